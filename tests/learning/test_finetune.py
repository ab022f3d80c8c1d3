"""Fine-training from logged strokes: the critics' fit, the actor's direction, the run folder,
determinism, and the strokes that cannot be credited (the online loop that plays the strokes:
tests/experiments/test_online.py)."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest
import torch

from spinback.control.policies import FitPolicy
from spinback.experiments.online import ExploringPolicy
from spinback.learning.agent import Critic
from spinback.learning.config import TrainConfig
from spinback.learning.finetune import (
    CHECKPOINT_FORMAT,
    FinetuneConfig,
    finetune,
    transitions_from_log,
)
from spinback.learning.nets import empty
from spinback.learning.policy import DrlPolicy, load_state
from spinback.learning.train import train
from spinback.reality import (
    CameraConfig,
    RealityConfig,
    RealWorld,
    read_strokes,
    reward_from_log,
    write_strokes,
)
from tests.tiny import TINY_TRAIN

#: A tiny but real pre-training of the paper's variant (the environment's 8 ms frames); the
#: physics learner's fine-training: tests/learning/test_physics_encoder.py.
TINY = TrainConfig.paper(
    group="100-2-2-2",
    target_mode="random",
    episodes=200,
    **TINY_TRAIN,
)
SMALL = FinetuneConfig(updates=200, batch_size=32, log_every=50)


def _world(rate_hz: float = 125.0) -> RealWorld:
    """The stand-in world with a camera at the training's frame interval (125 Hz = 8 ms)."""
    return RealWorld(RealityConfig(camera=CameraConfig(rate_hz=rate_hz)))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pretrained") / "run"
    train(TINY, out)
    return out


@pytest.fixture(scope="module")
def played(run):
    """120 strokes of the pre-trained policy with exploration noise (a session at the table)."""
    policy = DrlPolicy.load(run)
    explorer = ExploringPolicy(policy, 0.3, np.random.default_rng(1))
    log, _ = _world().play(explorer, 120, np.random.default_rng(2))
    return log


@pytest.fixture(scope="module")
def tuned(run, played, tmp_path_factory):
    out = tmp_path_factory.mktemp("tuned") / "ft"
    return finetune(run, played, out, config=SMALL, seed=3), out


def _critics(folder) -> tuple[Critic, Critic]:
    agent = load_state(folder / "checkpoint.pt")["agent"]
    config = TrainConfig.load(folder / "config.json")
    out = []
    for name in ("critic1", "critic2"):
        critic = empty(lambda: Critic(config.lstm_hidden, config.critic_hidden))
        critic.load_state_dict(agent[name])
        out.append(critic.eval())
    return out[0], out[1]


def test_transitions_are_the_logged_spin_and_reward(run, played) -> None:
    policy = DrlPolicy.load(run)
    data = transitions_from_log(played, policy)
    assert len(data) == len(played) and data.states.shape == (len(played), 50)
    np.testing.assert_allclose(data.actions * policy.spin_bound, played.spin, rtol=1e-12)
    assert np.abs(data.actions).max() <= 1.0
    np.testing.assert_array_equal(data.rewards, reward_from_log(played))
    # The state is the encoder's state of the logged frames, as the policy computes it.
    state, _ = policy.estimate(played.request())
    torch.testing.assert_close(data.states, state.float(), rtol=0, atol=0)


def test_finetune_fits_the_logged_rewards_and_loads(run, played, tuned) -> None:
    result, out = tuned
    assert result.strokes == len(played)
    assert result.critic_mse_after < result.critic_mse_before
    policy = DrlPolicy.load(out)
    decision = policy.decide(played.request())
    assert len(decision.command) == len(played)
    before, after = load_state(run / "policy.pt"), load_state(out / "policy.pt")
    for name, tensor in before["encoder"].items():  # the encoder stays frozen
        assert torch.equal(tensor, after["encoder"][name]), name
    assert any(not torch.equal(t, after["actor"][n]) for n, t in before["actor"].items())
    assert after["meta"] == before["meta"]
    ckpt = load_state(out / "checkpoint.pt")  # weights_only=True
    assert ckpt["format"] == CHECKPOINT_FORMAT and ckpt["strokes"] == len(played)
    assert TrainConfig.load(out / "config.json") == TINY
    assert {p.name for p in out.iterdir()} == {
        "config.json",
        "params.json",
        "encoder.pt",
        "policy.pt",
        "checkpoint.pt",
        "finetune_log.csv",
        "finetune.json",
        "manifest.json",
        ".lock",
    }
    info = json.loads((out / "finetune.json").read_text())
    assert info["config"] == SMALL.to_dict() and info["result"]["strokes"] == len(played)
    rows = list(csv.DictReader((out / "finetune_log.csv").read_text().splitlines()))
    assert [int(r["update"]) for r in rows] == [50, 100, 150, 200]


def test_actor_climbs_the_fine_tuned_critics(run, played, tuned) -> None:
    """The new actor's spin scores higher than the pre-trained actor's under min(Q1, Q2)."""
    _, out = tuned
    q1, q2 = _critics(out)
    states = transitions_from_log(played, DrlPolicy.load(run)).states
    with torch.no_grad():
        q = {
            name: torch.minimum(q1(states, a), q2(states, a)).mean().item()
            for name, a in (
                ("old", DrlPolicy.load(run).actor(states)),
                ("new", DrlPolicy.load(out).actor(states)),
            )
        }
    assert q["new"] > q["old"]


def test_anchor_keeps_the_actor_near_the_pre_trained_one(run, played, tmp_path) -> None:
    """The behaviour regulariser: the heavier β, the nearer the fine-tuned actor's spin stays
    to the pre-trained actor's on the logged states (same seed and data otherwise)."""
    states = transitions_from_log(played, DrlPolicy.load(run)).states
    with torch.no_grad():
        start = DrlPolicy.load(run).actor(states)
    moved = {}
    for beta in (0.0, 10.0, 1000.0):
        out = tmp_path / f"anchor{beta:g}"
        finetune(run, played, out, config=dataclasses.replace(SMALL, anchor_weight=beta), seed=3)
        with torch.no_grad():
            moved[beta] = float((DrlPolicy.load(out).actor(states) - start).abs().mean())
    assert moved[0.0] > moved[10.0] > moved[1000.0]
    assert moved[1000.0] < 0.1 * moved[0.0]


def test_same_seed_same_weights_and_chained_fine_tuning(run, played, tuned, tmp_path) -> None:
    _, out = tuned
    again = tmp_path / "again"
    finetune(run, played, again, config=SMALL, seed=3)
    a, b = load_state(out / "policy.pt")["actor"], load_state(again / "policy.pt")["actor"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    other = tmp_path / "other"
    finetune(run, played, other, config=SMALL, seed=4)
    c = load_state(other / "policy.pt")["actor"]
    assert any(not torch.equal(a[k], c[k]) for k in a)
    # A fine-tuned folder is a run too: fine-tune it again (its checkpoint holds the critics).
    chained = finetune(out, played, tmp_path / "chained", config=SMALL, seed=3)
    assert chained.critic_mse_before == pytest.approx(tuned[0].critic_mse_after, rel=1e-6)
    DrlPolicy.load(tmp_path / "chained")
    # Re-running into an earlier fine-tuned folder replaces it.
    finetune(run, played, again, config=SMALL, seed=3)


# ----------------------------------------------------------------------------------------------
# Bad inputs
# ----------------------------------------------------------------------------------------------


def test_log_without_spin_columns_is_refused(run, played, tmp_path) -> None:
    path = tmp_path / "strokes.csv"
    write_strokes(path, played)
    rows = list(csv.reader(path.read_text().splitlines()))
    keep = [j for j, name in enumerate(rows[0]) if name not in ("spin_x", "spin_y", "spin_z")]
    with (tmp_path / "nospin.csv").open("w", newline="") as handle:
        csv.writer(handle).writerows([[row[j] for j in keep] for row in rows])
    log = read_strokes(tmp_path / "nospin.csv")
    with pytest.raises(ValueError, match=r"no spin columns.*cannot be credited"):
        finetune(run, log, tmp_path / "out", config=SMALL)
    assert not (tmp_path / "out").exists()


def test_strokes_of_another_policy_are_refused(run, tmp_path) -> None:
    log, _ = _world().play(FitPolicy(), 10, np.random.default_rng(0))
    assert log.has_spin.all()  # the fit reports its spin estimate, but did not deploy it
    bound = DrlPolicy.load(run).spin_bound
    inside = dataclasses.replace(log, spin=np.clip(log.spin, -0.9 * bound, 0.9 * bound))
    with pytest.raises(ValueError, match="not made by this run's deploy function"):
        finetune(run, inside, tmp_path / "out", config=SMALL)


def test_frames_unlike_the_encoder_are_refused(run, played, tmp_path) -> None:
    fast = dataclasses.replace(played, times=played.times * 0.625)  # stamped at 200 Hz
    with pytest.raises(ValueError, match=r"0\.005 s apart, the encoder was trained at 0\.008 s"):
        finetune(run, fast, tmp_path / "out", config=SMALL)
    few = dataclasses.replace(
        played, times=played.times[:, :12], positions=played.positions[:, :12]
    )
    with pytest.raises(ValueError, match="12 frames per stroke, the encoder was trained on 20"):
        finetune(run, few, tmp_path / "out", config=SMALL)
    other_plane = dataclasses.replace(played, y_hit=played.y_hit + 0.1)
    with pytest.raises(ValueError, match="hitting plane"):
        finetune(run, other_plane, tmp_path / "out", config=SMALL)
    spin = played.spin.copy()
    spin[3] = [1.5 * DrlPolicy.load(run).spin_bound, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"stroke id 3: spin .* outside the actor's range"):
        finetune(run, dataclasses.replace(played, spin=spin), tmp_path / "out", config=SMALL)
    assert not (tmp_path / "out").exists()


def test_bad_folders_and_configs(run, played, tmp_path) -> None:
    with pytest.raises(ValueError, match="is the pre-trained run itself"):
        finetune(run, played, run, config=SMALL)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    with pytest.raises(
        ValueError, match=r"holds files that are not a fine-tuning's \(notes\.txt\)"
    ):
        finetune(run, played, busy, config=SMALL)
    no_ckpt = tmp_path / "no_ckpt"
    no_ckpt.mkdir()
    for name in ("config.json", "params.json", "policy.pt"):
        (no_ckpt / name).write_bytes((run / name).read_bytes())
    with pytest.raises(
        ValueError, match=r"no checkpoint\.pt: fine-training needs the run's critics"
    ):
        finetune(no_ckpt, played, tmp_path / "out", config=SMALL)
    with pytest.raises(ValueError, match="not a training run folder"):
        finetune(tmp_path, played, tmp_path / "out", config=SMALL)
    with pytest.raises(ValueError, match="empty"):
        finetune(run, played.select(np.zeros(len(played), dtype=bool)), tmp_path / "o")
    with pytest.raises(ValueError, match="freeze_encoder must be True"):
        FinetuneConfig(freeze_encoder=False)
    with pytest.raises(ValueError, match=r"FinetuneConfig\.updates"):
        FinetuneConfig(updates=0)
    with pytest.raises(ValueError, match=r"FinetuneConfig\.lr"):
        FinetuneConfig(lr=-1.0)
    with pytest.raises(ValueError, match=r"FinetuneConfig\.anchor_weight"):
        FinetuneConfig(anchor_weight=-0.5)
    with pytest.raises(ValueError, match="unknown FinetuneConfig field"):
        FinetuneConfig.from_dict({"updatez": 3})
    with pytest.raises(ValueError, match="seed"):
        finetune(run, played, tmp_path / "o", seed=-1)
