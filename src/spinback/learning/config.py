"""The learner's hyperparameters: one frozen dataclass, saved as JSON beside every run.

Every field carries its own docstring (the string right below it). :meth:`TrainConfig.to_dict`
and :meth:`TrainConfig.from_dict` round-trip through plain JSON; loading rejects unknown keys
and bad values with a ``ValueError`` that names the field. No pickle anywhere.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

from spinback._util.checks import check_integers, from_fields
from spinback._util.io import atomic_write_text, read_json
from spinback.control.types import PLANNERS, SOLVERS, PlannerName, SolverName
from spinback.env.episode import TARGET_MODES, TargetMode
from spinback.env.groups import parse_group

__all__ = ["ENCODERS", "PAPER_SETTINGS", "SIZE_LIMITS", "EncoderKind", "TrainConfig"]

#: The learner's encoder (see :attr:`TrainConfig.encoder`).
EncoderKind = Literal["physics", "paper"]
#: Every encoder kind.
ENCODERS: tuple[EncoderKind, ...] = get_args(EncoderKind)

#: The largest value of each size field of :class:`TrainConfig`, checked before anything is
#: allocated: beyond these a run needs more memory or time than any machine spinback targets
#: (e.g. the replay buffer holds ``buffer_size`` × 54 floats; the encoder's data set
#: ``encoder_samples`` × ``n_points`` × 3). Layer widths are bounded by ``"width"``, their
#: number by ``"layers"``.
SIZE_LIMITS: dict[str, int] = {
    "episodes": 100_000_000,
    "n_points": 1_000,
    "lstm_hidden": 1_024,
    "encoder_samples": 1_000_000,
    "encoder_holdout": 1_000_000,
    "encoder_steps": 10_000_000,
    "encoder_head_steps": 10_000_000,
    "encoder_batch": 65_536,
    "episodes_per_batch": 100_000,
    "updates_per_batch": 1_000_000,
    "batch_size": 65_536,
    "buffer_size": 10_000_000,
    "policy_delay": 1_000_000,
    "log_window": 100_000_000,
    "torch_threads": 256,
    "width": 4_096,
    "layers": 16,
}


#: The paper variant's settings where they differ from the physics learner's defaults:
#: :meth:`TrainConfig.paper` applies them (``spinback train --encoder paper``).
PAPER_SETTINGS: dict[str, Any] = {
    "encoder": "paper",
    "encoder_samples": 40_000,
    "encoder_steps": 4_000,
    "encoder_head_steps": 4_000,
    "updates_per_batch": 200,
    "warmup_episodes": 2_000,
}


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _checked_type(name: str, value: Any, default: Any) -> Any:
    """``value`` with the type of the field's default (ints accepted for floats, lists for
    tuples; None or a number for a field whose default is None), or a ValueError naming the
    field."""
    if default is None:
        if value is None:
            return None
        if not _is_number(value) or not math.isfinite(value):
            raise ValueError(f"TrainConfig.{name} must be None or a finite number, got {value!r}")
        return float(value)
    if isinstance(default, tuple):
        if isinstance(value, tuple | list) and all(_is_number(v) for v in value):
            return tuple(value)
        raise ValueError(f"TrainConfig.{name} must be a list of numbers, got {value!r}")
    if isinstance(default, float) and _is_number(value):
        if not math.isfinite(value):
            raise ValueError(f"TrainConfig.{name} must be finite, got {value!r}")
        return float(value)
    if isinstance(default, int) and isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(default, str) and isinstance(value, str):
        return value
    kind = {"int": "an integer", "float": "a number", "str": "a string"}[type(default).__name__]
    raise ValueError(f"TrainConfig.{name} must be {kind}, got {value!r}")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides a training run's numbers (with the seed and the ball params).

    Sizes are bounded by :data:`SIZE_LIMITS` (a ValueError names the field).

    Defaults are the physics-informed learner's (``encoder="physics"``);
    :meth:`TrainConfig.paper` gives the paper's variant with the sizes it was tuned with. The
    architecture fields default to the paper's (LSTM state 50, three dense layers per network,
    Adam 1e-3 with betas 0.9/0.999).
    """

    # ---------------------------------------------------------------- task -------------------
    group: str = "100-0-0-0"
    """Group ``W-nx-ny-nz``: serve spin range W rad/s and uniform position noise ±n mm."""
    target_mode: TargetMode = "fixed"
    """``"fixed"``: every return aims at the env's fixed target (x, y) = (0, −0.8) m and net
    height 0.30 m (as :class:`~spinback.env.TaskConfig`'s default, which ``evaluate`` uses);
    ``"random"``: per-ball targets of docs/physics.md §4. The actor does not see the target, so the
    parabolic planner's drag-absorbing relative spin is only learnable for a fixed target."""
    obs_interval: float = 0.008
    """s, interval between the observed positions (the paper's 8 ms; 0.005 for a 200 Hz
    camera). The trained policy accepts only observations at this interval."""
    n_points: int = 20
    """Observed positions per ball (the paper: 20); with a streaming window (``lead``) the
    physics encoder's LSTM reads each ball's last ``n_points`` frames (the fit reads all)."""
    drop_prob: float = 0.0
    """Probability that a camera frame is dropped (a NaN row) during training."""
    latency: float = 0.0
    """s, camera latency during training (frame k is taken at latency + k·obs_interval)."""
    seed: int = 0
    """Run seed: every random number (data, initial weights, exploration, replay sampling)
    comes from ``numpy.random.SeedSequence(seed)`` through its own spawned stream."""
    episodes: int = 50_000
    """Training episodes of the agent (exact: the last batch is cut to fit)."""
    planner: PlannerName = "aerodynamic"
    """Deploy function's planner: ``"aerodynamic"`` (drag + Magnus; the actor's spin is then a
    spin estimate) or ``"parabolic"`` (the paper's drag-free plan; the relative spin also
    absorbs the drag)."""
    solver: SolverName = "minnorm"
    """Inverse racket solver: ``"minnorm"`` (vector form) or ``"quadratic"`` (the paper's)."""

    lead: float | None = None
    """s, None for the paper's window (the first ``n_points`` frames); a number for the
    streaming window: every frame until ``lead`` before the ball reaches the hitting plane
    (only ``encoder="physics"`` reads such windows)."""

    # ---------------------------------------------------------------- encoder ----------------
    encoder: EncoderKind = "physics"
    """``"physics"``: the physics-informed learner (:mod:`spinback.learning.prior`): the
    trajectory fit's hit state and spin, an LSTM over its residuals that learns the fit's
    error, an actor that corrects the fit's spin within ``residual_sigmas`` of its
    uncertainty. ``"paper"``: the paper's LSTM over the raw positions, the actor's spin
    within ±``spin_bound``."""
    residual_sigmas: float = 3.0
    """``encoder="physics"``: the actor's a = ±1 moves the fit's spin by this many of its
    posterior standard deviations (per axis)."""
    residual_floor: float = 0.0
    """``encoder="physics"``, rad/s: the least half-width of the actor's spin correction (a
    systematic offset the posterior does not know of, e.g. the parabolic planner's drag)."""
    actor_prior_weight: float = 3.0
    """``encoder="physics"``: weight β of the actor's extra loss β·mean‖a‖², a prior that holds
    the correction at the fit's spin unless the critics' gradient outweighs it (3: of 0.3 and
    3, the smaller landing error on the tuning seed 100's own test balls, docs/learning.md)."""
    lstm_hidden: int = 50
    """LSTM state size; the agent's state (paper: 50)."""
    head_hidden: tuple[int, ...] = (64, 64)
    """Widths of the encoder's prediction head (LSTM state → hitting-plane x, z, v, t)."""
    encoder_samples: int = 10_000
    """Pre-training balls drawn from the group's environment (same noise as the agent's); the
    paper variant's 40,000 (:data:`PAPER_SETTINGS`) buys the physics encoder nothing: it learns
    only the fit's error."""
    encoder_holdout: int = 2_000
    """Further balls, never trained on, on which the encoder's error is reported."""
    encoder_steps: int = 500
    """Adam steps of the joint LSTM + head pre-training (the paper variant: 4,000; more,
    smaller steps beat fewer large ones at equal cost: ``benchmarks/bench_learning.py``)."""
    encoder_head_steps: int = 1_000
    """Further Adam steps of the head alone on the frozen LSTM's states (cheap: no LSTM; the
    paper variant: 4,000)."""
    encoder_batch: int = 256
    """Minibatch size of the pre-training (an LSTM step at 256 costs a third of one at 512)."""
    encoder_lr: float = 1e-2
    """Peak learning rate of the pre-training's one-cycle schedule (Adam)."""

    # ---------------------------------------------------------------- agent ------------------
    actor_hidden: tuple[int, ...] = (64, 64)
    """Actor widths: state → 64 → 64 → 3 relative spin (three dense layers; the state is the
    LSTM's 50, plus the fit's 13 features for the physics encoder)."""
    critic_hidden: tuple[int, ...] = (32, 32)
    """Each critic's widths: (state + action 3) → 32 → 32 → 1 (three dense layers)."""
    lr: float = 1e-3
    """Adam learning rate of actor and critics (paper: 0.001)."""
    betas: tuple[float, float] = (0.9, 0.999)
    """Adam moment coefficients (paper: 0.9, 0.999)."""
    spin_bound_factor: float = 2.0
    """The actor's spin is ``tanh(·) × spin_bound_factor × W`` per axis (rad/s): the table
    bounce adds up to ~100 rad/s of topspin, so the hitting-plane spin exceeds W."""
    episodes_per_batch: int = 500
    """Episodes simulated together (one ``sample_tasks`` → ``play`` call) between updates."""
    updates_per_batch: int = 50
    """Gradient steps of the critics after each batch of episodes (the paper variant: 200;
    the physics actor starts at the fit and needs a quarter of them)."""
    batch_size: int = 256
    """Replay minibatch size."""
    buffer_size: int = 50_000
    """Replay capacity, episodes (oldest overwritten first)."""
    policy_delay: int = 2
    """One actor step per this many critic steps (TD3's delayed policy update)."""
    exploration_noise: float = 0.1
    """Std of the Gaussian noise added to the actor's tanh output (units of the bound)."""
    exploration_noise_final: float = 0.02
    """Exploration std at the last episode (linear decay from ``exploration_noise``)."""
    warmup_episodes: int = 1_000
    """First episodes act uniformly at random in the spin box (fills the replay buffer); a
    batch that starts inside the warm-up is played wholly at random (the paper variant:
    2,000)."""

    # ---------------------------------------------------------------- logging ----------------
    log_window: int = 1_000
    """Episodes in the moving reward (mean reward of the most recent episodes)."""
    checkpoint_every: int = 10_000
    """Episodes between checkpoints (and one at the end)."""
    torch_threads: int = 1
    """Threads torch may use while training (set for the run, restored after). One: on two
    shared cores a second thread gains little (LSTM step 6.9 → 5.0 ms) and its spin-waiting
    slows everything down when the other core is busy; the numba flights use their own."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(
                self, f.name, _checked_type(f.name, getattr(self, f.name), f.default)
            )
        parse_group(self.group)  # raises ValueError naming a bad group
        for name, allowed in (
            ("target_mode", TARGET_MODES),
            ("encoder", ENCODERS),
            ("planner", PLANNERS),
            ("solver", SOLVERS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"TrainConfig.{name} must be one of {allowed}, got {getattr(self, name)!r}"
                )
        check_integers(
            self,
            (
                "episodes",
                "lstm_hidden",
                "encoder_samples",
                "encoder_holdout",
                "encoder_batch",
                "episodes_per_batch",
                "n_points",
                "batch_size",
                "buffer_size",
                "policy_delay",
                "log_window",
                "checkpoint_every",
                "torch_threads",
            ),
        )
        check_integers(
            self,
            ("seed", "encoder_steps", "encoder_head_steps", "updates_per_batch", "warmup_episodes"),
            minimum=0,
        )
        for name in ("head_hidden", "actor_hidden", "critic_hidden"):
            widths = getattr(self, name)
            if len(widths) < 1 or not all(isinstance(w, int) and w >= 1 for w in widths):
                raise ValueError(
                    f"TrainConfig.{name} must be one or more positive integers, got {widths!r}"
                )
        for name, limit in SIZE_LIMITS.items():
            if name in ("width", "layers"):
                continue
            if getattr(self, name) > limit:
                raise ValueError(
                    f"TrainConfig.{name} = {getattr(self, name)!r} is above its limit {limit:,} "
                    "(spinback.learning.config.SIZE_LIMITS)"
                )
        for name in ("head_hidden", "actor_hidden", "critic_hidden"):
            widths = getattr(self, name)
            if len(widths) > SIZE_LIMITS["layers"] or max(widths) > SIZE_LIMITS["width"]:
                raise ValueError(
                    f"TrainConfig.{name} = {list(widths)} is above its limits (at most "
                    f"{SIZE_LIMITS['layers']} layers of at most {SIZE_LIMITS['width']:,} units)"
                )
        for name in ("encoder_lr", "lr", "spin_bound_factor", "obs_interval", "residual_sigmas"):
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"TrainConfig.{name} must be positive, got {getattr(self, name)!r}"
                )
        if len(self.betas) != 2 or not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"TrainConfig.betas must be two numbers in [0, 1), got {self.betas!r}")
        if self.lead is not None and not 0.0 <= self.lead < 2.0:
            raise ValueError(
                f"TrainConfig.lead must be None or seconds in [0, 2), got {self.lead!r}"
            )
        if self.lead is not None and self.encoder != "physics":
            raise ValueError(
                "TrainConfig.lead (a streaming window) needs encoder='physics': the paper's "
                f"encoder reads a fixed window of n_points frames, got encoder={self.encoder!r}"
            )
        for name in (
            "exploration_noise",
            "exploration_noise_final",
            "drop_prob",
            "latency",
            "residual_floor",
            "actor_prior_weight",
        ):
            if getattr(self, name) < 0:
                raise ValueError(
                    f"TrainConfig.{name} must be non-negative, got {getattr(self, name)!r}"
                )

    @property
    def spin_range(self) -> float:
        """W, rad/s: the group's serve spin range."""
        return parse_group(self.group).spin_range

    @property
    def spin_bound(self) -> float:
        """rad/s per axis: the largest spin the actor can output (at least 1 rad/s)."""
        return self.spin_bound_factor * max(self.spin_range, 1.0 / self.spin_bound_factor)

    @classmethod
    def paper(cls, **changes: Any) -> TrainConfig:
        """The paper's variant (``encoder="paper"``) with the sizes it was tuned with
        (:data:`PAPER_SETTINGS`: a longer encoder pre-training and more critic steps than the
        physics learner needs); ``changes`` override any field."""
        return cls(**{**PAPER_SETTINGS, **changes})

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with some fields changed (validated like the original)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict (tuples become lists)."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in dataclasses.fields(self)
        }

    def differences(self, other: TrainConfig) -> list[str]:
        """The names of the fields whose values differ from ``other``'s, in field order."""
        mine, theirs = self.to_dict(), other.to_dict()
        return [k for k in mine if mine[k] != theirs[k]]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from a dict, rejecting unknown keys; missing keys keep their defaults."""
        return from_fields(cls, data)

    def save(self, path: str | Path) -> None:
        """Write the config as indented JSON (atomically)."""
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> TrainConfig:
        """Read a config written by :meth:`save` (validated).

        A file without an ``encoder`` key was written before the physics learner existed, when
        every run was the paper's: it loads as ``encoder="paper"`` (its sizes are in the file),
        so that older run folders keep loading and resuming as what they are.
        """
        data = read_json(Path(path))
        if isinstance(data, dict) and "encoder" not in data:
            data = {**data, "encoder": "paper"}
        return cls.from_dict(data)
