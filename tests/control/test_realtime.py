"""The compiled single-ball paths against the batched code they port."""

from __future__ import annotations

import numpy as np

from spinback.control import _realtime as rt
from spinback.control.controller import ControllerConfig, StrokeController, _Compiled
from spinback.control.planner import plan_stroke
from spinback.env.episode import TaskConfig, sample_tasks
from spinback.physics import BallParams, Table
from spinback.physics._kernel import (
    N_OUT_FLOAT,
    N_OUT_INT,
    OI_BOUNCES,
    flight_constants,
    fly_one,
    fly_serial,
)

PARAMS = BallParams()


def _starts(rng: np.random.Generator, m: int) -> np.ndarray:
    """(m, 9) serve-like states at the server's end of the table: p, v, ω."""
    return np.column_stack(
        [
            rng.uniform(-0.5, 0.5, m),
            rng.uniform(-1.4, -1.2, m),
            rng.uniform(0.1, 0.5, m),
            rng.uniform(-1, 1, m),
            rng.uniform(3, 7, m),
            rng.uniform(-1, 2, m),
            rng.uniform(-300, 300, (m, 3)),
        ]
    )


def test_fly_one_is_the_block_kernel_for_one_ball() -> None:
    """The scalar single-ball loop gives the blocked kernel's numbers to the last bit."""
    rng = np.random.default_rng(0)
    m = 300
    state = _starts(rng, m)
    cases = (
        (Table().without_net(), False, 1e9, 80),  # the fit's flights
        (Table(), False, 1.57, 0),  # to the hitting plane: net, bounce, stop plane
        (Table().without_net(), True, 1e9, 0),  # the planner's landings
        (Table(), False, 1.57, 300),  # recorded past the end of the flight
    )
    endings: set[int] = set()
    for params in (PARAMS, PARAMS.replace(spin_decay=0.5)):
        for table, stop_on_table, y_stop, n_record in cases:
            c = flight_constants(params, table, y_stop, 1.0)
            ob = np.zeros((m, N_OUT_FLOAT))
            oi = np.zeros((m, N_OUT_INT), dtype=np.int32)
            rec = np.zeros((m, max(n_record, 1), 3))
            fly_serial(state, c, stop_on_table, 0.008, 250, n_record, ob, oi, rec)
            ob1, oi1, rec1 = np.zeros_like(ob), np.zeros_like(oi), np.zeros_like(rec)
            for i in range(m):
                fly_one(i, state, c, stop_on_table, 0.008, 250, n_record, ob1, oi1, rec1)
            np.testing.assert_array_equal(ob1, ob)
            np.testing.assert_array_equal(oi1, oi)
            np.testing.assert_array_equal(rec1, rec)
            endings |= set(np.unique(oi[:, 0]).tolist())
    assert len(endings) >= 4  # plane, landed, net, floor, timeout: the event paths ran


def test_compiled_plan_equals_plan_stroke() -> None:
    """The compiled aerodynamic plan and minimum-norm racket against ``plan_stroke``."""
    tasks = sample_tasks(40, TaskConfig(group="300-0-0-0"), np.random.default_rng(4), PARAMS)
    hit = tasks.hit
    for max_speed in (10.0, 2.5):  # 2.5 m/s: some strokes are too fast for the robot
        config = ControllerConfig(max_speed=max_speed)
        compiled = _Compiled(PARAMS, config)
        buffers = rt.RealtimeBuffers.allocate(16, compiled.record)
        batched = plan_stroke(
            hit.p, hit.v, hit.w, config.target, config.net_height, PARAMS, max_speed=max_speed
        )
        for i in range(len(tasks)):
            rt.plan_stroke_one(
                hit.p[i].copy(),
                hit.v[i].copy(),
                hit.w[i].copy(),
                compiled.cp,
                compiled.c_plan,
                buffers,
            )
            res = buffers.command
            assert int(res[14]) == batched.issue[i]
            np.testing.assert_allclose(res[0:3], batched.velocity[i], atol=1e-9)
            np.testing.assert_allclose(res[3:6], batched.normal[i], atol=1e-9)
            np.testing.assert_allclose(res[8:11], batched.planned_v[i], atol=1e-9)
            np.testing.assert_allclose(res[11:14], batched.residual_spin[i], atol=1e-6)
            np.testing.assert_allclose(res[6:8], [batched.alpha[i], batched.beta[i]], atol=1e-9)
        assert (batched.issue == 0).any()
    assert (batched.issue != 0).any()


def test_hit_covariance_matches_the_batched_propagation() -> None:
    """The hit's covariance of a decision is the fit's, carried to the plane as the batched
    estimator carries it (same Jacobian steps), for the same fitted state."""
    from spinback.control.estimate import FitResult, _hit_covariance
    from spinback.control.types import HitState

    tasks = sample_tasks(
        3, TaskConfig(group="100-1-1-3", lead=0.0), np.random.default_rng(9), PARAMS
    )
    req = tasks.request()
    ctl = StrokeController(PARAMS)
    for k in range(200):
        decision = ctl.update(req.times[0, k], req.positions[0, k])
        if decision is not None:
            break
    assert decision is not None
    theta = ctl._b.theta.copy()
    cov = ctl._b.cov.copy()
    fit = FitResult(
        p0=theta[None, 0:3],
        v0=theta[None, 3:6],
        w0=theta[None, 6:9],
        w0_std=np.zeros((1, 3)),
        rms=np.zeros(1),
        n_valid=np.array([10]),
        enough_points=np.array([True]),
        converged=np.array([True]),
        iterations=np.array([1]),
        covariance=cov[None],
    )
    hit = HitState(t=decision.hit.t - ctl._t0, p=decision.hit.p, v=decision.hit.v, w=decision.hit.w)
    expected = _hit_covariance(fit, hit, np.array([True]), PARAMS, Table(), 0.008, 1.57)[0]
    np.testing.assert_allclose(decision.hit_covariance, expected, rtol=1e-6, atol=1e-12)


def test_small_solves_equal_numpy() -> None:
    """The fit's in-place solves: one factorisation reused for the nine columns of an inverse
    gives LAPACK's answer, as one elimination per system does."""
    rng = np.random.default_rng(5)
    lu, piv, x = np.zeros((9, 9)), np.zeros(9), np.zeros(9)
    unit, s, col, inv = np.zeros((9, 9)), np.zeros(9), np.zeros(9), np.zeros((9, 9))
    for n in (3, 9):
        for _ in range(50):
            a = rng.normal(size=(n, n)) * rng.lognormal(size=(n, 1))
            b = rng.normal(size=n)
            rt._lu_solve(a, b, n, x[:n], lu[:n, :n], piv[:n])
            np.testing.assert_allclose(x[:n], np.linalg.solve(a, b), rtol=1e-8, atol=1e-10)
    for _ in range(50):
        j = rng.normal(size=(40, 9)) * rng.lognormal(size=9)  # columns of very different scale
        a = j.T @ j
        rt._inverse9(a, inv, unit, lu, s, col, x, piv)
        np.testing.assert_allclose(inv @ a, np.eye(9), atol=1e-8)


def test_the_fit_flight_is_the_same_under_a_horizontal_shift() -> None:
    """What lets the compiled fit take its x₀, y₀ Jacobian columns as the identity through the
    bounce: on the fit's table (no net) a start shifted horizontally gives the same flight,
    shifted, bounce and spin included."""
    rng = np.random.default_rng(3)
    m = 200
    state = _starts(rng, m)
    shift = np.zeros(9)
    shift[:2] = 0.013, -0.021
    c = flight_constants(PARAMS, Table().without_net(), 1e9, 1.0)
    runs = []
    for start in (state, state + shift):
        ob = np.zeros((m, N_OUT_FLOAT))
        oi = np.zeros((m, N_OUT_INT), dtype=np.int32)
        rec = np.zeros((m, 120, 3))
        fly_serial(start, c, False, 0.008, 119, 120, ob, oi, rec)
        runs.append((oi, rec))
    (oi0, rec0), (oi1, rec1) = runs
    # One bounce in both: the others leave the footprint (a shifted second bounce can fall
    # on the other side of the table's edge; the fit's 1e-6 m steps never meet an edge).
    bounced = (oi0[:, OI_BOUNCES] == 1) & (oi1[:, OI_BOUNCES] == 1)
    assert bounced.sum() >= 50
    np.testing.assert_allclose(
        rec1[bounced] - rec0[bounced], np.broadcast_to(shift[:3], rec0[bounced].shape), atol=1e-12
    )
