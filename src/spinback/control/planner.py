"""Return planning: the outgoing ball velocity v₁ that lands on a target and crosses the net.

The tools, all batched over N balls (docs/physics.md §1-§2, world frame of §0):

* :func:`shoot`: a damped Newton shooting solver over the compiled flight
  :func:`spinback.physics.fly`, for any launch (returns and serves alike).
* :func:`plan_parabolic`: the paper's drag-free parabola, Eqs. (12)-(13) as corrected.
* :func:`plan_aerodynamic`: :func:`shoot` on all three components of v₁ under drag and Magnus,
  started from the parabola.
* :func:`command_for_plan`: the racket (:mod:`spinback.control.inverse`) for a plan, the
  plan's flags carried.
* :func:`plan_stroke`: plan and solve the racket, the aerodynamic plan flown with the spin
  that racket leaves: what policies call.

The landing point is the ball centre's (x, y) at its first descending contact with the plane
z = r (the target height is z_d = r); the net-pass height is the centre's z where the flight
crosses y = 0.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback.control._inputs import as_column, as_rows, broadcast_rows, solver_keyword
from spinback.control.inverse import solve_racket
from spinback.control.types import (
    PLANNERS,
    SOLVERS,
    CommandIssue,
    Plan,
    PlannerName,
    RacketCommand,
    SolverName,
)
from spinback.physics import BallParams, FlightResult, FlightStatus, PhysicsError, Table, fly

__all__ = [
    "ShotResult",
    "command_for_plan",
    "plan_aerodynamic",
    "plan_parabolic",
    "plan_stroke",
    "shoot",
]

FloatArray = NDArray[np.float64]
SpinOf = Callable[[NDArray[np.intp], FloatArray], FloatArray]

_FD_STEP = 1e-6  # m: forward-difference step of the Jacobian, in aim coordinates.
_MAX_STEP = 1.0  # m: the longest Newton step of the aim point taken at once ...
_MAX_DV = 3.0  # m/s: ... and the most it may change the launch velocity.
_MIN_DAMPING = 1e-4  # a ball whose step has been halved below this factor has failed.
_T_MAX = 3.0  # s: flights that have not landed by then count as failures.
_SPEED_LIMIT = 40.0  # m/s: launch velocities beyond this are not tried.
_RESTART_SHIFTS = (0.4, 0.8)  # m: fallback starts of plan_aerodynamic aim this far beyond.
_STROKE_TOL = 1e-3  # m: plan_stroke flags strokes whose real flight misses by more.


@dataclass(frozen=True)
class ShotResult:
    """The outcome of :func:`shoot` for N balls (finite everywhere, failures flagged).

    Attributes:
        v: (N, 3) m/s, the launch velocity found (the last accepted iterate where not
            converged; ``v_init`` itself where no step was taken).
        converged: (N,) bool, the residual is within ``tol``.
        landing: (N, 2) m, landing point (x, y) of ``v`` (0 where the flight did not land).
        net_z: (N,) m, centre height where the flight of ``v`` crosses y = 0; where it lands
            before reaching y = 0, the continuation described in :func:`shoot`; 0 where it did
            not land.
        net_crossed: (N,) bool, the flight of ``v`` crosses y = 0 before landing.
        t_flight: (N,) s, time from launch to landing (0 where it did not land).
        iterations: (N,) int, Newton iterations spent (rejected, damped trials included).
    """

    v: FloatArray
    converged: NDArray[np.bool_]
    landing: FloatArray
    net_z: FloatArray
    net_crossed: NDArray[np.bool_]
    t_flight: FloatArray
    iterations: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.v.shape[0])


# --------------------------------------------------------------------------------------------
# Drag-free flight: aim point <-> launch velocity
# --------------------------------------------------------------------------------------------


def _vacuum_velocity(
    p: FloatArray, aim: FloatArray, v_y: FloatArray | None, params: BallParams
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
    """Launch velocity whose drag-free flight from ``p`` lands (z = r) on ``aim``.

    ``aim`` is (x_a, y_a) with ``v_y`` given, or (x_a, y_a, H_a) with the height H_a at y = 0
    also prescribed: then the path is the parabola z = d y² + b y + c through (y_h, z_h),
    (0, H_a), (y_a, r) (Eq. 12 corrected) and v_y = sign(y_a − y_h) √(−g/(2d)). Then
    t = (y_a − y_h)/v_y, v_x = (x_a − x_h)/t, v_z = (r − z_h)/t + g t/2 (Eq. 13 corrected).

    Returns:
        (v (n, 3), ok (n,), t (n,)); rows that are not ok (d ≥ 0, coincident points, t ≤ 0)
        have v = 0 and t = 0.
    """
    x_h, y_h, z_h = p.T
    x_a, y_a = aim[:, 0], aim[:, 1]
    r, g = params.r, params.g
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if v_y is None:
            h_a = aim[:, 2]
            d = ((z_h - h_a) / y_h - (r - h_a) / y_a) / (y_h - y_a)
            ok = np.isfinite(d) & (d < 0.0)
            v_y = np.sign(y_a - y_h) * np.sqrt(np.where(ok, -g / (2.0 * d), 1.0))
        else:
            ok = np.ones(p.shape[0], dtype=bool)
        t = (y_a - y_h) / v_y
        v = np.column_stack([(x_a - x_h) / t, v_y, (r - z_h) / t + 0.5 * g * t])
    ok &= np.isfinite(t) & (t > 0.0) & np.all(np.isfinite(v), axis=1)
    return np.where(ok[:, None], v, 0.0), ok, np.where(ok, t, 0.0)


def _vacuum_aim(
    p: FloatArray, v: FloatArray, with_net: bool, params: BallParams
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Inverse of :func:`_vacuum_velocity`: where the drag-free flight of ``v`` lands (z = r),
    and (``with_net``) its height at y = 0 (the parabola continued, whichever side).

    Returns:
        (aim (n, 2 or 3), ok (n,)); not ok where the flight never reaches z = r descending or
        v_y = 0.
    """
    x_h, y_h, z_h = p.T
    g, r = params.g, params.r
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(v[:, 2] ** 2 + 2.0 * g * (z_h - r))
        t_land = (v[:, 2] + root) / g
        cols = [x_h + v[:, 0] * t_land, y_h + v[:, 1] * t_land]
        if with_net:
            t_net = -y_h / v[:, 1]
            cols.append(z_h + v[:, 2] * t_net - 0.5 * g * t_net**2)
        aim = np.column_stack(cols)
    ok = (t_land > 0.0) & (v[:, 1] != 0.0) & np.all(np.isfinite(aim), axis=1)
    return np.where(ok[:, None], aim, 0.0), ok


# --------------------------------------------------------------------------------------------
# Shooting
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Eval:
    """Flights of a row subset at given aim points."""

    valid: NDArray[np.bool_]
    v: FloatArray  # (n, 3)
    residual: FloatArray  # (n, k)
    landing: FloatArray  # (n, 2)
    net_z: FloatArray  # (n,)
    net_crossed: NDArray[np.bool_]
    t: FloatArray  # (n,)


class _Shooter:
    """The flights of one :func:`shoot` call: aim point → launch velocity → residual."""

    def __init__(
        self,
        p: FloatArray,
        v_y: FloatArray | None,
        spin_of: SpinOf,
        target: FloatArray,
        net_height: FloatArray | None,
        params: BallParams,
        table: Table,
        dt: float,
    ) -> None:
        self.p, self.v_y, self.spin_of = p, v_y, spin_of
        self.target, self.net_height = target, net_height
        self.params, self.dt = params, dt
        # The net is made transparent (a 1e-9 m net stops nothing above the table plane), so that
        # iterates through the net still land; whether the answer clears it is the caller's call.
        self.table = table.without_net()

    def evaluate(self, rows: NDArray[np.intp], aim: FloatArray) -> _Eval:
        """Fly the balls ``rows`` launched toward the aim points ``aim`` (n, k)."""
        n = rows.size
        v_y = None if self.v_y is None else self.v_y[rows]
        v, ok, _ = _vacuum_velocity(self.p[rows], aim, v_y, self.params)
        ok &= np.linalg.norm(v, axis=1) <= _SPEED_LIMIT
        v = np.where(ok[:, None], v, 0.0)
        w = np.asarray(self.spin_of(rows, v), dtype=np.float64)
        if w.shape != v.shape:
            raise ValueError(f"the spin function returned shape {w.shape}, expected {v.shape}")
        ok &= np.all(np.isfinite(w), axis=1)
        res, ok = self._fly(rows, v, np.where(ok[:, None], w, 0.0), ok)
        landed = ok & (res.status == FlightStatus.LANDED)
        landing = np.where(landed[:, None], res.p[:, :2], 0.0)
        crossed = res.net_crossed & landed
        valid = landed
        residual = np.zeros((n, aim.shape[1]))
        residual[:, :2] = landing - self.target[rows]
        net_z = np.where(crossed, res.net_p[:, 2], 0.0)
        if self.net_height is not None:
            # Where the ball lands before y = 0, continue it from the landing state to y = 0 under
            # gravity alone: equal in value and slope to the true crossing as the landing point
            # reaches the net, and exactly the flight's own parabola without drag and Magnus.
            vy = res.v[:, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                tau = -res.p[:, 1] / vy
                virtual = res.p[:, 2] + res.v[:, 2] * tau - 0.5 * self.params.g * tau**2
            valid = landed & (crossed | (np.isfinite(tau) & (tau >= 0.0)))
            net_z = np.where(crossed, net_z, np.where(valid, virtual, 0.0))
            residual[:, 2] = net_z - self.net_height[rows]
        residual[~valid] = 0.0
        return _Eval(
            valid=valid,
            v=v,
            residual=residual,
            landing=np.where(valid[:, None], landing, 0.0),
            net_z=np.where(valid, net_z, 0.0),
            net_crossed=crossed & valid,
            t=np.where(valid, res.t, 0.0),
        )

    def _fly(
        self, rows: NDArray[np.intp], v: FloatArray, w: FloatArray, ok: NDArray[np.bool_]
    ) -> tuple[FlightResult, NDArray[np.bool_]]:
        """Fly, treating a ball whose flight diverges (leaves the world box) as invalid.

        An invalid ball is flown at rest without spin, so each retry removes one wild trial;
        if a ball at rest still diverges, the ball parameters themselves cannot fly and the
        PhysicsError is raised (a retry would change nothing).
        """
        ok = ok.copy()
        while True:
            try:
                res = fly(
                    self.p[rows],
                    np.where(ok[:, None], v, 0.0),
                    np.where(ok[:, None], w, 0.0),
                    self.params,
                    table=self.table,
                    dt=self.dt,
                    t_max=_T_MAX,
                    stop_on_table=True,
                )
            except PhysicsError as err:  # rare: a wild trial, e.g. a 30 m lob without drag
                if not ok[err.index]:
                    raise PhysicsError(
                        f"a ball at rest without spin at p = {self.p[rows][err.index].tolist()} "
                        "cannot be flown: the ball parameters are far outside a real ball's "
                        f"({err})",
                        index=int(rows[err.index]),
                    ) from err
                ok[err.index] = False
                continue
            return res, ok

    def limit(
        self,
        rows: NDArray[np.intp],
        aim: FloatArray,
        step: FloatArray,
        scale: FloatArray,
        v: FloatArray,
    ) -> FloatArray:
        """The trial aim ``aim + scale·step``, shortened until its velocity moves ≤ 3 m/s.

        The aim → velocity map steepens near flat paths (1 m of aim can mean 20 m/s), so the
        step is also bounded in velocity: a few closed-form shrinks, no flights.
        """
        v_y = None if self.v_y is None else self.v_y[rows]
        scale = scale.copy()
        for _ in range(8):
            trial = aim + scale[:, None] * step
            v_trial, ok, _ = _vacuum_velocity(self.p[rows], trial, v_y, self.params)
            dv = np.where(ok, np.linalg.norm(v_trial - v, axis=1), np.inf)
            far = dv > _MAX_DV
            if not far.any():
                break
            scale[far] *= np.where(np.isfinite(dv[far]), 0.9 * _MAX_DV / dv[far], 0.5)
        return aim + scale[:, None] * step

    def jacobian(
        self,
        rows: NDArray[np.intp],
        aim: FloatArray,
        residual: FloatArray,
        crossed: NDArray[np.bool_],
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Forward-difference Jacobian (n, k, k) at ``aim`` (one flight per column) and validity.

        ``residual`` and ``crossed`` are those of the flights at ``aim``.
        """
        k = aim.shape[1]
        jac = np.zeros((rows.size, k, k))
        ok = np.ones(rows.size, dtype=bool)
        for j in range(k):
            shifted = aim.copy()
            shifted[:, j] += _FD_STEP
            ev = self.evaluate(rows, shifted)
            # A column across an event change (landing lost, net crossing lost) is unusable.
            ok &= ev.valid & (ev.net_crossed == crossed)
            jac[:, :, j] = (ev.residual - residual) / _FD_STEP
        return jac, ok


def _newton_step(
    jac: FloatArray,
    residual: FloatArray,
    crossed: NDArray[np.bool_],
    aim: FloatArray,
    net_height: FloatArray | None,
) -> FloatArray:
    """Newton step −J⁻¹F (pseudo-inverse, finite for singular J), (n, k).

    A ball that lands before the net has only a stand-in net height, which guides Newton
    poorly (it sits below the table plane); there the aimed net height is reset to the
    requested one and the aimed landing point moves by the landing rows of the Newton system.
    """
    jac = jac.copy()
    rhs = residual.copy()
    if net_height is not None:
        short = ~crossed
        jac[short, 2, :] = (0.0, 0.0, 1.0)
        rhs[short, 2] = aim[short, 2] - net_height[short]
    return -np.einsum("nij,nj->ni", np.linalg.pinv(jac), rhs)


def _size(residual: FloatArray) -> FloatArray:
    """The error measure: max(landing distance, |net-height error|), (n,) m."""
    dist = np.hypot(residual[:, 0], residual[:, 1])
    if residual.shape[1] == 3:
        dist = np.maximum(dist, np.abs(residual[:, 2]))
    return dist


def shoot(
    p: ArrayLike,
    v_init: ArrayLike,
    w: ArrayLike | SpinOf,
    target: ArrayLike,
    params: BallParams,
    *,
    net_height: ArrayLike | None = None,
    table: Table | None = None,
    dt: float = 0.008,
    tol: float = 1e-4,
    max_iter: int = 20,
) -> ShotResult:
    """Launch velocities that land on ``target`` (and pass y = 0 at ``net_height``), batched.

    Flights are those of :func:`spinback.physics.fly` with ``stop_on_table=True`` (RK4 at
    ``dt`` with exact event location): the landing is the first descending contact of the
    centre with the plane z = r, anywhere on that plane. The net is transparent during the
    solve, so that iterates through it still land; the answer's ``net_z`` tells whether it
    clears the net (z ≥ net top + r).

    With ``net_height=None`` the unknowns are (v_x, v_z), with v_y kept from ``v_init``, and the
    equations are landing (x, y) = target. Otherwise all three components are unknown and
    the net-pass height is the third equation. Where a flight lands before it reaches y = 0,
    its net-pass height is the continuation of its landing state to y = 0 under gravity alone,
    a stand-in that steers the iteration toward real crossings.

    The unknowns are not v itself but the *aim point* of v: where its drag-free flight would
    land (and its height at y = 0), mapped to v in closed form by the corrected Eqs. (12)-(13).
    Without drag and Magnus the residual is then the aim point minus the target, so the
    Jacobian is the identity, and with them it stays close to it: Newton is well conditioned
    even for lobs, where the (v_y, v_z) → (landing y, net height) map nearly folds.

    Newton's method with a forward-difference Jacobian (step 1e-6 m, one ``fly`` call per
    column for the whole batch), steps limited to 1 m of aim and 3 m/s of v, a damping factor
    per ball that is halved when a trial does not reduce the residual norm (or does not land)
    and doubled back toward 1 when it does. Each iteration makes one trial flight and the
    Jacobian flights of the balls that moved: 3 (two unknowns) or 4 ``fly`` calls per
    iteration for the batch. Converged and failed balls are frozen.

    Args:
        p: launch points, (N, 3) m.
        v_init: initial guesses, (N, 3) m/s (their v_y is kept when ``net_height`` is None).
            A guess whose drag-free flight never lands is replaced by the drag-free shot at
            the target itself.
        w: spins in flight, (N, 3) rad/s, or a function ``w(rows, v)`` giving the spins
            (len(rows), 3) of balls ``rows`` (indices into this batch) launched at ``v``
            (len(rows), 3), e.g. the spin a racket leaves when it sends the ball off at v;
            its dependence on v then enters the Jacobian.
        target: landing points (x, y), (N, 2) m.
        params: ball parameters.
        net_height: (N,) m (or a scalar), centre height at y = 0, or None.
        table: table geometry (the net is ignored during the solve).
        dt: flight step, s.
        tol: convergence threshold, m, on max(landing distance, |net-height error|). Reaches
            1e-10 m (the flights are deterministic).
        max_iter: iterations per ball.

    Returns:
        A :class:`ShotResult`; balls that never land, lose their net crossing for good, or do
        not converge within ``max_iter`` have ``converged`` False and finite values.

    Raises:
        ValueError: bad shapes, non-finite inputs, non-positive ``tol``/``dt``, negative
            ``max_iter``.
    """
    p_a = as_rows(p, 3, "p")
    v_a = as_rows(v_init, 3, "v_init")
    tgt = as_rows(target, 2, "target")
    if callable(w):
        n = max(p_a.shape[0], v_a.shape[0], tgt.shape[0])
        spin_of = w
    else:
        w_a = as_rows(w, 3, "w")
        n = max(p_a.shape[0], v_a.shape[0], w_a.shape[0], tgt.shape[0])
        (w_a,) = broadcast_rows(n, w=w_a)

        def spin_of(rows: NDArray[np.intp], v: FloatArray) -> FloatArray:
            return w_a[rows]

    p_a, v_a, tgt = broadcast_rows(n, p=p_a, v_init=v_a, target=tgt)
    h_a = None if net_height is None else as_column(net_height, n, "net_height")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be positive, got {tol!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, got {dt!r}")
    if int(max_iter) != max_iter or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative integer, got {max_iter!r}")

    v_y = v_a[:, 1].copy() if h_a is None else None
    shooter = _Shooter(p_a, v_y, spin_of, tgt, h_a, params, table or Table(), float(dt))
    aim, aim_ok = _vacuum_aim(p_a, v_a, h_a is not None, params)
    fallback = tgt if h_a is None else np.column_stack([tgt, h_a])
    aim = np.where(aim_ok[:, None], aim, fallback)

    all_rows = np.arange(n)
    ev = shooter.evaluate(all_rows, aim)
    state = {f.name: getattr(ev, f.name).copy() for f in dataclasses.fields(ev)}
    # Where v_init itself was used, report it exactly (the aim round trip is exact to ~1 ulp).
    state["v"][aim_ok] = v_a[aim_ok]
    residual = state["residual"]
    merit = np.where(ev.valid, np.linalg.norm(residual, axis=1), np.inf)
    converged = ev.valid & (_size(residual) <= tol)
    failed = ~ev.valid
    iterations = np.zeros(n, dtype=np.int64)
    damping = np.ones(n)
    k = aim.shape[1]
    jac = np.zeros((n, k, k))
    stale = np.ones(n, dtype=bool)  # the Jacobian is not that of the current iterate

    for _ in range(int(max_iter)):
        rows = np.flatnonzero(~converged & ~failed & stale)
        if rows.size:
            jac[rows], ok = shooter.jacobian(
                rows, aim[rows], residual[rows], state["net_crossed"][rows]
            )
            failed[rows[~ok]] = True
            stale[rows] = False
        rows = np.flatnonzero(~converged & ~failed)
        if rows.size == 0:
            break
        iterations[rows] += 1
        step = _newton_step(
            jac[rows],
            residual[rows],
            state["net_crossed"][rows],
            aim[rows],
            None if h_a is None else h_a[rows],
        )
        norm = np.linalg.norm(step, axis=1)
        scale = np.minimum(1.0, _MAX_STEP / np.maximum(norm, 1e-300)) * damping[rows]
        trial = shooter.limit(rows, aim[rows], step, scale, state["v"][rows])
        tev = shooter.evaluate(rows, trial)
        t_merit = np.where(tev.valid, np.linalg.norm(tev.residual, axis=1), np.inf)
        better = t_merit < merit[rows]
        acc, rej = rows[better], rows[~better]
        aim[acc] = trial[better]
        for name, value in state.items():
            value[acc] = getattr(tev, name)[better]
        merit[acc] = t_merit[better]
        stale[acc] = True
        damping[acc] = np.minimum(1.0, 2.0 * damping[acc])
        damping[rej] *= 0.5
        failed[rej[damping[rej] < _MIN_DAMPING]] = True
        converged[acc] = _size(residual[acc]) <= tol

    return ShotResult(
        v=state["v"],
        converged=converged,
        landing=state["landing"],
        net_z=state["net_z"],
        net_crossed=state["net_crossed"],
        t_flight=state["t"],
        iterations=iterations,
    )


# --------------------------------------------------------------------------------------------
# Planners
# --------------------------------------------------------------------------------------------


def _plan_inputs(
    hit_point: ArrayLike, target: ArrayLike, net_height: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    hit = as_rows(hit_point, 3, "hit_point")
    tgt = as_rows(target, 2, "target")
    n = max(hit.shape[0], tgt.shape[0])
    hit, tgt = broadcast_rows(n, hit_point=hit, target=tgt)
    return hit, tgt, as_column(net_height, n, "net_height")


def plan_parabolic(
    hit_point: ArrayLike, target: ArrayLike, net_height: ArrayLike, params: BallParams
) -> Plan:
    """The paper's drag-free plan, Eqs. (12)-(13) as corrected (docs/physics.md §1, §2).

    The parabola z = d y² + b y + c through the hit point (y_h, z_h), the net point (0, z_n) and
    the landing point (y_d, r):
    d = [(z_h − z_n)/(y_h − y_n) − (r − z_n)/(y_d − y_n)] / (y_h − y_d),
    b = (z_h − z_n)/(y_h − y_n) − d (y_h + y_n), with y_n = 0. Then
    v_y = sign(y_d − y_h) √(−g/(2d)), t_d = (y_d − y_h)/v_y, v_x = (x_d − x_h)/t_d,
    v_z = (r − z_h)/t_d + g t_d/2. In a vacuum the ball then lands exactly on the target.

    It needs d < 0 (the path bends down) and the net between the hit and the target
    (y_h y_d < 0); other balls are flagged ``PLAN_INFEASIBLE`` with v = 0 and t_flight = 0.
    Whether z_n clears the net is not checked here.

    Args:
        hit_point: ball centre at the stroke, (N, 3) m.
        target: landing point (x_d, y_d), (N, 2) m; the landing height is z_d = r.
        net_height: (N,) m (or a scalar), centre height z_n at y = 0.
        params: ball parameters (g, r).

    Returns:
        A :class:`Plan`; ``plan.v`` is v₁ (docs/architecture.md's ``v1 = plan_parabolic(...)``).

    Raises:
        ValueError: bad shapes or non-finite inputs.
    """
    hit, tgt, z_n = _plan_inputs(hit_point, target, net_height)
    v, ok, t_d = _vacuum_velocity(hit, np.column_stack([tgt, z_n]), None, params)
    ok &= hit[:, 1] * tgt[:, 1] < 0.0
    issue = np.where(ok, CommandIssue.OK, CommandIssue.PLAN_INFEASIBLE).astype(np.int8)
    return Plan(
        v=np.where(ok[:, None], v, 0.0),
        feasible=ok,
        t_flight=np.where(ok, t_d, 0.0),
        issue=issue,
        iterations=np.zeros(hit.shape[0], dtype=np.int64),
    )


def plan_aerodynamic(
    hit_point: ArrayLike,
    target: ArrayLike,
    net_height: ArrayLike,
    spin_after: ArrayLike | SpinOf,
    params: BallParams,
    *,
    v_init: ArrayLike | None = None,
    table: Table | None = None,
    dt: float = 0.008,
    tol: float = 1e-4,
    max_iter: int = 20,
) -> Plan:
    """The v₁ that lands on the target and crosses y = 0 at ``net_height`` under drag + Magnus.

    :func:`shoot` on all three components of v₁ with the ball spinning at ``spin_after`` in
    flight. Starts, each tried only on the balls that have not converged yet: ``v_init`` if
    given; the drag-free parabola of :func:`plan_parabolic`; the parabolas aimed 0.4 and
    0.8 m beyond the target (drag makes the parabola land ~0.4 m short, docs/physics.md §3(c)).

    The spin the racket leaves depends on v₁. A caller that wants a consistent flight either
    iterates (plan, solve the racket, re-plan with the racket's residual spin) or, better,
    passes that dependence as a function: :func:`plan_stroke` does the latter.

    Args:
        hit_point: ball centre at the stroke, (N, 3) m.
        target: landing point (x_d, y_d), (N, 2) m (landing height r).
        net_height: (N,) m (or a scalar), centre height at y = 0.
        spin_after: (N, 3) rad/s, the spin of the return in flight, or a function
            ``spin_after(rows, v1)`` → (len(rows), 3) rad/s of it (see :func:`shoot`).
        params: ball parameters.
        v_init: (N, 3) m/s, initial guesses (e.g. the previous plan), or None.
        table: table geometry.
        dt: flight step, s (that of the flights the plan will be judged with).
        tol: m, on max(landing distance, |net-height error|); the default is 0.1 mm.
        max_iter: Newton iterations per ball and start.

    Returns:
        A :class:`Plan`. ``t_flight`` is the flight's landing time and ``iterations`` the
        Newton iterations over all starts tried. Balls that did not converge from any start
        are flagged ``PLAN_NOT_CONVERGED`` and keep the iterate of their first start (finite).

    Raises:
        ValueError: bad shapes or non-finite inputs.
    """
    hit, tgt, z_n = _plan_inputs(hit_point, target, net_height)
    n = hit.shape[0]
    if callable(spin_after):
        spin_of = spin_after
    else:
        (spin,) = broadcast_rows(n, spin_after=as_rows(spin_after, 3, "spin_after"))

        def spin_of(rows: NDArray[np.intp], v: FloatArray) -> FloatArray:
            return spin[rows]

    ahead = np.sign(tgt[:, 1] - hit[:, 1])
    starts: list[FloatArray] = []
    if v_init is not None:
        starts.append(broadcast_rows(n, v_init=as_rows(v_init, 3, "v_init"))[0])
    for shift in (0.0, *_RESTART_SHIFTS):
        beyond = tgt.copy()
        beyond[:, 1] += shift * ahead
        # An infeasible parabola (v = 0) makes shoot start from the target's own parabola or
        # flag the ball.
        starts.append(plan_parabolic(hit, beyond, z_n, params).v)

    v = np.zeros((n, 3))
    t_flight = np.zeros(n)
    converged = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=np.int64)
    todo = np.arange(n)
    for attempt, start in enumerate(starts):

        def spin_todo(
            rows: NDArray[np.intp], v: FloatArray, todo: NDArray[np.intp] = todo
        ) -> FloatArray:
            return spin_of(todo[rows], v)

        shot = shoot(
            hit[todo],
            start[todo],
            spin_todo,
            tgt[todo],
            params,
            net_height=z_n[todo],
            table=table,
            dt=dt,
            tol=tol,
            max_iter=max_iter,
        )
        keep = shot.converged | (attempt == 0)
        v[todo[keep]] = shot.v[keep]
        t_flight[todo[keep]] = shot.t_flight[keep]
        converged[todo] = shot.converged
        iterations[todo] += shot.iterations
        todo = todo[~shot.converged]
        if todo.size == 0:
            break
    issue = np.where(converged, CommandIssue.OK, CommandIssue.PLAN_NOT_CONVERGED)
    return Plan(
        v=v,
        feasible=converged,
        t_flight=t_flight,
        issue=issue.astype(np.int8),
        iterations=iterations,
    )


def command_for_plan(
    v0: ArrayLike,
    w0: ArrayLike,
    plan: Plan,
    params: BallParams,
    *,
    solver: SolverName | None = None,
    w1_desired: ArrayLike | None = None,
    max_speed: float = 10.0,
    method: SolverName | None = None,
) -> RacketCommand:
    """:func:`~spinback.control.inverse.solve_racket` for a :class:`Plan`, its flags carried.

    Balls whose plan is not feasible keep the plan's issue (``PLAN_INFEASIBLE``,
    ``PLAN_NOT_CONVERGED``), which takes precedence over the racket's own; their command is
    still the finite solution for ``plan.v`` (0 for an infeasible parabola).

    Args:
        v0: incoming velocity at the hitting point, (N, 3) m/s.
        w0: incoming spin, (N, 3) rad/s.
        plan: the planned outgoing velocities (N balls).
        params: racket parameters.
        solver: ``"minnorm"`` (None: the default) or ``"quadratic"``.
        w1_desired: (N, 3) rad/s or None (zero).
        max_speed: m/s.
        method: the deprecated name of ``solver`` (a ``DeprecationWarning``).

    Returns:
        A :class:`~spinback.control.types.RacketCommand`.

    Raises:
        ValueError: as :func:`~spinback.control.inverse.solve_racket`.
        TypeError: both ``solver`` and ``method`` are given.
    """
    solver = solver_keyword(solver, method, "command_for_plan")
    cmd = solve_racket(
        v0, w0, plan.v, params, w1_desired=w1_desired, solver=solver, max_speed=max_speed
    )
    plan_bad = ~np.asarray(plan.feasible, dtype=bool)
    issue = np.where(plan_bad, plan.issue, cmd.issue).astype(np.int8)
    return RacketCommand(
        velocity=cmd.velocity,
        normal=cmd.normal,
        alpha=cmd.alpha,
        beta=cmd.beta,
        feasible=issue == CommandIssue.OK,
        issue=issue,
        planned_v=cmd.planned_v,
        residual_spin=cmd.residual_spin,
    )


def plan_stroke(
    p_hit: ArrayLike,
    v0: ArrayLike,
    w0: ArrayLike,
    target: ArrayLike,
    net_height: ArrayLike,
    params: BallParams,
    *,
    planner: PlannerName = "aerodynamic",
    solver: SolverName = "minnorm",
    w1_desired: ArrayLike | None = None,
    max_speed: float = 10.0,
    table: Table | None = None,
    dt: float = 0.008,
    tol: float = 1e-4,
) -> RacketCommand:
    """The racket command that returns each ball to its target (plan, then solve the racket).

    ``"parabolic"``: the paper's drag-free plan and one racket solve. ``"aerodynamic"``: the
    racket always leaves some spin (its component along Δv is beyond reach), the spin bends
    the return, and it depends on v₁. So the plan is solved together with it: the shooting
    of :func:`plan_aerodynamic` flies each trial v₁ with the residual spin the racket solver
    gives for that v₁ (the racket solve is closed form), and the dependence enters the
    Jacobian. This is the fixed point "plan, solve, re-plan with the residual spin" solved
    by Newton instead of by iteration, which contracts slowly for large spins (a factor ~3
    per round at 300 rad/s). The command's own outgoing state (v₁ and the residual spin of
    ``racket_rebound``) is then flown once more: a ball that misses the target or the net
    height by more than max(``tol``, 1 mm) is flagged ``PLAN_NOT_CONVERGED``.

    Args:
        p_hit: ball centre at the stroke, (N, 3) m.
        v0: incoming velocity there, (N, 3) m/s.
        w0: incoming spin (truth or estimate), (N, 3) rad/s.
        target: landing point (x, y), (N, 2) m.
        net_height: (N,) m (or a scalar), centre height where the return crosses y = 0.
        params: ball and racket parameters.
        planner: ``"aerodynamic"`` or ``"parabolic"``.
        solver: the racket solver, ``"minnorm"`` or ``"quadratic"``.
        w1_desired: (N, 3) rad/s, the outgoing spin asked of the racket (default 0).
        max_speed: m/s, the racket speed limit (flagged ``TOO_FAST`` beyond).
        table: table geometry.
        dt: flight step of the plan, s.
        tol: m, shooting tolerance of the aerodynamic plan.

    Returns:
        A :class:`~spinback.control.types.RacketCommand`; plan failures are flagged
        ``PLAN_INFEASIBLE`` or ``PLAN_NOT_CONVERGED`` and take precedence over racket flags.

    Raises:
        ValueError: bad shapes, non-finite inputs, an unknown planner or solver.
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    hit, tgt, z_n = _plan_inputs(p_hit, target, net_height)
    n = hit.shape[0]
    v0_a, w0_a = broadcast_rows(n, v0=as_rows(v0, 3, "v0"), w0=as_rows(w0, 3, "w0"))
    w1_a = (
        None
        if w1_desired is None
        else broadcast_rows(n, w1_desired=as_rows(w1_desired, 3, "w1"))[0]
    )

    def solve(plan_or_v: Plan | FloatArray, rows: NDArray[np.intp]) -> RacketCommand:
        w1 = None if w1_a is None else w1_a[rows]
        if isinstance(plan_or_v, Plan):
            return command_for_plan(
                v0_a[rows],
                w0_a[rows],
                plan_or_v,
                params,
                solver=solver,
                w1_desired=w1,
                max_speed=max_speed,
            )
        return solve_racket(
            v0_a[rows],
            w0_a[rows],
            plan_or_v,
            params,
            w1_desired=w1,
            solver=solver,
            max_speed=max_speed,
        )

    everyone = np.arange(n)
    if planner == "parabolic":
        return solve(plan_parabolic(hit, tgt, z_n, params), everyone)

    def residual_spin(rows: NDArray[np.intp], v1: FloatArray) -> FloatArray:
        return solve(v1, rows).residual_spin

    plan = plan_aerodynamic(hit, tgt, z_n, residual_spin, params, table=table, dt=dt, tol=tol)
    cmd = solve(plan, everyone)
    # Fly what the racket actually sends: v₁ with the spin it leaves.
    check = shoot(
        hit,
        cmd.planned_v,
        cmd.residual_spin,
        tgt,
        params,
        net_height=z_n,
        table=table,
        dt=dt,
        tol=max(tol, _STROKE_TOL),
        max_iter=0,
    )
    issue = cmd.issue.copy()
    issue[~check.converged & (issue == CommandIssue.OK)] = CommandIssue.PLAN_NOT_CONVERGED
    return dataclasses.replace(cmd, issue=issue, feasible=issue == CommandIssue.OK)
