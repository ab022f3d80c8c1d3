"""``spinback view`` through the CLI runner: pages of a policy's worst test episodes (also of a
trained DRL run), of a recording, and its errors as messages."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.data import Trajectory, trajectory_csv
from spinback.experiments.evaluate import evaluate_policy, make_policy, run_params
from spinback.physics import BallParams
from tests.calibrate.reference_flight import flight_positions
from tests.tiny import TINY_TRAIN

pytest.importorskip("plotly", reason="the [viewer] extra (plotly) is missing")

ENV = {"COLUMNS": "300"}


def _episodes(output: str) -> list[tuple[int, str, float]]:
    """(index, outcome, reward) of each episode line the command printed."""
    found = re.findall(r"episode (\d+) · (\w+) · reward ([-+]\d+\.\d+)", output)
    return [(int(i), o, float(r)) for i, o, r in found]


def _flat(output: str) -> str:
    return " ".join(output.replace("│", " ").split())


def test_worst_episodes_of_a_policy(tmp_path) -> None:
    out = tmp_path / "view.html"
    args = ["view", "--group", "300-2-2-5", "--policy", "traditional", "--episodes", "40"]
    res = CliRunner().invoke(app, [*args, "--worst", "4", "--out", str(out)], env=ENV)
    assert res.exit_code == 0, res.output
    shown = _episodes(res.output)
    errors = evaluate_policy(
        make_policy("traditional", "300-2-2-5", BallParams()), "300-2-2-5", episodes=40
    ).errors
    # The four lowest rewards of the same test balls evaluate strokes, worst first.
    assert [i for i, _, _ in shown] == np.argsort(errors.reward, kind="stable")[:4].tolist()
    assert [r for _, _, r in shown] == sorted(r for _, _, r in shown)
    html = out.read_text(encoding="utf-8")
    # The menu's labels, as the page's JSON writes them.
    assert all(json.dumps(f"episode {i} · {o}")[1:-1] in html for i, o, _ in shown)
    res = CliRunner().invoke(
        app, [*args, "--outcome", "success", "--limit", "2", "--out", str(out)], env=ENV
    )
    assert res.exit_code == 0, res.output
    shown = _episodes(res.output)
    assert [o for _, o, _ in shown] == ["success", "success"]
    assert [i for i, _, _ in shown] == np.flatnonzero(errors.success)[:2].tolist()


def test_a_trained_run(tmp_path) -> None:
    from spinback.learning.config import TrainConfig
    from spinback.learning.train import train

    run = tmp_path / "run"
    train(TrainConfig(group="100-0-0-0", episodes=200, **TINY_TRAIN), run)
    out = tmp_path / "drl.html"
    res = CliRunner().invoke(
        app,
        ["view", "--run", str(run), "--episodes", "30", "--index", "3", "7", "--out", str(out)],
        env=ENV,
    )
    assert res.exit_code == 0, res.output
    assert "drl on 100-0-0-0" in res.output  # the run's own group
    expected = evaluate_policy(
        make_policy("drl", "100-0-0-0", run_params(run), checkpoint=run),
        "100-0-0-0",
        episodes=30,
        params=run_params(run),
    ).errors.reward
    assert [(i, round(r, 2)) for i, _, r in _episodes(res.output)] == [
        (3, round(float(expected[3]), 2)),
        (7, round(float(expected[7]), 2)),
    ]
    res = CliRunner().invoke(
        app, ["view", "--run", str(run), "--policy", "fit", "--out", str(out)], env=ENV
    )
    assert res.exit_code == 2 and "--run is a drl policy" in _flat(res.output)


def test_a_recording_page(tmp_path) -> None:
    t = np.arange(150) * 0.005
    x, _, _ = flight_positions([0.0, -1.37, 0.3], [0.1, 5.0, 1.6], [0, 0, 0], BallParams(), t)
    path = tmp_path / "ball.csv"
    path.write_text(trajectory_csv(Trajectory(t=t, positions=x)))
    out = tmp_path / "rec.html"
    res = CliRunner().invoke(
        app, ["view", "--trajectory", str(path), "--no-spin", "--out", str(out)], env=ENV
    )
    assert res.exit_code == 0, res.output
    assert "20 points fitted" in res.output and "bounce error" in res.output
    html = out.read_text(encoding="utf-8")
    assert "predicted flight" in html and "recorded samples (truth)" in html


def test_errors_are_messages(tmp_path) -> None:
    out = tmp_path / "v.html"
    for args, message in (
        (["--outcome", "lost"], "'lost' is not one of success, failed, net"),
        (["--trajectory", str(tmp_path / "none.csv")], "no such data file"),
        (["--trajectory", str(out), "--worst", "3"], "--worst choose episodes"),
        (["--run", str(tmp_path)], "is not a training run folder"),
        (["--episodes", "5", "--index", "9"], "episode 9 is not among the 5"),
        (["--episodes", "200", "--limit", "150"], "more than one page holds"),
        (["--study", str(tmp_path)], "study.json"),
    ):
        res = CliRunner().invoke(app, ["view", *args, "--out", str(out)], env=ENV)
        assert res.exit_code == 2, (args, res.output)
        assert message in _flat(res.output), (args, res.output)
        assert "Traceback" not in res.output


def test_a_study_gives_its_seed_balls_and_params(tmp_path) -> None:
    params = BallParams(C_d=0.5).to_dict()
    settings = {
        "study": {"groups": ["100-1-1-3"], "seed": 5, "test_episodes": 12},
        "params": params,
    }
    (tmp_path / "study.json").write_text(json.dumps(settings))
    out = tmp_path / "v.html"
    args = ["view", "--study", str(tmp_path), "--group", "100-1-1-3", "--worst", "2"]
    res = CliRunner().invoke(app, [*args, "--out", str(out)], env=ENV)
    assert res.exit_code == 0, res.output
    assert "fit on 100-1-1-3, seed 5" in res.output and "of 12 test balls" in res.output
    errors = evaluate_policy(
        make_policy("fit", "100-1-1-3", BallParams(C_d=0.5)),
        "100-1-1-3",
        episodes=12,
        seed=5,
        params=BallParams(C_d=0.5),
    ).errors
    worst = np.argsort(errors.reward, kind="stable")[:2].tolist()
    assert [i for i, _, _ in _episodes(res.output)] == worst
    res = CliRunner().invoke(
        app, ["view", "--study", str(tmp_path), "--group", "300-1-1-3", "--out", str(out)], env=ENV
    )
    assert res.exit_code == 2 and "no group 300-1-1-3 (has 100-1-1-3)" in _flat(res.output)
