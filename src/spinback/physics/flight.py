"""Ball flight: the corrected aerodynamic model (docs/physics.md §2), integrators, flight to events.

Model: ṗ = v, v̇ = −k_d‖v‖v + k_m ω×v − g e_z, with ω constant (or decaying as e^(−λt) when
``BallParams.spin_decay = λ > 0``); with ``BallParams.aero = "spin_ratio"`` the drag and lift
coefficients depend on the Reynolds number and the spin ratio (:func:`acceleration`). Units SI;
vectors are the last axis of length 3.

:func:`acceleration`, :func:`rk4_step` and :func:`integrate_reference` are plain numpy (the
readable reference path). :func:`integrate` (free flight for a fixed duration) and :func:`fly`
(flight with events: table contact, net plane, a stop plane, the floor, a time limit) run on the
compiled kernels of :mod:`spinback.physics._kernel`, which exchange flat arrays with named slots;
this module packs the inputs and reads the outputs back by those names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback._util.jit import JIT_DISABLED
from spinback.physics._arrays import as_vectors, cross
from spinback.physics._kernel import (
    BLOCK,
    N_OUT_FLOAT,
    N_OUT_INT,
    OB_BOUNCE_P,
    OB_BOUNCE_T,
    OB_BOUNCE_V,
    OB_BOUNCE_W,
    OB_NET_P,
    OB_NET_T,
    OB_P,
    OB_T,
    OB_V,
    OB_W,
    OI_BOUNCES,
    OI_NET,
    OI_STATUS,
    flight_constants,
    fly_parallel,
    fly_serial,
    free_flight_parallel,
    free_flight_serial,
)
from spinback.physics._status import FlightStatus
from spinback.physics.params import BallParams, Table

__all__ = [
    "FlightResult",
    "FlightStatus",
    "PhysicsError",
    "acceleration",
    "fly",
    "integrate",
    "integrate_reference",
    "rk4_step",
]

FloatArray = NDArray[np.float64]

#: The largest Magnus rotation angle k_m‖ω‖·dt one RK4 step of :func:`fly` may take, rad.
#: The Magnus term turns the velocity at the rate k_m‖ω‖; RK4 amplifies such a rotation step
#: after step beyond 2√2 ≈ 2.83 rad per step, so a flight beyond 2 is refused as unstable
#: (the Table 1 ball at dt = 8 ms: ‖ω‖ above 41,000 rad/s, far beyond any real spin).
MAX_ROTATION_STEP = 2.0


class PhysicsError(RuntimeError):
    """The integration diverged (NaN, inf, or a ball left the world box), or its step cannot
    resolve the flight (a spin or Magnus gain far beyond a real ball's).

    Attributes:
        index: the first ball concerned (row of the batch).
    """

    def __init__(self, message: str, index: int) -> None:
        super().__init__(message)
        self.index = index


@dataclass(frozen=True)
class FlightResult:
    """What happened to each ball of a batched flight (N balls; arrays are independent copies).

    Attributes:
        status: (N,) int8, a :class:`FlightStatus` per ball.
        t: (N,) s, time at which the flight ended (relative to the start).
        p, v, w: (N, 3) state at the end (m, m/s, rad/s).
        net_crossed: (N,) bool, the ball crossed the net plane y = 0.
        net_t: (N,) s, time of the first crossing of y = 0 (NaN-free: 0 where not crossed).
        net_p: (N, 3) m, position at that crossing (its z is the net-pass height H).
        n_bounces: (N,) int32, table bounces inside the footprint (before the end).
        bounce_t: (N,) s, time of the first bounce (0 where none).
        bounce_p: (N, 3) m, position of the first bounce (z = r).
        bounce_v: (N, 3) m/s, velocity just before the first bounce.
        bounce_w: (N, 3) rad/s, spin just before the first bounce.
        positions: (N, n_record, 3) m, positions at t = k·dt for k < n_record; after a ball's
            flight ended they repeat its final position.
        dt: step used, s.
    """

    status: NDArray[np.int8]
    t: FloatArray
    p: FloatArray
    v: FloatArray
    w: FloatArray
    net_crossed: NDArray[np.bool_]
    net_t: FloatArray
    net_p: FloatArray
    n_bounces: NDArray[np.int32]
    bounce_t: FloatArray
    bounce_p: FloatArray
    bounce_v: FloatArray
    bounce_w: FloatArray
    positions: FloatArray
    dt: float

    def __len__(self) -> int:
        return int(self.status.shape[0])

    def select(self, index: NDArray) -> FlightResult:
        """The results of a subset of balls (boolean mask or integer index)."""
        fields = {
            name: getattr(self, name)[index] for name in self.__dataclass_fields__ if name != "dt"
        }
        return FlightResult(dt=self.dt, **fields)


# --------------------------------------------------------------------------------------------
# Reference path (numpy)
# --------------------------------------------------------------------------------------------


def acceleration(v: ArrayLike, w: ArrayLike, params: BallParams) -> FloatArray:
    """Acceleration of a ball in flight under the aerodynamic model ``params.aero``.

    ``"constant"`` (the paper's model): v̇ = −k_d‖v‖v + k_m ω×v − g e_z (Eq. 2, corrected).

    ``"spin_ratio"``: v̇ = −(ρA/2m) C_D ‖v‖v + (ρA/2m) r (C_L(S)/S) ω×v − g e_z, with the spin
    ratio S = r‖ω‖/‖v‖ and Re = 2r‖v‖/ν. The lift's size is C_L(S) sin∠(ω, v) ½ρA‖v‖²/m, so
    the constant model is the case C_L = C_m S:

    * lift C_L(S) = C_m S / (1 + S/S_0), i.e. C_L,max S/(S + S_0) with C_L,max = C_m S_0: the
      saturating hyperbola that A. M. Nathan fitted to spinning baseballs, C_L = S/(a + bS)
      ("The effect of spin on the flight of a baseball", Am. J. Phys. 76, 119 (2008),
      doi:10.1119/1.2805242; his trajectory calculator's C_L = 1.120 S/(0.583 + 2.333 S) is
      C_m = 1.92, S_0 = 0.25). It rises linearly at small S, as a constant Magnus gain does
      (C_L = C_m S), and levels off at large S, as the bilinear fit of G. S. Sawicki,
      M. Hubbard and W. J. Stronge (Am. J. Phys. 71, 1152 (2003), doi:10.1119/1.1604384) and
      the flight measurements of spinning table-tennis balls ("Lift crisis of a spinning table
      tennis ball", 3×10⁴ < Re < 9×10⁴, 0 < S < 1) also show. Written as k_m S_0/(S + S_0) ω×v,
      it is the constant model's k_m ω×v scaled down as S grows.
    * drag C_D = C_d + C_d_re (Re/Re_ref − 1) + C_d_spin S: the first-order terms of a drag
      coefficient that depends on the Reynolds number and the spin ratio, the dependence that
      C. Conti et al. (Sony AI, "Physics Models for Sim-to-Real Transfer in Professional-Level
      Robot Table Tennis", arXiv:2606.28805, 2026) give the drag and Magnus coefficients of a
      table-tennis ball; drag rising linearly with spin is Nathan's baseball model
      (C_D = C_D0 + C_Dω ω).

    Args:
        v: velocity, (..., 3) m/s.
        w: spin, (..., 3) rad/s.
        params: ball parameters (the model and its coefficients, g).

    Returns:
        (..., 3) m/s².
    """
    v = as_vectors(v, "v")
    w = as_vectors(w, "w")
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    if params.aero == "spin_ratio":
        spin = np.linalg.norm(w, axis=-1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            spin_ratio = np.where(speed > 0, params.r * spin / speed, np.inf)
        reynolds = 2.0 * params.r * speed / params.nu
        # C_D ‖v‖: the spin term C_d_spin S ‖v‖ = C_d_spin r ‖ω‖ stays finite as ‖v‖ → 0.
        drag_speed = (
            params.C_d + params.C_d_re * (reynolds / params.Re_ref - 1.0)
        ) * speed + params.C_d_spin * params.r * spin
        # C_L/S = C_m/(1 + S/S_0), which vanishes for a ball at rest (S = ∞).
        lift_over_s = params.C_m / (1.0 + spin_ratio / params.S_0)
        per_c = params.rho * params.A / (2.0 * params.m)  # acceleration per unit coefficient
        a = -per_c * drag_speed * v + per_c * params.r * lift_over_s * cross(w, v)
    else:
        a = -params.k_d * speed * v + params.k_m * cross(w, v)
    a[..., 2] -= params.g
    return a


def rk4_step(
    p: FloatArray, v: FloatArray, w: FloatArray, h: float | FloatArray, params: BallParams
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One classical RK4 step of the flight (numpy reference path), spin decaying as e^(−λt).

    Args:
        p: positions, (..., 3) m.
        v: velocities, (..., 3) m/s.
        w: spins, (..., 3) rad/s.
        h: step, s: a number, or (..., 1) for a step per ball (negative steps go backward).
        params: ball parameters.

    Returns:
        (p, v, w) after the step.
    """
    lam = params.spin_decay
    w_half = w * np.exp(-lam * np.asarray(h) / 2)
    w_end = w * np.exp(-lam * np.asarray(h))
    k1 = acceleration(v, w, params)
    v2 = v + 0.5 * h * k1
    k2 = acceleration(v2, w_half, params)
    v3 = v + 0.5 * h * k2
    k3 = acceleration(v3, w_half, params)
    v4 = v + h * k3
    k4 = acceleration(v4, w_end, params)
    p = p + h / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
    v = v + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return p, v, w_end


def _check_free_flight(
    p: ArrayLike, v: ArrayLike, w: ArrayLike, duration: float, dt: float, method: str
) -> tuple[FloatArray, FloatArray, FloatArray, list[tuple[float, int]]]:
    """Checked inputs of a free flight (broadcast, read-only views) and its legs (h in s, steps)."""
    p = as_vectors(p, "p")
    v = as_vectors(v, "v")
    w = as_vectors(w, "w")
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be finite and non-negative, got {duration!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt!r}")
    if method not in ("rk4", "euler"):
        raise ValueError(f"method must be 'rk4' or 'euler', got {method!r}")
    p, v, w = np.broadcast_arrays(p, v, w)
    n_full = math.floor(duration / dt + 1e-9)
    legs = [(dt, n_full)]
    rest = duration - n_full * dt
    if rest > 1e-12:  # a final partial step reaches the duration exactly
        legs.append((rest, 1))
    return p, v, w, legs


def integrate(
    p: ArrayLike,
    v: ArrayLike,
    w: ArrayLike,
    duration: float,
    params: BallParams,
    dt: float = 0.008,
    method: Literal["rk4", "euler"] = "rk4",
) -> tuple[FloatArray, FloatArray]:
    """Free flight (no events) for ``duration`` seconds with a fixed step, compiled.

    ``method="euler"`` is the paper's Eq. (3) with the signs corrected (positive k_d, k_m):
    p⁺ = p + dt v, v⁺ = v + dt a(v). ``"rk4"`` is the classical fourth-order Runge-Kutta
    scheme. A final partial step reaches ``duration`` exactly. The same arithmetic as
    :func:`integrate_reference`, on the blocked kernel of :mod:`spinback.physics._kernel`
    (threads over blocks of balls when the batch is larger than one block): the same bits for
    the constant model. The spin-ratio model's compiled RK4 step expands its lift factor to
    first order within a step (docs/physics.md §2): it differs from the reference by O(h²),
    < 20 µm after 0.4 s at 8 ms; its Euler step is the reference's to round-off.

    Args:
        p: positions, (..., 3) m.
        v: velocities, (..., 3) m/s.
        w: spins, (..., 3) rad/s (decaying with ``params.spin_decay``).
        duration: s, ≥ 0.
        params: ball parameters.
        dt: step, s.
        method: ``"rk4"`` or ``"euler"``.

    Returns:
        (p, v) at ``duration``, each (..., 3) (the broadcast shape of the inputs).

    Raises:
        ValueError: bad shapes, non-finite inputs, duration, dt or method.
    """
    p, v, w, legs = _check_free_flight(p, v, w, duration, dt, method)
    shape = p.shape
    state = np.concatenate([p.reshape(-1, 3), v.reshape(-1, 3), w.reshape(-1, 3)], axis=1)
    n = state.shape[0]
    lam = params.spin_decay
    steps = np.array([count for _, count in legs], dtype=np.int64)
    factors = np.empty((len(legs), 3))
    for j, (h, _) in enumerate(legs):
        # The decay factors computed as the reference path computes them: the same bits.
        if method == "euler":
            factors[j] = h, 1.0, math.exp(-lam * h)
        else:
            factors[j] = h, np.exp(-lam * np.asarray(h) / 2), np.exp(-lam * np.asarray(h))
    p_out = np.empty((n, 3))
    v_out = np.empty((n, 3))
    parallel = n > BLOCK and not JIT_DISABLED
    kernel = free_flight_parallel if parallel else free_flight_serial
    kernel(state, p_out, v_out, steps, factors, method == "euler", flight_constants(params))
    return p_out.reshape(shape), v_out.reshape(shape)


def integrate_reference(
    p: ArrayLike,
    v: ArrayLike,
    w: ArrayLike,
    duration: float,
    params: BallParams,
    dt: float = 0.008,
    method: Literal["rk4", "euler"] = "rk4",
) -> tuple[FloatArray, FloatArray]:
    """:func:`integrate` in plain numpy, one array operation per stage (the reference path).

    Same arguments, results and errors as :func:`integrate`; for the tests and the benchmark.
    """
    p, v, w, legs = _check_free_flight(p, v, w, duration, dt, method)
    p, v, w = (np.array(x) for x in (p, v, w))
    for h, count in legs:
        for _ in range(count):
            if method == "euler":
                a = acceleration(v, w, params)
                p, v = p + h * v, v + h * a
                w = w * math.exp(-params.spin_decay * h)
            else:
                p, v, w = rk4_step(p, v, w, h, params)
    return p, v


_SQRT3 = math.sqrt(3.0)


def _check_step(p: FloatArray, v: FloatArray, w: FloatArray, params: BallParams, dt: float) -> None:
    """Raise PhysicsError for the first ball whose Magnus rotation per step, k_m‖ω‖·dt,
    exceeds :data:`MAX_ROTATION_STEP` (RK4 would grow its speed step after step)."""
    # A bound first: ‖ω‖ ≤ √3 max|ωᵢ|, so most calls need no norms.
    if params.k_m * _SQRT3 * float(np.abs(w).max(initial=0.0)) * dt <= MAX_ROTATION_STEP:
        return
    with np.errstate(over="ignore", invalid="ignore"):
        angle = params.k_m * np.linalg.norm(w, axis=1) * dt
    bad = np.flatnonzero(~(angle <= MAX_ROTATION_STEP))
    if bad.size:
        i = int(bad[0])
        raise PhysicsError(
            f"the step dt = {dt:g} s cannot resolve the flight of ball {i} "
            f"(p0={p[i].tolist()}, v0={v[i].tolist()}, w={w[i].tolist()}): the Magnus term "
            f"turns its velocity by k_m‖ω‖·dt = {float(angle[i]):.3g} rad per step (at most "
            f"{MAX_ROTATION_STEP}). Likely cause: a spin far beyond any ball's (‖ω‖ = "
            f"{float(np.linalg.norm(w[i])):.3g} rad/s; real balls stay below 1,500) or a Magnus "
            f"gain k_m = C_m ρ A r / (2m) = {params.k_m:.3g} far beyond a ball's (Table 1: "
            f"0.006); {bad.size} ball(s) in all",
            index=i,
        )


#: The ITTF table, the default of every flight.
_DEFAULT_TABLE = Table()


def _start_vectors(
    p: ArrayLike, v: ArrayLike, w: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """p, v, w as finite (N, 3) float64 arrays of one shape, or a ValueError naming the bad
    one. The common case (three (N, 3) float64 arrays) is checked in one pass."""
    if (
        all(isinstance(x, np.ndarray) and x.dtype == np.float64 for x in (p, v, w))
        and p.ndim == 2  # type: ignore[union-attr]
        and p.shape[1] == 3  # type: ignore[union-attr]
        and p.shape == v.shape == w.shape  # type: ignore[union-attr]
        and np.isfinite(p).all()
        and np.isfinite(v).all()
        and np.isfinite(w).all()
    ):
        return p, v, w  # type: ignore[return-value]
    pa = np.atleast_2d(as_vectors(p, "p"))
    va = np.atleast_2d(as_vectors(v, "v"))
    wa = np.atleast_2d(as_vectors(w, "w"))
    if not (pa.ndim == va.ndim == wa.ndim == 2):
        raise ValueError("p, v, w must be (N, 3) arrays")
    pa, va, wa = np.broadcast_arrays(pa, va, wa)
    return pa, va, wa


def fly(
    p: ArrayLike,
    v: ArrayLike,
    w: ArrayLike,
    params: BallParams,
    *,
    table: Table | None = None,
    dt: float = 0.008,
    t_max: float = 2.0,
    stop_on_table: bool = False,
    y_stop: float | None = None,
    y_direction: int = 1,
    n_record: int = 0,
    parallel: bool | None = None,
) -> FlightResult:
    """Fly a batch of balls until an event ends each flight.

    Table contact (the centre descending through z = r) inside the table's footprint is a bounce
    (rebound model of :func:`spinback.physics.contact.table_rebound`) unless ``stop_on_table``,
    in which case the first contact anywhere on the plane z = r ends the flight (a landing).
    Outside the footprint a ball falls on toward the floor. Crossing y = 0 records the net pass;
    below the net top + r between the posts, the ball hits the net and stops. Crossing
    y = ``y_stop`` in direction ``y_direction`` (+1: toward +y) ends the flight.

    Args:
        p: start positions, (N, 3) m (a single (3,) ball is accepted and treated as N = 1).
        v: start velocities, (N, 3) m/s.
        w: spins, (N, 3) rad/s.
        params: ball parameters.
        table: table geometry (ITTF by default).
        dt: RK4 step, s; the event location inside a step is exact to the integrator's accuracy.
        t_max: time limit, s; a ball still flying stops at the first grid time k·dt ≥ t_max.
        stop_on_table: end each flight at its first contact with the table plane.
        y_stop: stop plane, m, or None for none.
        y_direction: +1 or −1, the direction of the crossing of ``y_stop``.
        n_record: number of positions to record at t = k·dt (0 for none).
        parallel: use threads over blocks of balls (default: when N > one block).

    Returns:
        A :class:`FlightResult` with N entries.

    Raises:
        ValueError: bad shapes, non-finite inputs or arguments.
        PhysicsError: a ball's state diverged, or the step cannot resolve its Magnus rotation
            (k_m‖ω‖·dt > :data:`MAX_ROTATION_STEP`); names the first such ball and the
            likely cause.
    """
    table = table or _DEFAULT_TABLE
    pa, va, wa = _start_vectors(p, v, w)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    if not (math.isfinite(t_max) and t_max > 0):
        raise ValueError(f"t_max must be positive and finite, got {t_max!r}")
    if y_direction not in (1, -1):
        raise ValueError(f"y_direction must be +1 or -1, got {y_direction!r}")
    if n_record < 0:
        raise ValueError(f"n_record must be non-negative, got {n_record!r}")
    if y_stop is not None and not math.isfinite(y_stop):
        raise ValueError(f"y_stop must be finite, got {y_stop!r}")
    n = pa.shape[0]
    _check_step(pa, va, wa, params, dt)
    state = np.ascontiguousarray(np.concatenate([pa, va, wa], axis=1))
    # No stop plane: put it out of the world so that it is never crossed.
    ys = float(y_stop) if y_stop is not None else 1e9 * y_direction
    consts = flight_constants(params, table, ys, float(y_direction))
    n_steps = math.ceil(t_max / dt - 1e-9)
    ob = np.zeros((n, N_OUT_FLOAT))
    oi = np.zeros((n, N_OUT_INT), dtype=np.int32)
    rec = np.zeros((n, max(n_record, 0), 3))
    if parallel is None:
        parallel = n > BLOCK and not JIT_DISABLED
    kernel = fly_parallel if parallel else fly_serial
    kernel(state, consts, bool(stop_on_table), float(dt), n_steps, int(n_record), ob, oi, rec)
    status = oi[:, OI_STATUS].astype(np.int8)
    if (status == FlightStatus.DIVERGED).any():
        diverged = np.flatnonzero(status == FlightStatus.DIVERGED)
        i = int(diverged[0])
        raise PhysicsError(
            f"flight of ball {i} diverged (p0={pa[i].tolist()}, v0={va[i].tolist()}, "
            f"w={wa[i].tolist()}); {diverged.size} ball(s) in all. Likely cause: a state or "
            f"ball parameters far outside a real ball's (C_d = {params.C_d:g}, "
            f"C_m = {params.C_m:g}, m = {params.m:g} kg, g = {params.g:g} m/s²)",
            index=i,
        )
    return FlightResult(
        status=status,
        t=ob[:, OB_T].copy(),
        p=ob[:, OB_P : OB_P + 3].copy(),
        v=ob[:, OB_V : OB_V + 3].copy(),
        w=ob[:, OB_W : OB_W + 3].copy(),
        net_crossed=oi[:, OI_NET].astype(bool),
        net_t=ob[:, OB_NET_T].copy(),
        net_p=ob[:, OB_NET_P : OB_NET_P + 3].copy(),
        n_bounces=oi[:, OI_BOUNCES].copy(),
        bounce_t=ob[:, OB_BOUNCE_T].copy(),
        bounce_p=ob[:, OB_BOUNCE_P : OB_BOUNCE_P + 3].copy(),
        bounce_v=ob[:, OB_BOUNCE_V : OB_BOUNCE_V + 3].copy(),
        bounce_w=ob[:, OB_BOUNCE_W : OB_BOUNCE_W + 3].copy(),
        positions=rec,
        dt=float(dt),
    )
