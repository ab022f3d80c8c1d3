"""The world watched with a streaming window: frames end before t_hit − lead, the policy gets
only frames and stamps, and the stroke log carries the variable-length windows through CSV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spinback.control.policies import FitPolicy
from spinback.control.types import StrokeDecision, StrokeRequest
from spinback.env.observe import frames_before
from spinback.reality import RealWorld, StrokeLog, read_strokes, write_strokes
from spinback.reality.world_file import default_world

LEAD = 0.15


class _Recorder:
    """A fit policy that keeps every request it is given."""

    name = "recorder"

    def __init__(self) -> None:
        self.inner = FitPolicy()
        self.seen: list[StrokeRequest] = []

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        self.seen.append(request)
        return self.inner.decide(request)


@pytest.fixture(scope="module")
def streamed():
    world = RealWorld(default_world(), lead=LEAD)
    balls = world.serve(40, np.random.default_rng(3))
    return world, balls


def test_windows_end_before_the_decision(streamed) -> None:
    world, balls = streamed
    cam = world.config.camera
    t_hit = balls.tasks.hit.t
    request = world.request(balls)
    assert request.lead == LEAD and request.times is not None
    counts = np.sum(np.isfinite(request.times), axis=1)
    np.testing.assert_array_equal(
        counts, frames_before(t_hit, LEAD, interval=cam.interval, latency=cam.latency)
    )
    # Frame k is stamped k/rate and really taken latency later: the last one is no later than
    # the decision, the next one would be.
    last = np.nanmax(request.times, axis=1) + cam.latency
    assert np.all(last <= t_hit - LEAD + 1e-9)
    assert np.all(last + cam.interval > t_hit - LEAD)
    assert len(set(counts.tolist())) > 1, "windows of different lengths"
    # Past a ball's last frame everything is padding.
    pad = ~np.isfinite(request.times)
    assert np.all(np.isnan(request.positions[pad]))
    # The paper's window of the same world is untouched.
    paper = world.with_lead(None)
    assert paper.lead is None and paper.with_lead(None) is paper
    same = paper.serve(40, np.random.default_rng(3))
    assert same.tasks.times is None and same.tasks.positions.shape[1] == cam.n_points


def test_play_shows_the_policy_no_truth(streamed) -> None:
    world, _ = streamed
    spy = _Recorder()
    log, result = world.play(spy, 30, np.random.default_rng(4))
    (request,) = spy.seen
    assert request.truth is None
    np.testing.assert_array_equal(request.times, result.balls.tasks.times)
    assert log.streaming and len(log) == 30
    np.testing.assert_array_equal(log.times, result.balls.tasks.times)
    np.testing.assert_array_equal(log.positions, result.balls.tasks.positions)


def test_streaming_log_round_trips_through_csv(tmp_path: Path, streamed) -> None:
    world, _ = streamed
    first, _ = world.play(FitPolicy(), 12, np.random.default_rng(5))
    second, _ = world.play(FitPolicy(), 9, np.random.default_rng(6), first_id=12)
    # A batch of one ball has no padding of its own: the join pads it all the same.
    single, _ = world.play(FitPolicy(), 1, np.random.default_rng(8), first_id=21)
    assert not single.streaming
    log = StrokeLog.concatenate([first, second, single])
    assert log.streaming and len(log) == 22
    assert log.n_points == max(first.n_points, second.n_points)
    assert log.obs_dt == pytest.approx(world.config.camera.interval)
    path = tmp_path / "strokes.csv"
    write_strokes(path, log)
    back = read_strokes(path)
    assert back.streaming
    request = back.request(lead=LEAD)
    assert request.lead == LEAD and request.truth is None
    np.testing.assert_array_equal(request.times, log.times)
    for name in StrokeLog.__dataclass_fields__:
        x, y = getattr(log, name), getattr(back, name)
        np.testing.assert_array_equal(x, y, err_msg=name)


def test_streaming_log_rules(streamed) -> None:
    world, _ = streamed
    log, _ = world.play(FitPolicy(), 10, np.random.default_rng(7))
    row = int(np.argmin(np.sum(np.isfinite(log.times), axis=1)))
    fields = {name: np.array(getattr(log, name)) for name in StrokeLog.__dataclass_fields__}
    gap = dict(fields, times=fields["times"].copy())
    gap["times"][row, 1] = np.nan
    gap["positions"] = fields["positions"].copy()
    gap["positions"][row, 1] = np.nan
    with pytest.raises(ValueError, match="timestamps must be given"):
        StrokeLog(**gap)
    seen = dict(fields, positions=fields["positions"].copy())
    seen["positions"][row, -1] = [0.0, 0.0, 0.2]
    with pytest.raises(ValueError, match="without a timestamp"):
        StrokeLog(**seen)
    longer = log.padded(log.n_points + 3)
    assert longer.n_points == log.n_points + 3 and longer.streaming
    assert np.all(np.isnan(longer.times[:, -3:])) and np.all(np.isnan(longer.positions[:, -3:]))
    np.testing.assert_array_equal(longer.times[:, : log.n_points], log.times)
