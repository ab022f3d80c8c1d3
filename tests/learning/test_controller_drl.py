"""The stroke controller with a DRL policy: its estimate, planned by the compiled planner."""

from __future__ import annotations

import math

import numpy as np
import torch

from spinback.control.controller import StrokeController
from spinback.control.estimate import FitConfig
from spinback.env.episode import TaskConfig, sample_tasks
from spinback.learning.agent import Actor
from spinback.learning.encoder import PhysicsEncoder, TrajectoryEncoder
from spinback.learning.nets import build
from spinback.learning.policy import DrlPolicy, deploy
from spinback.physics import BallParams

PARAMS = BallParams()


def _policy() -> DrlPolicy:
    """Untrained networks of the real shapes: what is tested is the plumbing, not the skill."""
    g = torch.Generator().manual_seed(0)
    encoder = build(lambda: TrajectoryEncoder(50, (64, 64)), g).eval()
    actor = build(lambda: Actor(50, (64, 64)), g).eval()
    return DrlPolicy(encoder, actor, 200.0, 1.57, 0.008, 20, params=PARAMS)


def _feed(ctl: StrokeController, req, i: int):
    """Ball i's frames, one update each from a reset, until the controller decides or stops
    tracking; the decision or None."""
    ctl.reset()
    for k in range(req.times.shape[1]):
        if not math.isfinite(req.times[i, k]):
            return None
        decision = ctl.update(req.times[i, k], req.positions[i, k])
        if decision is not None or ctl.status != "tracking":
            return decision
    return None


def test_drl_decision_is_its_own_decide_planned_compiled() -> None:
    """The paper encoder's policy: its estimate compiled, planned by the compiled planner."""
    policy = _policy()
    tasks = sample_tasks(
        6, TaskConfig(group="100-1-1-3", lead=0.0), np.random.default_rng(2), PARAMS
    )
    req = tasks.request()
    ctl = StrokeController(PARAMS, policy=policy)
    assert ctl.name == "drl" and ctl._plans_for is policy
    compared = 0
    for i in range(len(tasks)):
        decision = _feed(ctl, req, i)
        request = ctl.request()
        assert request.positions.shape == (1, 20, 3) and request.times is None
        theirs = policy.decide(request)
        if decision is None:  # an untrained policy may ask for an impossible stroke
            assert ctl.status == "declined" and not theirs.command.feasible[0]
            continue
        compared += 1
        # The estimate: the compiled networks (float64) against decide's float32 torch ones.
        hit, est = decision.hit, theirs.hit_estimate
        for mine, batched in ((hit.p, est.p), (hit.v, est.v), (hit.w, est.w)):
            np.testing.assert_allclose(mine, batched, rtol=2e-6, atol=1e-5)
        # The command: that estimate planned by plan_stroke, to 1e-9.
        planned = deploy(hit, hit.w, request.target, request.net_height, PARAMS)
        np.testing.assert_allclose(decision.command.velocity, planned.velocity, atol=1e-9)
        np.testing.assert_allclose(decision.command.normal, planned.normal, atol=1e-9)
        np.testing.assert_allclose(decision.command.velocity, theirs.command.velocity, atol=1e-4)
        assert decision.policy == "drl"
    assert compared >= 1


def _physics_policy() -> DrlPolicy:
    """An untrained physics-encoder policy for streaming windows (lead 0.15 s)."""
    g = torch.Generator().manual_seed(1)
    encoder = build(lambda: PhysicsEncoder(frames=20), g).eval()
    actor = build(lambda: Actor(encoder.state_size, (64, 64)), g).eval()
    fit = FitConfig.for_window(100.0, (1.0, 1.0, 3.0), streaming=True)
    return DrlPolicy(encoder, actor, 200.0, 1.57, 0.008, 20, params=PARAMS, fit=fit, lead=0.15)


def test_physics_drl_takes_the_controllers_fit_and_decides_as_the_batched_policy() -> None:
    """The controller hands its compiled fit to the physics encoder instead of a second
    (batched) fit: the same command as the policy's own decide on the same frames, to the
    compiled fit's tolerance (the stream-fit agreement test's)."""
    policy = _physics_policy()
    tasks = sample_tasks(
        12, TaskConfig(group="100-1-1-3", lead=0.0), np.random.default_rng(5), PARAMS
    )
    req = tasks.request()
    ctl = StrokeController(PARAMS, policy=policy, fit=policy.fit, lead=0.15)
    assert ctl._feeds_fit and ctl._held_fit is not None
    calls = []
    real = ctl._held_fit

    def spy(frames, held, n, model, fit_hit, hit_cov, cov_ok, usable, out):  # type: ignore[no-untyped-def]
        # The estimate from the controller's buffers is hit_estimate_from_fit's of the
        # request and OwnFit of the same frames (the model at the frames included).
        real(frames, held, n, model, fit_hit, hit_cov, cov_ok, usable, out)
        given = model[:n][held].copy()
        own = ctl._own_fit(usable, cov_ok, held)  # flies θ over the frames again
        np.testing.assert_array_equal(own.model[0], given)
        theirs = policy.hit_estimate_from_fit(ctl.request(held), own)
        flat = np.concatenate([theirs.t, theirs.p[0], theirs.v[0], theirs.w[0]])
        np.testing.assert_array_equal(out, flat)
        calls.append(n)

    ctl._held_fit = spy
    dv, dp_sigma = [], []
    for i in range(len(tasks)):
        decision = _feed(ctl, req, i)
        request = ctl.request()
        assert request.times is not None and request.positions.shape[1] > 20  # every frame
        theirs = policy.decide(request)
        if decision is None or not theirs.command.feasible[0]:
            continue  # an untrained actor may ask for an impossible stroke
        dv.append(np.abs(decision.command.velocity - theirs.command.velocity).max())
        sd = decision.hit_std[[1, 3]]
        dp_sigma.append(np.max(np.abs(decision.hit.p - theirs.hit_estimate.p)[0, [0, 2]] / sd))
    assert len(calls) >= len(dv) >= 6
    assert np.median(dv) < 1e-5  # m/s
    assert np.median(dp_sigma) < 1e-2
    assert np.max(dp_sigma) < 1.0


def test_a_policy_fitting_otherwise_is_not_fed_the_controllers_fit() -> None:
    policy = _physics_policy()
    other = FitConfig.for_window(300.0, (2.0, 2.0, 5.0), streaming=True)
    ctl = StrokeController(PARAMS, policy=policy, fit=other, lead=0.15)
    assert ctl._plans_for is policy and not ctl._feeds_fit
