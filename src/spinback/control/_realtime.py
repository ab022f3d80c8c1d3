"""Compiled single-ball paths of the stroke controller (numba): fit, flight to the plane, plan.

The batched code (:mod:`spinback.control.estimate`, :mod:`~spinback.control.planner`,
:mod:`~spinback.control.inverse`) costs milliseconds for one ball, nearly all of it numpy
overhead on arrays of one row. This module holds the same algorithms for one ball, compiled:

* the trajectory fit: the MAP objective of ``estimate.py`` (position residuals weighted by
  1/σ_axis at the frames kept, the spin prior ω/σ_ω), its Levenberg-Marquardt step, damping,
  convergence test (the Gauss-Newton decrement), covariance and outlier rule (5 robust σ), and
  the grid model for frames on the camera grid or the interpolated model for other stamps.
  What differs is the start: the controller's running estimate (warm), not the staged cold
  start; so the answer agrees with the batched fit to the fit's tolerance, not bit for bit;
* the flight of the fitted state through the bounce to the hitting plane and the linear
  propagation of the fit's covariance to the hit (``estimate_hit_state``);
* ``plan_stroke(planner="aerodynamic", solver="minnorm")``: the parabola starts, Newton
  shooting in aim coordinates with its step limits and damping, the racket's residual spin
  inside the shooting, the minimum-norm racket and the final check flight.

Every flight is :func:`spinback.physics._kernel.fly_one`, the flight kernel's step and event
code for one ball, so that a model position or a landing point is the batched code's for the
same state, to the last bit.

Data layout (preallocated by :class:`RealtimeBuffers`; nothing here allocates per frame except
the flight kernel's own block scratch): ``frames`` (cap, 4) holds x, y, z, t of each frame (t
since the first frame), ``used`` (cap,) uint8 marks the frames in the fit. ``cf`` and ``cp``
hold the fit's and the planner's settings in the slots ``CF_*`` and ``CP_*``; ``c_fit``,
``c_hit`` and ``c_plan`` are flight constants (:func:`~spinback.physics._kernel.flight_constants`)
of the fit's net-free table, of the hit flight and of the planner's flights.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from spinback.physics._kernel import (
    C_NET_HALF_SPAN,
    C_NET_TOP,
    C_R,
    C_Y_STOP,
    N_OUT_FLOAT,
    N_OUT_INT,
    OB_NET_P,
    OB_NET_T,
    OB_P,
    OB_T,
    OB_V,
    OB_W,
    OI_NET,
    OI_STATUS,
    fly_one,
    fly_serial,
)
from spinback.physics._status import FlightStatus

__all__ = [
    "CF_SIZE",
    "CP_SIZE",
    "RealtimeBuffers",
    "decide_fit",
    "decide_frame",
    "frame_step",
    "hit_flight",
    "plan_stroke_one",
    "rereference",
]

FloatArray = NDArray[np.float64]

#: s, the longest flight to the hitting plane (``estimate_hit_state``'s: fly's default t_max).
HIT_T_MAX = 2.0

# Slots of the fit settings ``cf``.
CF_OBS_DT = 0  #: s, the camera grid step (frames at k·obs_dt use the grid model)
CF_DT = 1  #: s, the model's integration step obs_dt / substeps
CF_SUB = 2  #: substeps per grid step
CF_SIGMA = 3  #: 3 slots: σ_x, σ_y, σ_z of a position, m
CF_PRIOR = 6  #: 1/σ_ω of the spin prior (0: none)
CF_LAMBDA = 7  #: initial Marquardt damping
CF_TOL = 8  #: decrement tolerance
CF_MAX_ITER = 9  #: Levenberg-Marquardt iterations of a decision's fit
CF_MAX_SPEED = 10  #: m/s, bound on |v| components of an iterate
CF_MAX_SPIN = 11  #: rad/s, bound on |ω| components of an iterate
CF_OUTLIER = 12  #: robust σ beyond which a frame is dropped at a decision (0: none)
CF_MIN_POINTS = 13  #: frames below which there is no fit
CF_R = 14  #: ball radius, m
CF_KD = 15  #: drag factor (the initial guess's spin)
CF_KM = 16  #: Magnus factor
CF_G = 17  #: gravity, m/s²
CF_HIT_STEPS = 18  #: steps of the flight to the hitting plane (its t_max / dt)
CF_GATE = 19  #: Mahalanobis distance beyond which a new frame is an outlier
CF_GATE_FLOOR = 20  #: m, ... and only if it is also this far from the prediction
CF_SIZE = 21

# Slots of the planner settings ``cp``.
CP_KV = 0  #: racket tangential restitution k_v
CP_ER = 1  #: racket normal restitution e_r
CP_KW = 2  #: k_w
CP_R = 3  #: ball radius, m
CP_GAIN = 4  #: spin gain c = k_w r / k_v, 1/m
CP_G = 5  #: gravity, m/s²
CP_MAX_RACKET = 6  #: m/s, the robot's racket speed limit
CP_DT = 7  #: s, flight step of the plan
CP_STEPS = 8  #: steps of a planned flight (its t_max / dt)
CP_TOL = 9  #: m, shooting tolerance
CP_MAX_ITER = 10  #: Newton iterations per start
CP_CHECK_TOL = 11  #: m, tolerance of the final check flight
CP_TARGET = 12  #: 2 slots: landing target x, y, m
CP_NET = 14  #: m, net-pass height
CP_SIZE = 15

# Outputs of ``decide_fit`` (float slots of ``out``).
OUT_T = 0  #: s, time of the hit since the first frame
OUT_P = 1  #: 3 slots
OUT_V = 4  #: 3 slots
OUT_W = 7  #: 3 slots
OUT_COST = 10  #: the fit's final cost (χ²/2)
OUT_SIZE = 11

_PLANE = int(FlightStatus.PLANE)
_LANDED = int(FlightStatus.LANDED)
_NET = int(FlightStatus.NET)
_TIMEOUT = int(FlightStatus.TIMEOUT)
_DIVERGED = int(FlightStatus.DIVERGED)

# The batched code's constants, repeated (the tests compare the two paths).
_FD_STEP = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-3, 1e-3, 1e-3])
_EVENT_MARGIN = 0.01  # m, estimate._EVENT_MARGIN
_MAX_POSITION = 10.0  # m, estimate._MAX_POSITION
_LAMBDA_STALL = 1e6  # estimate._LAMBDA_STALL
_AIM_STEP = 1e-6  # m, planner._FD_STEP
_MAX_AIM_STEP = 1.0  # m, planner._MAX_STEP
_MAX_DV = 3.0  # m/s, planner._MAX_DV
_MIN_DAMPING = 1e-4  # planner._MIN_DAMPING
_SPEED_LIMIT = 40.0  # m/s, planner._SPEED_LIMIT
_RESTART_SHIFTS = (0.0, 0.4, 0.8)  # m: the target's parabola, then planner._RESTART_SHIFTS
_DEGENERATE_DV = 1e-9  # m/s, inverse._DEGENERATE_DV
_GRID_TOL = 1e-9  # a stamp within this many grid steps of k·obs_dt is on the grid
_N_FLIGHTS = 10  # flights per batch: the base state and its 9 perturbations
_FRAME_TRIALS = 3  # trial flights per iteration of a frame (the damping climbs on next frame)
_NO_LIMIT = 1 << 30
# A fit whose reduced χ² is at most this explains its frames (estimate._ACCEPT_CHI2).
_ACCEPT_CHI2 = 4.0
_PIVOTS = 630  # scratch slots of an LU factorisation's row swaps (at most 9)
_BLOCK_FROM = 7  # flights from which the kernel's block beats its scalar loop (measured)

# Issues of a command (CommandIssue values, repeated: numba folds them as constants).
_OK, _PLAN_NOT_CONVERGED, _TOO_FAST, _FACES_AWAY, _DEGENERATE = 0, 2, 3, 4, 5

_jit = numba.njit(cache=True, fastmath=False, error_model="numpy")


class RealtimeBuffers(NamedTuple):
    """Every array the compiled paths work in, allocated once per controller (a named tuple:
    numba takes it whole and reads its fields by name).

    Attributes:
        frames: (cap, 4) x, y, z (m) and t (s since the first frame) of each frame.
        used: (cap,) uint8, 1 for the frames in the fit.
        theta: (9,) the fitted state (p, v, ω) at the first frame.
        cov: (9, 9) its covariance at the last Jacobian.
        hit_cov: (10, 10) the hit's covariance (t, p, v, ω) at a decision.
        pos: (10, cap, 3) model positions of a batch of flights at the frames.
        jac: (cap, 3, 9) the weighted Jacobian of the position residuals.
        fl_state, fl_ob, fl_oi, fl_rec: state, outputs and recorded positions of a batch of
            flights (the arguments of the flight kernel).
        scratch: (640,) float scratch of the small solves and the planner.
        zmin: (10,) the lowest modelled z of each flight of a batch.
        steps: (1,) the steps of the last model flights (their end is at steps·dt).
        out: (OUT_SIZE,) float outputs.
        command: (16,) the planner's outputs (velocity 3, normal 3, α, β, planned v₁ 3,
            residual spin 3, issue, iterations).
    """

    frames: FloatArray
    used: NDArray[np.uint8]
    theta: FloatArray
    cov: FloatArray
    hit_cov: FloatArray
    pos: FloatArray
    jac: FloatArray
    fl_state: FloatArray
    fl_ob: FloatArray
    fl_oi: NDArray[np.int32]
    fl_rec: FloatArray
    scratch: FloatArray
    zmin: FloatArray
    steps: NDArray[np.int64]
    out: FloatArray
    command: FloatArray

    @classmethod
    def allocate(cls, capacity: int, record: int) -> RealtimeBuffers:
        """Buffers for up to ``capacity`` frames and flights of up to ``record`` grid points."""
        return cls(
            frames=np.zeros((capacity, 4)),
            used=np.zeros(capacity, dtype=np.uint8),
            theta=np.zeros(9),
            cov=np.zeros((9, 9)),
            hit_cov=np.zeros((10, 10)),
            pos=np.zeros((_N_FLIGHTS, capacity, 3)),
            jac=np.zeros((capacity, 3, 9)),
            fl_state=np.zeros((_N_FLIGHTS, 9)),
            fl_ob=np.zeros((_N_FLIGHTS, N_OUT_FLOAT)),
            fl_oi=np.zeros((_N_FLIGHTS, N_OUT_INT), dtype=np.int32),
            fl_rec=np.zeros((_N_FLIGHTS, max(record, 2), 3)),
            scratch=np.zeros(640),
            zmin=np.zeros(_N_FLIGHTS),
            steps=np.zeros(1, dtype=np.int64),
            out=np.zeros(OUT_SIZE),
            command=np.zeros(16),
        )


# --------------------------------------------------------------------------------------------
# Small dense linear algebra (in place, no allocation)
# --------------------------------------------------------------------------------------------


@_jit
def _lu_factor(a, n, lu, piv):
    """LU factors of the n×n ``a`` with partial pivoting → ``lu`` (L below the diagonal, unit
    diagonal implied) and the row swaps ``piv`` (float, a row index each); ``a`` is kept."""
    for i in range(n):
        for j in range(n):
            lu[i, j] = a[i, j]
    for k in range(n):
        p = k
        big = abs(lu[k, k])
        for i in range(k + 1, n):
            if abs(lu[i, k]) > big:
                big = abs(lu[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                lu[k, j], lu[p, j] = lu[p, j], lu[k, j]
        for i in range(k + 1, n):
            f = lu[i, k] / lu[k, k]
            lu[i, k] = f
            for j in range(k + 1, n):
                lu[i, j] -= f * lu[k, j]


@_jit
def _lu_apply(lu, piv, b, n, x):
    """x = a⁻¹ b from :func:`_lu_factor`'s factors of a: every row swap, then the forward
    and back substitutions. Each entry of x gets the operations, in the order, that one
    elimination of [a | b] would give it (its multipliers travel with its row), so the
    numbers are that elimination's."""
    for i in range(n):
        x[i] = b[i]
    for k in range(n):
        p = int(piv[k])
        if p != k:
            x[k], x[p] = x[p], x[k]
    for k in range(n):
        for i in range(k + 1, n):
            x[i] -= lu[i, k] * x[k]
    for k in range(n - 1, -1, -1):
        s = x[k]
        for j in range(k + 1, n):
            s -= lu[k, j] * x[j]
        x[k] = s / lu[k, k]


@_jit
def _lu_solve(a, b, n, x, lu, piv):
    """x = a⁻¹ b for one n×n system by Gaussian elimination with partial pivoting.

    ``a`` is left as it is (``lu`` (n, n) holds the factors, ``piv`` (n,) the swaps); a zero
    pivot gives non-finite x, as LAPACK's solve would fail there.
    """
    _lu_factor(a, n, lu, piv)
    _lu_apply(lu, piv, b, n, x)


@_jit
def _jacobi(a, n, s):
    """s = 1/√diag(a) (1 where the diagonal is not positive): ``estimate._jacobi_scale``."""
    for i in range(n):
        d = a[i, i]
        s[i] = 1.0 / math.sqrt(d if d > 0.0 else 1.0)


@_jit
def _inverse9(a, out, unit, lu, s, col, x, piv):
    """out = a⁻¹ for a symmetric 9×9 a, Jacobi-scaled, 1e-14 jitter (``estimate._inverse``):
    one factorisation, nine solves."""
    _jacobi(a, 9, s)
    for i in range(9):
        for j in range(9):
            unit[i, j] = a[i, j] * s[i] * s[j]
        unit[i, i] += 1e-14
    _lu_factor(unit, 9, lu, piv)
    for j in range(9):
        for i in range(9):
            col[i] = 1.0 if i == j else 0.0
        _lu_apply(lu, piv, col, 9, x)
        for i in range(9):
            out[i, j] = x[i] * s[i] * s[j]


@_jit
def _solve_damped(jtj, g, lam, step, unit, lu, s, rhs, x, piv):
    """The Marquardt step −(JᵀJ + λ diag JᵀJ)⁻¹ g in scaled form (``estimate._solve_damped``)."""
    _jacobi(jtj, 9, s)
    for i in range(9):
        for j in range(9):
            unit[i, j] = jtj[i, j] * s[i] * s[j]
        unit[i, i] += lam + 1e-14
        rhs[i] = g[i] * s[i]
    _lu_solve(unit, rhs, 9, x, lu, piv)
    for i in range(9):
        step[i] = -s[i] * x[i]


# --------------------------------------------------------------------------------------------
# Flights
# --------------------------------------------------------------------------------------------


@_jit
def _fly(m, c, stop_on_table, dt, n_steps, n_record, fs, ob, oi, rec):
    """The first m states of ``fs`` flown as ``fly`` would (outputs zeroed first).

    A few balls go one at a time through the kernel's scalar loop (``fly_one``), a batch
    (a Jacobian's 7 or 8 flights) through its block (``fly_serial``), whose vectorised loop
    then pays for itself; both give the same numbers.
    """
    for i in range(m):
        for j in range(ob.shape[1]):
            ob[i, j] = 0.0
        for j in range(oi.shape[1]):
            oi[i, j] = 0
    if m >= _BLOCK_FROM:
        fly_serial(fs[:m], c, stop_on_table, dt, n_steps, n_record, ob[:m], oi[:m], rec[:m])
    else:
        for i in range(m):
            fly_one(i, fs, c, stop_on_table, dt, n_steps, n_record, ob, oi, rec)


@_jit
def _on_grid(frames, used, span, obs_dt):
    """Every frame in the fit up to ``span`` is stamped k·obs_dt (``estimate._grid_columns``)."""
    for k in range(span + 1):
        if used[k]:
            u = frames[k, 3] / obs_dt
            if abs(u - np.rint(u)) > _GRID_TOL:
                return False
    return True


@_jit
def _last_used(used, span):
    for k in range(span, -1, -1):
        if used[k]:
            return k
    return -1


@_jit
def _model(row, m, frames, span, grid, cf, c, b):
    """Model positions of the m states ``b.fl_state[row:row+m]`` at frames 0..span →
    ``b.pos[row:row+m]``, and each flight's lowest modelled z → ``b.zmin``.

    Grid: one flight on the grid k·dt to the column of frame ``span``, sampled at each frame's
    column, its lowest z over every column (``estimate._model_positions``). Otherwise the
    flight on the grid of dt, linearly interpolated at each stamp (``estimate.positions_at``).
    """
    obs_dt, dt = cf[CF_OBS_DT], cf[CF_DT]
    sub = int(cf[CF_SUB])
    hi = row + m
    fs, ob, oi, rec, pos = b.fl_state[row:hi], b.fl_ob[row:hi], b.fl_oi[row:hi], b.fl_rec, b.pos
    rec = rec[row:hi]
    if grid:
        width = int(np.rint(frames[span, 3] / obs_dt)) + 1
        n_rec = (width - 1) * sub + 1
        t_max = (n_rec - 1) * dt
        n_steps = math.ceil(t_max / dt - 1e-9)
        _fly(m, c, False, dt, n_steps, n_rec, fs, ob, oi, rec)
        b.steps[0] = n_steps
        for i in range(m):
            z = math.inf
            for j in range(width):
                z = min(z, rec[i, j * sub, 2])
            b.zmin[row + i] = z
        for k in range(span + 1):
            j = int(np.rint(frames[k, 3] / obs_dt)) * sub
            for i in range(m):
                for a in range(3):
                    pos[row + i, k, a] = rec[i, j, a]
        return
    t_end = frames[span, 3]
    n_steps = max(1, math.ceil(t_end / dt - 1e-9) + 1)
    n_kernel = math.ceil(n_steps * dt / dt - 1e-9)
    _fly(m, c, False, dt, n_kernel, n_steps + 1, fs, ob, oi, rec)
    b.steps[0] = n_kernel
    for i in range(m):
        b.zmin[row + i] = math.inf
    for k in range(span + 1):
        u = frames[k, 3] / dt
        j = min(max(math.floor(u), 0), n_steps - 1)
        f = u - j
        for i in range(m):
            for a in range(3):
                pos[row + i, k, a] = rec[i, j, a] * (1.0 - f) + rec[i, j + 1, a] * f
            b.zmin[row + i] = min(b.zmin[row + i], pos[row + i, k, 2])


@_jit
def _clip(theta, cf):
    """The state kept where the flight model is defined (``estimate._clip``), in place."""
    vmax, wmax = cf[CF_MAX_SPEED], cf[CF_MAX_SPIN]
    for j in range(3):
        theta[j] = min(max(theta[j], -_MAX_POSITION), _MAX_POSITION)
        theta[3 + j] = min(max(theta[3 + j], -vmax), vmax)
        theta[6 + j] = min(max(theta[6 + j], -wmax), wmax)


@_jit
def _cost(row, frames, used, span, theta, cf, pos):
    """½ Σ weighted residual² of the model positions ``pos[row]`` plus the spin prior."""
    total = 0.0
    for k in range(span + 1):
        if used[k]:
            for a in range(3):
                e = (pos[row, k, a] - frames[k, a]) / cf[CF_SIGMA + a]
                total += e * e
    prior = cf[CF_PRIOR]
    for a in range(3):
        e = theta[6 + a] * prior
        total += e * e
    return 0.5 * total


@_jit
def _evaluate(row, theta, frames, used, span, grid, cf, c, b):
    """The cost at θ; its model positions go to ``b.pos[row]``."""
    for j in range(9):
        b.fl_state[row, j] = theta[j]
    _model(row, 1, frames, span, grid, cf, c, b)
    return _cost(row, frames, used, span, theta, cf, b.pos)


@_jit
def _load_perturbed(fs, theta):
    """Rows of ``fs``: θ (row 0) and θ + one forward-difference step per parameter (rows
    :func:`_fd_row`)."""
    for i in range(_N_FLIGHTS):
        for q in range(9):
            fs[i, q] = theta[q]
    for j in range(9):
        fs[_fd_row(j), j] += _FD_STEP[j]


@_jit
def _fd_row(j):
    """The flight row of the perturbation of θ_j: v and ω (j = 3..8) in rows 1..6, then z₀
    (row 7), x₀ and y₀ (rows 8, 9), so that the flights a Jacobian needs are one block: 7
    in free flight, 8 near the table (:func:`_jacobian`)."""
    return j - 2 if j >= 3 else (7 if j == 2 else j + 8)


@_jit
def _jacobian(theta, frames, used, span, grid, cf, c, b, near_hint):
    """Model at θ (``b.pos[0]``) and the weighted Jacobian of the residuals in ``b.jac``.

    Forward differences with the batched fit's steps, in one kernel call. The p₀ columns are
    the identity unless the model comes within 1 cm of the table plane
    (``estimate._Problem.jacobian``). Near it, only the z₀ column is flown (with the others
    when ``near_hint`` says so, after them when the base flight shows it): the fit's flight
    is the same under a horizontal shift of its start (the fit's table has no net; its edges
    matter only to a bounce within a step of them, where no difference quotient holds), so
    the x₀ and y₀ columns are the identity there too, exactly, where the batched fit's
    quotients give it to ~1e-10. Returns whether z₀ was needed.
    """
    fs, pos, jac = b.fl_state, b.pos, b.jac
    _load_perturbed(fs, theta)
    _model(0, 8 if near_hint else 7, frames, span, grid, cf, c, b)
    near = b.zmin[0] < cf[CF_R] + _EVENT_MARGIN
    if near and not near_hint:
        _model(7, 1, frames, span, grid, cf, c, b)
    for k in range(span + 1):
        for a in range(3):
            w = (1.0 / cf[CF_SIGMA + a]) if used[k] else 0.0
            for j in range(9):
                if j < 2 or (j == 2 and not near):
                    jac[k, a, j] = w if j == a else 0.0
                else:
                    jac[k, a, j] = (pos[_fd_row(j), k, a] - pos[0, k, a]) / _FD_STEP[j] * w
    return near


@_jit
def _normal_equations(frames, used, span, theta, cf, b, jtj, g):
    """JᵀJ (9, 9) and the gradient Jᵀr (9,) from ``b.jac`` and the residuals at ``b.pos[0]``."""
    jac, pos = b.jac, b.pos
    for i in range(9):
        g[i] = 0.0
        for j in range(9):
            jtj[i, j] = 0.0
    for k in range(span + 1):
        if not used[k]:
            continue
        for a in range(3):
            r = (pos[0, k, a] - frames[k, a]) / cf[CF_SIGMA + a]
            for i in range(9):
                ji = jac[k, a, i]
                g[i] += ji * r
                for j in range(i, 9):
                    jtj[i, j] += ji * jac[k, a, j]
    for i in range(9):
        for j in range(i):
            jtj[i, j] = jtj[j, i]
    prior = cf[CF_PRIOR]
    for a in range(3):
        jtj[6 + a, 6 + a] += prior * prior
        g[6 + a] += prior * (theta[6 + a] * prior)


@_jit
def _keep_trial(span, b):
    """The trial flight (row 1) becomes θ's (row 0): positions, lowest z, end state."""
    for k in range(span + 1):
        for a in range(3):
            b.pos[0, k, a] = b.pos[1, k, a]
    b.zmin[0] = b.zmin[1]
    for j in range(b.fl_ob.shape[1]):
        b.fl_ob[0, j] = b.fl_ob[1, j]
    for j in range(b.fl_oi.shape[1]):
        b.fl_oi[0, j] = b.fl_oi[1, j]


@_jit
def _lm(theta, cost, lam, iterations, trials, jac_ready, frames, used, span, grid, cf, c, b):
    """Up to ``iterations`` Levenberg-Marquardt iterations from θ (in place, clipped first).

    The iteration of ``estimate._levenberg_marquardt`` for one ball, with at most ``trials``
    trial flights in all (a frame's budget; the damping climbs on at the next call). ``cost``
    is the cost at θ with row 0 of the flight buffers its model (NaN: evaluate both);
    ``jac_ready``: ``b.jac`` already holds the Jacobian at θ. Afterwards row 0 holds the
    model of the final θ (positions, lowest z, end state) and ``b.cov`` the covariance at the
    last Jacobian.

    Returns:
        (cost, λ, converged, Jacobians evaluated, the last Jacobian's flights are those of
        the final θ (rows 1..7 intact), its p₀ columns were flown).
    """
    sc = b.scratch
    jtj = sc[0:81].reshape((9, 9))
    cov = b.cov
    g, step, trial = sc[81:90], sc[90:99], sc[99:108]
    unit, lu = sc[108:189].reshape((9, 9)), sc[189:270].reshape((9, 9))
    s, rhs, x = sc[270:279], sc[279:288], sc[288:297]
    piv = sc[_PIVOTS : _PIVOTS + 9]
    _clip(theta, cf)
    if not math.isfinite(cost):
        cost = _evaluate(0, theta, frames, used, span, grid, cf, c, b)
        jac_ready = False
    converged = False
    fresh = jac_ready
    near = b.zmin[0] < cf[CF_R] + _EVENT_MARGIN
    done = 0
    tried = 0
    for it in range(iterations):
        if tried >= trials:
            break
        done += 1
        if it > 0 or not jac_ready:
            near = b.zmin[0] < cf[CF_R] + _EVENT_MARGIN
            near = _jacobian(theta, frames, used, span, grid, cf, c, b, near)
        fresh = True
        _normal_equations(frames, used, span, theta, cf, b, jtj, g)
        _inverse9(jtj, cov, unit, lu, s, rhs, x, piv)
        dec = 0.0
        for i in range(9):
            for j in range(9):
                dec += g[i] * cov[i, j] * g[j]
        if 0.5 * dec <= cf[CF_TOL]:
            converged = True
            break
        while tried < trials:
            tried += 1
            _solve_damped(jtj, g, lam, step, unit, lu, s, rhs, x, piv)
            for i in range(9):
                trial[i] = theta[i] + step[i]
            _clip(trial, cf)
            new = _evaluate(1, trial, frames, used, span, grid, cf, c, b)
            fresh = False
            if new < cost:
                for i in range(9):
                    theta[i] = trial[i]
                _keep_trial(span, b)
                cost = new
                lam = max(lam / 10.0, 1e-15)
                break
            lam *= 10.0
            if lam > _LAMBDA_STALL:
                converged = True
                break
        if converged:
            break
    return cost, lam, converged, done, fresh, near


@_jit
def fresh_fit(theta, frames, used, span, grid, cf, c, b):
    """:func:`_lm` from θ with fresh damping and the whole iteration budget of ``cf``: a
    fit from a new start, as the batched fit runs each of its stages."""
    return _lm(
        theta,
        math.nan,
        cf[CF_LAMBDA],
        int(cf[CF_MAX_ITER]),
        _NO_LIMIT,
        False,
        frames,
        used,
        span,
        grid,
        cf,
        c,
        b,
    )


def fit_settings(fit, params, obs_dt, iterations):
    """The fit's settings ``cf`` (slots ``CF_*``) from a ``FitConfig`` and ``BallParams``:
    ``obs_dt`` s the camera grid, ``iterations`` the Levenberg-Marquardt budget of a fit; the
    flight to the hitting plane lasts at most :data:`HIT_T_MAX`. The gate slots stay 0."""
    dt = obs_dt / fit.substeps
    cf = np.zeros(CF_SIZE)
    cf[CF_OBS_DT] = obs_dt
    cf[CF_DT] = dt
    cf[CF_SUB] = fit.substeps
    cf[CF_SIGMA : CF_SIGMA + 3] = fit.position_sigma
    cf[CF_PRIOR] = 0.0 if fit.spin_sigma is None else 1.0 / fit.spin_sigma
    cf[CF_LAMBDA] = fit.lambda_init
    cf[CF_TOL] = fit.decrement_tolerance
    cf[CF_MAX_ITER] = iterations
    cf[CF_MAX_SPEED] = fit.max_speed
    cf[CF_MAX_SPIN] = fit.max_spin
    cf[CF_OUTLIER] = 0.0 if fit.outlier_sigma is None else fit.outlier_sigma
    cf[CF_MIN_POINTS] = fit.min_points
    cf[CF_R] = params.r
    cf[CF_KD] = params.k_d
    cf[CF_KM] = params.k_m
    cf[CF_G] = params.g
    cf[CF_HIT_STEPS] = math.ceil(HIT_T_MAX / dt - 1e-9)
    return cf


def record_length(cf, t_last):
    """Grid points the flight buffers hold for fits under ``cf`` (``fit_settings``) over
    frames up to ``t_last`` s: the longer of those frames and the flight to the hitting
    plane, at the model's step, plus the ends."""
    return max(int(cf[CF_HIT_STEPS]), math.ceil(t_last / cf[CF_DT])) + 4


@_jit
def _initial_guess(frames, used, span, cf, theta, sc):
    """θ from a quadratic fit in t per axis, with the spin that explains its curvature
    (``estimate._initial_guess``)."""
    gram = sc[0:9].reshape((3, 3))
    lu = sc[9:18].reshape((3, 3))
    rhs, x, coef = sc[18:21], sc[21:24], sc[24:33].reshape((3, 3))
    for i in range(3):
        for j in range(3):
            gram[i, j] = 0.0
    wsum, tsum = 0.0, 0.0
    for k in range(span + 1):
        if used[k]:
            t = frames[k, 3]
            bk = (1.0, t, t * t)
            for i in range(3):
                for j in range(3):
                    gram[i, j] += bk[i] * bk[j]
            wsum += 1.0
            tsum += t
    trace = gram[0, 0] + gram[1, 1] + gram[2, 2]
    ridge = 1e-12 * max(trace, 1.0)
    for i in range(3):
        gram[i, i] += ridge
    for a in range(3):
        for i in range(3):
            rhs[i] = 0.0
        for k in range(span + 1):
            if used[k]:
                t = frames[k, 3]
                rhs[0] += frames[k, a]
                rhs[1] += t * frames[k, a]
                rhs[2] += t * t * frames[k, a]
        _lu_solve(gram, rhs, 3, x, lu, sc[_PIVOTS : _PIVOTS + 3])
        for i in range(3):
            coef[i, a] = x[i]
    t_mid = tsum / max(wsum, 1.0)
    vx = coef[1, 0] + 2.0 * coef[2, 0] * t_mid
    vy = coef[1, 1] + 2.0 * coef[2, 1] * t_mid
    vz = coef[1, 2] + 2.0 * coef[2, 2] * t_mid
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    kd, km, g = cf[CF_KD], cf[CF_KM], cf[CF_G]
    ax = 2.0 * coef[2, 0] + kd * speed * vx
    ay = 2.0 * coef[2, 1] + kd * speed * vy
    az = 2.0 * coef[2, 2] + kd * speed * vz + g
    den = km * speed * speed
    w = ((vy * az - vz * ay) / den, (vz * ax - vx * az) / den, (vx * ay - vy * ax) / den)
    for a in range(3):
        theta[a] = coef[0, a]
        theta[3 + a] = coef[1, a]
        theta[6 + a] = w[a] if math.isfinite(w[a]) else 0.0


# --------------------------------------------------------------------------------------------
# One frame, one decision
# --------------------------------------------------------------------------------------------


@_jit
def _gate(frames, used, span, grid, theta, state, cf, c_fit, b):
    """Compare the new frame ``span`` with the prediction of θ (a fit of the earlier frames).

    Its Mahalanobis distance under the position noise plus the prediction's own uncertainty
    (the fit's covariance carried to the frame by the Jacobian) beyond ``cf[CF_GATE]``, when
    it is also farther than ``cf[CF_GATE_FLOOR]``, makes it an outlier (``used`` cleared).
    Leaves the Jacobian at θ over frames 0..span in ``b.jac`` and θ's model in row 0.

    Returns:
        (gated, the cost at θ).
    """
    sc = b.scratch
    _clip(theta, cf)
    _jacobian(theta, frames, used, span, grid, cf, c_fit, b, b.zmin[0] < cf[CF_R] + _EVENT_MARGIN)
    s_mat = sc[0:9].reshape((3, 3))
    lu = sc[9:18].reshape((3, 3))
    e, x = sc[18:21], sc[21:24]
    for a in range(3):
        e[a] = frames[span, a] - b.pos[0, span, a]
    for a in range(3):
        for q in range(3):
            acc = 0.0
            for i in range(9):
                ji = b.jac[span, a, i] * cf[CF_SIGMA + a]
                for j in range(9):
                    acc += ji * b.cov[i, j] * b.jac[span, q, j] * cf[CF_SIGMA + q]
            s_mat[a, q] = acc
        s_mat[a, a] += cf[CF_SIGMA + a] ** 2
    _lu_solve(s_mat, e, 3, x, lu, sc[_PIVOTS : _PIVOTS + 3])
    d2 = e[0] * x[0] + e[1] * x[1] + e[2] * x[2]
    dist = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
    state[2] = d2
    gated = (not math.isfinite(d2) or d2 > cf[CF_GATE] ** 2) and dist > cf[CF_GATE_FLOOR]
    if gated:
        used[span] = 0
        for a in range(3):
            for j in range(9):
                b.jac[span, a, j] = 0.0
    return gated, _cost(0, frames, used, span, theta, cf, b.pos)


@_jit
def _count(used, n):
    total = 0
    for k in range(n):
        total += used[k]
    return total


@_jit
def _vy(frames, used, span, b):
    """v_y of θ's model (row 0) between the last two frames in the fit."""
    last = _last_used(used, span)
    prev = _last_used(used, last - 1) if last > 0 else -1
    if prev < 0:
        return 0.0
    return (b.pos[0, last, 1] - b.pos[0, prev, 1]) / (frames[last, 3] - frames[prev, 3])


@_jit
def frame_step(frames, used, n, fitted, theta, state, cf, c_fit, c_hit, b, iterations):
    """Take frame n − 1 into the running fit: gate it, improve θ, fly θ to the hitting plane.

    With a fit (``fitted``) the new frame is gated (:func:`_gate`), then θ gets
    ``iterations`` Levenberg-Marquardt iterations, warm: the previous frame's θ and damping.
    Without a fit, once ``min_points`` frames are in, θ starts from the quadratic guess (and
    gets at least 3 iterations).

    Args:
        frames, used: the frame buffers; frame n − 1 is the new one (``used`` set by the caller).
        n: frames in the buffer.
        fitted: θ holds a fit of the earlier frames (and ``b.cov`` its covariance).
        theta: (9,) the fitted state, updated in place.
        state: (4,) λ, converged (0/1), the new frame's Mahalanobis distance², cost; updated.
        cf, c_fit, c_hit: settings and flight constants.
        b: the buffers.
        iterations: Levenberg-Marquardt iterations for this frame.

    Returns:
        (fitted, gated, hit status, t, v_y, frames in the fit): the status of θ's flight to
        the plane (0 without a fit) and the time it ends (at the plane when it gets there);
        v_y of the model between the last two frames in the fit.
    """
    span = n - 1
    n_used = _count(used, n)
    if n_used < int(cf[CF_MIN_POINTS]):
        return False, False, 0, 0.0, 0.0, n_used
    grid = _on_grid(frames, used, span, cf[CF_OBS_DT])
    gated = False
    cost = math.nan
    jac_ready = False
    if not fitted:
        _initial_guess(frames, used, span, cf, theta, b.scratch)
        state[0] = cf[CF_LAMBDA]
        iterations = max(iterations, 3)
    else:
        gated, cost = _gate(frames, used, span, grid, theta, state, cf, c_fit, b)
        jac_ready = True
        n_used -= 1 if gated else 0
    # A new frame starts with no more damping than a fresh fit: a kink of the model (the
    # bounce) can have raised it far, and carried on it would keep the running fit lagging.
    cost, lam, conv, _, _, _ = _lm(
        theta,
        cost,
        min(state[0], cf[CF_LAMBDA]),
        iterations,
        _FRAME_TRIALS * iterations,
        jac_ready,
        frames,
        used,
        span,
        grid,
        cf,
        c_fit,
        b,
    )
    state[0], state[1], state[3] = lam, 1.0 if conv else 0.0, cost
    vy = _vy(frames, used, span, b)
    status, t_end = _continue(theta, 1, cf, c_hit, b, frames[_last_used(used, span), 3])
    return True, gated, status, t_end, vy, n_used


@_jit
def hit_flight(theta, cf, c_hit, b):
    """Fly θ from the first frame through the bounce to the hitting plane: (status, t end).

    The end state is left in ``b.fl_ob[0]`` (``b.pos`` is not touched).
    """
    for j in range(9):
        b.fl_state[0, j] = theta[j]
    _fly(
        1, c_hit, False, cf[CF_DT], int(cf[CF_HIT_STEPS]), 0, b.fl_state, b.fl_ob, b.fl_oi, b.fl_rec
    )
    return int(b.fl_oi[0, OI_STATUS]), b.fl_ob[0, OB_T]


@_jit
def _continue(theta, m, cf, c_hit, b, t_seen):
    """The flights of rows 0..m−1 (θ and its perturbations, flown over the frames on the fit's
    table) continued to the hitting plane on the real table: (status, t end) of row 0.

    The same steps as flying from the first frame (``hit_flight``), so the same numbers,
    with one difference on purpose: up to the last frame the two tables differ only in the
    net, and a model that crosses y = 0 below the net top before ``t_seen`` (s, the last
    frame in the fit) is not believed: the camera has seen the ball past the net (a serve
    that grazes the net, fitted a few millimetres low). A crossing after it ends the flight
    there (NET), as ``estimate_hit_state`` would end it; a flight that ended before the last
    frame keeps its status. If a flight already passed the plane, every row is flown again
    from the first frame. Afterwards row i of ``b.fl_ob``/``b.fl_oi`` holds the end of
    flight i.
    """
    ob, oi, fs = b.fl_ob, b.fl_oi, b.fl_state
    done = b.steps[0]
    r, net_top, span_x, y_hit = (
        c_hit[C_R],
        c_hit[C_NET_TOP],
        c_hit[C_NET_HALF_SPAN],
        c_hit[C_Y_STOP],
    )
    restart = False
    for i in range(m):
        if oi[i, OI_STATUS] == _TIMEOUT and ob[i, OB_P + 1] >= y_hit:
            restart = True
    if restart:
        for i in range(m):
            for q in range(9):
                fs[i, q] = theta[q]
            if i > 0:
                j = i + 2 if i <= 6 else i - 7
                fs[i, j] += _FD_STEP[j]
        _fly(m, c_hit, False, cf[CF_DT], int(cf[CF_HIT_STEPS]), 0, fs, ob, oi, b.fl_rec)
        return int(oi[0, OI_STATUS]), ob[0, OB_T]
    # Rows that end before the last frame (floor) or at the real net are done; fly the rest.
    fly_row = b.scratch[600:610]
    for i in range(m):
        fly_row[i] = 0.0
        status = oi[i, OI_STATUS]
        if status != _TIMEOUT:
            continue
        if (
            oi[i, OI_NET] == 1
            and abs(ob[i, OB_NET_P]) <= span_x
            and ob[i, OB_NET_P + 2] < net_top + r
            and ob[i, OB_NET_T] > t_seen
        ):
            oi[i, OI_STATUS] = _NET
            ob[i, OB_T] = ob[i, OB_NET_T]
            continue
        fly_row[i] = 1.0
        for q in range(3):
            fs[i, q] = ob[i, OB_P + q]
            fs[i, 3 + q] = ob[i, OB_V + q]
            fs[i, 6 + q] = ob[i, OB_W + q]
    left = int(cf[CF_HIT_STEPS]) - done
    if left <= 0:
        return int(oi[0, OI_STATUS]), ob[0, OB_T]
    all_fly = True
    for i in range(m):
        all_fly = all_fly and fly_row[i] == 1.0
    t0 = done * cf[CF_DT]
    if all_fly:
        _fly(m, c_hit, False, cf[CF_DT], left, 0, fs, ob, oi, b.fl_rec)
        for i in range(m):
            ob[i, OB_T] += t0
    else:  # rare: some rows are done; fly the others one by one in place
        for i in range(m):
            if fly_row[i] == 1.0:
                _fly(1, c_hit, False, cf[CF_DT], left, 0, fs[i:], ob[i:], oi[i:], b.fl_rec[i:])
                ob[i, OB_T] += t0
    return int(oi[0, OI_STATUS]), ob[0, OB_T]


@_jit
def hit_out(t_hit, b):
    """The hit (time ``t_hit`` s and the end state of flight 0) → ``b.out`` slots ``OUT_T``
    to ``OUT_W``."""
    out = b.out
    out[OUT_T] = t_hit
    for j in range(3):
        out[OUT_P + j] = b.fl_ob[0, OB_P + j]
        out[OUT_V + j] = b.fl_ob[0, OB_V + j]
        out[OUT_W + j] = b.fl_ob[0, OB_W + j]


@_jit
def _hit_covariance(theta, cf, c_hit, b):
    """Σ_hit = J Σ_θ Jᵀ of the hit (t, p, v, ω) by forward differences (``_hit_covariance``),
    from the ends of θ's flight (row 0) and its 9 perturbations (rows 1..9) at the plane.

    Returns False (Σ_hit zero) when a perturbed flight misses the plane.
    """
    ob, oi = b.fl_ob, b.fl_oi
    jt = b.scratch[300:390].reshape((9, 10))  # ∂hit/∂θ, parameter-major
    ok = True
    for j in range(9):
        i = _fd_row(j)
        ok = ok and oi[i, OI_STATUS] == _PLANE
        for o in range(10):
            if o == 0:
                slot = OB_T
            elif o < 4:
                slot = OB_P + o - 1
            elif o < 7:
                slot = OB_V + o - 4
            else:
                slot = OB_W + o - 7
            jt[j, o] = (ob[i, slot] - ob[0, slot]) / _FD_STEP[j]
    hc = b.hit_cov
    for o in range(10):
        for q in range(10):
            acc = 0.0
            if ok:
                for i in range(9):
                    ji = jt[i, o]
                    for j in range(9):
                        acc += ji * b.cov[i, j] * jt[j, q]
            hc[o, q] = acc
    return ok


@_jit
def _outliers(frames, used, span, cf, b):
    """Drop the frames beyond ``cf[CF_OUTLIER]`` robust σ of the residuals at ``b.pos[0]``.

    The rule of ``estimate._fit_chunk``: per axis the scale is 1.4826 × the median |residual|/σ
    over the frames in the fit, at least 1; a frame is dropped when any axis exceeds the limit,
    and only if ``min_points`` frames remain. Returns whether any frame was dropped.
    """
    limit_sigma = cf[CF_OUTLIER]
    if limit_sigma <= 0.0:
        return False
    n_used = 0
    for k in range(span + 1):
        n_used += used[k]
    if n_used == 0:
        return False
    vals = np.empty(n_used)  # one small allocation per decision (a median needs a sort)
    limit = np.empty(3)
    for a in range(3):
        i = 0
        for k in range(span + 1):
            if used[k]:
                vals[i] = abs((b.pos[0, k, a] - frames[k, a]) / cf[CF_SIGMA + a])
                i += 1
        limit[a] = limit_sigma * max(1.4826 * np.median(vals), 1.0)
    bad = 0
    for k in range(span + 1):
        if used[k]:
            for a in range(3):
                if abs((b.pos[0, k, a] - frames[k, a]) / cf[CF_SIGMA + a]) > limit[a]:
                    bad += 1
                    break
    if bad == 0 or n_used - bad < int(cf[CF_MIN_POINTS]):
        return False
    for k in range(span + 1):
        if used[k]:
            for a in range(3):
                if abs((b.pos[0, k, a] - frames[k, a]) / cf[CF_SIGMA + a]) > limit[a]:
                    used[k] = 0
                    break
    return True


@_jit
def _decide(frames, used, n, theta, cost, jac_ready, lam, robust, cf, c_fit, c_hit, b):
    """The fit of a decision and its hit (see :func:`decide_fit`); ``cost``/``jac_ready`` as
    :func:`_lm` takes them; ``lam``: the damping of its first iteration; ``robust``: apply
    the outlier rule (its refit starts with fresh damping).

    Returns (usable, converged: the last Levenberg-Marquardt's own test, hit status,
    covariance ok, Jacobians evaluated)."""
    span = n - 1  # the flights reach the newest frame even if it left the fit: same numbers
    grid = _on_grid(frames, used, span, cf[CF_OBS_DT])
    max_iter = int(cf[CF_MAX_ITER])
    cost, _, conv, iters, fresh, near = _lm(
        theta, cost, lam, max_iter, _NO_LIMIT, jac_ready, frames, used, span, grid, cf, c_fit, b
    )
    if robust and _outliers(frames, used, span, cf, b):
        cost, _, conv, more, fresh, near = fresh_fit(theta, frames, used, span, grid, cf, c_fit, b)
        iters += more
    # The flights of θ and its perturbations over the frames (the hit's covariance continues
    # all of them): those of the last Jacobian when it was taken at θ (a converged fit), with
    # the p₀ rows it had no need of flown now (its _load_perturbed loaded every row at θ).
    if not fresh:
        near = _jacobian(theta, frames, used, span, grid, cf, c_fit, b, True)
    first = 8 if near or not fresh else 7
    _model(first, _N_FLIGHTS - first, frames, span, grid, cf, c_fit, b)
    # A fit stopped by the iteration budget is used when it explains its frames (reduced χ²
    # at most 4): it sits at a minimum where the model is not smooth (the bounce), where the
    # iteration only grinds on with steps far below the fit's uncertainty.
    n_used = _count(used, n)
    usable = conv or 2.0 * cost / (3.0 * max(n_used, 1)) <= _ACCEPT_CHI2
    t_seen = frames[_last_used(used, span), 3]
    status, t_hit = _continue(theta, _N_FLIGHTS, cf, c_hit, b, t_seen)
    hit_out(t_hit, b)
    b.out[OUT_COST] = cost
    cov_ok = False
    if status == _PLANE:
        cov_ok = _hit_covariance(theta, cf, c_hit, b)
    else:
        for o in range(10):
            for q in range(10):
                b.hit_cov[o, q] = 0.0
    return usable, conv, status, cov_ok, iters


@_jit
def decide_fit(frames, used, n, theta, robust, cf, c_fit, c_hit, b):
    """The fit of a decision and its hit: converge θ, drop outliers, fly to the plane.

    From the running θ (the warm start): Levenberg-Marquardt to convergence with fresh
    damping, then (``robust``) the outlier rule and a refit without the outliers. Then θ's
    flight to the hitting plane and the hit's covariance. θ, ``b.cov``, ``b.hit_cov``,
    ``used`` (the outliers cleared) and ``b.out`` (slots ``OUT_*``) are updated.

    Returns:
        (usable: converged, or stopped by the iteration budget with a reduced χ² ≤ 4; hit
        status, covariance ok, Jacobians evaluated).
    """
    usable, _, status, cov_ok, iters = _decide(
        frames, used, n, theta, math.nan, False, cf[CF_LAMBDA], robust, cf, c_fit, c_hit, b
    )
    return usable, status, cov_ok, iters


@_jit
def decide_frame(frames, used, n, fitted, theta, state, cf, c_fit, c_hit, cp, c_plan, b, plan):
    """A decision at the new frame n − 1: gate it, then :func:`decide_fit` (starting from the
    gate's Jacobian and the running fit's damping) and, with ``plan``, for a fit that reaches
    the plane, :func:`plan_stroke_one` (without: another policy plans, the fit gives the
    uncertainty).

    Returns:
        (gated, converged, hit status, covariance ok, planned, frames in the fit): ``b.out``
        holds the hit, ``b.command`` the command when ``planned``.
    """
    span = n - 1
    grid = _on_grid(frames, used, span, cf[CF_OBS_DT])
    gated = False
    cost = math.nan
    lam = cf[CF_LAMBDA]
    if fitted:
        gated, cost = _gate(frames, used, span, grid, theta, state, cf, c_fit, b)
        # Warm in the damping too, as a frame's iteration is: the running fit's λ has come
        # down with its accepted steps, and a fresh λ would hold back the steps along the
        # poorly determined directions (spin), which then need one iteration more.
        lam = min(state[0], lam)
    conv, _, status, cov_ok, _ = _decide(
        frames, used, n, theta, cost, fitted, lam, True, cf, c_fit, c_hit, b
    )
    planned = plan and conv and status == _PLANE
    if planned:
        out = b.out
        plan_stroke_one(
            out[OUT_P : OUT_P + 3], out[OUT_V : OUT_V + 3], out[OUT_W : OUT_W + 3], cp, c_plan, b
        )
    return gated, conv, status, cov_ok, planned, _count(used, n)


@_jit
def model_positions(frames, used, n, theta, cf, c_fit, b):
    """The fitted flight of θ at frames 0..n − 1 → ``b.pos[0, :n]`` (the fit's own model:
    on the grid when the frames in the fit are, else interpolated, as ``positions_at``)."""
    span = n - 1
    grid = _on_grid(frames, used, span, cf[CF_OBS_DT])
    for j in range(9):
        b.fl_state[0, j] = theta[j]
    _model(0, 1, frames, span, grid, cf, c_fit, b)


@_jit
def rereference(theta, steps, cf, c_fit, b):
    """Move the fitted state ``steps`` model steps later (a sliding window's new first frame).

    θ and its 9 perturbations are flown on the fit's table; θ becomes the state there and
    ``b.cov`` is carried along, Φ Σ Φᵀ with Φ its forward-difference transition matrix.
    Returns False (nothing changed) when a flight ended on the way.
    """
    fs, ob, oi = b.fl_state, b.fl_ob, b.fl_oi
    _load_perturbed(fs, theta)
    _fly(_N_FLIGHTS, c_fit, False, cf[CF_DT], steps, 0, fs, ob, oi, b.fl_rec)
    for i in range(_N_FLIGHTS):
        if oi[i, OI_STATUS] != _TIMEOUT:
            return False
    phi = b.scratch[300:381].reshape((9, 9))
    tmp = b.scratch[381:462].reshape((9, 9))
    for j in range(9):
        r = _fd_row(j)
        for o in range(9):
            slot = OB_P + o if o < 3 else (OB_V + o - 3 if o < 6 else OB_W + o - 6)
            phi[o, j] = (ob[r, slot] - ob[0, slot]) / _FD_STEP[j]
    for o in range(9):
        for q in range(9):
            acc = 0.0
            for i in range(9):
                acc += phi[o, i] * b.cov[i, q]
            tmp[o, q] = acc
    for o in range(9):
        for q in range(9):
            acc = 0.0
            for i in range(9):
                acc += tmp[o, i] * phi[q, i]
            b.cov[o, q] = acc
    for o in range(3):
        theta[o] = ob[0, OB_P + o]
        theta[3 + o] = ob[0, OB_V + o]
        theta[6 + o] = ob[0, OB_W + o]
    return True


# --------------------------------------------------------------------------------------------
# The racket (minimum-norm) and the aerodynamic plan
# --------------------------------------------------------------------------------------------


@_jit
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def _racket(v0, w0, v1, cp, res):
    """``solve_racket(solver="minnorm", w1_desired=0)`` for one ball → ``res`` (16,).

    ``res``: velocity (0:3), normal (3:6), α, β (6, 7), planned v₁ (8:11), residual spin
    (11:14), issue (14).
    """
    kv, er, kw, r, gain = cp[CP_KV], cp[CP_ER], cp[CP_KW], cp[CP_R], cp[CP_GAIN]
    dx, dy, dz = v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]
    still = math.sqrt(dx * dx + dy * dy + dz * dz) < _DEGENERATE_DV
    sx, sy, sz = (0.0, -1.0, 0.0) if still else (dx, dy, dz)
    xi = (gain * sx, gain * sy, gain * sz)
    eta = (-w0[0], -w0[1], -w0[2])
    xn = math.sqrt(xi[0] * xi[0] + xi[1] * xi[1] + xi[2] * xi[2])
    xh = (xi[0] / xn, xi[1] / xn, xi[2] / xn)
    ed = eta[0] * xh[0] + eta[1] * xh[1] + eta[2] * xh[2]
    ep = (eta[0] - ed * xh[0], eta[1] - ed * xh[1], eta[2] - ed * xh[2])
    pn = math.sqrt(ep[0] * ep[0] + ep[1] * ep[1] + ep[2] * ep[2])
    too_big = pn >= xn
    shrink = xn / pn if too_big else 1.0
    ep = (ep[0] * shrink, ep[1] * shrink, ep[2] * shrink)
    ratio = min(pn * shrink / xn, 1.0)
    cx, cy, cz = _cross(ep[0], ep[1], ep[2], xi[0], xi[1], xi[2])
    root = math.sqrt(1.0 - ratio * ratio)
    x2 = xn * xn
    nx, ny, nz = cx / x2 + root * xh[0], cy / x2 + root * xh[1], cz / x2 + root * xh[2]
    if still:
        sp = math.sqrt(v0[0] * v0[0] + v0[1] * v0[1] + v0[2] * v0[2])
        if sp > 0.0:
            sp = max(sp, 1e-300)
            nx, ny, nz = -v0[0] / sp, -v0[1] / sp, -v0[2] / sp
        else:
            nx, ny, nz = 0.0, -1.0, 0.0
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / nn, ny / nn, nz / nn
    degenerate = too_big or still
    # Eq. (14), frame-free: V_R = v₀ + (Δv − n(n·Δv))/k_v + n(n·Δv)/(1 + e_r) − r ω₀ × n.
    dvn = nx * dx + ny * dy + nz * dz
    ox, oy, oz = _cross(w0[0], w0[1], w0[2], nx, ny, nz)
    vrx = v0[0] + (dx - dvn * nx) / kv + dvn * nx / (1.0 + er) - r * ox
    vry = v0[1] + (dy - dvn * ny) / kv + dvn * ny / (1.0 + er) - r * oy
    vrz = v0[2] + (dz - dvn * nz) / kv + dvn * nz / (1.0 + er) - r * oz
    # racket_rebound: u = v − V_R, s = u − r ω × n, ω₁ = ω − k_w r (s × n).
    ux, uy, uz = v0[0] - vrx, v0[1] - vry, v0[2] - vrz
    s_x, s_y, s_z = ux - r * ox, uy - r * oy, uz - r * oz
    qx, qy, qz = _cross(s_x, s_y, s_z, nx, ny, nz)
    res[0], res[1], res[2] = vrx, vry, vrz
    res[3], res[4], res[5] = nx, ny, nz
    # alpha_beta_from_normal (normalised again, as it does).
    m = math.sqrt(nx * nx + ny * ny + nz * nz)
    res[6] = math.asin(min(max(-ny / m, -1.0), 1.0))
    res[7] = math.atan2(nx / m, nz / m)
    res[8], res[9], res[10] = v1[0], v1[1], v1[2]
    res[11] = w0[0] - kw * r * qx
    res[12] = w0[1] - kw * r * qy
    res[13] = w0[2] - kw * r * qz
    issue = _OK
    if math.sqrt(vrx * vrx + vry * vry + vrz * vrz) > cp[CP_MAX_RACKET]:
        issue = _TOO_FAST
    if nx * ux + ny * uy + nz * uz >= 0.0:
        issue = _FACES_AWAY
    if degenerate:
        issue = _DEGENERATE
    res[14] = issue


@_jit
def _vacuum_velocity(px, py, pz, ax, ay, ah, r, g):
    """The drag-free launch from p through (0, ah) at y = 0 to (ax, ay) at z = r
    (``planner._vacuum_velocity`` with the net height): (vx, vy, vz, ok)."""
    d = ((pz - ah) / py - (r - ah) / ay) / (py - ay)
    ok = math.isfinite(d) and d < 0.0
    diff = ay - py
    sign = 1.0 if diff > 0.0 else (-1.0 if diff < 0.0 else 0.0)
    vy = sign * math.sqrt(-g / (2.0 * d) if ok else 1.0)
    t = diff / vy
    vx = (ax - px) / t
    vz = (r - pz) / t + 0.5 * g * t
    ok = ok and math.isfinite(t) and t > 0.0
    ok = ok and math.isfinite(vx) and math.isfinite(vy) and math.isfinite(vz)
    if not ok:
        return 0.0, 0.0, 0.0, False
    return vx, vy, vz, True


@_jit
def _vacuum_aim(px, py, pz, vx, vy, vz, r, g):
    """Where the drag-free flight of v lands and its height at y = 0 (``planner._vacuum_aim``)."""
    root = math.sqrt(vz * vz + 2.0 * g * (pz - r))
    t_land = (vz + root) / g
    ax, ay = px + vx * t_land, py + vy * t_land
    t_net = -py / vy
    ah = pz + vz * t_net - 0.5 * g * t_net * t_net
    ok = t_land > 0.0 and vy != 0.0
    ok = ok and math.isfinite(ax) and math.isfinite(ay) and math.isfinite(ah)
    if not ok:
        return 0.0, 0.0, 0.0, False
    return ax, ay, ah, True


@_jit
def _shots(m, p, aims, v0, w0, spin_fixed, w_fixed, cp, c_plan, b, ev):
    """Fly m shots from p aimed at ``aims[:m]`` (``planner._Shooter.evaluate``) → ``ev[:m]``.

    The spin in flight is the racket's residual spin for each launch velocity (``v0``, ``w0``
    the incoming ball), or ``w_fixed`` if ``spin_fixed``. ``ev`` rows: valid, v (3), residual
    (3), landing (2), net_z, net crossed, t.
    """
    r, g = cp[CP_R], cp[CP_G]
    tx, ty, h = cp[CP_TARGET], cp[CP_TARGET + 1], cp[CP_NET]
    fs = b.fl_state
    res = b.command
    v1 = b.scratch[420:423]
    ok = np.zeros(m, dtype=np.bool_)  # a few bytes per call of the planner
    for i in range(m):
        vx, vy, vz, good = _vacuum_velocity(
            p[0], p[1], p[2], aims[i, 0], aims[i, 1], aims[i, 2], r, g
        )
        good = good and math.sqrt(vx * vx + vy * vy + vz * vz) <= _SPEED_LIMIT
        if not good:
            vx, vy, vz = 0.0, 0.0, 0.0
        ev[i, 1], ev[i, 2], ev[i, 3] = vx, vy, vz
        if spin_fixed:
            wx, wy, wz = w_fixed[0], w_fixed[1], w_fixed[2]
        else:
            v1[0], v1[1], v1[2] = vx, vy, vz
            _racket(v0, w0, v1, cp, res)
            wx, wy, wz = res[11], res[12], res[13]
        good = good and math.isfinite(wx) and math.isfinite(wy) and math.isfinite(wz)
        ok[i] = good
        fs[i, 0], fs[i, 1], fs[i, 2] = p[0], p[1], p[2]
        fs[i, 3], fs[i, 4], fs[i, 5] = vx, vy, vz
        if good:
            fs[i, 6], fs[i, 7], fs[i, 8] = wx, wy, wz
        else:
            fs[i, 6], fs[i, 7], fs[i, 8] = 0.0, 0.0, 0.0
    _fly(m, c_plan, True, cp[CP_DT], int(cp[CP_STEPS]), 0, fs, b.fl_ob, b.fl_oi, b.fl_rec)
    ob, oi = b.fl_ob, b.fl_oi
    for i in range(m):
        status = oi[i, OI_STATUS]
        landed = ok[i] and status == _LANDED
        crossed = landed and oi[i, OI_NET] == 1
        lx = ob[i, OB_P] if landed else 0.0
        ly = ob[i, OB_P + 1] if landed else 0.0
        net_z = ob[i, OB_NET_P + 2] if crossed else 0.0
        # Landing before y = 0: the landing state continued under gravity to y = 0.
        pvy = ob[i, OB_V + 1]
        tau = -ob[i, OB_P + 1] / pvy
        virtual = ob[i, OB_P + 2] + ob[i, OB_V + 2] * tau - 0.5 * g * tau * tau
        valid = landed and (crossed or (math.isfinite(tau) and tau >= 0.0))
        if not crossed:
            net_z = virtual if valid else 0.0
        ev[i, 0] = 1.0 if valid else 0.0
        ev[i, 4] = lx - tx if valid else 0.0
        ev[i, 5] = ly - ty if valid else 0.0
        ev[i, 6] = net_z - h if valid else 0.0
        ev[i, 7] = lx if valid else 0.0
        ev[i, 8] = ly if valid else 0.0
        ev[i, 9] = net_z if valid else 0.0
        ev[i, 10] = 1.0 if (crossed and valid) else 0.0
        ev[i, 11] = ob[i, OB_T] if valid else 0.0


@_jit
def _newton_step(jac, rhs, step):
    """step ← −J⁺ rhs for the 3×3 aim Jacobian (``planner._newton_step``'s pseudo-inverse).

    A well-conditioned J (|det J| above 1e-6 of the product of its row norms, i.e. a condition
    number below about 1e6) is inverted by its adjugate: the same step to ~1e-16 relative as
    the SVD pseudo-inverse, without the LAPACK calls and their allocations (~8 µs each, three
    or more per plan). Any other J takes ``np.linalg.pinv``, as the batched planner does.
    """
    a, b, c = jac[0, 0], jac[0, 1], jac[0, 2]
    d, e, f = jac[1, 0], jac[1, 1], jac[1, 2]
    g, h, k = jac[2, 0], jac[2, 1], jac[2, 2]
    c00, c01, c02 = e * k - f * h, f * g - d * k, d * h - e * g
    det = a * c00 + b * c01 + c * c02
    rows = (
        math.sqrt(a * a + b * b + c * c)
        * math.sqrt(d * d + e * e + f * f)
        * math.sqrt(g * g + h * h + k * k)
    )
    if math.isfinite(det) and math.isfinite(rows) and abs(det) > 1e-6 * rows:
        # J⁻¹ = adj(J) / det, adj(J) the transposed cofactors.
        c10, c11, c12 = c * h - b * k, a * k - c * g, b * g - a * h
        c20, c21, c22 = b * f - c * e, c * d - a * f, a * e - b * d
        r0, r1, r2 = rhs[0], rhs[1], rhs[2]
        step[0] = -((c00 * r0 + c10 * r1 + c20 * r2) / det)
        step[1] = -((c01 * r0 + c11 * r1 + c21 * r2) / det)
        step[2] = -((c02 * r0 + c12 * r1 + c22 * r2) / det)
        return step
    pinv = np.linalg.pinv(jac)
    full = -(pinv @ rhs)
    for i in range(3):
        step[i] = full[i]
    return step


@_jit
def _size(rx, ry, rz):
    return max(math.hypot(rx, ry), abs(rz))


@_jit
def _shoot(p, v_init, v0, w0, spin_fixed, w_fixed, tol, max_iter, cp, c_plan, b, out):
    """``planner.shoot`` with the net height, for one ball → ``out`` (12,): converged, v (3),
    landing (2), net_z, crossed, t, iterations."""
    r, g = cp[CP_R], cp[CP_G]
    tx, ty, h = cp[CP_TARGET], cp[CP_TARGET + 1], cp[CP_NET]
    aims = b.scratch[430:442].reshape((4, 3))
    ev = b.scratch[442:490].reshape((4, 12))
    cur = b.scratch[490:502]  # the accepted evaluation (same layout as an ev row)
    jac = np.empty((3, 3))  # the planner runs once per decision: its few small arrays
    rhs = np.empty(3)
    ax, ay, ah, aim_ok = _vacuum_aim(p[0], p[1], p[2], v_init[0], v_init[1], v_init[2], r, g)
    if not aim_ok:
        ax, ay, ah = tx, ty, h
    aim = np.array([ax, ay, ah])
    aims[0, :] = aim
    _shots(1, p, aims, v0, w0, spin_fixed, w_fixed, cp, c_plan, b, ev)
    cur[:] = ev[0]
    if aim_ok:
        cur[1], cur[2], cur[3] = v_init[0], v_init[1], v_init[2]
    valid = cur[0] > 0.0
    merit = math.sqrt(cur[4] ** 2 + cur[5] ** 2 + cur[6] ** 2) if valid else math.inf
    converged = valid and _size(cur[4], cur[5], cur[6]) <= tol
    failed = not valid
    iterations = 0
    damping = 1.0
    stale = True
    for _ in range(max_iter):
        if not converged and not failed and stale:
            for j in range(3):
                aims[1 + j, :] = aim
                aims[1 + j, j] += _AIM_STEP
            _shots(3, p, aims[1:], v0, w0, spin_fixed, w_fixed, cp, c_plan, b, ev)
            good = True
            for j in range(3):
                good = good and ev[j, 0] > 0.0 and ev[j, 10] == cur[10]
                for i in range(3):
                    jac[i, j] = (ev[j, 4 + i] - cur[4 + i]) / _AIM_STEP
            if not good:
                failed = True
            stale = False
        if converged or failed:
            break
        iterations += 1
        # planner._newton_step: short of the net, aim the net height at the request.
        for i in range(3):
            rhs[i] = cur[4 + i]
        if cur[10] == 0.0:
            jac[2, 0], jac[2, 1], jac[2, 2] = 0.0, 0.0, 1.0
            rhs[2] = aim[2] - h
        step = _newton_step(jac, rhs, b.scratch[502:505])
        norm = math.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)
        scale = min(1.0, _MAX_AIM_STEP / max(norm, 1e-300)) * damping
        # planner._Shooter.limit: the trial's velocity moves by at most 3 m/s.
        for _k in range(8):
            t0, t1, t2 = (
                aim[0] + scale * step[0],
                aim[1] + scale * step[1],
                aim[2] + scale * step[2],
            )
            qx, qy, qz, qok = _vacuum_velocity(p[0], p[1], p[2], t0, t1, t2, r, g)
            dv = math.inf
            if qok:
                dv = math.sqrt((qx - cur[1]) ** 2 + (qy - cur[2]) ** 2 + (qz - cur[3]) ** 2)
            if not dv > _MAX_DV:
                break
            scale *= 0.9 * _MAX_DV / dv if math.isfinite(dv) else 0.5
        for i in range(3):
            aims[0, i] = aim[i] + scale * step[i]
        _shots(1, p, aims, v0, w0, spin_fixed, w_fixed, cp, c_plan, b, ev)
        t_valid = ev[0, 0] > 0.0
        t_merit = math.sqrt(ev[0, 4] ** 2 + ev[0, 5] ** 2 + ev[0, 6] ** 2) if t_valid else math.inf
        if t_merit < merit:
            aim[:] = aims[0]
            cur[:] = ev[0]
            merit = t_merit
            stale = True
            damping = min(1.0, 2.0 * damping)
            converged = _size(cur[4], cur[5], cur[6]) <= tol
        else:
            damping *= 0.5
            if damping < _MIN_DAMPING:
                failed = True
    out[0] = 1.0 if converged else 0.0
    out[1:4] = cur[1:4]
    out[4:6] = cur[7:9]
    out[6] = cur[9]
    out[7] = cur[10]
    out[8] = cur[11]
    out[9] = iterations


@_jit
def plan_stroke_one(p, v0, w0, cp, c_plan, b):
    """``plan_stroke(planner="aerodynamic", solver="minnorm")`` for one ball → ``b.command``.

    The starts of ``plan_aerodynamic`` (the parabola at the target, then aimed 0.4 and 0.8 m
    beyond), each shot with the racket's residual spin for its launch velocity; the racket for
    the plan (its issue, or the plan's when the plan failed); the command's own outgoing state
    flown once more (a miss beyond ``cp[CP_CHECK_TOL]`` is ``PLAN_NOT_CONVERGED``).

    ``b.command``: velocity (0:3), normal (3:6), α, β (6, 7), planned v₁ (8:11), residual spin
    (11:14), issue (14), Newton iterations (15).
    """
    r, g = cp[CP_R], cp[CP_G]
    tx, ty, h = cp[CP_TARGET], cp[CP_TARGET + 1], cp[CP_NET]
    shot = b.scratch[510:520]
    v_plan = b.scratch[520:523]
    start = b.scratch[523:526]
    ahead = 1.0 if ty - p[1] > 0.0 else (-1.0 if ty - p[1] < 0.0 else 0.0)
    converged = False
    iterations = 0
    for attempt in range(len(_RESTART_SHIFTS)):
        by = ty + _RESTART_SHIFTS[attempt] * ahead
        vx, vy, vz, ok = _vacuum_velocity(p[0], p[1], p[2], tx, by, h, r, g)
        ok = ok and p[1] * by < 0.0  # plan_parabolic: the net lies between
        start[0], start[1], start[2] = (vx, vy, vz) if ok else (0.0, 0.0, 0.0)
        _shoot(
            p, start, v0, w0, False, start, cp[CP_TOL], int(cp[CP_MAX_ITER]), cp, c_plan, b, shot
        )
        iterations += int(shot[9])
        if shot[0] > 0.0 or attempt == 0:
            v_plan[0], v_plan[1], v_plan[2] = shot[1], shot[2], shot[3]
        if shot[0] > 0.0:
            converged = True
            break
    res = b.command
    _racket(v0, w0, v_plan, cp, res)
    if not converged:
        res[14] = _PLAN_NOT_CONVERGED
    elif res[14] == _OK:
        planned = b.scratch[526:529]
        spin = b.scratch[529:532]
        planned[:] = res[8:11]
        spin[:] = res[11:14]
        _shoot(p, planned, v0, w0, True, spin, cp[CP_CHECK_TOL], 0, cp, c_plan, b, shot)
        # The check's own racket solves (none: the spin is fixed) leave b.command as it is.
        if shot[0] == 0.0:
            res[14] = _PLAN_NOT_CONVERGED
    res[15] = iterations


# --------------------------------------------------------------------------------------------
# The cache of these kernels
# --------------------------------------------------------------------------------------------


def track_sources(dispatchers: tuple[Any, ...], sources: tuple[Path, ...]) -> None:
    """Make numba's on-disk cache of ``dispatchers`` depend on the files ``sources`` too.

    numba keys a cached function on its own file only, but a compiled function carries the
    code of every jitted function it calls: after a change in one of their files, a stale
    cache would keep running the old code (here: flying the old physics). The stamp of each
    cache index gets the stamps of ``sources`` (numba internals; without them numba's own
    rule applies).
    """
    try:
        extra = tuple((st.st_mtime, st.st_size) for st in (os.stat(f) for f in sources))
    except OSError:
        return
    for disp in dispatchers:
        cache_file = getattr(getattr(disp, "_cache", None), "_cache_file", None)
        stamp = getattr(cache_file, "_source_stamp", None)
        if cache_file is not None and stamp is not None:
            cache_file._source_stamp = (stamp, extra)


#: The flight kernel's file, whose code the compiled paths here inline.
KERNEL_SOURCE = Path(__file__).resolve().parents[1] / "physics" / "_kernel.py"

track_sources(
    (frame_step, decide_fit, decide_frame, hit_flight, plan_stroke_one, rereference),
    (KERNEL_SOURCE,),
)
