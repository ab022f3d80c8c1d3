"""The compiled one-ball paths of a DrlPolicy (physics and paper encoders) against torch."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from spinback.control.controller import OwnFit
from spinback.control.estimate import FitConfig
from spinback.control.types import HitState, StrokeRequest
from spinback.learning.agent import Actor
from spinback.learning.encoder import (
    PhysicsEncoder,
    TrajectoryEncoder,
    hit_targets,
    normalise_positions,
)
from spinback.learning.nets import build
from spinback.learning.policy import DrlPolicy, SpinMap
from spinback.learning.prior import prior_of_fit, spin_of_action
from spinback.physics import BallParams

PARAMS = BallParams()
DT = 0.008


def _policy(seed: int, floor: float = 0.0) -> DrlPolicy:
    """Untrained networks of the trained shapes, with standardisations and a gate that are
    not the identity (so that each enters the comparison)."""
    g = torch.Generator().manual_seed(seed)
    encoder = build(lambda: PhysicsEncoder(frames=20), g).eval()
    actor = build(lambda: Actor(encoder.state_size, (64, 64)), g).eval()
    with torch.no_grad():
        encoder.target_std.copy_(torch.rand(6, generator=g) + 0.5)
        encoder.target_mean.copy_(0.1 * torch.randn(6, generator=g))
        encoder.feature_mean.copy_(torch.randn(13, generator=g))
        encoder.feature_std.copy_(torch.rand(13, generator=g) + 0.2)
        encoder.residual_gate.copy_(torch.tensor([1.0, 1.0, 0.0, 1.0, 0.0, 1.0]))
    fit = FitConfig.for_window(100.0, (1.0, 1.0, 3.0), streaming=True)
    return DrlPolicy(
        encoder,
        actor,
        200.0,
        1.57,
        DT,
        20,
        params=PARAMS,
        spin_map=SpinMap("physics", 200.0, 2.5, floor),
        fit=fit,
        lead=0.15,
    )


def _ball(rng: np.random.Generator, k: int, usable: bool) -> tuple[StrokeRequest, OwnFit]:
    """A fitted ball of k frames: frames near a model flight, a few dropped, one outlier."""
    t = np.arange(k) * DT
    model = np.column_stack([0.1 + 0.2 * t, -1.3 + 4.5 * t, 0.3 + 1.2 * t - 4.9 * t * t])
    pos = model + rng.normal(0.0, 0.002, model.shape)
    pos[rng.integers(0, k, 2)] = np.nan
    pos[k // 2] += 0.2  # beyond the residual clip
    w = rng.normal(0.0, 60.0, 3)
    hit = HitState(
        t=np.array([0.45]),
        p=np.array([[0.12, 1.57, 0.2]]),
        v=rng.normal(0.0, 2.0, (1, 3)),
        w=w[None],
    )
    spin_std = np.abs(rng.normal(0.0, 5.0, 3))
    spin_std[0] = 1e-5  # below the log's floor
    hit_std = np.zeros((1, 10))
    hit_std[0, 7:10] = spin_std
    fit = OwnFit(
        start=(model[None, 0], np.array([[0.2, 4.5, 1.2]]), w[None]),
        hit=hit,
        hit_std=hit_std,
        usable=np.array([usable]),
        model=model[None],
    )
    request = StrokeRequest(
        positions=pos[None],
        obs_dt=DT,
        target=np.array([[0.0, -0.8]]),
        net_height=np.array([0.3]),
        y_hit=1.57,
        times=t[None],
        lead=0.15,
    )
    return request, fit


def _torch_float64(policy: DrlPolicy, request: StrokeRequest, fit: OwnFit) -> np.ndarray:
    """The policy's estimate with its networks in float64, fed the inputs its float32 path
    gets: the reference the compiled path must equal. (t, p, v, ω), (10,)."""
    assert policy.fit is not None
    encoder = copy.deepcopy(policy.encoder).double()
    actor = copy.deepcopy(policy.actor).double()
    prior = prior_of_fit(
        request.positions,
        DT,
        PARAMS,
        policy.fit,
        fit.hit,
        fit.start,
        fit.hit_std[:, 7:10],
        fit.usable,
        times=request.times,
        frames=encoder.frames,
        model=fit.model,
    )
    with torch.no_grad():
        h = encoder.state(
            torch.from_numpy(prior.inputs.astype(np.float64)), torch.from_numpy(prior.lengths)
        )
        correction = encoder.to_si(encoder.head(h)).numpy() * encoder.residual_gate.numpy()
        correction[~prior.usable] = 0.0
        est = hit_targets(prior.hit) + correction
        f32 = torch.from_numpy(prior.features.astype(np.float32).astype(np.float64))
        f = ((f32 - encoder.feature_mean) / encoder.feature_std).clamp(-5.0, 5.0)
        action = actor(torch.cat([h, f], dim=1)).numpy()
    sm = policy.action_spin
    spin = spin_of_action(prior, action, sm.residual_sigmas, sm.residual_floor)
    return np.concatenate([est[0, 5:6], [est[0, 0], 1.57, est[0, 1]], est[0, 2:5], spin[0]])


def _flat(hit: HitState) -> np.ndarray:
    return np.concatenate([hit.t, hit.p[0], hit.v[0], hit.w[0]])


@pytest.mark.parametrize("k", [35, 12])  # more frames than the LSTM's window, and fewer
@pytest.mark.parametrize("usable", [True, False])
def test_compiled_forward_equals_the_torch_networks_in_float64(k: int, usable: bool) -> None:
    rng = np.random.default_rng(k)
    for seed in range(3):
        policy = _policy(seed, floor=0.5 * seed)
        request, fit = _ball(rng, k, usable)
        mine = _flat(policy.hit_estimate_from_fit(request, fit))
        np.testing.assert_allclose(mine, _torch_float64(policy, request, fit), rtol=0, atol=1e-9)


def test_compiled_forward_is_the_float32_torch_path_to_float32_rounding() -> None:
    """The float32 networks differ from the float64 ones by float32's rounding: ~1e-7
    relative at each layer, a few 1e-6 rad/s on spins of O(100) rad/s."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for seed in range(4):
        policy = _policy(seed)
        request, fit = _ball(rng, 40, True)
        mine = _flat(policy.hit_estimate_from_fit(request, fit))
        theirs = _flat(policy._torch_hit_from_fit(request, fit))
        np.testing.assert_allclose(mine, theirs, rtol=2e-6, atol=1e-5)
        worst = max(worst, float(np.abs(mine - theirs).max()))
    assert worst > 0.0  # two computations, not one path taken twice


def test_the_compiled_path_follows_changed_weights() -> None:
    """Weights changed in place (training, load_state_dict) are exported again."""
    policy = _policy(0)
    request, fit = _ball(np.random.default_rng(1), 30, True)
    before = _flat(policy.hit_estimate_from_fit(request, fit))
    with torch.no_grad():
        policy.actor.net[0].bias.add_(0.3)
        policy.encoder.residual_gate.fill_(1.0)
    after = _flat(policy.hit_estimate_from_fit(request, fit))
    assert np.abs(after - before).max() > 1e-3
    np.testing.assert_allclose(after, _torch_float64(policy, request, fit), rtol=0, atol=1e-9)


def _paper_policy(seed: int) -> DrlPolicy:
    g = torch.Generator().manual_seed(seed)
    encoder = build(lambda: TrajectoryEncoder(50, (64, 64)), g).eval()
    actor = build(lambda: Actor(50, (64, 64)), g).eval()
    with torch.no_grad():
        encoder.target_std.copy_(torch.rand(6, generator=g) + 0.5)
        encoder.target_mean.copy_(0.1 * torch.randn(6, generator=g))
    return DrlPolicy(encoder, actor, 200.0, 1.57, DT, 20, params=PARAMS)


@pytest.mark.parametrize("dropped", [(), (0,), (7, 8), (19,), (0, 1, 18, 19)])
def test_compiled_paper_encoder_equals_its_torch_networks_in_float64(dropped: tuple) -> None:
    """The paper's encoder of one ball (dropped frames filled as fill_dropped fills them, at
    either end too) against its networks in float64 on the inputs its float32 path gets."""
    rng = np.random.default_rng(len(dropped))
    t = np.arange(20) * DT
    pos = np.column_stack([0.1 + 0.2 * t, -1.3 + 4.5 * t, 0.3 + 1.2 * t - 4.9 * t * t])
    pos = pos + rng.normal(0.0, 0.002, pos.shape)
    pos[list(dropped)] = np.nan
    request = StrokeRequest(
        positions=pos[None],
        obs_dt=DT,
        target=np.array([[0.0, -0.8]]),
        net_height=np.array([0.3]),
        y_hit=1.57,
    )
    for seed in range(2):
        policy = _paper_policy(seed)
        mine = _flat(policy.hit_estimate(request))
        encoder = copy.deepcopy(policy.encoder).double()
        actor = copy.deepcopy(policy.actor).double()
        x = normalise_positions(pos[None], DT).astype(np.float64)
        with torch.no_grad():
            h, pred = encoder(torch.from_numpy(x))
            si = encoder.to_si(pred).numpy()[0]
            spin = actor(h).numpy()[0] * policy.spin_bound
        ref = np.concatenate([si[5:6], [si[0], 1.57, si[1]], si[2:5], spin])
        np.testing.assert_allclose(mine, ref, rtol=0, atol=1e-9)
        theirs = _flat(policy.estimate(request)[1])  # the float32 torch path
        np.testing.assert_allclose(mine, theirs, rtol=2e-6, atol=1e-5)


def test_compiled_paper_encoder_refuses_what_the_numpy_path_refuses() -> None:
    policy = _paper_policy(0)
    pos = np.full((1, 20, 3), np.nan)
    pos[0, 3] = (0.0, -1.0, 0.3)
    request = StrokeRequest(
        positions=pos,
        obs_dt=DT,
        target=np.array([[0.0, -0.8]]),
        net_height=np.array([0.3]),
        y_hit=1.57,
    )
    with pytest.raises(ValueError, match="valid frame"):
        policy.hit_estimate(request)
