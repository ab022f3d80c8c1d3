"""Training: pre-train the encoder, then the agent for exactly ``config.episodes`` episodes.

One call of :func:`train` fills a run folder (every path stays inside it)::

    config.json    the TrainConfig            params.json   the BallParams of the simulation
    encoder.pt     the pre-trained encoder    encoder.json  its held-out errors
    checkpoint.pt  the latest agent checkpoint (written atomically every checkpoint_every)
    encoder_checkpoint.pt  the pre-training's state every few seconds (removed once done)
    log.csv        moving reward per batch    tb/           TensorBoard, only if installed
    policy.pt      the finished policy (encoder + actor), what DrlPolicy.load reads
    result.json    the summary of the finished run
    manifest.json  sizes and SHA-256 of the finished policy's files (spinback._util.manifest)
    .lock          the folder's lock (spinback._util.lock)

Episodes are simulated in batches (encode → act with exploration noise →
:func:`~spinback.learning.policy.deploy` → ``play``); after each batch the agent takes
``updates_per_batch`` gradient steps. The encoder is frozen while the agent trains, so each
ball's state is computed once. The batches' balls (``sample_tasks``) do not depend on the
agent, so they are drawn a chunk of batches at a time (:data:`EPISODE_CHUNK` episodes, each
chunk from its own generator spawned from the episodes stream): the serve generator's
rejection rounds then cost a tenth as many calls. Nor do their encodings (the fits and the
frozen LSTM), so with a core to spare (``prefetch``) the next batch is drawn and encoded in a
second thread while the agent takes its gradient steps on this one: the same batches in the
same order, and so the same numbers.

**Resuming.** Calling :func:`train` again on an interrupted folder (the same config) continues
from the last checkpoint and ends with the same numbers, bit for bit, as an uninterrupted run:
checkpoints hold the weights, optimiser states, replay buffer, the numpy generators' states and
the progress, and they are taken only between batches (a chunk of balls is drawn again from its
own generator). The encoder's pre-training saves its
own state every few seconds (``encoder_checkpoint.pt``) and resumes from it the same way. A
finished folder is returned as is.

**One run per folder.** :func:`train` holds the folder's lock (:mod:`spinback._util.lock`)
while it works: a second process on the same folder is refused with the first one's pid.
Temporaries that a killed run left behind are removed when the next run takes the lock. A
folder that holds only the settings of a run that never made progress (no encoder, no
checkpoint) is taken over by a new config; one this call created is removed again if the
call fails before any progress.

**Randomness.** One seed: its ``SeedStream.TRAIN`` stream spawns one sub-stream per use
(encoder data, encoder weights, encoder minibatches, agent weights, episodes, exploration,
replay sampling). The named streams of ``spinback._util.seeds`` keep training apart from the
evaluation balls of ``spinback.experiments``. No global RNG: torch draws only the initial
weights, from a ``torch.Generator`` seeded from its stream.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import shutil
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spinback._util import manifest
from spinback._util.io import (
    atomic_write_bytes,
    atomic_write_text,
    check_output_folder,
    remove_stale_temporaries,
)
from spinback._util.lock import folder_lock
from spinback._util.seeds import SeedStream, seed_sequence
from spinback.control.policies import flag_unusable
from spinback.env.episode import TaskBatch, TaskConfig, play, sample_tasks
from spinback.learning.agent import Agent, ReplayBuffer
from spinback.learning.config import TrainConfig
from spinback.learning.encoder import (
    PhysicsEncoder,
    TrajectoryEncoder,
    encoder_errors,
    hit_errors,
    hit_targets,
    normalise_positions,
    pretrain_encoder,
    residual_targets,
)
from spinback.learning.nets import build, count_parameters, torch_threads
from spinback.learning.policy import (
    ENCODER_FILE,
    POLICY_FILE,
    Encoded,
    SpinMap,
    deploy,
    encode_observations,
    fit_config,
    load_state,
    make_encoder,
    save_state,
)
from spinback.learning.prior import physics_prior
from spinback.physics import BallParams

__all__ = [
    "ENCODER_NEUTRAL_FIELDS",
    "EPISODE_CHUNK",
    "LOG_COLUMNS",
    "EpisodeStore",
    "Progress",
    "TrainResult",
    "encoder_differences",
    "task_config",
    "train",
]

_STREAMS = (
    "encoder_data",
    "encoder_init",
    "encoder_batches",
    "agent_init",
    "episodes",
    "exploration",
    "replay",
)
#: 2: the episodes' balls are drawn in chunks (:data:`EPISODE_CHUNK`), so the checkpoint holds
#: no episodes generator (format 1: one generator, a batch at a time).
_CHECKPOINT_FORMAT = 2
#: Episodes whose balls are drawn in one ``sample_tasks`` call (rounded down to whole batches):
#: the serve generator's rounds then run on 5,000 balls at once instead of 500. Measured on
#: the 2-core machine: 0.6 s for 5,000 serves in one call, 2.0-2.3 s in ten calls of 500.
EPISODE_CHUNK = 5_000
_CHECKPOINT = "checkpoint.pt"
_ENCODER_CHECKPOINT = "encoder_checkpoint.pt"
#: TrainConfig fields that the encoder's pre-training never reads (the agent's deploy planner,
#: its actor's prior and reach): two runs that differ only in these pre-train the same encoder,
#: bit for bit (tested), so one may take the other's (``train(..., encoder_from=)``).
ENCODER_NEUTRAL_FIELDS = frozenset({"planner", "actor_prior_weight", "residual_floor"})
#: Files whose presence means that a run has made progress (it is no longer only settings).
_PROGRESS_FILES = (ENCODER_FILE, _ENCODER_CHECKPOINT, _CHECKPOINT, POLICY_FILE, "result.json")

#: Columns of log.csv, one row per batch of episodes.
LOG_COLUMNS = (
    "episodes",
    "batch_reward",
    "moving_reward",
    "batch_success",
    "moving_success",
    "critic_loss",
    "actor_q",
    "exploration_noise",
)

Progress = Callable[[str, int, int, dict[str, float]], None]
"""``progress(phase, done, total, info)``: phase ``"encoder"`` (steps) or ``"agent"``
(episodes); ``info`` holds the latest loss or moving reward. Raising from it stops training
(an interrupted run resumes from its last checkpoint)."""


@dataclass(frozen=True)
class TrainResult:
    """Summary of a finished run (also written to ``result.json``).

    Attributes:
        run_dir: the run folder.
        episodes: episodes trained.
        moving_reward: mean reward of the last ``log_window`` training episodes (with
            exploration noise).
        moving_success: success rate of those episodes.
        encoder: the encoder's held-out errors (m, m/s, s).
        parameters: trainable scalars per network (LSTM, head, actor, critics) and totals.
        wall_s: seconds spent per phase (this call only when resumed).
    """

    run_dir: Path
    episodes: int
    moving_reward: float
    moving_success: float
    encoder: dict[str, float]
    parameters: dict[str, int]
    wall_s: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        out = dict(self.__dict__)
        out["run_dir"] = str(self.run_dir)
        return out


def task_config(config: TrainConfig) -> TaskConfig:
    """The environment setting of a training run (the env's defaults, the run's group, targets
    and camera)."""
    return TaskConfig(
        group=config.group,
        target_mode=config.target_mode,
        obs_interval=config.obs_interval,
        n_points=config.n_points,
        drop_prob=config.drop_prob,
        latency=config.latency,
        lead=config.lead,
    )


def _streams(seed: int) -> dict[str, np.random.SeedSequence]:
    root = seed_sequence(seed, SeedStream.TRAIN)
    return dict(zip(_STREAMS, root.spawn(len(_STREAMS)), strict=True))


def _torch_generator(seq: np.random.SeedSequence) -> torch.Generator:
    return torch.Generator().manual_seed(int(seq.generate_state(1, dtype=np.uint64)[0] >> 1))


def _pin_threads(config: TrainConfig) -> None:
    """Set torch's thread count again before each torch phase.

    The compiled flights (numba's OpenMP threading layer) reset the process-wide OpenMP thread
    count that torch also reads: after a parallel flight, torch would run on two threads, and
    on two shared cores their spin-waiting made an LSTM step ~75× slower (measured).
    """
    torch.set_num_threads(config.torch_threads)


def _spare_core() -> bool:
    """Whether a second thread may prefetch the agent's next batch: numba has more than one
    thread (a study's workers are given one each, one core per worker), and its threading
    layer is the work queue, which leaves torch's own thread count alone (the OpenMP layer
    would reset it under the agent's updates, see :func:`_pin_threads`)."""
    import numba

    layer = str(numba.config.THREADING_LAYER)  # type: ignore[attr-defined]
    return numba.get_num_threads() > 1 and layer == "workqueue"


def _rng_state(rng: np.random.Generator) -> str:
    return json.dumps(rng.bit_generator.state)


def _set_rng_state(rng: np.random.Generator, state: str) -> None:
    rng.bit_generator.state = json.loads(state)


# ----------------------------------------------------------------------------------------------
# Run folder
# ----------------------------------------------------------------------------------------------


def _has_progress(out_dir: Path) -> bool:
    return any((out_dir / name).exists() for name in _PROGRESS_FILES)


def _prepare(out_dir: Path, config: TrainConfig, params: BallParams) -> None:
    """Create the folder, or check that it belongs to this config and these params."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg_path, par_path = out_dir / "config.json", out_dir / "params.json"
    if not _has_progress(out_dir):
        # Settings alone (a run that failed or was killed before any progress): take it over.
        cfg_path.unlink(missing_ok=True)
        par_path.unlink(missing_ok=True)
    if cfg_path.exists():
        saved = TrainConfig.load(cfg_path)
        if saved != config:
            raise ValueError(
                f"{out_dir} holds a run with a different config (differs in: "
                f"{', '.join(config.differences(saved))}); choose another output folder or "
                "the same options"
            )
        if par_path.exists() and BallParams.load(par_path) != params:
            raise ValueError(f"{out_dir} holds a run with different ball parameters")
    else:
        config.save(cfg_path)
    if not par_path.exists():
        params.save(par_path)


# ----------------------------------------------------------------------------------------------
# Encoder
# ----------------------------------------------------------------------------------------------


def encoder_differences(a: TrainConfig, b: TrainConfig) -> list[str]:
    """The fields, beyond :data:`ENCODER_NEUTRAL_FIELDS`, in which ``a`` and ``b`` differ:
    none when the two pre-train the same encoder and draw the same episodes."""
    return [k for k in a.differences(b) if k not in ENCODER_NEUTRAL_FIELDS]


def _take_encoder(source: Path, out_dir: Path, config: TrainConfig, params: BallParams) -> None:
    """Copy ``source``'s pre-trained encoder into ``out_dir`` (unless it has one), after
    checking that ``source`` would have pre-trained the same one (``train``'s encoder_from)."""
    files = (ENCODER_FILE, "encoder.json")
    if all((out_dir / name).exists() for name in files):
        return
    missing = [
        name for name in (*files, "config.json", "params.json") if not (source / name).exists()
    ]
    if missing:
        raise ValueError(
            f"{source} holds no finished encoder pre-training (no {', '.join(missing)})"
        )
    foreign = encoder_differences(config, TrainConfig.load(source / "config.json"))
    if foreign:
        raise ValueError(
            f"{source} pre-trained its encoder under another config (differs in: "
            f"{', '.join(foreign)}); only {', '.join(sorted(ENCODER_NEUTRAL_FIELDS))} may differ"
        )
    if BallParams.load(source / "params.json") != params:
        raise ValueError(f"{source} pre-trained its encoder under other ball parameters")
    for name in files:
        atomic_write_bytes(out_dir / name, (source / name).read_bytes())
    (out_dir / _ENCODER_CHECKPOINT).unlink(missing_ok=True)  # a pre-training it no longer needs


def _encoder(
    config: TrainConfig,
    task: TaskConfig,
    params: BallParams,
    streams: dict[str, np.random.SeedSequence],
    out_dir: Path,
    progress: Progress | None,
) -> tuple[TrajectoryEncoder, dict[str, Any]]:
    """The pre-trained encoder: loaded from the run folder, or trained (deterministically)."""
    path, info_path = out_dir / ENCODER_FILE, out_dir / "encoder.json"
    encoder = build(lambda: make_encoder(config), _torch_generator(streams["encoder_init"]))
    if path.exists() and info_path.exists():
        saved = load_state(path)
        try:
            encoder.load_state_dict(saved["encoder"])
        except (KeyError, TypeError, RuntimeError) as exc:
            raise ValueError(f"{path} does not hold this run's encoder ({exc})") from exc
        return encoder.eval(), json.loads(info_path.read_text())
    ckpt_path = out_dir / _ENCODER_CHECKPOINT
    resume = load_state(ckpt_path) if ckpt_path.exists() else None
    start = time.perf_counter()
    data_rng = np.random.default_rng(streams["encoder_data"])
    n, n_hold = config.encoder_samples, config.encoder_holdout
    tasks = sample_tasks(n + n_hold, task, data_rng, params)

    def report(done: int, total: int) -> None:
        if progress is not None and (done % 50 == 0 or done == total):
            progress("encoder", done, total, {})

    def pretrain(
        x: np.ndarray, targets: np.ndarray, lengths: np.ndarray | None = None
    ) -> list[float]:
        _pin_threads(config)
        return pretrain_encoder(
            encoder,
            x,
            targets,
            steps=config.encoder_steps,
            head_steps=config.encoder_head_steps,
            batch=config.encoder_batch,
            lr=config.encoder_lr,
            rng=np.random.default_rng(streams["encoder_batches"]),
            progress=report,
            resume=resume,
            save=lambda state: save_state(ckpt_path, state),
            lengths=lengths,
        )

    if isinstance(encoder, PhysicsEncoder):
        info = _pretrain_physics(encoder, tasks, n, config, task, params, pretrain)
    else:
        x = normalise_positions(tasks.positions, task.obs_interval)
        holdout = tasks.hit.select(np.arange(n, n + n_hold))
        t_data = time.perf_counter() - start
        losses = pretrain(x[:n], hit_targets(tasks.hit)[:n])
        untrained = build(lambda: make_encoder(config), _torch_generator(streams["encoder_init"]))
        untrained.target_mean.copy_(encoder.target_mean)
        untrained.target_std.copy_(encoder.target_std)
        info = {
            "holdout": encoder_errors(encoder, x[n:], holdout).to_dict(),
            "holdout_untrained": encoder_errors(untrained, x[n:], holdout).to_dict(),
            "final_loss": losses[-1] if losses else None,
            "data_s": t_data,
        }
    info["train_s"] = time.perf_counter() - start - info["data_s"]
    save_state(path, {"encoder": encoder.state_dict()})
    atomic_write_text(info_path, json.dumps(info, indent=2) + "\n")
    ckpt_path.unlink(missing_ok=True)
    return encoder, info


def _pretrain_physics(
    encoder: PhysicsEncoder,
    tasks: TaskBatch,
    n: int,
    config: TrainConfig,
    task: TaskConfig,
    params: BallParams,
    pretrain: Callable[..., list[float]],
) -> dict[str, Any]:
    """Fit every ball, learn the fit's error on the first n, gate and score on the rest.

    Only balls whose fit is usable are learned from (a failed fit's "hit state" is wherever
    its flight ended, and its strokes are flagged infeasible anyway). The gate keeps the
    head's correction of a component only where it lowers that component's mean absolute
    error on the held-out balls, which the pre-training never saw.
    """
    start = time.perf_counter()
    prior = physics_prior(
        tasks.positions,
        task.obs_interval,
        tasks.serves.y_hit,
        params,
        fit_config(config),
        times=tasks.times,
        frames=encoder.frames,
    )
    targets = residual_targets(prior, tasks.hit)
    index = np.arange(len(prior))
    learn = index[(index < n) & prior.usable]
    held = index[(index >= n) & prior.usable]
    if learn.size == 0 or held.size == 0:
        raise ValueError(
            "the physics encoder has no ball with a usable fit to learn from or to hold out "
            f"({learn.size} and {held.size}); raise encoder_samples / encoder_holdout"
        )
    encoder.set_feature_scale(prior.features[learn])
    t_data = time.perf_counter() - start
    losses = pretrain(prior.inputs[learn], targets[learn], prior.lengths[learn])

    held_prior = prior.select(held)
    _, predicted = encoder.predicted_error(held_prior)
    before = np.abs(targets[held]).mean(axis=0)
    after = np.abs(targets[held] - predicted).mean(axis=0)
    encoder.residual_gate.copy_(torch.from_numpy((after < before).astype(np.float32)))
    truth = tasks.hit.select(held)
    _, corrected = encoder.encode_prior(held_prior, float(tasks.serves.y_hit))
    return {
        "holdout": hit_errors(corrected, truth).to_dict(),
        "holdout_fit": hit_errors(held_prior.hit, truth).to_dict(),
        "usable_fraction": float(prior.usable.mean()),
        "residual_gate": dict(
            zip(("x", "z", "vx", "vy", "vz", "t"), encoder.residual_gate.tolist(), strict=True)
        ),
        "final_loss": losses[-1] if losses else None,
        "data_s": t_data,
    }


# ----------------------------------------------------------------------------------------------
# Agent loop
# ----------------------------------------------------------------------------------------------


@dataclass
class _Progress:
    """What the loop carries from batch to batch (all of it goes into the checkpoint)."""

    episodes: int
    recent_rewards: np.ndarray  # rewards of the last log_window episodes, oldest first
    recent_success: np.ndarray
    log: list[list[float]]


def _noise(config: TrainConfig, episodes_done: int) -> float:
    """Exploration std, decaying linearly from exploration_noise to exploration_noise_final."""
    frac = episodes_done / max(config.episodes, 1)
    return config.exploration_noise + frac * (
        config.exploration_noise_final - config.exploration_noise
    )


def _write_log(path: Path, rows: list[list[float]]) -> None:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(LOG_COLUMNS)
    writer.writerows([_fmt(row) for row in rows])
    atomic_write_text(path, text.getvalue())


def _fmt(row: list[float]) -> list[str]:
    """A log row as CSV fields; a quantity that does not exist yet (no update) is left blank."""
    return [str(int(row[0])), *(format(v, ".9g") if np.isfinite(v) else "" for v in row[1:])]


def _open_tensorboard(out_dir: Path) -> Any:
    """A SummaryWriter under out_dir/tb when tensorboard is installed, else None."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(log_dir=str(out_dir / "tb"))  # pragma: no cover - not installed here


class EpisodeStore:
    """The agent's episodes of one run (each batch's balls and their encodings), kept in
    memory for a next run on the same episodes.

    The balls do not depend on the agent, and a run whose config differs from another's only
    in :data:`ENCODER_NEUTRAL_FIELDS`, with the same params and encoder, draws and encodes the
    very same ones: it reads them here instead (``train(..., episodes=store)``; the study's
    paper-set-up learner after spinback's). A run of other episodes empties it first. It holds
    every batch of its run: about 0.9 MB per 500 episodes of the paper's window (measured:
    0.36 MB of balls, 0.50 MB of encodings), 90 MB for 50,000.
    """

    def __init__(self) -> None:
        self._key: tuple[str, str, str] | None = None
        self._batches: dict[tuple[int, int], tuple[TaskBatch, Encoded]] = {}

    def use(self, key: tuple[str, str, str]) -> None:
        """Serve the run identified by ``key`` (its episodes' config, params, encoder)."""
        if key != self._key:
            self._key, self._batches = key, {}

    def get(self, start: int, n: int) -> tuple[TaskBatch, Encoded] | None:
        """The batch of episodes start … start + n − 1, if it is kept."""
        return self._batches.get((start, n))

    def put(self, start: int, n: int, batch: tuple[TaskBatch, Encoded]) -> None:
        """Keep a batch."""
        self._batches[(start, n)] = batch


def _episodes_key(
    config: TrainConfig, params: BallParams, encoder: TrajectoryEncoder
) -> tuple[str, str, str]:
    """What a run's episodes and their encodings depend on: its config but the neutral
    fields, its params, and its encoder's weights (a digest)."""
    fields = {k: v for k, v in config.to_dict().items() if k not in ENCODER_NEUTRAL_FIELDS}
    digest = hashlib.sha256()
    for name, tensor in encoder.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return (
        json.dumps(fields, sort_keys=True),
        json.dumps(params.to_dict(), sort_keys=True),
        digest.hexdigest(),
    )


class _EpisodeChunks:
    """The agent's episodes, their balls drawn :data:`EPISODE_CHUNK` at a time, each chunk from
    its own generator (child ``c`` of the episodes stream), so episode k's ball is the same
    however the run was interrupted and resumed; each batch encoded as it is asked for (or
    read from an :class:`EpisodeStore` that holds it), or ahead of that in ``pool``'s thread
    (:meth:`ahead`)."""

    def __init__(
        self,
        config: TrainConfig,
        task: TaskConfig,
        params: BallParams,
        stream: np.random.SeedSequence,
        encoder: TrajectoryEncoder,
        store: EpisodeStore | None = None,
        pool: ThreadPoolExecutor | None = None,
    ) -> None:
        self.config, self.task, self.params, self.stream = config, task, params, stream
        self.encoder, self.store, self.pool = encoder, store, pool
        self.size = config.episodes_per_batch * max(1, EPISODE_CHUNK // config.episodes_per_batch)
        self._chunk: tuple[int, TaskBatch] | None = None  # the last chunk drawn
        self._ahead: tuple[int, Future[tuple[TaskBatch, Encoded]]] | None = None
        if store is not None:
            store.use(_episodes_key(config, params, encoder))

    def ahead(self, start: int) -> None:
        """Start drawing and encoding the batch that begins at episode ``start`` in the pool's
        thread (nothing without a pool, or past the last episode). Called after a batch's
        play, whose plans fly numba's parallel kernels: its work-queue layer takes one
        launching thread at a time."""
        if self.pool is not None and start < self.config.episodes:
            n = min(self.config.episodes_per_batch, self.config.episodes - start)
            self._ahead = (start, self.pool.submit(self._make, start, n))

    def batch(self, start: int, n: int) -> tuple[TaskBatch, Encoded]:
        """Episodes start … start + n − 1 (within one chunk) and their encodings."""
        ahead, self._ahead = self._ahead, None
        if ahead is not None and ahead[0] == start:
            return ahead[1].result()
        return self._make(start, n)

    def _make(self, start: int, n: int) -> tuple[TaskBatch, Encoded]:
        kept = self.store.get(start, n) if self.store is not None else None
        if kept is not None:
            return kept
        tasks = self._tasks(start, n)
        _pin_threads(self.config)
        encoded = encode_observations(
            self.encoder,
            tasks.positions,
            self.task.obs_interval,
            tasks.serves.y_hit,
            params=self.params,
            fit=fit_config(self.config) if self.config.encoder == "physics" else None,
            times=tasks.times,
        )
        if self.store is not None:
            self.store.put(start, n, (tasks, encoded))
        return tasks, encoded

    def _tasks(self, start: int, n: int) -> TaskBatch:
        chunk, offset = divmod(start, self.size)
        if self._chunk is None or self._chunk[0] != chunk:
            count = min(self.size, self.config.episodes - chunk * self.size)
            seq = np.random.SeedSequence(
                self.stream.entropy, spawn_key=(*self.stream.spawn_key, chunk)
            )
            rng = np.random.default_rng(seq)
            self._chunk = (chunk, sample_tasks(count, self.task, rng, self.params))
        return _trim_padding(self._chunk[1].select(np.arange(offset, offset + n)))


def _trim_padding(tasks: TaskBatch) -> TaskBatch:
    """``tasks`` without the frames past the longest streaming window among them (the padding,
    whose times are NaN); a fixed window is returned as is."""
    if tasks.times is None:
        return tasks
    stamped = np.flatnonzero(np.isfinite(tasks.times).any(axis=0))
    k = int(stamped[-1]) + 1 if stamped.size else tasks.times.shape[1]
    if k == tasks.times.shape[1]:
        return tasks
    return replace(
        tasks,
        positions=tasks.positions[:, :k],
        times=tasks.times[:, :k],
    )


def _play_batch(
    *,
    config: TrainConfig,
    params: BallParams,
    agent: Agent,
    state: _Progress,
    batch: tuple[TaskBatch, Encoded],
    rng_explore: np.random.Generator,
) -> tuple[torch.Tensor, np.ndarray, np.ndarray, np.ndarray]:
    """Simulate the episodes of ``batch`` (their balls, encoded): explore, deploy, play."""
    tasks, encoded = batch
    actions = agent.explore(
        encoded.states,
        _noise(config, state.episodes),
        rng_explore,
        uniform=state.episodes < config.warmup_episodes,
    )
    command = deploy(
        encoded.hit,
        encoded.spin(actions, SpinMap.of(config)),
        tasks.target,
        tasks.net_height,
        params,
        planner=config.planner,
        solver=config.solver,
    )
    result = play(tasks, flag_unusable(command, encoded.usable), params)
    return encoded.states, actions, result.reward, result.outcome.success


def train(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    params: BallParams | None = None,
    progress: Progress | None = None,
    encoder_from: str | Path | None = None,
    episodes: EpisodeStore | None = None,
    prefetch: bool | None = None,
) -> TrainResult:
    """Pre-train the encoder, then train the agent; resumable (module docstring).

    Args:
        config: the hyperparameters (saved as ``config.json``).
        out_dir: the run folder (created; an existing one must hold the same config).
        params: ball parameters of the simulation (Table 1 by default; saved as params.json).
        progress: called after encoder steps and after each batch of episodes.
        encoder_from: a run folder whose pre-trained encoder this run takes instead of
            pre-training its own (copied into ``out_dir``, and the same bit for bit as the one
            it would have trained): its config may differ from ``config`` only in
            :data:`ENCODER_NEUTRAL_FIELDS`, and its params must be ``params``. Unused when
            ``out_dir`` already holds its encoder.
        episodes: a store of episodes: a run of the same episodes (:class:`EpisodeStore`)
            reads its balls and encodings there, bit for bit those it would draw and encode,
            and leaves its own for the next one.
        prefetch: draw and encode the next batch in a second thread during the agent's
            updates (the same numbers either way); None: when there is a core to spare for
            it: numba may use more than one thread, on its work-queue layer (not in a study's
            one-core workers).

    Returns:
        The run's :class:`TrainResult`.

    Raises:
        ValueError: the folder holds a run of another config or other params, cannot be
            written, or is in use by another process (:class:`~spinback._util.lock.
            FolderInUseError`, naming its pid).
    """
    out_dir = Path(out_dir)
    check_output_folder(out_dir, "the run folder")
    created = not out_dir.exists()
    prefetch = _spare_core() if prefetch is None else prefetch
    with (
        folder_lock(out_dir),
        torch_threads(config.torch_threads),
        ThreadPoolExecutor(1, "prefetch") if prefetch else nullcontext() as pool,
    ):
        remove_stale_temporaries(out_dir)
        try:
            return _train(
                config, out_dir, params or BallParams(), progress, encoder_from, episodes, pool
            )
        except Exception:
            if created and not _has_progress(out_dir):
                shutil.rmtree(out_dir, ignore_errors=True)  # nothing worth keeping
            raise


def _train(
    config: TrainConfig,
    out_dir: Path,
    params: BallParams,
    progress: Progress | None,
    encoder_from: str | Path | None,
    store: EpisodeStore | None,
    pool: ThreadPoolExecutor | None,
) -> TrainResult:
    _prepare(out_dir, config, params)
    result_path = out_dir / "result.json"
    finished = result_path.exists() and (out_dir / POLICY_FILE).exists()
    if finished and not (out_dir / manifest.INCOMPLETE).exists():
        saved = json.loads(result_path.read_text())
        return TrainResult(**{**saved, "run_dir": out_dir})

    t0 = time.perf_counter()
    if encoder_from is not None:
        _take_encoder(Path(encoder_from), out_dir, config, params)
    streams = _streams(config.seed)
    task = task_config(config)
    encoder, encoder_info = _encoder(config, task, params, streams, out_dir, progress)
    t_encoder = time.perf_counter() - t0

    agent = Agent(encoder.state_size, config, _torch_generator(streams["agent_init"]))
    buffer = ReplayBuffer(config.buffer_size, encoder.state_size)
    rngs = {k: np.random.default_rng(streams[k]) for k in ("exploration", "replay")}
    episodes = _EpisodeChunks(config, task, params, streams["episodes"], encoder, store, pool)
    state = _Progress(0, np.zeros(0), np.zeros(0, dtype=bool), [])
    ckpt_path, log_path = out_dir / _CHECKPOINT, out_dir / "log.csv"
    if ckpt_path.exists():
        ckpt = load_state(ckpt_path)
        if not isinstance(ckpt, dict) or ckpt.get("format") != _CHECKPOINT_FORMAT:
            found = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
            raise ValueError(
                f"{ckpt_path} has an unknown format {found!r} (this spinback writes format "
                f"{_CHECKPOINT_FORMAT}); remove it to restart the agent's training"
            )
        try:
            agent.load_state_dict(ckpt["agent"])
            buffer.load_state_dict(ckpt["buffer"])
            for name, rng in rngs.items():
                _set_rng_state(rng, ckpt["rng"][name])
            state = _Progress(
                int(ckpt["episodes"]),
                ckpt["recent_rewards"].numpy(),
                ckpt["recent_success"].numpy(),
                [list(map(float, row)) for row in ckpt["log"]],
            )
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
            raise ValueError(
                f"{ckpt_path} is not a checkpoint of this run ({type(exc).__name__}: {exc}); "
                "remove it to restart the agent's training"
            ) from exc
    _write_log(log_path, state.log)  # drops rows logged after the checkpoint
    writer = _open_tensorboard(out_dir)

    def checkpoint() -> None:
        save_state(
            ckpt_path,
            {
                "format": _CHECKPOINT_FORMAT,
                "episodes": state.episodes,
                "agent": agent.state_dict(),
                "buffer": buffer.state_dict(),
                "rng": {name: _rng_state(rng) for name, rng in rngs.items()},
                "recent_rewards": torch.from_numpy(state.recent_rewards.copy()),
                "recent_success": torch.from_numpy(state.recent_success.copy()),
                "log": torch.tensor(state.log, dtype=torch.float64),
            },
        )

    t_loop = time.perf_counter()
    while state.episodes < config.episodes:
        n = min(config.episodes_per_batch, config.episodes - state.episodes)
        states, actions, rewards, success = _play_batch(
            config=config,
            params=params,
            agent=agent,
            state=state,
            batch=episodes.batch(state.episodes, n),
            rng_explore=rngs["exploration"],
        )
        buffer.add(states, actions, rewards)
        noise = _noise(config, state.episodes)
        state.episodes += n
        episodes.ahead(state.episodes)  # drawn and encoded during the updates that follow
        state.recent_rewards = np.concatenate([state.recent_rewards, rewards])[-config.log_window :]
        state.recent_success = np.concatenate([state.recent_success, success])[-config.log_window :]

        n_updates = round(config.updates_per_batch * n / config.episodes_per_batch)
        critic_losses, actor_qs = [], []
        if buffer.size >= config.batch_size:
            _pin_threads(config)
            for _ in range(n_updates):
                info = agent.update(buffer, rngs["replay"])
                critic_losses.append(info["critic_loss"])
                if "actor_q" in info:
                    actor_qs.append(info["actor_q"])
        row = [
            float(state.episodes),
            float(rewards.mean()),
            float(state.recent_rewards.mean()),
            float(success.mean()),
            float(state.recent_success.mean()),
            float(np.mean(critic_losses)) if critic_losses else float("nan"),
            float(np.mean(actor_qs)) if actor_qs else float("nan"),
            float(noise),
        ]
        state.log.append(row)
        with log_path.open("a", encoding="utf-8") as handle:
            handle.write(",".join(_fmt(row)) + "\n")
        if writer is not None:  # pragma: no cover - tensorboard is not installed here
            for name, value in zip(LOG_COLUMNS[1:], row[1:], strict=True):
                writer.add_scalar(name, value, state.episodes)
        previous = state.episodes - n
        if (
            state.episodes // config.checkpoint_every > previous // config.checkpoint_every
            or state.episodes == config.episodes
        ):
            checkpoint()
        if progress is not None:
            progress(
                "agent",
                state.episodes,
                config.episodes,
                {"moving_reward": row[2], "moving_success": row[4]},
            )
    if writer is not None:  # pragma: no cover
        writer.close()
    t_agent = time.perf_counter() - t_loop

    manifest.begin(out_dir)  # the policy and its result: all or nothing for the readers
    save_state(
        out_dir / POLICY_FILE,
        {
            "encoder": encoder.state_dict(),
            "actor": agent.actor.state_dict(),
            "meta": json.dumps(
                {"y_hit": task.serve.y_hit, "obs_dt": task.obs_interval, "n_points": task.n_points}
            ),
        },
    )
    counts = {
        "lstm": count_parameters(encoder.lstm),
        "encoder_head": count_parameters(encoder.head),
        **agent.parameter_count(),
    }
    counts["lstm_actor_critics"] = counts["lstm"] + counts["actor"] + counts["critics"]
    counts["total"] = counts["lstm_actor_critics"] + counts["encoder_head"]
    result = TrainResult(
        run_dir=out_dir,
        episodes=state.episodes,
        moving_reward=float(state.recent_rewards.mean()),
        moving_success=float(state.recent_success.mean()),
        encoder=encoder_info["holdout"],
        parameters=counts,
        wall_s={
            "encoder": t_encoder,
            "agent": t_agent,
            "total": time.perf_counter() - t0,
        },
    )
    atomic_write_text(result_path, json.dumps(result.to_dict(), indent=2) + "\n")
    manifest.commit(out_dir, ("config.json", "params.json", ENCODER_FILE, POLICY_FILE))
    return result
