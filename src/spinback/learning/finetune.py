"""Fine-training a pre-trained policy from logged strokes (§V of the paper).

A lab that has pre-trained a policy in simulation (:func:`spinback.learning.train.train`) plays
it at the table, logs every stroke (:mod:`spinback.reality.strokes`) and fine-trains on the log.
Each logged stroke becomes one transition of the one-step problem:

* **state**: the frozen encoder's LSTM state of the logged observed positions (the same
  :func:`~spinback.learning.encoder.normalise_positions` → LSTM path as in training);
* **action**: the spin the policy computed the stroke for (the log's ``spin_x..z``), divided by
  the run's spin bound: the actor's tanh output, as in the replay buffer of training;
* **reward**: Eq. (24) of the measured landing point and net-crossing height
  (:func:`spinback.reality.reward_from_log`), −1 for a failure.

The update is the agent's own (:meth:`spinback.learning.agent.Agent.update`): the twin critics
regress Q(s, a) on the reward, and the actor (every ``policy_delay``-th step) ascends
min(Q₁, Q₂)(s, π(s)). The critics start from the pre-trained ones (``checkpoint.pt`` of the run),
the actor from the deployed one (``policy.pt``); both optimisers start afresh at the fine-tuning
learning rate.

**Which strokes can be credited.** Only strokes that this run's deploy function made from the
logged spin: the reward belongs to (state, action) only if the command came from
deploy(encoder's hitting-plane estimate, spin). A log without spin (a policy that reports none)
is refused; so is a log whose commands differ from what this run's deploy function makes of
the logged spin (strokes of the fit policy, or of a policy with another encoder), and one
recorded with another frame interval, frame count or hitting plane than the encoder's.

**The encoder stays frozen** (:attr:`FinetuneConfig.freeze_encoder`, the only supported value).
The log has no ground truth to supervise it, and the same LSTM state feeds the head whose
hitting-plane estimate the deploy function strokes with: moving the LSTM would change the
commands behind every logged reward.

:func:`spinback.experiments.online.finetune_online` is the loop against the stand-in world
that feeds this function: play a batch of strokes with exploration noise, log them, fine-train
on all strokes so far, repeat.

Run folder written by :func:`finetune` (all paths inside it; atomic writes)::

    config.json  params.json   the pre-trained run's TrainConfig and BallParams (copied)
    encoder.pt                 the (unchanged) encoder
    policy.pt                  encoder + fine-tuned actor: what DrlPolicy.load reads
    checkpoint.pt              actor, critics and optimisers (format "finetune-1"), so that a
                               fine-tuned folder can be fine-tuned again
    finetune_log.csv           critic loss and actor Q during the updates
    finetune.json              the FinetuneConfig, the strokes used and the critics' fit
    manifest.json              sizes and SHA-256 of all of the above (spinback._util.manifest)
    .lock                      the folder's lock while a fine-tuning writes it

The files are all or nothing: a fine-tuning killed while it writes them leaves the folder
marked incomplete, and :meth:`DrlPolicy.load` refuses it (and any folder whose files differ
from the manifest) until the command is run again. The temporaries of a killed run are removed
by the next one.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spinback._util import manifest
from spinback._util.checks import check_integers, from_fields
from spinback._util.io import atomic_write_text, check_output_folder, remove_stale_temporaries
from spinback._util.lock import LOCK_NAME, folder_lock
from spinback._util.seeds import SeedStream, seed_sequence
from spinback.control.policies import flag_unusable
from spinback.learning.agent import Agent, ReplayBuffer
from spinback.learning.config import TrainConfig
from spinback.learning.nets import torch_threads
from spinback.learning.policy import (
    ENCODER_FILE,
    POLICY_FILE,
    DrlPolicy,
    Encoded,
    SpinMap,
    deploy,
    encode_observations,
    load_state,
    save_state,
)
from spinback.physics import BallParams
from spinback.reality.strokes import StrokeLog, reward_from_log

__all__ = [
    "CHECKPOINT_FORMAT",
    "FinetuneConfig",
    "FinetuneResult",
    "Transitions",
    "finetune",
    "transitions_from_log",
]

#: The ``format`` of a fine-tuned folder's checkpoint.pt (``train`` refuses to resume it).
CHECKPOINT_FORMAT = "finetune-1"
_TRAIN_CHECKPOINT = "checkpoint.pt"
_INFO = "finetune.json"
_LOG = "finetune_log.csv"
#: Every file :func:`finetune` writes (an output folder holding only these is replaced).
_RESULT_FILES = (
    "config.json",
    "params.json",
    ENCODER_FILE,
    POLICY_FILE,
    _TRAIN_CHECKPOINT,
    _LOG,
    _INFO,
)
_FILES = frozenset((*_RESULT_FILES, manifest.MANIFEST, manifest.INCOMPLETE, LOCK_NAME))
#: The largest ``updates`` and ``batch_size`` (beyond them a fine-tuning of a few hundred
#: logged strokes needs hours or gigabytes for nothing).
MAX_UPDATES = 10_000_000
MAX_BATCH_SIZE = 65_536
#: m/s and unit-normal tolerance of the logged command against this run's deploy function.
_COMMAND_TOL = 1e-6
_SPIN_TOL = 1e-6


@dataclass(frozen=True)
class FinetuneConfig:
    """Hyperparameters of fine-training (saved in ``finetune.json``).

    The network sizes, spin bound, policy delay and the deploy function's planner and solver
    come from the pre-trained run's :class:`~spinback.learning.config.TrainConfig`.
    """

    updates: int = 300
    """Critic steps over the logged strokes (the actor steps every ``policy_delay``-th). With
    minibatches of ``batch_size``, 300 steps draw each stroke of a log of a few hundred strokes
    some tens of times: enough for the critics to fit the log's rewards, few enough that they
    do not memorise each stroke's noise."""
    batch_size: int = 64
    """Minibatch size, strokes drawn uniformly with replacement from the log. Smaller than the
    pre-training's 256, which would be most of a log of a few hundred strokes in every
    minibatch."""
    lr: float = 3e-4
    """Adam learning rate of actor and critics (fresh optimisers with the run's betas). A third
    of the pre-training's 0.001: the log holds a few hundred noisy rewards rather than tens of
    thousands, and smaller steps keep the critics from fitting that noise and the actor from
    following it away from the pre-trained policy."""
    anchor_weight: float = 5.0
    """β of the behaviour regulariser β·mean‖π(s) − π₀(s)‖² on the actor's loss, π₀ the
    pre-trained actor (TD3+BC's idea; the action is the tanh output in [−1, 1]³): the actor
    moves only as far as the critics' evidence from the few logged strokes outweighs it. 0
    turns it off. The critics' values are rewards in [−1, 1], so β = 5 makes a move of 0.2 of
    the spin bound cost 0.2 of reward: the actor moves that far only where the critics promise
    a gain of that order, and stays put where the log says little."""
    freeze_encoder: bool = True
    """Keep the encoder as pre-trained (module docstring); ``False`` is refused."""
    exploration_noise: float = 0.1
    """The online loop (:func:`spinback.experiments.online.finetune_online`): std of the
    Gaussian noise on the actor's tanh output (units of the spin bound) while playing strokes;
    clipped to the box. The pre-training's starting exploration: the logged spins spread
    around the policy's own, so that the critics see the neighbourhood the actor may move
    into."""
    log_every: int = 50
    """Updates per row of ``finetune_log.csv`` (mean losses over those updates)."""

    def __post_init__(self) -> None:
        check_integers(self, ("updates", "batch_size", "log_every"))
        for name, limit in (("updates", MAX_UPDATES), ("batch_size", MAX_BATCH_SIZE)):
            if getattr(self, name) > limit:
                raise ValueError(
                    f"FinetuneConfig.{name} = {getattr(self, name)!r} is above its limit {limit:,}"
                )
        for name in ("lr", "exploration_noise", "anchor_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"FinetuneConfig.{name} must be a number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"FinetuneConfig.lr must be positive, got {self.lr!r}")
        if not (math.isfinite(self.exploration_noise) and self.exploration_noise >= 0):
            raise ValueError(
                "FinetuneConfig.exploration_noise must be non-negative, got "
                f"{self.exploration_noise!r}"
            )
        if not (math.isfinite(self.anchor_weight) and self.anchor_weight >= 0):
            raise ValueError(
                f"FinetuneConfig.anchor_weight must be non-negative, got {self.anchor_weight!r}"
            )
        if self.freeze_encoder is not True:
            raise ValueError(
                "FinetuneConfig.freeze_encoder must be True: the log holds no ground truth for "
                "the encoder, and moving its LSTM would change the commands behind every logged "
                f"reward (got {self.freeze_encoder!r})"
            )

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FinetuneConfig:
        """Build from a dict, rejecting unknown keys; missing keys keep their defaults."""
        return from_fields(cls, data)


# ----------------------------------------------------------------------------------------------
# The pre-trained run and the transitions of a log
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Run:
    """What fine-training reads from a run folder."""

    config: TrainConfig
    params: BallParams
    policy: DrlPolicy
    critics: tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]
    meta: str  # policy.pt's meta (hitting plane, frame interval, frame count), kept verbatim


def _load_run(run_dir: Path, params: BallParams | None) -> _Run:
    policy = DrlPolicy.load(run_dir, params=params)  # checks config.json and policy.pt
    ckpt_path = run_dir / _TRAIN_CHECKPOINT
    if not ckpt_path.is_file():
        raise ValueError(
            f"{run_dir} has no {_TRAIN_CHECKPOINT}: fine-training needs the run's critics"
        )
    ckpt = load_state(ckpt_path)
    agent = ckpt.get("agent") if isinstance(ckpt, dict) else None
    if not isinstance(agent, dict) or not {"critic1", "critic2"} <= set(agent):
        raise ValueError(f"{ckpt_path} holds no critics (not a spinback training checkpoint)")
    saved = load_state(run_dir / POLICY_FILE)
    return _Run(
        config=TrainConfig.load(run_dir / "config.json"),
        params=policy.params,
        policy=policy,
        critics=(agent["critic1"], agent["critic2"]),
        meta=str(saved["meta"]),
    )


@dataclass(frozen=True)
class Transitions:
    """The logged strokes as one-step transitions of the agent.

    Attributes:
        states: (N, state_size) float32, the encoder's LSTM states.
        actions: (N, 3) in [−1, 1], the logged spin over the spin bound.
        rewards: (N,) Eq. (24) of the measured outcome.
    """

    states: torch.Tensor
    actions: np.ndarray
    rewards: np.ndarray

    def __len__(self) -> int:
        return int(self.rewards.shape[0])

    def buffer(self) -> ReplayBuffer:
        """A replay buffer holding exactly these transitions."""
        buf = ReplayBuffer(max(len(self), 1), int(self.states.shape[1]))
        buf.add(self.states, self.actions, self.rewards)
        return buf


def _joined(strokes: StrokeLog | Sequence[StrokeLog]) -> StrokeLog:
    if isinstance(strokes, StrokeLog):
        log = strokes
    else:
        logs = list(strokes)
        if not logs or not all(isinstance(x, StrokeLog) for x in logs):
            raise ValueError("strokes must be a StrokeLog or a non-empty list of them")
        log = logs[0] if len(logs) == 1 else StrokeLog.concatenate(logs)
    if len(log) == 0:
        raise ValueError("the stroke log is empty: nothing to fine-train on")
    return log


def _check_log(log: StrokeLog, policy: DrlPolicy) -> None:
    """Refuse strokes that cannot be credited to this policy's (state, spin) (module docstring)."""
    if not log.has_spin.all():
        missing = np.flatnonzero(~log.has_spin)
        what = "has no spin columns" if not log.has_spin.any() else "lacks the spin"
        raise ValueError(
            f"the stroke log {what} ({missing.size} of {len(log)} strokes, first stroke id "
            f"{int(log.stroke[missing[0]])}): strokes not taken by a DRL policy cannot be "
            "credited to a spin action"
        )
    if policy.lead is None and log.streaming:
        raise ValueError(
            "the stroke log holds streaming windows (strokes with fewer frames than others); "
            "the policy was trained on the paper's first "
            f"{policy.n_points} frames"
        )
    # A streaming window's length varies per stroke: only the paper's window has a fixed count.
    if policy.lead is None and log.n_points != policy.n_points:
        raise ValueError(
            f"the stroke log has {log.n_points} frames per stroke, the encoder was trained on "
            f"{policy.n_points}"
        )
    obs_dt = log.obs_dt
    if not math.isclose(obs_dt, policy.obs_dt, rel_tol=1e-6):
        raise ValueError(
            f"the stroke log's frames are {obs_dt:.6g} s apart, the encoder was trained at "
            f"{policy.obs_dt:.6g} s"
        )
    y_hit = np.unique(log.y_hit)
    if y_hit.size != 1 or not math.isclose(float(y_hit[0]), policy.y_hit, rel_tol=1e-9):
        raise ValueError(
            f"the stroke log's hitting plane {y_hit.tolist()} m differs from the policy's "
            f"{policy.y_hit!r} m"
        )


def _check_actions(log: StrokeLog, actions: np.ndarray) -> None:
    """The logged spins must be ones the actor can give (|a| ≤ 1 per axis)."""
    over = ~(np.abs(actions) <= 1.0 + _SPIN_TOL)
    if over.any():
        i = int(np.flatnonzero(over.any(axis=1))[0])
        raise ValueError(
            f"stroke id {int(log.stroke[i])}: spin {log.spin[i].tolist()} rad/s is outside the "
            f"actor's range for this stroke (action {actions[i].tolist()}): not a stroke of "
            "this policy"
        )


def _check_commands(log: StrokeLog, policy: DrlPolicy, encoded: Encoded) -> None:
    """The logged commands must be this run's deploy function of the logged spin.

    Args:
        log: the strokes.
        policy: the pre-trained policy.
        encoded: the encoder's view of the logged observations.
    """
    command = deploy(
        encoded.hit,
        log.spin,
        log.target,
        log.net_height,
        policy.params,
        planner=policy.planner,
        solver=policy.solver,
    )
    command = flag_unusable(command, encoded.usable)
    feasible = np.asarray(command.feasible, dtype=bool)
    swung = log.feasible
    bad = feasible != swung
    both = feasible & swung
    dv = np.linalg.norm(np.asarray(command.velocity) - log.racket_velocity, axis=1)
    dn = np.linalg.norm(np.asarray(command.normal) - log.racket_normal, axis=1)
    bad |= both & ((dv > _COMMAND_TOL) | (dn > _COMMAND_TOL))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{int(bad.sum())} of {len(log)} logged strokes (first: stroke id "
            f"{int(log.stroke[i])}, racket velocity off by {dv[i]:.3g} m/s) were not made by "
            "this run's deploy function from the logged spin; fine-train the run that played "
            "them (with the ball parameters it planned with)"
        )


def transitions_from_log(
    strokes: StrokeLog | Sequence[StrokeLog],
    policy: DrlPolicy,
    *,
    check_commands: bool = True,
) -> Transitions:
    """The (state, action, reward) of every logged stroke for ``policy`` (module docstring).

    Args:
        strokes: one log or several (joined; stroke ids must be unique).
        policy: the pre-trained policy (its encoder, spin bound and deploy function).
        check_commands: verify that every logged command is the policy's deploy function of
            the logged spin.

    Raises:
        ValueError: an empty log, a log without spin, frames or hitting plane unlike the
            encoder's, or commands this policy did not make.
    """
    log = _joined(strokes)
    _check_log(log, policy)
    with torch_threads(1):
        encoded = encode_observations(
            policy.encoder,
            log.positions,
            log.obs_dt,
            policy.y_hit,
            params=policy.params,
            fit=policy.fit,
            # A streaming policy reads each frame's stamp (its window's length varies).
            times=log.times if policy.lead is not None else None,
        )
    actions = encoded.action(log.spin, policy.spin_map or SpinMap("paper", policy.spin_bound))
    _check_actions(log, actions)
    if check_commands:
        _check_commands(log, policy, encoded)
    return Transitions(states=encoded.states.float(), actions=actions, rewards=reward_from_log(log))


# ----------------------------------------------------------------------------------------------
# Offline fine-training
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FinetuneResult:
    """Summary of one fine-training (also in ``finetune.json``).

    Attributes:
        run_dir: the new run folder.
        strokes: logged strokes trained on.
        success: fraction of them that succeeded.
        mean_reward: their mean reward.
        critic_mse_before: mean over both critics of (Q(s, a) − r)² on the logged strokes,
            before fine-training.
        critic_mse_after: the same after.
        actor_q_before: mean min(Q₁, Q₂)(s, π(s)) on the logged states, before (pre-trained
            actor and critics).
        actor_q_after: the same after.
        wall_s: seconds.
    """

    run_dir: Path
    strokes: int
    success: float
    mean_reward: float
    critic_mse_before: float
    critic_mse_after: float
    actor_q_before: float
    actor_q_after: float
    wall_s: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {**dataclasses.asdict(self), "run_dir": str(self.run_dir)}


@torch.no_grad()
def _fit(agent: Agent, data: Transitions) -> tuple[float, float]:
    """(critic MSE on the logged rewards, mean min-Q of the actor's actions) on ``data``."""
    s = data.states
    a = torch.as_tensor(data.actions, dtype=torch.float32)
    r = torch.as_tensor(data.rewards, dtype=torch.float32)
    mse = 0.5 * (
        float(((agent.critic1(s, a) - r) ** 2).mean())
        + float(((agent.critic2(s, a) - r) ** 2).mean())
    )
    pi = agent.actor(s)
    q = torch.minimum(agent.critic1(s, pi), agent.critic2(s, pi))
    return mse, float(q.mean())


def _update(
    run: _Run,
    data: Transitions,
    config: FinetuneConfig,
    replay_seq: np.random.SeedSequence,
    init_seq: np.random.SeedSequence,
) -> tuple[Agent, list[tuple[int, float, float]], tuple[float, float], tuple[float, float]]:
    """The agent (pre-trained actor and critics, fresh optimisers) after ``config.updates``
    steps of :meth:`Agent.update` on ``data``; the log rows; the fit before and after."""
    agent_config = run.config.replace(lr=config.lr, batch_size=config.batch_size)
    seed_init = int(init_seq.generate_state(1, dtype=np.uint64)[0] >> 1)
    agent = Agent(
        run.policy.encoder.state_size, agent_config, torch.Generator().manual_seed(seed_init)
    )
    agent.actor.load_state_dict(run.policy.actor.state_dict())
    agent.critic1.load_state_dict(run.critics[0])
    agent.critic2.load_state_dict(run.critics[1])
    before = _fit(agent, data)
    anchor = copy.deepcopy(agent.actor).eval().requires_grad_(False)
    buffer = data.buffer()
    rng = np.random.default_rng(replay_seq)
    rows: list[tuple[int, float, float]] = []
    losses: list[float] = []
    qs: list[float] = []
    for step in range(1, config.updates + 1):
        info = agent.update(buffer, rng, anchor=anchor, anchor_weight=config.anchor_weight)
        losses.append(info["critic_loss"])
        if "actor_q" in info:
            qs.append(info["actor_q"])
        if step % config.log_every == 0 or step == config.updates:
            rows.append((step, float(np.mean(losses)), float(np.mean(qs)) if qs else math.nan))
            losses, qs = [], []
    agent.actor.eval()
    return agent, rows, before, _fit(agent, data)


def _is_temporary(name: str) -> bool:
    """An atomic write's temporary (``.<name>.<random>.tmp``; removed under the lock)."""
    return name.startswith(".") and name.endswith(".tmp")


def _prepare_out(out_dir: Path, run_dir: Path) -> None:
    """Create ``out_dir``; refuse the source run itself or a folder holding something else."""
    if out_dir.exists() and run_dir.exists() and out_dir.resolve() == run_dir.resolve():
        raise ValueError(f"the output folder {out_dir} is the pre-trained run itself")
    if out_dir.exists():
        if not out_dir.is_dir():
            raise ValueError(f"{out_dir} exists and is not a folder")
        foreign = sorted(
            p.name for p in out_dir.iterdir() if p.name not in _FILES and not _is_temporary(p.name)
        )
        if foreign:
            raise ValueError(
                f"{out_dir} holds files that are not a fine-tuning's ({', '.join(foreign)}); "
                "choose another --out"
            )
    out_dir.mkdir(parents=True, exist_ok=True)


def _streams(seed: int, n: int) -> list[np.random.SeedSequence]:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return seed_sequence(seed, SeedStream.FINETUNE).spawn(n)


def finetune(
    run_dir: str | Path,
    strokes: StrokeLog | Sequence[StrokeLog],
    out_dir: str | Path,
    *,
    config: FinetuneConfig | None = None,
    seed: int = 0,
    params: BallParams | None = None,
) -> FinetuneResult:
    """Fine-train a run's actor and critics on logged strokes; write a new run folder.

    Args:
        run_dir: a finished ``spinback train`` run (or an earlier fine-tuned folder).
        strokes: the logged strokes (one log or several).
        out_dir: the new run folder (created; an earlier fine-tuning there is replaced).
        config: fine-tuning hyperparameters.
        seed: seeds the replay minibatches (same seed and data, same weights).
        params: ball parameters the deploy function plans with (default: the run's own).

    Returns:
        The summary; ``DrlPolicy.load(out_dir)`` gives the fine-tuned policy.

    Raises:
        ValueError: not a run folder, bad output folder, or strokes that cannot be credited
            (:func:`transitions_from_log`).
    """
    t0 = time.perf_counter()
    config = config or FinetuneConfig()
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    replay_seq, init_seq = _streams(seed, 2)
    check_output_folder(out_dir, "the output folder")
    run = _load_run(run_dir, params)
    log = _joined(strokes)
    data = transitions_from_log(log, run.policy)
    _prepare_out(out_dir, run_dir)
    with folder_lock(out_dir):
        remove_stale_temporaries(out_dir)
        return _finetune(run, run_dir, log, data, out_dir, config, seed, replay_seq, init_seq, t0)


def _finetune(
    run: _Run,
    run_dir: Path,
    log: StrokeLog,
    data: Transitions,
    out_dir: Path,
    config: FinetuneConfig,
    seed: int,
    replay_seq: np.random.SeedSequence,
    init_seq: np.random.SeedSequence,
    t0: float,
) -> FinetuneResult:
    # One torch thread for the tiny networks; set after the flights above, which reset it.
    with torch_threads(1):
        agent, rows, (mse_before, q_before), (mse_after, q_after) = _update(
            run, data, config, replay_seq, init_seq
        )

    encoder_state = run.policy.encoder.state_dict()
    manifest.begin(out_dir)  # from here until commit, readers refuse the folder
    run.config.save(out_dir / "config.json")
    run.params.save(out_dir / "params.json")
    save_state(out_dir / ENCODER_FILE, {"encoder": encoder_state})
    save_state(
        out_dir / _TRAIN_CHECKPOINT,
        {"format": CHECKPOINT_FORMAT, "agent": agent.state_dict(), "strokes": len(log)},
    )
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(("update", "critic_loss", "actor_q"))
    writer.writerows([(u, format(c, ".9g"), format(q, ".9g")) for u, c, q in rows])
    atomic_write_text(out_dir / _LOG, text.getvalue())
    save_state(
        out_dir / POLICY_FILE,
        {"encoder": encoder_state, "actor": agent.actor.state_dict(), "meta": run.meta},
    )
    result = FinetuneResult(
        run_dir=out_dir,
        strokes=len(log),
        success=float(np.mean(log.success)),
        mean_reward=float(np.mean(data.rewards)),
        critic_mse_before=mse_before,
        critic_mse_after=mse_after,
        actor_q_before=q_before,
        actor_q_after=q_after,
        wall_s=time.perf_counter() - t0,
    )
    info = {
        "config": config.to_dict(),
        "seed": seed,
        "source_run": str(run_dir),
        "stroke_ids": [int(log.stroke.min()), int(log.stroke.max())],
        "result": result.to_dict(),
    }
    atomic_write_text(out_dir / _INFO, json.dumps(info, indent=2) + "\n")
    manifest.commit(out_dir, _RESULT_FILES)
    return result
