"""The env's pictures: rgb_array frames, the human window (headless), the vector env, video."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import spinback  # noqa: F401  (registers spinback/ReturnBall-v0)
from spinback.env.episode import TaskConfig, play, sample_tasks
from spinback.env.gym import EnvConfig, ReturnBallEnv, ReturnBallVectorEnv, action_to_command
from spinback.env.render import episode_scene, render_rgb
from spinback.physics import BallParams

PARAMS = BallParams()


def test_scene_follows_the_episode() -> None:
    """The incoming flight runs from the serve to the true hit point through the bounce; the
    return starts there and ends at the landing point; before the stroke there is none."""
    tasks = sample_tasks(3, TaskConfig(group="100-0-0-0"), np.random.default_rng(2), PARAMS)
    before = episode_scene(tasks, 1, PARAMS)
    np.testing.assert_allclose(before.incoming[0], tasks.serves.p0[1])
    np.testing.assert_allclose(before.incoming[-1], tasks.hit.p[1], atol=1e-9)
    assert before.incoming[:, 2].min() == pytest.approx(PARAMS.r, abs=0.01)  # the bounce
    assert before.outgoing is None and before.normal is None
    assert len(before.observed) == 20
    cfg = EnvConfig(task=tasks.config, action="spin-oracle")
    command = action_to_command(tasks.hit.w / cfg.spin_scale, tasks, cfg, PARAMS)
    result = play(tasks, command, PARAMS)
    assert result.outcome.success.all()
    after = episode_scene(tasks, 1, PARAMS, command, result)
    assert after.outgoing is not None and after.landing is not None
    np.testing.assert_allclose(after.outgoing[0], tasks.hit.p[1], atol=1e-9)
    np.testing.assert_allclose(after.outgoing[-1, :2], after.landing, atol=1e-6)
    np.testing.assert_allclose(after.landing, tasks.target[1], atol=5e-3)
    assert "success" in after.caption


def test_rgb_array_frames() -> None:
    env = ReturnBallEnv(group="100-1-1-3", render_mode="rgb_array")
    blank = env.render()  # before any episode: the table alone
    assert blank is not None and blank.shape == (480, 640, 3) and blank.dtype == np.uint8
    env.reset(seed=0)
    incoming = env.render()
    env.step(np.zeros(3, dtype=np.float32))
    struck = env.render()
    assert incoming is not None and struck is not None
    assert struck.shape == (480, 640, 3) and struck.dtype == np.uint8
    changed = lambda a, b: np.mean(np.any(a != b, axis=2))  # noqa: E731
    assert changed(blank, incoming) > 0.01 and changed(incoming, struck) > 0.001
    assert len(np.unique(struck.reshape(-1, 3), axis=0)) > 20  # a picture, not a flat colour
    env.close()


def test_gym_make_with_rgb_array_as_sb3_asks_for_it() -> None:
    """Stable-Baselines3's make_vec_env builds each env as gym.make(id, render_mode="rgb_array")."""
    env = gym.make("spinback/ReturnBall-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (480, 640, 3)
    env.close()


def test_human_mode_runs_headless() -> None:
    """On a machine without a display (the Agg backend) the window is drawn, not shown."""
    import matplotlib

    matplotlib.use("Agg")
    env = ReturnBallEnv(group="100-1-1-3", render_mode="human")
    env.reset(seed=1)
    env.step(np.zeros(3, dtype=np.float32))
    assert env.render() is None
    env.close()
    import matplotlib.pyplot as plt

    assert not plt.get_fignums()  # close() closed the window


def test_vector_env_renders_each_sub_env() -> None:
    vec = ReturnBallVectorEnv(2, action="racket", render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert frames is not None and len(frames) == 2
    assert all(f.shape == (480, 640, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # two different balls
    with pytest.raises(ValueError, match="human"):
        ReturnBallVectorEnv(2, render_mode="human")
    assert render_rgb(None).shape == (480, 640, 3)


@pytest.mark.skipif(
    importlib.util.find_spec("moviepy") is None,
    reason="moviepy is not installed: gymnasium's RecordVideo writes videos with it",
)
def test_record_video(tmp_path: Path) -> None:
    from gymnasium.wrappers import RecordVideo

    videos = tmp_path / "videos"  # a new folder: RecordVideo warns about an existing one
    env = RecordVideo(
        gym.make("spinback/ReturnBall-v0", render_mode="rgb_array"),
        str(videos),
        episode_trigger=lambda i: True,
        disable_logger=True,
    )
    for seed in range(2):
        env.reset(seed=seed)
        env.step(env.action_space.sample())
    env.close()
    assert len(list(videos.glob("*.mp4"))) == 2
    assert all(p.stat().st_size > 1000 for p in videos.glob("*.mp4"))
