"""The real-time stroke controller: camera detections in, one racket command per ball out.

A robot runs one :class:`StrokeController` in a long-running process, one ball at a time::

    ctl = StrokeController(params=BallParams(), target=(0.0, -0.8), net_height=0.30, lead=0.15)
    for t, xyz in camera:                   # s (any epoch), m, world frame
        decision = ctl.update(t, xyz)       # None until it decides
        if decision is not None:
            robot.execute(decision.command)
    ctl.reset()                             # the next ball

**Per frame** (cheap: one warm-started iteration). A detection is checked (time order, finite,
inside the world box, no long gap) and gated against the running estimate's prediction; it
then enters the trajectory fit of :mod:`spinback.control.estimate` (the same MAP objective),
improved by one Levenberg-Marquardt iteration from the previous frame's state, and the fitted
state is flown through the bounce to the hitting plane: that flight is the controller's own
estimate of the time to hit.

**When it decides.** At the last frame before its estimated t_hit − ``lead``: the first frame
after which the next one (``camera_interval`` later) would come too late, by the estimate
of the frames before it. Fed the frames of the batched study
(:func:`spinback.env.observe.observe_stream`), it decides on the same frames as the study's
cut whenever its estimate of t_hit is right to a frame (about 95 % of the balls, the others
one frame either side).

**What it decides.** ``policy="stream-fit"``: the compiled single-ball path of
:mod:`spinback.control._realtime`: the fit converged from the running estimate, the outlier
rule (for this decision only: the running fit keeps its frames) and the hit's covariance,
then ``plan_stroke(planner="aerodynamic", solver="minnorm")``. It is the batched stream-fit
decision to the fit's tolerance, not bit for bit: docs/performance.md measures the
difference (the same command to ~1e-7 m/s for nine balls in ten, up to a few σ of the
estimate where the bounce gives the fit nearby minima; the returns land the same). Any other
:class:`~spinback.control.types.Policy` (the batched stream-fit itself from
:func:`spinback.experiments.evaluate.make_policy`, a ``DrlPolicy``) gets the frames as a
one-ball :class:`~spinback.control.types.StrokeRequest` with their stamps and decides with
its own code: with the batched stream-fit the command is the study's exactly. A policy that
is an :class:`EstimatingPolicy` (a ``DrlPolicy``) gives its estimate, and the compiled
planner plans it (its own ``decide`` would, to 1e-9); one that is also a
:class:`FitFedPolicy` with the controller's fit settings (a ``DrlPolicy`` with the physics
encoder) is handed the compiled fit of the frames (:class:`OwnFit`) instead of fitting them
again, its command the batched policy's to the fit's tolerance; one that is a
:class:`HeldFitPolicy` (the physics ``DrlPolicy`` of a streaming window) reads that fit in
the controller's buffers with its own compiled networks, building no request. A planned
policy with a ``warm_up`` method (a ``DrlPolicy``: its compiled networks) has it called at
construction, so that the first decision does not load code. The uncertainty of a decision
is always the compiled fit's.

**A sliding window** (``window``, off by default): only the frames of the last ``window``
seconds are fitted, the state moved to the oldest kept. The batched study fits every frame;
a real ball over a long flight may not follow one set of constant coefficients, and
``spinback replay`` uses 0.15 s for recordings.

**Revisions and commit.** After the first decision the controller may revise: with
``commit`` < ``lead`` it returns a new :class:`Decision` at every frame while the estimated
time to hit stays above ``commit``, the last one marked ``final``. ``commit`` is the latest
time before the hit at which the robot can still take a new command; by default it equals
``lead`` (one decision, final).

**No command.** A ball that moves away (v_y ≤ 0 over ``patience`` frames), whose estimated
flight ends before the plane (net, floor, out of time) when its decision would be due, whose
fit fails, or whose stroke the robot cannot make (racket speed above ``max_speed``, no plan)
gets no command; :attr:`StrokeController.status` becomes ``"declined"`` and
:attr:`StrokeController.reason` says why.

**Bad detections** are dropped and counted by reason (:attr:`StrokeController.dropped`):
``time`` (a stamp that repeats or goes backwards), ``nonfinite`` (NaN, inf, unreadable),
``box`` (outside the world box), ``outlier`` (a tracking jump or a second ball: farther from
the prediction than its uncertainty allows; a run of ``max_rejects`` such frames is taken
back, the model was wrong, not the camera), ``gap`` (the first frame after a silence longer
than ``max_gap``: the ball is lost; a track of fewer than ``min_points`` frames restarts
there instead), ``full`` (the window holds ``max_frames`` frames or spans the 2 s a flight
may take).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, get_args, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback._util.checks import check_integers, from_fields
from spinback._util.io import atomic_write_text, read_json
from spinback.control import _realtime as rt
from spinback.control.estimate import RECORDED_TABLE, FitConfig, positions_at
from spinback.control.types import (
    CommandIssue,
    HitState,
    PlannerName,
    Policy,
    RacketCommand,
    SolverName,
    StrokeRequest,
)
from spinback.physics import BallParams, FlightStatus, Table
from spinback.physics._kernel import flight_constants

__all__ = [
    "DROP_REASONS",
    "STATUSES",
    "TABLES",
    "ControllerConfig",
    "Decision",
    "EstimatingPolicy",
    "FitFedPolicy",
    "HeldFitEstimator",
    "HeldFitPolicy",
    "OwnFit",
    "StrokeController",
]

FloatArray = NDArray[np.float64]

#: Why a detection was dropped (the keys of :attr:`StrokeController.dropped`).
DROP_REASONS = ("time", "nonfinite", "box", "outlier", "gap", "full")
#: The states of the ball in hand: ``tracking`` (no command yet), ``decided`` (a command that
#: may still be revised), ``committed`` (final), ``declined`` (no command; see ``reason``).
STATUSES = ("tracking", "decided", "committed", "declined")
#: The table model of the flights: ``"ittf"`` (the simulated world's table with its net),
#: ``"net-free"`` (the same table, its net stopping nothing: a lab whose net is not where the
#: model would put it) or ``"recorded"`` (:data:`~spinback.control.estimate.RECORDED_TABLE`,
#: a net-free plane without edges, for recordings whose lab frame places the table only
#: roughly).
TableName = Literal["ittf", "net-free", "recorded"]
TABLES: tuple[TableName, ...] = get_args(TableName)

_FORMAT = "spinback.controller"
_VERSION = 1
_PLAN_DT = 0.008  # s: plan_stroke's flight step
_PLAN_T_MAX = 3.0  # s: planner._T_MAX
_PLAN_TOL = 1e-4  # m: plan_stroke's shooting tolerance
_PLAN_MAX_ITER = 20  # Newton iterations per start (plan_aerodynamic's)
_STROKE_TOL = 1e-3  # m: planner._STROKE_TOL
_NEXT_FRAME_SLACK = 1e-9  # frames: a frame exactly at the cut belongs to it (frames_before)
# Plain ints of the enums the decision compares with (an IntEnum's attribute and comparison
# cost microseconds on the hot path).
_PLANE = int(FlightStatus.PLANE)
_OK = int(CommandIssue.OK)


def _stream_fit() -> FitConfig:
    # The stream-fit policy's settings for the default group 100-1-1-3 (make_policy).
    return FitConfig(outlier_sigma=5.0)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that sets a :class:`StrokeController` apart, besides its ball parameters.

    Attributes:
        target: (x, y) m, where the return should land.
        net_height: m, the ball centre's height where the return crosses y = 0.
        lead: s, decide when the ball is this long (by the controller's estimate) from the
            hitting plane.
        commit: s ≤ lead, the latest time before the hit at which a revised command is still
            taken; None: equal to ``lead`` (one decision, final).
        camera_interval: s, the camera's frame interval: the model's grid (frames stamped
            k·interval from the first use the grid model) and the spacing the decision rule
            expects of the next frame.
        y_hit: m, the hitting plane.
        fit: the trajectory fit's settings (noise, spin prior, outlier rule); the default is
            stream-fit's for the group 100-1-1-3.
        table: ``"ittf"``, ``"net-free"`` or ``"recorded"`` (:data:`TABLES`).
        max_speed: m/s, the robot's racket speed limit.
        world_box: ((x lo, hi), (y lo, hi), (z lo, hi)) m; detections outside are dropped.
        max_gap: s, a silence longer than this loses the ball.
        gate: the Mahalanobis distance from the prediction beyond which a frame is an outlier
            (the position noise and the prediction's uncertainty together) ...
        gate_floor: m, ... when it is also this far from the prediction.
        max_ball_speed: m/s, before the first fit, a frame that implies a faster ball than
            this since the previous one is an outlier.
        max_rejects: consecutive outliers that are taken back into the fit.
        patience: frames that must agree before a ball is declined (moving away, no plane).
        iterations_per_frame: Levenberg-Marquardt iterations per frame.
        decision_iterations: Levenberg-Marquardt iterations of a decision's fit, from the
            running fit and its damping (``fit.max_iterations`` is the batched fit's, from a
            cold start; from the running fit most decisions reach the decrement test at the
            third). A fit stopped by this budget is used if it explains its frames (reduced
            χ² ≤ 4): near the bounce the model is not smooth and the iteration can grind on
            for tens of iterations (1.5-2 ms) with steps that no longer move the answer
            (measured, ``benchmarks/bench_controller.py``: the same agreement with the
            batched decisions at 3 as at 4, 8 or 30).
        max_frames: frames a window holds.
        window: s, fit only the frames of the last ``window`` seconds (the fitted state moved
            to the oldest frame kept): a constant-coefficient model then only has to hold
            over that span, which a real ball's long flight may need; None: every frame since
            the first, the batched study's fit.
    """

    target: tuple[float, float] = (0.0, -0.8)
    net_height: float = 0.30
    lead: float = 0.15
    commit: float | None = None
    camera_interval: float = 0.008
    y_hit: float = 1.57
    fit: FitConfig = field(default_factory=_stream_fit)
    table: TableName = "ittf"
    max_speed: float = 10.0
    world_box: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
        (-3.0, 3.0),
        (-5.0, 5.0),
        (-1.0, 4.0),
    )
    max_gap: float = 0.1
    gate: float = 6.0
    gate_floor: float = 0.02
    max_ball_speed: float = 30.0
    max_rejects: int = 3
    patience: int = 3
    iterations_per_frame: int = 1
    decision_iterations: int = 3
    max_frames: int = 1024
    window: float | None = None

    def __post_init__(self) -> None:
        try:
            target = tuple(float(x) for x in self.target)
        except (TypeError, ValueError):
            target = ()
        if len(target) != 2 or not all(math.isfinite(x) for x in target):
            raise ValueError(f"ControllerConfig.target must be (x, y) m, got {self.target!r}")
        object.__setattr__(self, "target", target)
        for name in ("net_height", "lead", "camera_interval", "y_hit", "max_speed", "max_gap"):
            _number(self, name, positive=name not in ("net_height", "lead", "y_hit"))
        for name in ("gate", "gate_floor", "max_ball_speed"):
            _number(self, name, positive=True)
        if self.lead < 0:
            raise ValueError(f"ControllerConfig.lead must be >= 0 s, got {self.lead!r}")
        if self.commit is not None:
            _number(self, "commit")
            if not 0 <= self.commit <= self.lead:
                raise ValueError(
                    f"ControllerConfig.commit must lie in [0, lead = {self.lead}] s, "
                    f"got {self.commit!r}"
                )
        if not isinstance(self.fit, FitConfig):
            raise ValueError(f"ControllerConfig.fit must be a FitConfig, got {self.fit!r}")
        if self.table not in TABLES:
            raise ValueError(f"ControllerConfig.table must be one of {TABLES}, got {self.table!r}")
        try:
            box = tuple((float(lo), float(hi)) for lo, hi in self.world_box)
        except (TypeError, ValueError):
            box = ()
        if len(box) != 3 or not all(
            math.isfinite(lo) and math.isfinite(hi) and lo < hi for lo, hi in box
        ):
            raise ValueError(
                "ControllerConfig.world_box must be three (low, high) ranges in m, "
                f"got {self.world_box!r}"
            )
        object.__setattr__(self, "world_box", box)
        if self.window is not None:
            _number(self, "window", positive=True)
            if self.window < self.fit.min_points * self.camera_interval:
                raise ValueError(
                    f"ControllerConfig.window must span at least min_points = "
                    f"{self.fit.min_points} frames, got {self.window!r} s"
                )
        check_integers(
            self, ("max_rejects", "patience", "iterations_per_frame", "decision_iterations")
        )
        check_integers(self, ("max_frames",), minimum=self.fit.min_points)

    @property
    def commit_lead(self) -> float:
        """s, the commit time before the hit (``commit``, or ``lead`` when None)."""
        return self.lead if self.commit is None else self.commit

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values (``fit`` as a dict of its fields)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["fit"] = dataclasses.asdict(self.fit)
        out["target"] = list(self.target)
        out["world_box"] = [list(r) for r in self.world_box]
        out["fit"]["noise_halfwidth"] = list(self.fit.noise_halfwidth)
        return out

    @classmethod
    def from_dict(cls, data: Any) -> ControllerConfig:
        """Settings from :meth:`to_dict`'s form; unknown keys are refused, missing ones default.

        Raises:
            ValueError: not an object, an unknown key, or a bad value.
        """
        if not isinstance(data, dict):
            raise ValueError(f"ControllerConfig data must be a JSON object, got {data!r}")
        data = dict(data)
        if "fit" in data:
            fit = data["fit"]
            if isinstance(fit, dict) and "noise_halfwidth" in fit:
                fit = {**fit, "noise_halfwidth": _as_tuple(fit["noise_halfwidth"])}
            data["fit"] = from_fields(FitConfig, fit)
        for key in ("target", "world_box"):
            if key in data:
                data[key] = _as_tuple(data[key])
        return from_fields(cls, data)


@runtime_checkable
class EstimatingPolicy(Protocol):
    """A policy whose decision is its hit estimate planned by ``plan_stroke``.

    With the aerodynamic planner and the minimum-norm solver and the controller's ball
    parameters, the controller plans that estimate with its compiled planner (the same
    command to 1e-9) instead of calling ``decide``: a ``DrlPolicy`` is one.
    """

    name: str
    params: BallParams
    planner: PlannerName
    solver: SolverName

    def hit_estimate(self, request: StrokeRequest) -> HitState:
        """The ball at the hitting plane (and the spin to plan for), N balls."""
        ...

    def decide(self, request: StrokeRequest) -> Any:
        """The policy's own decision."""
        ...


@dataclass(frozen=True)
class OwnFit:
    """The controller's own trajectory fit of the frames of a decision (one ball), what a
    :class:`FitFedPolicy` builds on instead of fitting the same frames again.

    Attributes:
        start: the fitted state at the first frame: p₀ (1, 3) m, v₀ (1, 3) m/s, ω₀ (1, 3)
            rad/s (the request's clock: s since the first frame).
        hit: the fitted flight at the hitting plane (t s since the first frame, p, v, ω).
        hit_std: (1, 10) one-sigma uncertainty of the hit (t, p, v, ω); zero where the
            covariance could not be carried to the plane.
        usable: (1,) bool, the fit converged and its flight reaches the plane.
        model: (1, K, 3) m, the fitted flight at the request's K frames.
    """

    start: tuple[FloatArray, FloatArray, FloatArray]
    hit: HitState
    hit_std: FloatArray
    usable: NDArray[np.bool_]
    model: FloatArray


@runtime_checkable
class FitFedPolicy(Protocol):
    """An :class:`EstimatingPolicy` that can take the controller's fit instead of its own
    (a ``DrlPolicy`` with the physics encoder, whose decision starts with the same fit).

    The controller hands it its fit when the policy's ``fit`` settings are the controller's;
    otherwise it calls ``hit_estimate``.
    """

    fit: FitConfig | None

    def hit_estimate_from_fit(self, request: StrokeRequest, fit: OwnFit) -> HitState:
        """The hit estimate of ``hit_estimate(request)``, from the fit of its frames."""
        ...


#: A :class:`HeldFitPolicy`'s one-ball estimate over the controller's buffers: (frames (cap, 4)
#: x, y, z m and t s, held (cap,) the request's frames among 0..n − 1, n, model (cap, 3) m the
#: fitted flight at each frame, fit_hit (≥ 10,) the fit's hit t, p, v, ω, hit_cov (10, 10),
#: cov_ok, usable, out (10,) ← the hit estimate t, p, v, ω) → None.
HeldFitEstimator = Callable[
    [FloatArray, NDArray[Any], int, FloatArray, FloatArray, FloatArray, bool, bool, FloatArray],
    None,
]


@runtime_checkable
class HeldFitPolicy(Protocol):
    """A :class:`FitFedPolicy` with an allocation-free path for one ball: instead of a
    request and an :class:`OwnFit`, its estimator reads the controller's buffers (no numpy
    objects built per decision). The estimate is ``hit_estimate_from_fit``'s of the same
    frames and fit."""

    def held_fit_estimator(self, request: StrokeRequest) -> HeldFitEstimator | None:
        """The estimator for requests like ``request`` (None: use ``hit_estimate_from_fit``)."""
        ...


def _as_tuple(x: Any) -> Any:
    return tuple(_as_tuple(v) for v in x) if isinstance(x, list | tuple) else x


def _number(obj: object, name: str, *, positive: bool = False) -> None:
    value = getattr(obj, name)
    where = f"{type(obj).__name__}.{name}"
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{where} must be positive, got {value!r}")


@dataclass(frozen=True)
class Decision:
    """A command for the ball in hand, and what the controller believed when it made it.

    Attributes:
        command: the stroke (a :class:`~spinback.control.types.RacketCommand` of one ball:
            send ``velocity[0]`` and ``normal[0]``); always feasible.
        hit: the predicted ball at the hitting plane (one ball; ``t`` in the camera's clock).
        hit_covariance: (10, 10) the covariance of the hit (t s, p m, v m/s, ω rad/s), the
            fit's carried to the plane (p_y is the plane itself; zero when it could not be
            carried); :attr:`hit_std` is the root of its diagonal.
        t: s, the camera time of the frame the decision was made on.
        time_to_hit: s, ``hit.t − t``.
        frames: frames in the fit.
        latency_s: s, the wall time of the ``update`` call that returned this decision, from
            its start to the command.
        revision: 0 for the first decision, then 1, 2, ... for revisions.
        final: no revision will follow (the commit time is reached).
        policy: the name of the policy that made it.
    """

    command: RacketCommand
    hit: HitState
    hit_covariance: FloatArray
    t: float
    time_to_hit: float
    frames: int
    latency_s: float
    revision: int
    final: bool
    policy: str

    @property
    def hit_std(self) -> FloatArray:
        """(10,) one-sigma uncertainty of the hit (t, p, v, ω)."""
        return np.sqrt(np.maximum(np.diagonal(self.hit_covariance), 0.0))

    @property
    def velocity(self) -> FloatArray:
        """(3,) m/s, the racket velocity at impact."""
        return self.command.velocity[0]

    @property
    def normal(self) -> FloatArray:
        """(3,) the unit normal of the racket face at impact."""
        return self.command.normal[0]


class _Compiled:
    """The settings of the compiled paths as their arrays (built once per controller)."""

    def __init__(self, params: BallParams, config: ControllerConfig) -> None:
        fit = config.fit
        table = _table(config.table)
        cf = rt.fit_settings(fit, params, config.camera_interval, config.decision_iterations)
        self.dt = float(cf[rt.CF_DT])  # s, the model's step
        cf[rt.CF_GATE] = config.gate
        cf[rt.CF_GATE_FLOOR] = config.gate_floor
        self.cf = cf
        # The fit flies over a net that stops nothing (estimate._fit_table), the hit flight
        # over the real table, the planner over a transparent net (planner._Shooter).
        self.c_fit = flight_constants(params, table.without_net(), 1e9, 1.0)
        self.c_hit = flight_constants(params, table, config.y_hit, 1.0)
        self.c_plan = flight_constants(params, Table().without_net(), 1e9, 1.0)
        cp = np.zeros(rt.CP_SIZE)
        cp[rt.CP_KV] = params.k_v
        cp[rt.CP_ER] = params.e_r
        cp[rt.CP_KW] = params.k_w
        cp[rt.CP_R] = params.r
        cp[rt.CP_GAIN] = params.spin_gain
        cp[rt.CP_G] = params.g
        cp[rt.CP_MAX_RACKET] = config.max_speed
        cp[rt.CP_DT] = _PLAN_DT
        cp[rt.CP_STEPS] = math.ceil(_PLAN_T_MAX / _PLAN_DT - 1e-9)
        cp[rt.CP_TOL] = _PLAN_TOL
        cp[rt.CP_MAX_ITER] = _PLAN_MAX_ITER
        cp[rt.CP_CHECK_TOL] = max(_PLAN_TOL, _STROKE_TOL)
        cp[rt.CP_TARGET : rt.CP_TARGET + 2] = config.target
        cp[rt.CP_NET] = config.net_height
        self.cp = cp
        # Grid points of the longest model flight: frames over at most HIT_T_MAX s.
        self.record = rt.record_length(cf, rt.HIT_T_MAX)


_WARM = False


def _warm_up() -> None:
    """Load the compiled paths once per process, so that the first real update does not pay
    for it (from numba's cache: about 0.1 s; the very first run compiles them, minutes)."""
    global _WARM
    if _WARM:
        return
    ctl = StrokeController.__new__(StrokeController)
    ctl._setup(BallParams(), ControllerConfig(), "stream-fit")
    t = np.arange(12) * ctl.config.camera_interval
    p = np.column_stack([0.1 + 0.0 * t, -1.2 + 4.0 * t, 0.3 + 1.0 * t - 4.9 * t * t])
    for k in range(t.size):
        ctl._ingest(float(t[k]), p[k], 0.0)
    ctl._decide(0.0)
    b, c = ctl._b, ctl._c
    rt.decide_fit(b.frames, b.used, ctl._n, b.theta, False, c.cf, c.c_fit, c.c_hit, b)
    rt.rereference(b.theta.copy(), 1, c.cf, c.c_fit, b)  # a sliding window's first move
    _WARM = True


class StrokeController:
    """Camera detections of one ball in, one racket command out, before the ball arrives.

    See the module docstring for what it does per frame, when it decides and why it may not.

    Args:
        params: the ball parameters of the model (Table 1 by default; ``spinback calibrate``
            writes a lab's).
        target: (x, y) m, where the return should land.
        net_height: m, the return's centre height at y = 0.
        lead: s, the decision lead before the ball reaches the hitting plane.
        policy: ``"stream-fit"`` (the compiled path) or any
            :class:`~spinback.control.types.Policy`, which then decides on a one-ball request
            of the frames held.
        config: the other settings (:class:`ControllerConfig`); ``target``, ``net_height``,
            ``lead`` and ``**settings`` replace its fields.
        **settings: fields of :class:`ControllerConfig` (``commit``, ``camera_interval``,
            ``fit``, ``table``, ``max_speed``, ...).

    Raises:
        ValueError: a bad setting or policy.
    """

    def __init__(
        self,
        params: BallParams | None = None,
        target: tuple[float, float] | None = None,
        net_height: float | None = None,
        lead: float | None = None,
        policy: str | Policy = "stream-fit",
        *,
        config: ControllerConfig | None = None,
        **settings: Any,
    ) -> None:
        changes = dict(settings)
        for name, value in (("target", target), ("net_height", net_height), ("lead", lead)):
            if value is not None:
                changes[name] = value
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(ControllerConfig)})
        if unknown:
            raise ValueError(f"unknown StrokeController setting(s): {', '.join(unknown)}")
        config = dataclasses.replace(config or ControllerConfig(), **changes)
        params = params or BallParams()
        if not isinstance(params, BallParams):
            raise ValueError(f"params must be a BallParams, got {params!r}")
        self._setup(params, config, policy)
        _warm_up()

    def _setup(self, params: BallParams, config: ControllerConfig, policy: str | Policy) -> None:
        if isinstance(policy, str):
            if policy != "stream-fit":
                raise ValueError(
                    f"policy must be 'stream-fit' or a Policy object, got {policy!r} "
                    "(spinback.experiments.evaluate.make_policy builds the others)"
                )
        elif not isinstance(policy, Policy):
            raise ValueError(f"policy must be 'stream-fit' or a Policy, got {policy!r}")
        self._params = params
        self._config = config
        self._policy = policy
        self._plans_for: EstimatingPolicy | None = None
        if (
            isinstance(policy, EstimatingPolicy)
            and policy.planner == "aerodynamic"
            and policy.solver == "minnorm"
            and policy.params == params
        ):
            self._plans_for = policy
        # The controller's compiled fit is the policy's own when their settings agree (the
        # policy fits over the simulated world's table).
        self._feeds_fit = (
            self._plans_for is not None
            and config.table == "ittf"
            and isinstance(policy, FitFedPolicy)
            and policy.fit is not None
            and policy.fit == config.fit
        )
        self._c = _Compiled(params, config)
        self._b = rt.RealtimeBuffers.allocate(config.max_frames, self._c.record)
        self._state = np.zeros(4)
        self._hit_out = np.zeros(10)
        self.reset()
        self._held_fit: HeldFitEstimator | None = None
        if self._feeds_fit and isinstance(policy, HeldFitPolicy):
            self._held_fit = policy.held_fit_estimator(self.request())
        warm_up = getattr(policy, "warm_up", None)
        if self._plans_for is not None and callable(warm_up):
            warm_up()  # a policy's own compiled path, loaded before the first frame

    # ----------------------------------------------------------------------------------------
    # What can be inspected
    # ----------------------------------------------------------------------------------------

    @property
    def name(self) -> str:
        """The policy's name (``"stream-fit"``, ``"drl"``, ...)."""
        return self._policy if isinstance(self._policy, str) else self._policy.name

    @property
    def params(self) -> BallParams:
        """The ball parameters of the model."""
        return self._params

    @property
    def config(self) -> ControllerConfig:
        """The settings."""
        return self._config

    @property
    def policy(self) -> str | Policy:
        """``"stream-fit"`` or the Policy object that decides."""
        return self._policy

    @property
    def status(self) -> str:
        """One of :data:`STATUSES`."""
        return self._status

    @property
    def reason(self) -> str | None:
        """Why the ball in hand gets no command (``status == "declined"``), else None."""
        return self._reason

    @property
    def dropped(self) -> dict[str, int]:
        """Detections of this ball dropped, by reason (:data:`DROP_REASONS`)."""
        return dict(self._dropped)

    @property
    def frames_seen(self) -> int:
        """Detections of this ball given to :meth:`update`."""
        return self._seen

    @property
    def frames_used(self) -> int:
        """Detections of this ball in the fit."""
        return int(self._b.used[: self._n].sum())

    @property
    def time_to_hit(self) -> float | None:
        """s from the last frame to the estimated arrival at the hitting plane, or None."""
        return self._time_to_hit

    @property
    def decision_due(self) -> bool:
        """A decision has been due for the ball in hand (made, declined or being retried)."""
        return self._due

    @property
    def last_decision(self) -> Decision | None:
        """The latest decision for the ball in hand (None before the first)."""
        return self._decision

    def predict(self, t: ArrayLike) -> FloatArray:
        """Where the current estimate puts the ball at times ``t`` (camera clock), (..., 3) m.

        The fitted flight (drag, Magnus, table bounces on the controller's table, no net) from
        the first frame, on the model's grid, interpolated between grid points: after a
        decision, its prediction.

        Raises:
            ValueError: no fit yet, or a time before the first frame.
        """
        if not self._fitted:
            raise ValueError("no estimate yet: the controller has fewer than min_points frames")
        times = np.asarray(t, dtype=np.float64) - self._t0
        theta = self._b.theta
        table = _table(self._config.table)
        out = positions_at(
            theta[None, 0:3],
            theta[None, 3:6],
            theta[None, 6:9],
            times.reshape(1, -1),
            self._params,
            dt=self._c.dt,
            table=table.without_net(),
        )
        return out[0].reshape((*times.shape, 3))

    def frames(self) -> tuple[FloatArray, FloatArray]:
        """The detections in the fit: (times (K,) s in the camera's clock, positions (K, 3) m)."""
        used = self._b.used[: self._n].astype(bool)
        f = self._b.frames[: self._n][used]
        return f[:, 3] + self._t0, f[:, :3].copy()

    def request(self, used: NDArray[np.bool_] | None = None) -> StrokeRequest:
        """The frames in the fit as a one-ball :class:`StrokeRequest` (what a policy is given):
        stamps since the first frame, the controller's target, net height and plane.

        Args:
            used: (frames,) which of the frames held to include (default: those in the fit).
        """
        if used is None:
            used = self._b.used[: self._n].astype(bool)
        f = self._b.frames[: self._n][used]
        cfg = self._config
        n_points = getattr(self._policy, "n_points", None)
        times: FloatArray | None = f[None, :, 3].copy()
        positions = f[None, :, :3].copy()
        fixed = getattr(self._policy, "lead", None) is None  # a streaming policy reads all
        if isinstance(n_points, int) and fixed and not isinstance(self._policy, str):
            # A policy trained on a fixed window (the paper's first 20 frames): the frames on
            # their grid columns, NaN where none.
            col = np.rint(f[:, 3] / cfg.camera_interval).astype(np.int64)
            grid = np.full((1, n_points, 3), np.nan)
            keep = col < n_points
            grid[0, col[keep]] = f[keep, :3]
            positions, times = grid, None
        return StrokeRequest(
            positions=positions,
            obs_dt=cfg.camera_interval,
            target=np.array([cfg.target]),
            net_height=np.array([cfg.net_height]),
            y_hit=cfg.y_hit,
            times=times,
            lead=cfg.lead,
        )

    # ----------------------------------------------------------------------------------------
    # The loop
    # ----------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the ball in hand (its frames, estimate, decision and counts): the next ball."""
        self._n = 0
        self._n_used = 0
        self._t0 = 0.0
        self._t_last = -math.inf
        self._fitted = False
        self._status = "tracking"
        self._reason: str | None = None
        self._decision: Decision | None = None
        self._time_to_hit: float | None = None
        self._t_plane: float | None = None  # s since the first frame, at the plane
        self._dropped = dict.fromkeys(DROP_REASONS, 0)
        self._seen = 0
        self._ignored = 0
        self._rejects = 0  # consecutive outliers
        self._away = 0
        self._miss = 0
        self._due = False  # a decision is due (one that found no stroke is retried)
        self._pending: tuple[float, FloatArray] | None = None  # a rejected frame before a fit
        self._b.used[:] = 0
        self._b.theta[:] = 0.0
        self._state[:] = 0.0

    def update(self, t: float, xyz: Iterable[float]) -> Decision | None:
        """Take one detection; return a decision when one is due, else None.

        Args:
            t: s, the detection's time stamp (any epoch; increasing).
            xyz: (3,) m, the ball centre in the world frame.

        Returns:
            A :class:`Decision` at the frame of the decision and at each revision; None
            otherwise (no decision due, a dropped detection, or no command for this ball:
            see :attr:`status` and :attr:`reason`).
        """
        start = time.perf_counter()
        self._seen += 1
        try:
            t = float(t)
            x, y, z = (float(c) for c in xyz)
        except (TypeError, ValueError):
            self._drop("nonfinite")
            return None
        if not (math.isfinite(t) and math.isfinite(x + y + z)):  # NaN and inf propagate
            self._drop("nonfinite")
            return None
        if self._status in ("committed", "declined"):
            self._ignored += 1
            return None
        if t <= self._t_last:
            self._drop("time")
            return None
        (x0, x1), (y0, y1), (z0, z1) = self._config.world_box
        if not (x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1):
            self._drop("box")
            return None
        return self._ingest(t, np.array((x, y, z)), start)

    # ----------------------------------------------------------------------------------------
    # Internals
    # ----------------------------------------------------------------------------------------

    def _drop(self, reason: str) -> None:
        self._dropped[reason] += 1

    def _restart(self, t: float, p: FloatArray) -> None:
        """Start the track again at frame (t, p), dropping what came before."""
        seen, dropped = self._seen, self._dropped
        self.reset()
        self._seen, self._dropped = seen, dropped
        self._append(t, p)

    def _append(self, t: float, p: FloatArray) -> None:
        if self._n == 0:
            self._t0 = t
        k = self._n
        self._b.frames[k, :3] = p
        self._b.frames[k, 3] = t - self._t0
        self._b.used[k] = 1
        self._n += 1
        self._t_last = t

    def _ingest(self, t: float, p: FloatArray, start: float) -> Decision | None:
        cfg = self._config
        b = self._b
        if self._n and t - self._t_last > cfg.max_gap:
            self._drop("gap")
            if not self._fitted:
                self._restart(t, p)
                self._dropped["gap"] -= 1  # the frame starts the new track: not dropped
                return None
            if self._status == "tracking":
                self._decline(f"lost: no detection for {t - self._t_last:.3f} s")
            else:
                self._commit()
            return None
        if self._n >= cfg.max_frames or (self._n and t - self._t0 > rt.HIT_T_MAX):
            self._drop("full")
            if self._status == "decided":
                self._commit()
            return None
        if not self._fitted and self._n:
            # No fit yet: a frame that implies an impossible speed is an outlier.
            last = b.frames[self._n - 1]
            if _speed(last[:3], last[3] + self._t0, p, t) > cfg.max_ball_speed:
                pending = self._pending
                if pending is None or _speed(pending[1], pending[0], p, t) > cfg.max_ball_speed:
                    self._drop("outlier")
                    self._pending = (t, p.copy())
                    return None
                # Two consistent frames against a young track: the track was the glitch (its
                # frames are dropped instead, and the pending frame comes back).
                self._dropped["outlier"] += self._n - 1
                self._restart(*pending)
        self._append(t, p)
        if cfg.window is not None and self._fitted:
            self._slide(cfg.window)
        now = t - self._t0
        if self._fitted and (self._status == "decided" or self._due_at(now)):
            return self._decide(start)
        fitted, gated, status, t_end, vy, n_used = rt.frame_step(
            b.frames,
            b.used,
            self._n,
            self._fitted,
            b.theta,
            self._state,
            self._c.cf,
            self._c.c_fit,
            self._c.c_hit,
            b,
            cfg.iterations_per_frame,
        )
        self._fitted = fitted
        self._n_used = n_used
        if gated and not self._rejected():
            return None
        if not fitted:
            return None
        self._estimate(now, status, t_end, vy)
        return None

    def _slide(self, window: float) -> None:
        """Drop the frames older than ``window`` before the newest; the state moves to the
        model's grid point at (or just before) the oldest frame kept."""
        b = self._b
        n = self._n
        newest = b.frames[n - 1, 3]
        first = int(np.searchsorted(b.frames[:n, 3], newest - window - 1e-12))
        first = min(first, n - self._config.fit.min_points)
        if first <= 0:
            return
        dt = self._c.dt
        steps = math.floor(b.frames[first, 3] / dt + 1e-9)
        if steps <= 0 or not rt.rereference(b.theta, steps, self._c.cf, self._c.c_fit, b):
            return
        shift = steps * dt
        kept = n - first
        b.frames[:kept] = b.frames[first:n]
        b.frames[:kept, 3] -= shift
        b.used[:kept] = b.used[first:n]
        b.used[kept:n] = 0
        self._n = kept
        self._t0 += shift
        if self._t_plane is not None:
            self._t_plane -= shift

    def _due_at(self, now: float) -> bool:
        """A decision is due at a frame at ``now`` (s since the first frame): the next frame,
        ``camera_interval`` later, would come after the estimated t_hit − lead."""
        if self._t_plane is None:
            return self._due
        cfg = self._config
        slack = _NEXT_FRAME_SLACK * cfg.camera_interval
        return self._due or now + cfg.camera_interval > self._t_plane - cfg.lead + slack

    def _rejected(self) -> bool:
        """Count an outlier; True when a run of them was taken back into the fit."""
        self._drop("outlier")
        self._rejects += 1
        if self._rejects < self._config.max_rejects:
            return False
        self._take_back()
        status, t_end, vy = self._iterate()
        self._estimate(self._b.frames[self._n - 1, 3], status, t_end, vy)
        return False

    def _take_back(self) -> None:
        """The last ``max_rejects`` outliers were the ball: the model was wrong, not them."""
        b = self._b
        k = self._n - 1
        back = 0
        while k >= 0 and back < self._config.max_rejects:
            if not b.used[k]:
                b.used[k] = 1
                back += 1
            k -= 1
        self._dropped["outlier"] -= back
        self._rejects = 0

    def _iterate(self) -> tuple[int, float, float]:
        """The running fit converged again without a new frame (after a take-back)."""
        b = self._b
        self._state[0] = self._c.cf[rt.CF_LAMBDA]
        conv, status, _, _ = rt.decide_fit(
            b.frames, b.used, self._n, b.theta, False, self._c.cf, self._c.c_fit, self._c.c_hit, b
        )
        self._state[1] = 1.0 if conv else 0.0
        self._n_used = int(b.used[: self._n].sum())
        used = np.flatnonzero(b.used[: self._n])
        vy = 0.0
        if used.size > 1:
            k0, k1 = used[-2], used[-1]
            vy = (b.frames[k1, 1] - b.frames[k0, 1]) / (b.frames[k1, 3] - b.frames[k0, 3])
        return status, float(b.out[rt.OUT_T]), vy

    def _estimate(self, now: float, status: int, t_end: float, vy: float) -> None:
        """Take the running estimate of one frame: its time to hit, or why there is none."""
        cfg = self._config
        plane = status == _PLANE
        self._t_plane = t_end if plane else None
        self._time_to_hit = t_end - now if plane else None
        enough = self._n_used >= 2 * cfg.fit.min_points
        self._away = self._away + 1 if (vy <= 0.0 and enough) else 0
        if self._status != "tracking":
            return
        if self._away >= cfg.patience:
            self._decline("moving away from the robot")
        elif plane:
            self._miss = 0
        else:
            # The flight ends before the plane (net, floor, out of time): declined once that
            # end has come by the estimate (an early estimate of a net ball can be wrong, and
            # waiting costs nothing), after ``patience`` frames that agree.
            self._miss += 1
            if enough and self._miss >= cfg.patience and now >= t_end:
                self._decline(f"does not reach the hitting plane ({_END[int(status)]})")

    def _decide(self, start: float) -> Decision | None:
        """Decide (or revise) at the newest frame."""
        cfg = self._config
        b = self._b
        c = self._c
        policy = self._policy
        # The uint8 flags before the decision's own outlier rule; made bool below.
        held: NDArray[Any] = b.used[: self._n].copy()
        self._due = True
        args = (c.cf, c.c_fit, c.c_hit, c.cp, c.c_plan, b)
        own = isinstance(policy, str)  # the compiled stream-fit plans; others plan themselves
        gated, conv, status, cov_ok, planned, n_used = rt.decide_frame(
            b.frames, b.used, self._n, self._fitted, b.theta, self._state, *args, own
        )
        if gated:
            self._drop("outlier")
            self._rejects += 1
            held[-1] = 0
            if self._rejects >= cfg.max_rejects:
                # A run of outliers ends at the decision: take it back and decide again.
                b.used[: self._n] = held
                self._take_back()
                held = b.used[: self._n].copy()
                gated, conv, status, cov_ok, planned, n_used = rt.decide_frame(
                    b.frames, b.used, self._n, False, b.theta, self._state, *args, own
                )
        else:
            self._rejects = 0
        self._n_used = n_used
        # The decision's outlier rule is the decision's: the running fit keeps every frame it
        # held (a revision judges them again, as the batched fit of its frames would).
        decided_on = self._n_used
        b.used[: self._n] = held
        if not own:
            held = held.astype(bool)
        out = b.out
        now = float(b.frames[self._n - 1, 3])
        t_hit = float(out[rt.OUT_T])
        plane = status == _PLANE
        self._t_plane = t_hit if plane else None
        self._time_to_hit = t_hit - now if plane else None
        # Final: no revisions (commit = lead), or the next frame would come after the commit.
        final = (
            not plane
            or cfg.commit_lead >= cfg.lead
            or now + cfg.camera_interval
            > t_hit - cfg.commit_lead + _NEXT_FRAME_SLACK * cfg.camera_interval
        )
        if self._held_fit is not None:
            # The decision's fit left θ's model at the frames in b.pos[0] (model_positions).
            h = self._hit_out
            self._held_fit(
                b.frames, held, self._n, b.pos[0], out, b.hit_cov, bool(cov_ok),
                bool(conv) and plane, h,
            )  # fmt: skip
            rt.plan_stroke_one(h[1:4], h[4:7], h[7:10], c.cp, c.c_plan, b)
            command = _command(b.command)
            hit_row = h.copy()
            hit_t, hit_p, hit_v, hit_w = (
                float(hit_row[0]), hit_row[None, 1:4], hit_row[None, 4:7], hit_row[None, 7:10]
            )  # fmt: skip
        elif self._plans_for is not None:
            request = self.request(held)
            if self._feeds_fit:
                mine = self._own_fit(bool(conv) and plane, bool(cov_ok), held)
                hit = policy.hit_estimate_from_fit(request, mine)  # type: ignore[union-attr]
            else:
                hit = self._plans_for.hit_estimate(request)
            p, v, w = (np.ascontiguousarray(a[0], dtype=np.float64) for a in (hit.p, hit.v, hit.w))
            rt.plan_stroke_one(p, v, w, c.cp, c.c_plan, b)
            command = _command(b.command)
            hit_t, hit_p, hit_v, hit_w = float(hit.t[0]), hit.p, hit.v, hit.w
        elif not isinstance(policy, str):
            decision = policy.decide(self.request(held))
            command, hit = decision.command, decision.hit_estimate
            hit_t, hit_p, hit_v, hit_w = float(hit.t[0]), hit.p, hit.v, hit.w
        elif not planned:
            why = "the fit did not converge" if not conv else None
            if why is None:
                why = f"does not reach the hitting plane ({_END[int(status)]})"
            self._no_command(why, final)
            return None
        else:
            command = _command(b.command)
            hit_state = out.copy()
            hit_t = t_hit
            hit_p = hit_state[None, rt.OUT_P : rt.OUT_P + 3]
            hit_v = hit_state[None, rt.OUT_V : rt.OUT_V + 3]
            hit_w = hit_state[None, rt.OUT_W : rt.OUT_W + 3]
        if int(command.issue[0]) != _OK:
            issue_name = CommandIssue(int(command.issue[0])).name
            self._no_command(f"cannot be returned within the robot's limits ({issue_name})", final)
            return None
        revision = 0 if self._decision is None else self._decision.revision + 1
        self._status = "committed" if final else "decided"
        frame_t = self._t0 + now
        t_abs = self._t0 + hit_t
        cov = b.hit_cov.copy() if cov_ok else np.zeros((10, 10))
        latency = time.perf_counter() - start
        self._decision = Decision(
            command=command,
            hit=HitState(t=np.array([t_abs]), p=hit_p, v=hit_v, w=hit_w),
            hit_covariance=cov,
            t=frame_t,
            time_to_hit=t_abs - frame_t,
            frames=decided_on,
            latency_s=latency,
            revision=revision,
            final=final,
            policy=self.name,
        )
        return self._decision

    def _own_fit(self, usable: bool, cov_ok: bool, held: NDArray[np.bool_]) -> OwnFit:
        """The decision's compiled fit (``b.theta``, ``b.out``, ``b.hit_cov``) as an OwnFit of
        the frames ``held`` (the request's)."""
        b = self._b
        theta, out = b.theta, b.out
        rt.model_positions(b.frames, b.used, self._n, theta, self._c.cf, self._c.c_fit, b)
        model = b.pos[0, : self._n][held][None]
        if cov_ok:
            hit_std = np.sqrt(np.maximum(np.diagonal(b.hit_cov), 0.0))[None]
        else:
            hit_std = np.zeros((1, 10))
        return OwnFit(
            start=(theta[None, 0:3].copy(), theta[None, 3:6].copy(), theta[None, 6:9].copy()),
            hit=HitState(
                t=out[rt.OUT_T : rt.OUT_T + 1].copy(),
                p=out[None, rt.OUT_P : rt.OUT_P + 3].copy(),
                v=out[None, rt.OUT_V : rt.OUT_V + 3].copy(),
                w=out[None, rt.OUT_W : rt.OUT_W + 3].copy(),
            ),
            hit_std=hit_std,
            usable=np.array([usable]),
            model=model,
        )

    def _no_command(self, reason: str, final: bool) -> None:
        """A decision that found no feasible stroke: declined at the commit, else retried at
        the next frame (the decision is due)."""
        if final:
            if self._decision is not None:
                self._commit()
            else:
                self._decline(reason)
        return None  # retried at the next frame, until the commit

    def _decline(self, reason: str) -> None:
        self._status = "declined"
        self._reason = reason

    def _commit(self) -> None:
        self._status = "committed"

    # ----------------------------------------------------------------------------------------
    # Files
    # ----------------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The controller as JSON values: format, version, policy, params, config.

        Raises:
            ValueError: the policy is an object (only ``"stream-fit"`` is saved by name).
        """
        if not isinstance(self._policy, str):
            raise ValueError(
                f"a controller with the policy object {self.name!r} cannot be saved; save "
                "the policy itself and pass it to StrokeController.load(..., policy=...)"
            )
        return {
            "format": _FORMAT,
            "version": _VERSION,
            "policy": self._policy,
            "params": self._params.to_dict(),
            "config": self._config.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: Any, *, policy: Policy | None = None) -> StrokeController:
        """A controller from :meth:`to_dict`'s form (validated: format, version, every field).

        Args:
            data: the parsed JSON.
            policy: a Policy object to decide with instead of the saved policy name.

        Raises:
            ValueError: a foreign format, a newer version, unknown keys or bad values.
        """
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ValueError(f"not a saved StrokeController (format {_FORMAT!r} expected)")
        if data.get("version") != _VERSION:
            raise ValueError(
                f"saved StrokeController version {data.get('version')!r} is not {_VERSION}"
            )
        unknown = sorted(set(data) - {"format", "version", "policy", "params", "config"})
        if unknown:
            raise ValueError(f"unknown StrokeController key(s): {', '.join(unknown)}")
        if not isinstance(data.get("params", {}), dict):
            raise ValueError("StrokeController params must be a JSON object")
        params = BallParams.from_dict(data.get("params", {}))
        config = ControllerConfig.from_dict(data.get("config", {}))
        name = data.get("policy", "stream-fit")
        return cls(params, policy=policy if policy is not None else name, config=config)

    def save(self, path: str | Path) -> None:
        """Write the controller (params and settings) as JSON, atomically."""
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path, *, policy: Policy | None = None) -> StrokeController:
        """A controller saved by :meth:`save`.

        Raises:
            ValueError: the file is not a valid saved controller (the message names it).
            OSError: it cannot be read.
        """
        path = Path(path)
        try:
            return cls.from_dict(read_json(path), policy=policy)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {exc}") from exc

    def __repr__(self) -> str:
        cfg = self._config
        return (
            f"StrokeController(policy={self.name!r}, lead={cfg.lead}, target={cfg.target}, "
            f"net_height={cfg.net_height}, status={self._status!r})"
        )


_END = {
    int(FlightStatus.NET): "net",
    int(FlightStatus.FLOOR): "floor",
    int(FlightStatus.TIMEOUT): "too slow",
    int(FlightStatus.LANDED): "landed",
    int(FlightStatus.DIVERGED): "diverged",
    int(FlightStatus.NOT_FLOWN): "not flown",
    int(FlightStatus.PLANE): "plane",
}


def _table(name: TableName) -> Table:
    if name == "ittf":
        return Table()
    return Table().without_net() if name == "net-free" else RECORDED_TABLE


def _speed(p0: Iterable[float], t0: float, p1: Iterable[float], t1: float) -> float:
    d = math.dist(p0, p1)
    return d / (t1 - t0) if t1 > t0 else math.inf


def _command(slots: FloatArray) -> RacketCommand:
    """The planner's output slots as a one-ball RacketCommand (views of one copy)."""
    res = slots.copy()
    issue = np.array([int(res[14])], dtype=np.int8)
    return RacketCommand(
        velocity=res[None, 0:3],
        normal=res[None, 3:6],
        alpha=res[6:7],
        beta=res[7:8],
        feasible=issue == _OK,
        issue=issue,
        planned_v=res[None, 8:11],
        residual_spin=res[None, 11:14],
    )
