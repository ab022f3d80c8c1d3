"""Training runs: determinism, resume after an interruption, run-folder checks, and learning."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from spinback.env import TaskConfig, play, sample_tasks
from spinback.learning import train as train_module
from spinback.learning.agent import Actor
from spinback.learning.config import TrainConfig
from spinback.learning.nets import build
from spinback.learning.policy import DrlPolicy, load_state
from spinback.learning.train import (
    ENCODER_NEUTRAL_FIELDS,
    LOG_COLUMNS,
    EpisodeStore,
    task_config,
    train,
)
from spinback.physics import BallParams

TINY = TrainConfig(
    episodes=1200,
    encoder_samples=1500,
    encoder_holdout=300,
    encoder_steps=60,
    encoder_head_steps=100,
    encoder_batch=128,
    warmup_episodes=300,
    episodes_per_batch=200,
    updates_per_batch=40,
    batch_size=128,
    checkpoint_every=400,
    log_window=400,
)


class _Stop(Exception):
    pass


def _weights(run) -> dict[str, torch.Tensor]:
    saved = load_state(run / "policy.pt")
    return {f"{k}.{n}": t for k in ("encoder", "actor") for n, t in saved[k].items()}


def _same_weights(a, b) -> bool:
    wa, wb = _weights(a), _weights(b)
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two uninterrupted runs of the same config and seed, and one of another seed."""
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for name, config in (("a", TINY), ("b", TINY), ("seed1", TINY.replace(seed=1))):
        out[name] = root / name
        train(config, out[name])
    return out


def test_run_folder_holds_config_params_log_checkpoint_policy(runs) -> None:
    run = runs["a"]
    assert TrainConfig.load(run / "config.json") == TINY
    assert BallParams.load(run / "params.json") == BallParams()
    lines = (run / "log.csv").read_text().splitlines()
    assert lines[0] == ",".join(LOG_COLUMNS)
    episodes = [int(line.split(",")[0]) for line in lines[1:]]
    assert episodes == list(range(200, 1201, 200))  # exactly TINY.episodes, in batches
    ckpt = load_state(run / "checkpoint.pt")  # weights_only=True: tensors, numbers, strings
    assert ckpt["episodes"] == 1200
    assert set(ckpt) >= {"agent", "buffer", "rng", "recent_rewards", "log"}
    assert ckpt["buffer"]["rewards"].shape == (1200,)
    result = json.loads((run / "result.json").read_text())
    assert result["episodes"] == 1200
    # LSTM 5 → 50 (4 gates, two biases), actor 63 → 64 → 64 → 3, two critics 66 → 32 → 32 → 1.
    lstm = 4 * 50 * (5 + 50) + 8 * 50
    actor = 63 * 64 + 64 + 64 * 64 + 64 + 64 * 3 + 3
    critics = 2 * (66 * 32 + 32 + 32 * 32 + 32 + 32 + 1)
    assert result["parameters"]["lstm_actor_critics"] == lstm + actor + critics
    assert -1.0 <= result["moving_reward"] <= 1.0
    assert set(result["encoder"]) >= {"position_mean", "position_p95", "velocity_mean"}
    files = {p.name for p in run.iterdir()}
    assert files == {
        "config.json",
        "params.json",
        "encoder.pt",
        "encoder.json",
        "checkpoint.pt",
        "log.csv",
        "policy.pt",
        "result.json",
        "manifest.json",
        ".lock",
    }


def test_same_seed_same_numbers(runs) -> None:
    assert (runs["a"] / "log.csv").read_text() == (runs["b"] / "log.csv").read_text()
    assert _same_weights(runs["a"], runs["b"])
    assert (runs["a"] / "log.csv").read_text() != (runs["seed1"] / "log.csv").read_text()
    assert not _same_weights(runs["a"], runs["seed1"])


def test_resume_after_an_interruption_ends_like_an_uninterrupted_run(runs, tmp_path) -> None:
    run = tmp_path / "interrupted"

    def stop_at_600(phase: str, done: int, total: int, info: dict) -> None:
        if phase == "agent" and done == 600:  # past the checkpoint at 400
            raise _Stop

    with pytest.raises(_Stop):
        train(TINY, run, progress=stop_at_600)
    assert load_state(run / "checkpoint.pt")["episodes"] == 400
    assert not (run / "policy.pt").exists()
    assert len((run / "log.csv").read_text().splitlines()) == 1 + 3  # rows up to 600
    seen = []
    train(TINY, run, progress=lambda phase, done, total, info: seen.append((phase, done)))
    assert seen[0] == ("agent", 600)  # resumed after the checkpoint, no encoder steps
    assert (run / "log.csv").read_text() == (runs["a"] / "log.csv").read_text()
    assert _same_weights(run, runs["a"])
    a, b = load_state(run / "checkpoint.pt"), load_state(runs["a"] / "checkpoint.pt")
    assert a["rng"] == b["rng"]
    assert torch.equal(a["buffer"]["states"], b["buffer"]["states"])


def test_prefetching_the_next_batch_changes_no_number(runs, tmp_path) -> None:
    """The next batch drawn and encoded in a second thread during the updates, or in turn:
    the same run, also when it is interrupted with a batch in flight and resumed."""
    calm, interrupted = tmp_path / "in-turn", tmp_path / "prefetched"
    train(TINY, calm, prefetch=False)

    def stop_at_600(phase: str, done: int, total: int, info: dict) -> None:
        if phase == "agent" and done == 600:  # the batch of 600-800 is being prefetched
            raise _Stop

    with pytest.raises(_Stop):
        train(TINY, interrupted, prefetch=True, progress=stop_at_600)
    train(TINY, interrupted, prefetch=True)
    for run in (calm, interrupted):
        assert (run / "log.csv").read_text() == (runs["a"] / "log.csv").read_text()
        assert _same_weights(run, runs["a"])


def test_balls_drawn_in_chunks_resume_across_a_chunk_boundary(tmp_path, monkeypatch) -> None:
    """Chunks of 400 episodes (two batches): a run stopped inside the second chunk draws that
    chunk again from its own generator and ends like an uninterrupted run."""
    monkeypatch.setattr(train_module, "EPISODE_CHUNK", 400)
    whole, run = tmp_path / "whole", tmp_path / "interrupted"
    train(TINY, whole)

    def stop_at_1000(phase: str, done: int, total: int, info: dict) -> None:
        if phase == "agent" and done == 1000:  # past the checkpoint at 800, in chunk 2
            raise _Stop

    with pytest.raises(_Stop):
        train(TINY, run, progress=stop_at_1000)
    assert load_state(run / "checkpoint.pt")["episodes"] == 800
    train(TINY, run)
    assert (run / "log.csv").read_text() == (whole / "log.csv").read_text()
    assert _same_weights(run, whole)


def test_a_chunks_balls_are_the_same_whatever_the_batch() -> None:
    """Within a chunk, episode k's ball does not depend on the batch that asks for it."""
    config = TINY.replace(episodes=600)

    def chunks(batch: int):
        return train_module._EpisodeChunks(
            config.replace(episodes_per_batch=batch),
            task_config(config),
            BallParams(),
            np.random.SeedSequence(5),
            build(lambda: train_module.make_encoder(config), torch.Generator().manual_seed(0)),
        )

    first, _ = chunks(600).batch(0, 600)
    again, _ = chunks(300).batch(300, 300)
    np.testing.assert_array_equal(first.positions[300:], again.positions)
    np.testing.assert_array_equal(first.target[300:], again.target)


def test_a_run_that_differs_only_in_agent_fields_shares_the_encoder_and_episodes(
    runs, tmp_path, monkeypatch
) -> None:
    """The study's paper-set-up learner: taking spinback's learner's encoder and episodes
    gives the very run it would have made with its own pre-training and draws."""
    other = TINY.replace(planner="parabolic", actor_prior_weight=0.0, residual_floor=100.0)
    assert {k for k, v in other.to_dict().items() if TINY.to_dict()[k] != v} == set(
        ENCODER_NEUTRAL_FIELDS
    )
    store = EpisodeStore()
    base, own, shared = tmp_path / "base", tmp_path / "own", tmp_path / "shared"
    train(TINY, base, episodes=store)  # fills the store, and is the run it always was
    assert (base / "log.csv").read_text() == (runs["a"] / "log.csv").read_text()
    train(other, own)

    def no_draws(*args, **kwargs):
        raise AssertionError("drew balls that the store holds")

    monkeypatch.setattr(train_module, "sample_tasks", no_draws)
    seen = []
    train(other, shared, encoder_from=base, episodes=store, progress=lambda p, *a: seen.append(p))
    assert "encoder" not in seen  # no pre-training step
    a, b = load_state(own / "encoder.pt")["encoder"], load_state(shared / "encoder.pt")["encoder"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert (own / "log.csv").read_text() == (shared / "log.csv").read_text()
    assert _same_weights(own, shared)


def test_a_store_serves_only_the_run_of_its_episodes(runs, tmp_path) -> None:
    """Another seed's run empties the store first, and trains as it would without it."""
    store = EpisodeStore()
    train(TINY.replace(seed=1), tmp_path / "seed1", episodes=store)
    train(TINY, tmp_path / "seed0", episodes=store)
    assert (tmp_path / "seed1" / "log.csv").read_text() == (runs["seed1"] / "log.csv").read_text()
    assert (tmp_path / "seed0" / "log.csv").read_text() == (runs["a"] / "log.csv").read_text()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"encoder_steps": 61}, r"differs in: encoder_steps\); only actor_prior_weight"),
        ({"seed": 3}, r"differs in: seed\)"),
    ],
)
def test_an_encoder_of_another_pre_training_is_not_taken(runs, tmp_path, change, message) -> None:
    with pytest.raises(ValueError, match=message):
        train(TINY.replace(**change), tmp_path / "run", encoder_from=runs["a"])
    with pytest.raises(ValueError, match="other ball parameters"):
        train(TINY, tmp_path / "other", params=BallParams(C_d=0.4), encoder_from=runs["a"])
    with pytest.raises(ValueError, match="no finished encoder pre-training"):
        train(TINY, tmp_path / "none", encoder_from=tmp_path)


def _mtimes(run) -> dict[str, int]:
    """Modification times of a run's files (the lock file changes with every run)."""
    return {p.name: p.stat().st_mtime_ns for p in run.iterdir() if p.name != ".lock"}


def test_a_finished_run_is_returned_unchanged(runs) -> None:
    before = _mtimes(runs["a"])
    result = train(TINY, runs["a"], progress=lambda *a: pytest.fail("trained again"))
    assert result.episodes == TINY.episodes
    assert _mtimes(runs["a"]) == before


def test_a_folder_of_another_config_or_params_is_refused(runs) -> None:
    with pytest.raises(ValueError, match=r"different config.*episodes"):
        train(TINY.replace(episodes=999), runs["a"])
    with pytest.raises(ValueError, match="different ball parameters"):
        train(TINY, runs["a"], params=BallParams(mu=0.3))


def _eta(policy, tasks, params) -> float:
    return float(play(tasks, policy.decide(tasks.request()).command, params).outcome.success.mean())


def test_short_training_improves_eta_over_the_untrained_policy(tmp_path) -> None:
    config = TrainConfig.paper(
        episodes=3000,
        encoder_samples=10_000,
        encoder_holdout=500,
        encoder_steps=600,
        encoder_head_steps=500,
        encoder_batch=512,
        warmup_episodes=500,
        episodes_per_batch=250,
        updates_per_batch=100,
        checkpoint_every=3000,
    )
    train(config, tmp_path)
    params = BallParams()
    trained = DrlPolicy.load(tmp_path)
    untrained = dataclasses.replace(
        trained, actor=build(lambda: Actor(50, (64, 64)), torch.Generator().manual_seed(0))
    )
    tasks = sample_tasks(1000, TaskConfig(group="100-0-0-0"), np.random.default_rng(99), params)
    eta_untrained, eta_trained = _eta(untrained, tasks, params), _eta(trained, tasks, params)
    assert eta_trained > eta_untrained + 0.15, (eta_untrained, eta_trained)


@pytest.mark.slow
def test_paper_scale_training_returns_nearly_every_ball(tmp_path) -> None:
    """50,000 episodes of 100-0-0-0 (the paper: η = 100 %), about two minutes."""
    result = train(TrainConfig(group="100-0-0-0", episodes=50_000), tmp_path)
    params = BallParams()
    tasks = sample_tasks(1000, TaskConfig(group="100-0-0-0"), np.random.default_rng(7), params)
    assert _eta(DrlPolicy.load(tmp_path), tasks, params) >= 0.97
    assert result.moving_reward > 0.5
