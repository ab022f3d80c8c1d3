"""The viewer's pages: their traces and menu, self-contained HTML, and what a real browser
(headless Chromium) draws of them."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("plotly", reason="the [viewer] extra (plotly) is missing")

from spinback.data import Trajectory
from spinback.experiments.episodes import stroke_test_balls
from spinback.experiments.evaluate import make_policy
from spinback.experiments.recording_scene import recording_scene
from spinback.experiments.viewer import (
    COLOURS,
    episodes_figure,
    recording_figure,
    write_html,
)
from spinback.physics import BallParams
from tests.calibrate.reference_flight import flight_positions

PARAMS = BallParams()
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")


@pytest.fixture(scope="module")
def played():
    policy = make_policy("oracle", "100-1-1-3", PARAMS)
    return stroke_test_balls(policy, "100-1-1-3", episodes=4, seed=1)


@pytest.fixture(scope="module")
def recording() -> Trajectory:
    t = np.arange(160) * 0.005
    x, _, _ = flight_positions([0.0, -1.37, 0.3], [0.1, 5.0, 1.6], [0, 0, 0], PARAMS, t)
    return Trajectory(t=t, positions=x, source="synthetic")


def _by_name(fig, name: str) -> list:
    return [tr for tr in fig.data if tr.name == name]


def test_episode_page_traces_and_menu(played) -> None:
    scenes = [played.scene(i) for i in range(3)]
    labels = [f"episode {i}" for i in range(3)]
    fig = episodes_figure(scenes, labels, title="oracle")
    incoming = _by_name(fig, "incoming flight")
    assert len(incoming) == 3 * 3  # three episodes, three views each
    np.testing.assert_allclose(incoming[0].z, scenes[0].incoming[:, 2])  # the 3D view
    np.testing.assert_allclose(incoming[1].y, scenes[0].incoming[:, 0])  # top: x against y
    np.testing.assert_allclose(incoming[2].y, scenes[0].incoming[:, 2])  # side: z against y
    assert incoming[0].line.color == COLOURS["incoming"]
    normal = _by_name(fig, "racket normal")[0]
    np.testing.assert_allclose(normal.x[0], scenes[0].hit[0])
    returns = _by_name(fig, "return flight")
    assert len(returns) == 9 and [r.visible for r in returns[::3]] == [True, False, False]
    buttons = fig.layout.updatemenus[0].buttons
    assert [b.label for b in buttons] == labels
    for k, button in enumerate(buttons):
        visible = button.args[0]["visible"]
        assert len(visible) == len(fig.data)
        shown = {id(tr) for tr, v in zip(fig.data, visible, strict=True) if v}
        # Each entry shows its own episode's return and no other's, and always the net.
        assert [id(r) in shown for r in returns[::3]] == [j == k for j in range(3)]
        assert all(id(tr) in shown for tr in _by_name(fig, "net"))
        assert scenes[k].caption in button.args[1]["title.text"]
    with pytest.raises(ValueError, match="one label per scene"):
        episodes_figure(scenes, labels[:2])


def test_recording_page_shows_prediction_and_truth(recording) -> None:
    scene = recording_scene(recording, PARAMS, points=20, fit_spin=False)
    # A noise-free flight fitted without spin: the prediction is the flight itself.
    truth = np.array(
        [np.interp(scene.predicted_t, recording.t, recording.positions[:, j]) for j in range(3)]
    ).T
    inside = scene.predicted_t <= recording.t[-1]
    assert np.abs(scene.predicted[inside] - truth[inside]).max() < 5e-3
    assert scene.bounce_recorded is not None and scene.bounce_predicted is not None
    assert np.hypot(*(scene.bounce_predicted[:2] - scene.bounce_recorded[:2])) < 0.01
    assert len(scene.fitted) == 20 and "20 points fitted" in scene.caption
    fig = recording_figure(scene)
    names = {tr.name for tr in fig.data}
    assert {"recorded samples (truth)", "samples fitted", "predicted flight"} <= names
    assert {"recorded bounce", "predicted bounce", "predicted hit plane"} <= names
    assert len(_by_name(fig, "recorded samples (truth)")[0].x) == len(recording)


def test_html_is_self_contained(played, tmp_path) -> None:
    path = write_html(episodes_figure([played.scene(0)], ["episode 0"]), tmp_path / "v.html")
    html = path.read_text(encoding="utf-8")
    assert "<html>" in html[:200] and html.rstrip().endswith("</html>")
    assert "<script src=" not in html  # plotly.js is inline: nothing to fetch
    assert "Plotly.newPlot" in html and len(html) > 1_000_000


# --------------------------------------------------------------------------------------------
# In a real browser
# --------------------------------------------------------------------------------------------


def _browser() -> str:
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    pytest.skip(
        f"no headless browser found (looked for {', '.join(BROWSERS)}): apt-get install chromium"
    )


def _chromium(page: Path, profile: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [
        _browser(),
        "--headless",
        "--disable-gpu",
        "--no-sandbox",
        "--enable-unsafe-swiftshader",  # WebGL in software, for the 3D view
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        "--window-size=1200,900",
        "--virtual-time-budget=15000",  # let plotly draw before the capture
        *args,
        page.resolve().as_uri(),
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=True)


def _near(image: np.ndarray, colour: str, tol: int = 30) -> int:
    """Pixels of ``image`` (H, W, 3) within ``tol`` of ``colour`` (#rrggbb) per channel."""
    rgb = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)])
    return int(np.all(np.abs(image.astype(int) - rgb) <= tol, axis=2).sum())


def test_chromium_draws_the_episode_and_recording_pages(played, recording, tmp_path) -> None:
    from PIL import Image

    episode = write_html(
        episodes_figure([played.scene(i) for i in range(2)], ["episode 0", "episode 1"]),
        tmp_path / "episodes.html",
    )
    dom = _chromium(episode, tmp_path / "profile", "--dump-dom").stdout
    # plotly drew it: its SVG layers, the WebGL canvas of the 3D view, and one SVG trace per
    # shown layer of the two flat views (invisible episode traces are not drawn).
    assert dom.count('class="main-svg"') >= 2 and "gl-container" in dom and "<canvas" in dom
    shown_2d = 2 * (3 + 8)  # two views × (table, centre line, net + the episode's 8 layers)
    assert dom.count('class="trace scatter') == shown_2d
    shot = tmp_path / "episodes.png"
    _chromium(episode, tmp_path / "profile", f"--screenshot={shot}")
    image = np.asarray(Image.open(shot).convert("RGB"))
    assert image.shape == (900, 1200, 3)
    assert (image.min(axis=2) < 240).mean() > 0.05  # not a blank page
    for layer in ("incoming", "return", "bounce", "table"):
        assert _near(image, COLOURS[layer]) > 40, f"no {layer} colour on the page"
    # The recording page has no return flight: the check above can fail.
    page = write_html(recording_figure(recording_scene(recording, PARAMS)), tmp_path / "r.html")
    shot = tmp_path / "recording.png"
    _chromium(page, tmp_path / "profile", f"--screenshot={shot}")
    image = np.asarray(Image.open(shot).convert("RGB"))
    assert _near(image, COLOURS["incoming"]) > 40 and _near(image, COLOURS["prediction"]) > 40
    assert _near(image, COLOURS["return"], tol=10) < 10
