"""The estimator on streaming windows: through the bounce, ragged lengths, its own uncertainty.

Every test runs both engines of ``estimate_hit_state`` (batched numpy and compiled per ball);
the last tests compare the two on the same windows."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.control import FitConfig, estimate_hit_state
from spinback.control.estimate import ENGINES
from spinback.env.episode import TaskConfig, sample_tasks
from spinback.physics import BallParams

PARAMS = BallParams()


def _tasks(group: str, n: int, seed: int, lead: float = 0.15):
    return sample_tasks(n, TaskConfig(group=group, lead=lead), np.random.default_rng(seed), PARAMS)


def _estimate(req, cfg: FitConfig, engine: str, positions=None, times=None, stamped: bool = True):
    """``estimate_hit_state`` of the request's frames (or ``positions``) with their stamps (or
    ``times``; none when not ``stamped``)."""
    positions = req.positions if positions is None else positions
    times = (req.times if times is None else times) if stamped else None
    return estimate_hit_state(
        positions, req.obs_dt, req.y_hit, PARAMS, cfg, times=times, engine=engine
    )


@pytest.mark.parametrize("engine", ENGINES)
def test_noise_free_flight_through_the_bounce_is_recovered(engine: str) -> None:
    """Windows that hold the bounce and frames after it: the hit state to 1e-6."""
    tasks = _tasks("300-0-0-0", 60, 1)
    req = tasks.request()
    t_last = np.nanmax(req.times, axis=1)
    seen = t_last > tasks.serves.bounce_t + 0.03  # ≥ 3 frames after the bounce
    assert seen.sum() > 20
    cfg = FitConfig.for_group(300.0, (0.0, 0.0, 0.0), noise_floor=1e-7)
    hit, fit = _estimate(req, cfg, engine)
    assert fit.ok.all()
    truth = tasks.hit
    np.testing.assert_allclose(hit.p[seen], truth.p[seen], atol=1e-6)
    np.testing.assert_allclose(hit.v[seen], truth.v[seen], atol=1e-6)
    np.testing.assert_allclose(hit.w[seen], truth.w[seen], atol=1e-4)  # rad/s: 1e-6 relative


@pytest.mark.parametrize("engine", ENGINES)
def test_stamps_on_the_grid_equal_the_padded_grid(engine: str) -> None:
    """The same frames with stamps, or as NaN-padded rows on the grid: one answer."""
    tasks = _tasks("100-1-1-3", 40, 2)
    req = tasks.request()
    cfg = FitConfig.for_group(100.0, (1.0, 1.0, 3.0))
    a, _ = _estimate(req, cfg, engine)
    b, _ = _estimate(req, cfg, engine, stamped=False)
    np.testing.assert_allclose(a.p, b.p, atol=1e-9)
    np.testing.assert_allclose(a.w, b.w, atol=1e-6)
    # Shuffled columns with their stamps: still the same balls.
    perm = np.random.default_rng(0).permutation(req.positions.shape[1])
    c, _ = _estimate(req, cfg, engine, req.positions[:, perm], req.times[:, perm])
    np.testing.assert_allclose(c.p, a.p, atol=1e-9)


@pytest.mark.parametrize("engine", ENGINES)
def test_reported_uncertainty_matches_the_actual_error(engine: str) -> None:
    """Over many noisy balls the reported hit std is within ±30 % of the actual error std."""
    tasks = _tasks("100-2-2-5", 300, 3)
    req = tasks.request()
    cfg = FitConfig.for_group(100.0, (2.0, 2.0, 5.0))
    hit, fit = _estimate(req, cfg, engine)
    ok = fit.ok
    assert ok.mean() > 0.99
    err = np.concatenate(
        [
            (hit.t - tasks.hit.t)[:, None],
            hit.p - tasks.hit.p,
            hit.v - tasks.hit.v,
            hit.w - tasks.hit.w,
        ],
        axis=1,
    )[ok]
    reported = np.sqrt(np.mean(fit.hit_std[ok] ** 2, axis=0))
    for j in (0, 1, 3, 4, 5, 6, 7, 8, 9):  # p_y is the plane itself
        ratio = err[:, j].std() / reported[j]
        assert 0.7 <= ratio <= 1.3, (j, ratio)


@pytest.mark.parametrize("engine", ENGINES)
def test_gross_outliers_are_dropped(engine: str) -> None:
    tasks = _tasks("100-1-1-3", 30, 4)
    req = tasks.request()
    bad = req.positions.copy()
    bad[:, 10] += [0.0, 0.0, 0.25]  # a tracking jump on one frame of every ball
    cfg = FitConfig.for_group(100.0, (1.0, 1.0, 3.0), outlier_sigma=5.0)
    clean, _ = _estimate(req, cfg, engine)
    hit, fit = _estimate(req, cfg, engine, bad)
    np.testing.assert_array_equal(fit.n_valid, np.isfinite(req.times).sum(axis=1) - 1)
    np.testing.assert_allclose(hit.p, clean.p, atol=2e-3)


@pytest.mark.parametrize("group", ["100-1-1-3", "300-2-2-5"])
@pytest.mark.parametrize("engine", ENGINES)
def test_streaming_beats_the_paper_window(group: str, engine: str) -> None:
    """Watching through the bounce pins the hit point far better than the first 20 frames."""
    stream = _tasks(group, 100, 5)
    paper = sample_tasks(100, TaskConfig(group=group), np.random.default_rng(5), PARAMS)
    w, *noise = (float(x) for x in group.split("-"))
    cfg = FitConfig.for_group(w, tuple(noise))
    errs = []
    for tasks in (stream, paper):
        req = tasks.request()
        hit, _ = _estimate(req, cfg, engine)
        errs.append(np.median(np.linalg.norm(hit.p - tasks.hit.p, axis=1)))
    assert errs[0] < 0.3 * errs[1], errs


@pytest.mark.parametrize("engine", ENGINES)
def test_a_net_the_camera_saw_the_ball_pass_does_not_stop_the_prediction(engine: str) -> None:
    """Among 1,000 streaming windows, some end just past the net (seed 0 holds one whose fit
    grazes the net top): every prediction still reaches the plane, the camera saw the balls
    clear the net."""
    tasks = _tasks("100-1-1-3", 1000, 0)
    req = tasks.request()
    cfg = FitConfig.for_group(100.0, (1.0, 1.0, 3.0))
    hit, fit = _estimate(req, cfg, engine)
    assert fit.reached.mean() == 1.0
    np.testing.assert_allclose(hit.p[:, 1], req.y_hit)


@pytest.mark.parametrize("lead", [0.15, None])
def test_the_engines_agree(lead: float | None) -> None:
    """The compiled engine runs the batched algorithm: on noisy windows most balls get the
    same hit to 1e-6 m, and the others (fits stopped at a minimum where the model is not
    smooth, across the bounce) differ by far less than the noise moves the estimate; both
    are as close to the truth; the flags agree."""
    tasks = _tasks("300-2-2-5", 300, 7, lead=lead)
    req = tasks.request()
    cfg = FitConfig.for_group(300.0, (2.0, 2.0, 5.0), outlier_sigma=5.0)
    runs = [_estimate(req, cfg, engine) for engine in ENGINES]
    (a, fa), (b, fb) = runs
    np.testing.assert_array_equal(fa.ok, fb.ok)
    np.testing.assert_array_equal(fa.enough_points, fb.enough_points)
    gap = np.linalg.norm(a.p - b.p, axis=1)
    if lead is None:  # the paper's window, no bounce: every ball, to the fit's tolerance
        assert np.max(gap) < 1e-6
    assert np.mean(gap < 1e-6) >= 0.9, np.mean(gap < 1e-6)
    assert np.quantile(gap, 0.99) < 1e-3
    # The largest gaps are within two of the hit's own standard deviations (x, z).
    std = np.linalg.norm(fa.hit_std[:, [1, 3]], axis=1)
    assert np.all(gap[fa.ok] <= 2.0 * std[fa.ok] + 1e-6)
    assert np.median(gap) < 1e-8
    errors = [np.median(np.linalg.norm(h.p - tasks.hit.p, axis=1)) for h in (a, b)]
    np.testing.assert_allclose(errors[1], errors[0], rtol=0.03)
    same = gap < 1e-6
    np.testing.assert_allclose(fb.hit_std[same], fa.hit_std[same], rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose(fb.covariance[same], fa.covariance[same], rtol=1e-3, atol=1e-12)


def test_the_compiled_engine_flags_what_it_cannot_fit() -> None:
    """Too few frames, dropped frames, a bad engine name: as the batched engine."""
    tasks = _tasks("100-1-1-3", 6, 8)
    req = tasks.request()
    pos, times = req.positions.copy(), req.times.copy()
    pos[0, 3:] = np.nan  # 3 frames: too few
    pos[1, ::2] = np.nan  # every other frame dropped
    cfg = FitConfig.for_group(100.0, (1.0, 1.0, 3.0))
    (a, fa), (b, fb) = (_estimate(req, cfg, e, pos, times) for e in ENGINES)
    assert not fb.enough_points[0] and not fb.ok[0]
    np.testing.assert_array_equal(fa.ok, fb.ok)
    np.testing.assert_array_equal(fa.n_valid, fb.n_valid)
    np.testing.assert_allclose(fb.p0[0], np.nanmean(pos[0], axis=0))
    np.testing.assert_allclose(b.p[1:], a.p[1:], atol=1e-6)
    assert np.all(np.isfinite(b.p)) and np.all(np.isfinite(fb.covariance))
    with pytest.raises(ValueError, match="'fortran'"):
        _estimate(req, cfg, "fortran", pos, times)


def test_the_compiled_engine_gives_the_same_numbers_on_any_number_of_threads() -> None:
    """Each ball is fitted on its own: slices of the balls in threads change nothing."""
    numba = pytest.importorskip("numba")
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one numba thread only")
    tasks = _tasks("100-1-1-3", 200, 9)
    req = tasks.request()
    cfg = FitConfig.for_group(100.0, (1.0, 1.0, 3.0))
    previous = numba.get_num_threads()
    runs = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            runs.append(_estimate(req, cfg, "compiled"))
    finally:
        numba.set_num_threads(previous)
    (a, fa), (b, fb) = runs
    for x, y in ((a.p, b.p), (a.w, b.w), (fa.covariance, fb.covariance), (fa.rms, fb.rms)):
        np.testing.assert_array_equal(x, y)
