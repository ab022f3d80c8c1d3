"""The physics-informed learner: it starts at the fit, beats the paper's encoder, streams."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from spinback.control.estimate import FitConfig
from spinback.control.policies import FitPolicy
from spinback.env import TaskConfig, sample_tasks
from spinback.env.groups import parse_group
from spinback.learning.agent import Agent
from spinback.learning.config import TrainConfig
from spinback.learning.encoder import PhysicsEncoder
from spinback.learning.nets import build
from spinback.learning.policy import DrlPolicy, SpinMap, encode_observations, fit_config
from spinback.learning.prior import FEATURE_NAMES, INPUT_CHANNELS, physics_prior
from spinback.learning.train import train
from spinback.physics import BallParams

SMALL = dict(
    episodes=200,
    encoder_samples=2000,
    encoder_holdout=400,
    encoder_steps=150,
    encoder_head_steps=150,
    encoder_batch=128,
    warmup_episodes=100,
    episodes_per_batch=100,
    updates_per_batch=10,
    batch_size=64,
    checkpoint_every=200,
    log_window=100,
)


def _untrained_physics_policy(config: TrainConfig) -> DrlPolicy:
    """A physics policy with an untrained encoder whose head is gated off, and the agent's
    freshly built actor."""
    encoder = build(lambda: PhysicsEncoder(), torch.Generator().manual_seed(3)).eval()
    encoder.residual_gate.zero_()
    agent = Agent(encoder.state_size, config, torch.Generator().manual_seed(4))
    return DrlPolicy(
        encoder=encoder,
        actor=agent.actor.eval(),
        spin_bound=config.spin_bound,
        y_hit=0.0,
        obs_dt=config.obs_interval,
        n_points=config.n_points,
        spin_map=SpinMap.of(config),
        fit=fit_config(config),
    )


def test_the_untrained_physics_policy_strokes_exactly_like_the_fit() -> None:
    """Before any learning the physics actor adds no correction: the policy is the fit (with
    the fit's compiled engine, the learner's)."""
    config = TrainConfig(group="100-1-1-3")
    params = BallParams()
    tasks = sample_tasks(60, TaskConfig(group="100-1-1-3"), np.random.default_rng(5), params)
    request = tasks.request()
    policy = dataclasses.replace(_untrained_physics_policy(config), y_hit=request.y_hit)
    drl = policy.decide(request)
    group = parse_group("100-1-1-3")
    fit_config_ = FitConfig.for_window(100.0, group.noise_mm, streaming=False)
    fit = FitPolicy(params, fit_config_, engine="compiled")
    ref = fit.decide(request)
    np.testing.assert_array_equal(drl.command.feasible, ref.command.feasible)
    ok = np.asarray(ref.command.feasible)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(drl.command.velocity[ok], ref.command.velocity[ok], atol=1e-9)
    np.testing.assert_allclose(drl.command.normal[ok], ref.command.normal[ok], atol=1e-9)
    np.testing.assert_allclose(drl.spin_estimate, ref.spin_estimate, atol=1e-9)


def test_the_spin_map_and_its_inverse_agree() -> None:
    config = TrainConfig(group="300-2-2-5")
    params = BallParams()
    tasks = sample_tasks(20, TaskConfig(group="300-2-2-5"), np.random.default_rng(6), params)
    encoder = build(lambda: PhysicsEncoder(), torch.Generator().manual_seed(3)).eval()
    enc = encode_observations(
        encoder,
        tasks.positions,
        0.008,
        tasks.serves.y_hit,
        params=params,
        fit=fit_config(config),
    )
    assert enc.states.shape == (20, 50 + len(FEATURE_NAMES))
    a = np.random.default_rng(0).uniform(-1, 1, (20, 3))
    spin_map = SpinMap.of(config)
    spin = enc.spin(a, spin_map)
    assert enc.prior is not None
    half = 3.0 * enc.prior.spin_std
    assert np.all(np.abs(spin - enc.prior.hit.w) <= half + 1e-9)
    np.testing.assert_allclose(enc.action(spin, spin_map), a, atol=1e-9)
    # A ball without room (σ̂_ω = 0): its prior's spin, refitted to 1e-5 rad/s, is action 0,
    # and any other spin no action of the actor's.
    from dataclasses import replace

    std = enc.prior.spin_std.copy()
    std[0] = 0.0
    stuck = replace(enc, prior=replace(enc.prior, spin_std=std))
    nudged = spin.copy()
    nudged[0] = enc.prior.hit.w[0] + 1e-5
    np.testing.assert_array_equal(stuck.action(nudged, spin_map)[0], 0.0)
    nudged[0] = enc.prior.hit.w[0] + 1.0
    assert np.isinf(stuck.action(nudged, spin_map)[0]).all()


def test_the_prior_reads_no_truth_and_marks_the_frames() -> None:
    """The prior's residuals are the frames minus the fit, in noise units: noise-free frames
    give residuals near zero, and noisy ones residuals of order one."""
    params = BallParams()
    for group, low, high in (("100-0-0-0", 0.0, 0.05), ("100-2-2-5", 0.3, 3.0)):
        g = parse_group(group)
        tasks = sample_tasks(40, TaskConfig(group=group), np.random.default_rng(8), params)
        prior = physics_prior(
            tasks.positions,
            0.008,
            tasks.serves.y_hit,
            params,
            FitConfig.for_window(g.spin_range, g.noise_mm, streaming=False),
        )
        assert prior.inputs.shape == (40, 20, INPUT_CHANNELS)
        rms = np.sqrt((prior.inputs[prior.usable, :, :3] ** 2).mean())
        assert low <= rms <= high, (group, rms)
        np.testing.assert_array_equal(prior.inputs[:, :, 3], 1.0)  # every frame valid
        np.testing.assert_array_equal(prior.lengths, 20)


def test_the_physics_encoder_beats_the_paper_encoder_held_out_by_three_times(tmp_path) -> None:
    """A small run of each on the same group, seed and held-out balls (noise-free serves)."""
    errors = {}
    for kind in ("physics", "paper"):
        config = TrainConfig(group="100-0-0-0", encoder=kind, **SMALL)
        train(config, tmp_path / kind)
        info = json.loads((tmp_path / kind / "encoder.json").read_text())
        errors[kind] = info["holdout"]
    assert errors["physics"]["position_mean"] * 3 <= errors["paper"]["position_mean"], errors
    assert errors["physics"]["velocity_mean"] * 3 <= errors["paper"]["velocity_mean"], errors


def test_a_streaming_policy_trains_and_strokes_streaming_windows_only(tmp_path) -> None:
    config = TrainConfig(group="100-1-1-3", lead=0.15, **SMALL)
    train(config, tmp_path)
    policy = DrlPolicy.load(tmp_path)
    assert policy.lead == 0.15
    params = BallParams()
    stream = TaskConfig(group="100-1-1-3", lead=0.15)
    tasks = sample_tasks(30, stream, np.random.default_rng(9), params)
    decision = policy.decide(tasks.request())
    assert np.asarray(decision.command.feasible).mean() > 0.8
    window = sample_tasks(5, TaskConfig(group="100-1-1-3"), np.random.default_rng(9), params)
    with pytest.raises(ValueError, match="streaming windows"):
        policy.decide(window.request())


def test_a_streaming_window_needs_the_physics_encoder() -> None:
    with pytest.raises(ValueError, match="encoder='physics'"):
        TrainConfig(encoder="paper", lead=0.15)
    with pytest.raises(ValueError, match="encoder"):
        TrainConfig(encoder="lstm")  # type: ignore[arg-type]


def test_the_physics_policy_fine_trains_from_its_own_strokes(tmp_path) -> None:
    """The logged spins map back to the actions that made them, and fine-training runs."""
    from spinback.experiments.online import ExploringPolicy
    from spinback.learning.finetune import FinetuneConfig, finetune, transitions_from_log
    from spinback.reality import CameraConfig, RealityConfig, RealWorld

    config = TrainConfig(group="100-2-2-2", target_mode="random", **SMALL)
    train(config, tmp_path / "run")
    policy = DrlPolicy.load(tmp_path / "run")
    world = RealWorld(RealityConfig(camera=CameraConfig(rate_hz=125.0)))
    explorer = ExploringPolicy(policy, 0.3, np.random.default_rng(1))
    log, _ = world.play(explorer, 60, np.random.default_rng(2))
    data = transitions_from_log(log, policy)
    assert np.abs(data.actions).max() <= 1.0 + 1e-9
    enc, _ = policy.encoded(log.request())
    np.testing.assert_allclose(enc.spin(data.actions, policy.action_spin), log.spin, atol=1e-9)
    small = FinetuneConfig(updates=50, batch_size=32, log_every=25)
    result = finetune(tmp_path / "run", log, tmp_path / "ft", config=small, seed=3)
    assert result.strokes == 60
    tuned = DrlPolicy.load(tmp_path / "ft")
    assert len(tuned.decide(log.request()).command) == 60


def test_a_run_folder_from_before_the_physics_learner_loads_as_the_paper_s(tmp_path) -> None:
    """An older run's config.json has no ``encoder`` key: it is the paper's learner, and the
    folder (its manifest consistent, as such a run wrote it) loads and decides as before."""
    from spinback._util import manifest

    config = TrainConfig.paper(group="100-1-1-3", **SMALL)
    train(config, tmp_path / "run")
    run = tmp_path / "run"
    before = DrlPolicy.load(run)
    data = json.loads((run / "config.json").read_text())
    del data["encoder"], data["lead"], data["residual_sigmas"], data["residual_floor"]
    del data["actor_prior_weight"]
    (run / "config.json").write_text(json.dumps(data, indent=2) + "\n")
    manifest.commit(run, ("config.json", "params.json", "encoder.pt", "policy.pt"))
    assert TrainConfig.load(run / "config.json") == config
    after = DrlPolicy.load(run)
    params = BallParams()
    tasks = sample_tasks(20, TaskConfig(group="100-1-1-3"), np.random.default_rng(4), params)
    a, b = before.decide(tasks.request()), after.decide(tasks.request())
    np.testing.assert_array_equal(a.command.velocity, b.command.velocity)
