"""The robot's execution errors, the timing shift along the flight, and outcome measurement."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from spinback.control.types import CommandIssue, HitState, RacketCommand
from spinback.physics import Failure, ReturnOutcome, integrate
from spinback.reality import (
    REALITY_BALL,
    CameraConfig,
    RobotConfig,
    execute,
    measure_outcome,
    shift_along_flight,
)


def _commands(n: int, rng: np.random.Generator) -> RacketCommand:
    v = rng.normal(0.0, 1.5, (n, 3))
    normal = rng.normal(0.0, 1.0, (n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return RacketCommand(
        velocity=v,
        normal=normal,
        alpha=np.zeros(n),
        beta=np.zeros(n),
        feasible=np.ones(n, dtype=bool),
        issue=np.zeros(n, dtype=np.int8),
        planned_v=np.zeros((n, 3)),
        residual_spin=np.zeros((n, 3)),
    )


def test_execution_error_statistics() -> None:
    """Gain, per-component velocity error, RMS normal tilt and timing std as configured."""
    n = 40_000
    cfg = RobotConfig()
    cmd = _commands(n, np.random.default_rng(0))
    executed, ex = execute(cmd, cfg, np.random.default_rng(1))
    speed = np.linalg.norm(cmd.velocity, axis=1, keepdims=True)
    rel = (ex.velocity - cfg.velocity_gain * cmd.velocity) / speed
    assert rel.mean(axis=0) == pytest.approx(np.zeros(3), abs=4 * cfg.velocity_error / 200)
    assert rel.std(axis=0) == pytest.approx(np.full(3, cfg.velocity_error), rel=0.02)
    # Systematic gain: the least-squares factor between executed and commanded velocity.
    gain = np.sum(ex.velocity * cmd.velocity) / np.sum(cmd.velocity**2)
    assert gain == pytest.approx(cfg.velocity_gain, abs=1e-3)
    np.testing.assert_allclose(np.linalg.norm(ex.normal, axis=1), 1.0, atol=1e-12)
    angle = np.arccos(np.clip(np.sum(ex.normal * cmd.normal, axis=1), -1.0, 1.0))
    assert math.degrees(math.sqrt(np.mean(angle**2))) == pytest.approx(
        cfg.normal_error_deg, rel=0.02
    )
    # Timing: N(0, σ²) clipped at ±cσ: variance σ²(1 − 2cφ(c) − 2Q(c)(1 − c²)).
    clip = cfg.timing_clip
    z = clip
    phi = math.exp(-z * z / 2) / math.sqrt(2 * math.pi)
    tail = 0.5 * math.erfc(z / math.sqrt(2))
    var = 1 - 2 * z * phi - 2 * tail + 2 * tail * z * z
    assert ex.timing_error.std() == pytest.approx(cfg.timing_error * math.sqrt(var), rel=0.02)
    assert np.abs(ex.timing_error).max() <= clip * cfg.timing_error + 1e-15
    assert abs(ex.timing_error.mean()) < 4 * cfg.timing_error / 200
    # The executed command keeps the command's feasibility and plan.
    np.testing.assert_array_equal(executed.velocity, ex.velocity)
    np.testing.assert_array_equal(executed.feasible, cmd.feasible)


def test_perfect_robot_and_infeasible_rows() -> None:
    cmd = _commands(50, np.random.default_rng(2))
    executed, ex = execute(cmd, RobotConfig.perfect(), np.random.default_rng(3))
    np.testing.assert_array_equal(executed.velocity, cmd.velocity)
    np.testing.assert_allclose(executed.normal, cmd.normal, atol=1e-15)
    np.testing.assert_array_equal(ex.timing_error, 0.0)
    # Infeasible commands may hold NaN: they are passed through untouched, without warnings,
    # and the draws (hence the other strokes' errors) do not depend on them.
    vel = cmd.velocity.copy()
    vel[::3] = np.nan
    feasible = np.ones(50, dtype=bool)
    feasible[::3] = False
    issue = np.where(feasible, 0, CommandIssue.PLAN_INFEASIBLE).astype(np.int8)
    bad = dataclasses.replace(cmd, velocity=vel, feasible=feasible, issue=issue)
    out_bad, ex_bad = execute(bad, RobotConfig(), np.random.default_rng(4))
    out_ok, ex_ok = execute(cmd, RobotConfig(), np.random.default_rng(4))
    assert np.all(np.isnan(out_bad.velocity[::3]))
    np.testing.assert_array_equal(out_bad.velocity[feasible], out_ok.velocity[feasible])
    np.testing.assert_array_equal(ex_bad.timing_error, ex_ok.timing_error)


def _hits(n: int) -> HitState:
    rng = np.random.default_rng(5)
    return HitState(
        t=rng.uniform(0.4, 0.8, n),
        p=np.column_stack([rng.uniform(-0.5, 0.5, n), np.full(n, 1.57), rng.uniform(0.1, 0.5, n)]),
        v=np.column_stack([rng.uniform(-1, 1, n), rng.uniform(3, 7, n), rng.uniform(-2, 2, n)]),
        w=rng.uniform(-150, 150, (n, 3)),
    )


def test_shift_along_flight_matches_integrate_and_reverses() -> None:
    hit = _hits(6)
    dt = 0.0042
    fwd = shift_along_flight(hit, np.full(6, dt), REALITY_BALL)
    # physics.integrate with the same five equal RK4 steps is the same scheme.
    p_ref, v_ref = integrate(hit.p, hit.v, hit.w, dt, REALITY_BALL, dt=dt / 5)
    np.testing.assert_allclose(fwd.p, p_ref, atol=1e-13)
    np.testing.assert_allclose(fwd.v, v_ref, atol=1e-12)
    np.testing.assert_allclose(fwd.w, hit.w * math.exp(-REALITY_BALL.spin_decay * dt), rtol=1e-13)
    np.testing.assert_allclose(fwd.t, hit.t + dt)
    # Per-ball shifts, both signs: going back by the same time returns the start (RK4 at 1 ms:
    # the round trip error is far below a micrometre).
    shifts = np.array([-0.009, -0.003, 0.0, 0.002, 0.006, 0.009])
    there = shift_along_flight(hit, shifts, REALITY_BALL)
    back = shift_along_flight(there, -shifts, REALITY_BALL)
    np.testing.assert_allclose(back.p, hit.p, atol=1e-9)
    np.testing.assert_allclose(back.v, hit.v, atol=1e-8)
    np.testing.assert_allclose(back.w, hit.w, rtol=1e-12)
    np.testing.assert_array_equal(there.p[2], hit.p[2])
    # To first order the ball moves v·δt.
    np.testing.assert_allclose(there.p - hit.p, hit.v * shifts[:, None], atol=5e-4)


def test_measure_outcome_noise() -> None:
    n = 20_000
    rng = np.random.default_rng(6)
    landed = rng.random(n) < 0.8
    outcome = ReturnOutcome(
        success=landed,
        failure=np.where(landed, Failure.NONE, Failure.NET).astype(np.int8),
        landed=landed,
        landing=np.where(landed[:, None], rng.uniform(-1, 0, (n, 2)), 0.0),
        net_crossed=np.ones(n, dtype=bool),
        net_height=rng.uniform(0.15, 0.4, n),
    )
    cam = CameraConfig(outcome_noise_mm=(1.0, 2.0, 3.0))
    land, net = measure_outcome(outcome, cam, rng)
    err = np.column_stack([land - outcome.landing, net - outcome.net_height])[landed]
    assert np.all(np.abs(err) <= np.array([1e-3, 2e-3, 3e-3]) + 1e-15)
    # Uniform on ±h: std h/√3.
    np.testing.assert_allclose(
        err.std(axis=0), np.array([1e-3, 2e-3, 3e-3]) / math.sqrt(3), rtol=0.03
    )
    np.testing.assert_array_equal(land[~landed], 0.0)


def test_bad_robot_and_camera_configs() -> None:
    with pytest.raises(ValueError, match="velocity_error"):
        RobotConfig(velocity_error=-0.1)
    with pytest.raises(ValueError, match="normal_error_deg"):
        RobotConfig(normal_error_deg=45.0)
    with pytest.raises(ValueError, match="timing"):
        RobotConfig(timing_error=0.03)
    with pytest.raises(ValueError, match="rate_hz"):
        CameraConfig(rate_hz=0.0)
    with pytest.raises(ValueError, match="noise_mm"):
        CameraConfig(noise_mm=(1.0, 2.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="drop_prob"):
        CameraConfig(drop_prob=1.0)
    assert CameraConfig().interval == pytest.approx(0.005)
