"""The batched one-stroke task: sample N balls, let a policy act, score every return.

This is the API the learner uses directly (no autoreset, no Gymnasium)::

    tasks = sample_tasks(n, config, rng, params)      # serves, truth, observations, targets
    command = policy.decide(tasks.request()).command  # any RacketCommand of N strokes
    result = play(tasks, command, params)             # rebound, return flight, outcome, reward

Each stage is one batched call over N balls. An episode is: the serve flies and bounces once
on the robot's half; the racket meets it where it crosses the hitting plane (the true state
``tasks.hit``); the return flies toward the opponent until it first reaches the table plane or
the net; :func:`spinback.physics.classify_return` types the outcome and Eq. (24) scores it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Literal, TypedDict, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback._util.checks import (
    check_finite_fields,
    check_integers,
    check_positive,
    check_range,
)
from spinback.control.types import HitState, RacketCommand, StrokeRequest
from spinback.env._rng import RngLike, check_rng, uniform01
from spinback.env.groups import Group, parse_group
from spinback.env.observe import observe, observe_stream
from spinback.env.reward import RewardConfig, return_errors, reward
from spinback.env.serve import ServeBatch, ServeConfig, sample_serves
from spinback.physics import (
    BallParams,
    FlightResult,
    ReturnOutcome,
    approaches_racket,
    classify_return,
    fly,
    racket_rebound,
)

__all__ = [
    "TARGET_MODES",
    "EpisodeResult",
    "ReturnTaskConfig",
    "TargetMode",
    "TaskBatch",
    "TaskConfig",
    "play",
    "sample_tasks",
    "strike",
    "tasks_from_serves",
]

FloatArray = NDArray[np.float64]

#: How the landing targets are set: ``"fixed"`` (one for every ball) or ``"random"`` (drawn).
TargetMode = Literal["fixed", "random"]
#: Every target mode (what a setting is validated against).
TARGET_MODES: tuple[TargetMode, ...] = get_args(TargetMode)


@dataclass(frozen=True, kw_only=True)
class ReturnTaskConfig:
    """What a return is asked to do and how it is flown and scored (docs/physics.md §4; SI units).

    The part of an episode's setting that the virtual env (:class:`TaskConfig`) and the stand-in
    world (:class:`~spinback.reality.RealityConfig`) share; both inherit it. Keyword-only.

    Attributes:
        target_mode: ``"fixed"``: every ball aims at ``target`` and ``net_height``;
            ``"random"``: each ball draws x_d ∈ ``target_x_range``, y_d ∈ ``target_y_range``
            and H_set ∈ ``net_height_range`` uniformly (docs/physics.md §4).
        target: (x_d, y_d) m, the fixed landing target.
        net_height: m, the fixed net-pass height H_set (ball centre at y = 0).
        target_x_range: m, range of x_d in random mode.
        target_y_range: m, range of y_d in random mode.
        net_height_range: m, range of H_set in random mode (0.1725 + [0.05, 0.25]).
        reward: constants of Eqs. (25)-(26).
        return_dt: s, RK4 step of the return flights.
        return_t_max: s, time limit of a return flight (a ball still flying is a failure).
    """

    target_mode: TargetMode = "fixed"
    target: tuple[float, float] = (0.0, -0.8)
    net_height: float = 0.30
    target_x_range: tuple[float, float] = (-0.55, 0.55)
    target_y_range: tuple[float, float] = (-1.15, -0.35)
    net_height_range: tuple[float, float] = (0.2225, 0.4225)
    reward: RewardConfig = field(default_factory=RewardConfig)
    return_dt: float = 0.008
    return_t_max: float = 2.0

    def __post_init__(self) -> None:
        # Subclasses run this too: the messages name the class that was constructed.
        where = type(self).__name__
        if not isinstance(self.reward, RewardConfig):
            raise ValueError(f"{where}.reward must be a RewardConfig, got {self.reward!r}")
        if self.target_mode not in TARGET_MODES:
            raise ValueError(
                f"{where}.target_mode must be one of {TARGET_MODES}, got {self.target_mode!r}"
            )
        for name in ("target_x_range", "target_y_range", "net_height_range"):
            check_range(getattr(self, name), f"{where}.{name}")
        if len(self.target) != 2 or not all(math.isfinite(x) for x in self.target):
            raise ValueError(f"{where}.target must be two finite numbers, got {self.target!r}")
        check_finite_fields(self)
        check_positive(self, ("return_dt", "return_t_max"))

    def return_task_fields(self) -> dict[str, Any]:
        """The fields of :class:`ReturnTaskConfig` by name (to build another config from)."""
        return {f.name: getattr(self, f.name) for f in fields(ReturnTaskConfig)}


@dataclass(frozen=True, kw_only=True)
class TaskConfig(ReturnTaskConfig):
    """One episode's setting (docs/physics.md §4 defaults; SI units). Keyword-only.

    Attributes:
        group: the group: serve spin range and observation noise (a name ``W-nx-ny-nz`` is
            parsed into a :class:`~spinback.env.groups.Group` on construction).
        serve: how serves are drawn and validated (hitting plane ``serve.y_hit``).
        obs_interval: s, time between observed positions (0.008; 0.005 for 200 Hz cameras).
        n_points: number of observed positions, the first at the serve.
        obs_substeps: integration steps per observation interval (1: RK4 at the interval).
        drop_prob: probability that an observed frame is lost (NaN row); 0 in the paper.
        latency: s, camera latency of :func:`spinback.env.observe.observe`; 0 in the paper.
        lead: s, None for the paper's window (the first ``n_points`` frames); a number for
            a streaming window: every frame until ``lead`` seconds before the ball reaches
            the hitting plane (:func:`spinback.env.observe.observe_stream`).

    The targets, the reward and the return flights: those of :class:`ReturnTaskConfig`
    (``target_mode`` ``"fixed"`` by default).
    """

    group: Group | str = "100-0-0-0"
    serve: ServeConfig = field(default_factory=ServeConfig)
    obs_interval: float = 0.008
    n_points: int = 20
    obs_substeps: int = 1
    drop_prob: float = 0.0
    latency: float = 0.0
    lead: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "group", parse_group(self.group))
        if self.lead is not None and (
            isinstance(self.lead, bool)
            or not isinstance(self.lead, int | float)
            or not (math.isfinite(self.lead) and self.lead >= 0)
        ):
            raise ValueError(f"TaskConfig.lead must be None or seconds >= 0, got {self.lead!r}")
        if not isinstance(self.serve, ServeConfig):
            raise ValueError(f"TaskConfig.serve must be a ServeConfig, got {self.serve!r}")
        super().__post_init__()
        check_positive(self, ("obs_interval",))
        check_integers(self, ("n_points", "obs_substeps"))
        if not 0.0 <= self.drop_prob < 1.0:
            raise ValueError(f"TaskConfig.drop_prob must lie in [0, 1), got {self.drop_prob!r}")
        if self.latency < 0:
            raise ValueError(f"TaskConfig.latency must be non-negative, got {self.latency!r}")


@dataclass(frozen=True)
class TaskBatch:
    """N one-stroke episodes, ready for a policy.

    Attributes:
        serves: the serves, with the truth at the hitting plane (``serves.hit``).
        positions: (N, K, 3) m, the observed positions (noise; NaN rows = dropped frames,
            and in a streaming window the padding past each ball's last frame).
        target: (N, 2) m, desired landing points (x_d, y_d).
        net_height: (N,) m, desired net-pass heights H_set.
        config: the setting they were drawn with (its reward and return-flight settings are
            the ones :func:`play` uses).
        times: (N, K) s, the stamp of each frame of a streaming window (NaN past a ball's
            last frame); None for the paper's window (frame k at k·obs_interval).
    """

    serves: ServeBatch
    positions: FloatArray
    target: FloatArray
    net_height: FloatArray
    config: TaskConfig
    times: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.serves)

    @property
    def hit(self) -> HitState:
        """The true ball state at the hitting plane (for oracles and metrics)."""
        return self.serves.hit

    def request(self) -> StrokeRequest:
        """The policy's input: observations, targets, the hitting plane, and the truth."""
        return StrokeRequest(
            positions=self.positions,
            obs_dt=self.config.obs_interval,
            target=self.target,
            net_height=self.net_height,
            y_hit=self.serves.y_hit,
            truth=self.hit,
            times=self.times,
            lead=self.config.lead,
        )

    def select(self, index: NDArray) -> TaskBatch:
        """A subset of the episodes (boolean mask or integer index)."""
        return TaskBatch(
            serves=self.serves.select(index),
            positions=self.positions[index],
            target=self.target[index],
            net_height=self.net_height[index],
            config=self.config,
            times=None if self.times is None else self.times[index],
        )


class _Camera(TypedDict):
    """The camera arguments shared by :func:`observe` and :func:`observe_stream`."""

    params: BallParams
    interval: float
    noise_mm: ArrayLike
    drop_prob: float
    latency: float
    substeps: int


def tasks_from_serves(
    serves: ServeBatch,
    config: TaskConfig,
    rng: RngLike,
    params: BallParams,
    *,
    target: ArrayLike | None = None,
    net_height: ArrayLike | None = None,
) -> TaskBatch:
    """Episodes for given serves: targets (from ``config``, unless given) and observations.

    Random numbers per ball, in order: 3 uniforms for (x_d, y_d, H_set) when
    ``config.target_mode == "random"`` and no target is given, then the observation's.

    Args:
        serves: N serves (drawn or replayed).
        config: the episode setting.
        rng: a numpy Generator, or a sequence of N of them (one per ball).
        params: ball parameters.
        target: (N, 2) or (2,) m, landing targets overriding the config's.
        net_height: (N,) or scalar m, net-pass heights overriding the config's.

    Returns:
        A :class:`TaskBatch`.
    """
    n = len(serves)
    check_rng(rng, n)
    if config.target_mode == "random" and target is None and net_height is None:
        u = uniform01(rng, np.arange(n), (3,))
        lo = np.array(
            [config.target_x_range[0], config.target_y_range[0], config.net_height_range[0]]
        )
        hi = np.array(
            [config.target_x_range[1], config.target_y_range[1], config.net_height_range[1]]
        )
        drawn = lo + (hi - lo) * u
        tgt, height = drawn[:, :2], drawn[:, 2]
    else:
        tgt = np.broadcast_to(
            np.asarray(config.target if target is None else target, dtype=np.float64), (n, 2)
        ).copy()
        height = np.broadcast_to(
            np.asarray(config.net_height if net_height is None else net_height, dtype=np.float64),
            (n,),
        ).copy()
    if not (np.all(np.isfinite(tgt)) and np.all(np.isfinite(height))):
        raise ValueError("target and net_height must be finite")
    camera: _Camera = {
        "params": params,
        "interval": config.obs_interval,
        "noise_mm": parse_group(config.group).noise_mm,
        "drop_prob": config.drop_prob,
        "latency": config.latency,
        "substeps": config.obs_substeps,
    }
    times = None
    if config.lead is None:
        positions = observe(serves, rng, n_points=config.n_points, **camera)
    else:
        positions, times = observe_stream(serves, rng, lead=config.lead, **camera)
    return TaskBatch(
        serves=serves,
        positions=positions,
        target=tgt,
        net_height=height,
        config=config,
        times=times,
    )


def sample_tasks(n: int, config: TaskConfig, rng: RngLike, params: BallParams) -> TaskBatch:
    """Draw N episodes: valid serves of the config's group, then targets and observations.

    Args:
        n: number of episodes.
        config: the episode setting.
        rng: a numpy Generator, or a sequence of N of them (one per ball: episode i then
            depends on ``rng[i]`` alone, which is how the vector env matches N scalar envs).
        params: ball parameters.

    Returns:
        A :class:`TaskBatch` of N episodes.
    """
    serves = sample_serves(n, config.group, rng, params, config.serve)
    return tasks_from_serves(serves, config, rng, params)


@dataclass(frozen=True)
class EpisodeResult:
    """The scored strokes of N episodes.

    Attributes:
        outcome: the typed outcome of each return.
        reward: (N,) Eq. (24), in [−1, 1].
        landing_error: (N, 2) m, ΔP = landing − target (0 where the return failed).
        net_height_error: (N,) m, ΔH = net-pass height − H_set (0 where it failed).
        hit_ok: (N,) bool, the command was feasible and the racket approached the ball.
        v1: (N, 3) m/s, ball velocity just after the stroke (0 where not ``hit_ok``).
        w1: (N, 3) rad/s, ball spin just after the stroke (0 where not ``hit_ok``).
        flight: the return flights, N entries (status 0 and zeros where not ``hit_ok``).
    """

    outcome: ReturnOutcome
    reward: FloatArray
    landing_error: FloatArray
    net_height_error: FloatArray
    hit_ok: NDArray[np.bool_]
    v1: FloatArray
    w1: FloatArray
    flight: FlightResult

    def __len__(self) -> int:
        return int(self.reward.shape[0])


def _scatter_flight(sub: FlightResult, rows: NDArray[np.intp], n: int) -> FlightResult:
    """A FlightResult of n balls holding ``sub`` at ``rows`` and zeros (status 0) elsewhere."""
    out = {}
    for f in fields(FlightResult):
        if f.name == "dt":
            continue
        part = getattr(sub, f.name)
        full = np.zeros((n, *part.shape[1:]), dtype=part.dtype)
        full[rows] = part
        out[f.name] = full
    return FlightResult(dt=sub.dt, **out)


def strike(
    hit: HitState,
    velocity: FloatArray,
    normal: FloatArray,
    candidates: NDArray[np.bool_],
    params: BallParams,
    *,
    dt: float,
    t_max: float,
) -> tuple[NDArray[np.bool_], FloatArray, FloatArray, FlightResult]:
    """The racket strokes ``candidates`` of N balls at the hitting plane, and their returns.

    A candidate is struck when its ball approaches the face, n·(v₀ − V_R) < 0; a struck ball
    rebounds (:func:`spinback.physics.racket_rebound`) and flies from the hit point with
    ``stop_on_table=True`` (RK4 at ``dt``, at most ``t_max``).

    Args:
        hit: N hitting-plane states (m, m/s, rad/s).
        velocity: (N, 3) m/s, racket velocities.
        normal: (N, 3) unit face normals.
        candidates: (N,) the strokes to try (the others are not struck).
        params: ball and racket model.
        dt: s, RK4 step of the returns.
        t_max: s, longest return.

    Returns:
        ((N,) struck, (N, 3) m/s outgoing velocities, (N, 3) rad/s outgoing spins, the N
        returns' flights); zeros (status ``NOT_FLOWN``) where not struck.
    """
    n = len(hit.p)
    struck = np.asarray(candidates, dtype=bool).copy()
    rows = np.flatnonzero(struck)
    struck[rows] = approaches_racket(hit.v[rows], velocity[rows], normal[rows])
    rows = np.flatnonzero(struck)
    v1 = np.zeros((n, 3))
    w1 = np.zeros((n, 3))
    v1[rows], w1[rows] = racket_rebound(
        hit.v[rows], hit.w[rows], velocity[rows], normal[rows], params
    )
    sub = fly(hit.p[rows], v1[rows], w1[rows], params, dt=dt, t_max=t_max, stop_on_table=True)
    return struck, v1, w1, _scatter_flight(sub, rows, n)


def play(tasks: TaskBatch, command: RacketCommand, params: BallParams) -> EpisodeResult:
    """Strike every ball of ``tasks`` with ``command`` and score the returns (one batched call).

    The racket meets the true ball state at the hitting plane. A stroke is a real impact
    (``hit_ok``) when the command is feasible and the ball approaches the face,
    n·(v₀ − V_R) < 0; otherwise the episode is a ``NO_HIT`` failure and nothing is flown.
    The others rebound and fly (:func:`strike`, RK4 at ``config.return_dt``), then are
    classified and scored.

    Args:
        tasks: N episodes.
        command: N racket commands (the contents of infeasible ones are ignored).
        params: ball parameters.

    Returns:
        An :class:`EpisodeResult`.

    Raises:
        ValueError: the command has the wrong length, or a feasible command has a non-finite
            velocity or a non-unit normal.
    """
    n = len(tasks)
    if len(command) != n:
        raise ValueError(f"command has {len(command)} strokes for {n} episodes")
    cfg = tasks.config
    hit = tasks.hit
    velocity = np.asarray(command.velocity, dtype=np.float64)
    normal = np.asarray(command.normal, dtype=np.float64)
    feasible = np.asarray(command.feasible, dtype=bool)
    if velocity.shape != (n, 3) or normal.shape != (n, 3) or feasible.shape != (n,):
        raise ValueError(
            f"command arrays must be (N, 3), (N, 3), (N,) with N = {n}; got velocity "
            f"{velocity.shape}, normal {normal.shape}, feasible {feasible.shape}"
        )
    bad = feasible & ~command.well_formed()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"feasible command {i} has a non-finite velocity or a non-unit normal: "
            f"velocity={velocity[i].tolist()}, normal={normal[i].tolist()}"
        )
    hit_ok, v1, w1, flight = strike(
        hit, velocity, normal, feasible, params, dt=cfg.return_dt, t_max=cfg.return_t_max
    )
    outcome = classify_return(flight, hit_ok)
    dP, dH = return_errors(outcome, tasks.target, tasks.net_height)
    return EpisodeResult(
        outcome=outcome,
        reward=reward(dP, dH, outcome.success, cfg.reward),
        landing_error=dP,
        net_height_error=dH,
        hit_ok=hit_ok,
        v1=v1,
        w1=w1,
        flight=flight,
    )
