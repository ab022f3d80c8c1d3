"""The compiled flight kernels (numba): flight to events, and free flight for a fixed duration.

Both follow docs/performance.md: balls in cache-sized blocks of :data:`BLOCK`, one contiguous array
per state component inside a block, the time loop outside and the ball loop innermost so that
it runs as SIMD, ``prange`` over blocks for large batches and a serial loop for small ones.

Flight to events (:func:`fly_serial`, :func:`fly_parallel`). Each step tests every ball for a
crossing with a branch-free select; the few balls that crossed are then re-stepped by a scalar
pass that locates each event inside the step (root of the step's cubic Hermite interpolant, then
an RK4 sub-step to it; never "the first step past it"), applies it, and finishes the step, so
every ball stays on the time grid t = k·dt. The kernel exchanges flat arrays with its caller,
each slot named here:

- ``state`` (N, 9): p, v, w of each ball at the start (m, m/s, rad/s).
- ``c`` (:data:`N_CONST`,): the constants, slots ``C_*`` (built by :func:`flight_constants`),
  among them the aerodynamic model as a small integer code (``C_AERO``: :data:`AERO_CONSTANT`
  or :data:`AERO_SPIN_RATIO`) and its coefficients (``C_SR_*``). Each kernel branches on the
  code once, outside its SIMD loop, so every model runs its own vectorised loop and the
  constant model's loop is the one it always was.
- ``ob`` (N, :data:`N_OUT_FLOAT`) float64 outputs, slots ``OB_*``: the end time and state
  (``OB_T``; ``OB_P``, ``OB_V``, ``OB_W`` each 3 wide), the first bounce (``OB_BOUNCE_T``;
  ``OB_BOUNCE_P``, ``OB_BOUNCE_V``, ``OB_BOUNCE_W``, the state just before it) and the first
  net-plane crossing (``OB_NET_T``; ``OB_NET_P``).
- ``oi`` (N, :data:`N_OUT_INT`) int32 outputs: ``OI_STATUS`` (a :class:`FlightStatus`),
  ``OI_BOUNCES`` (table bounces inside the footprint), ``OI_NET`` (1 once y = 0 was crossed).
- ``rec`` (N, n_record, 3): positions at t = k·dt.

Free flight (:func:`free_flight_serial`, :func:`free_flight_parallel`): no events, ``n_full``
steps of ``dt`` and then, where ``rest > 0``, one partial step of ``rest``, with the arithmetic
of the numpy reference path (:func:`spinback.physics.flight.integrate_reference`).

Scalar states inside the event pass are 9-tuples (px, py, pz, vx, vy, vz, wx, wy, wz).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from spinback._util.jit import njit, prange
from spinback.physics._status import FlightStatus
from spinback.physics.params import E_N_FLOOR, BallParams, Table

__all__ = [
    "AERO_CONSTANT",
    "AERO_SPIN_RATIO",
    "BLOCK",
    "C_AERO",
    "C_E_N",
    "C_E_N_SLOPE",
    "C_FLOOR_Z",
    "C_G",
    "C_HALF_LENGTH",
    "C_HALF_WIDTH",
    "C_KD",
    "C_KM",
    "C_MU",
    "C_NET_HALF_SPAN",
    "C_NET_TOP",
    "C_R",
    "C_SPIN_DECAY",
    "C_SR_KD0",
    "C_SR_KDRE",
    "C_SR_KDS",
    "C_SR_KL",
    "C_SR_S0",
    "C_Y_DIR",
    "C_Y_STOP",
    "N_CONST",
    "N_OUT_FLOAT",
    "N_OUT_INT",
    "OB_BOUNCE_P",
    "OB_BOUNCE_T",
    "OB_BOUNCE_V",
    "OB_BOUNCE_W",
    "OB_NET_P",
    "OB_NET_T",
    "OB_P",
    "OB_T",
    "OB_V",
    "OB_W",
    "OI_BOUNCES",
    "OI_NET",
    "OI_STATUS",
    "flight_constants",
    "fly_one",
    "fly_parallel",
    "fly_serial",
    "free_flight_parallel",
    "free_flight_serial",
]

# numba's threading layer is chosen where njit comes from (spinback._util.jit: workqueue, which
# leaves torch's OpenMP threads alone), and numba is not imported at all when its JIT is off.

BLOCK = 1024  # balls per block: 9 state + 6 scratch arrays × 8 B × 1024 ≈ 120 KiB, in L2.
_WORLD = 20.0  # |coordinate| beyond which a ball has left the world box (m): divergence.

# Slots of the constants array ``c``.
C_KD = 0  #: drag factor k_d, 1/m
C_KM = 1  #: Magnus factor k_m
C_G = 2  #: gravity, m/s²
C_SPIN_DECAY = 3  #: spin decay rate λ, 1/s
C_R = 4  #: ball radius, m
C_E_N = 5  #: table normal restitution
C_MU = 6  #: ball-table friction
C_HALF_WIDTH = 7  #: table half width (x), m
C_HALF_LENGTH = 8  #: table half length (y), m
C_NET_TOP = 9  #: net top height, m
C_NET_HALF_SPAN = 10  #: half span of the net between the posts (x), m
C_FLOOR_Z = 11  #: floor height, m
C_Y_STOP = 12  #: stop plane y, m
C_Y_DIR = 13  #: direction of the stop-plane crossing, +1.0 or -1.0
C_AERO = 14  #: aerodynamic model code, AERO_* (as a float)
C_SR_KD0 = 15  #: spin-ratio drag: (ρA/2m)(C_d − C_d_re), 1/m (times |v|)
C_SR_KDRE = 16  #: spin-ratio drag: (ρA/2m) C_d_re / v_ref, s/m² (times |v|²)
C_SR_KDS = 17  #: spin-ratio drag: (ρA/2m) C_d_spin r, dimensionless (times |ω|)
C_SR_KL = 18  #: spin-ratio lift: k_m S_0, dimensionless (see _acc_sr)
C_SR_S0 = 19  #: spin-ratio lift: S_0
C_E_N_SLOPE = 20  #: decrease of the table restitution with impact speed, s/m
N_CONST = 21

# Aerodynamic model codes (BallParams.aero).
AERO_CONSTANT = 0  #: constant C_d, C_m (the paper)
AERO_SPIN_RATIO = 1  #: C_L(S) saturating in the spin ratio, C_D(Re, S)
_AERO_CODES = {"constant": AERO_CONSTANT, "spin_ratio": AERO_SPIN_RATIO}

# Slots of the float outputs ``ob``; the 3-wide ones hold x, y, z.
OB_T = 0  #: time at which the flight ended, s
OB_P = 1  #: end position (3), m
OB_V = 4  #: end velocity (3), m/s
OB_W = 7  #: end spin (3), rad/s
OB_BOUNCE_T = 10  #: time of the first bounce, s
OB_BOUNCE_P = 11  #: position of the first bounce (3), m
OB_BOUNCE_V = 14  #: velocity just before the first bounce (3), m/s
OB_BOUNCE_W = 17  #: spin just before the first bounce (3), rad/s
OB_NET_T = 20  #: time of the first crossing of y = 0, s
OB_NET_P = 21  #: position at that crossing (3), m
N_OUT_FLOAT = 24

# Slots of the int outputs ``oi``.
OI_STATUS = 0  #: a FlightStatus
OI_BOUNCES = 1  #: table bounces inside the footprint
OI_NET = 2  #: 1 once the net plane y = 0 was crossed
N_OUT_INT = 3

# Coordinates of a scalar 9-tuple state, for snapping a located coordinate.
_Y, _Z = 1, 2

# Event kinds located inside a step by the scalar pass.
_EV_NONE, _EV_TABLE, _EV_PLANE = 0, 1, 3

# FlightStatus members are folded to constants inside the kernels (checked: the same machine
# code as module-level ints).

_jit = njit(cache=True, fastmath=False, error_model="numpy")
# Inlined at numba-IR level: without it each call stays an opaque function call and LLVM cannot
# vectorise the ball loop across balls (measured: 4× slower).
_jit_inline = njit(cache=True, fastmath=False, error_model="numpy", inline="always")


def flight_constants(
    params: BallParams, table: Table | None = None, y_stop: float = 1e9, y_dir: float = 1.0
) -> NDArray[np.float64]:
    """The constants array ``c`` of the flight kernels, (:data:`N_CONST`,), slots ``C_*``.

    Free flight reads only the flight slots; its table and stop plane are then unused.
    """
    table = table or Table()
    c = np.zeros(N_CONST, dtype=np.float64)
    c[C_KD] = params.k_d
    c[C_KM] = params.k_m
    c[C_G] = params.g
    c[C_SPIN_DECAY] = params.spin_decay
    c[C_R] = params.r
    c[C_E_N] = params.e_n
    c[C_MU] = params.mu
    c[C_HALF_WIDTH] = table.half_width
    c[C_HALF_LENGTH] = table.half_length
    c[C_NET_TOP] = table.net_top
    c[C_NET_HALF_SPAN] = table.net_half_span
    c[C_FLOOR_Z] = table.floor_z
    c[C_Y_STOP] = y_stop
    c[C_Y_DIR] = y_dir
    c[C_AERO] = _AERO_CODES[params.aero]
    per_cd = params.rho * params.A / (2.0 * params.m)  # drag factor per unit C_D, 1/m
    v_ref = params.Re_ref * params.nu / (2.0 * params.r)  # m/s: the speed at Re_ref
    c[C_SR_KD0] = per_cd * (params.C_d - params.C_d_re)
    c[C_SR_KDRE] = per_cd * params.C_d_re / v_ref
    c[C_SR_KDS] = per_cd * params.C_d_spin * params.r
    c[C_SR_KL] = params.k_m * params.S_0
    c[C_SR_S0] = params.S_0
    c[C_E_N_SLOPE] = params.e_n_slope
    return c


# --------------------------------------------------------------------------------------------
# The flight ODE
# --------------------------------------------------------------------------------------------


@_jit_inline
def _acc(vx, vy, vz, wx, wy, wz, kd, km, g):
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    ax = -kd * s * vx + km * (wy * vz - wz * vy)
    ay = -kd * s * vy + km * (wz * vx - wx * vz)
    az = -kd * s * vz + km * (wx * vy - wy * vx) - g
    return ax, ay, az


@_jit_inline
def _acc_sr(vx, vy, vz, wx, wy, wz, s, drag_rest, lift_slope, lift_rest, kd0, g):
    """The acceleration of the spin-ratio model (``BallParams.aero = "spin_ratio"``).

    Drag (ρA/2m) C_D(Re, S) |v| v = (kd0 |v| + drag_rest) v, drag_rest = kdre |v|² + kds |ω|,
    and lift L ω × v with the lift factor L = k_m S_0/(S + S_0) (S = r|ω|/|v|), as
    :func:`spinback.physics.flight.acceleration` writes them; L = lift_slope |v| + lift_rest
    (its first-order expansion in |v|, :func:`_rk4_sr`). Written as |v| P + Q, with P and Q
    computed from v while |v| = √|v|² is still being taken: after the square root, two
    operations finish the acceleration (the loop is latency-bound).
    """
    cx = wy * vz - wz * vy
    cy = wz * vx - wx * vz
    cz = wx * vy - wy * vx
    ax = s * (lift_slope * cx - kd0 * vx) + (lift_rest * cx - drag_rest * vx)
    ay = s * (lift_slope * cy - kd0 * vy) + (lift_rest * cy - drag_rest * vy)
    az = s * (lift_slope * cz - kd0 * vz) + (lift_rest * cz - drag_rest * vz - g)
    return ax, ay, az


@_jit_inline
def _lift_recip(wx, wy, wz, vx, vy, vz, r, s0):
    """x = 1/(r|ω| + S_0|v|), the reciprocal the lift factor k_m S_0/(S + S_0) = kl |v| x needs.

    A ball at rest without spin (r|ω| + S_0|v| = 0) gets x = 0: it feels no lift.
    """
    e = r * math.sqrt(wx * wx + wy * wy + wz * wz) + s0 * math.sqrt(vx * vx + vy * vy + vz * vz)
    return 1.0 / e if e > 0.0 else 0.0


@_jit_inline
def _rk4_sr(px, py, pz, vx, vy, vz, wx, wy, wz, x1, h, f_half, f_end, kd0, kdre, kds, kl, s0, r, g):
    """:func:`_rk4` with the spin-ratio acceleration :func:`_acc_sr`; also returns x at the end.

    ``x1`` ≈ :func:`_lift_recip` of the state at the start of the step (the ``x_end`` the
    previous step returned). The lift factor L = kl |v| x is taken with x1 at the first stage
    and, at the later three, as its first-order Taylor expansion about the first stage in |v|
    and in the decayed r|ω|. Within one step |v| changes by ~1 % and r|ω| by λh, so the
    neglected terms are ~1e-4 of L (µm per second of flight at 8 ms, ~h² less at finer steps;
    tests compare against the exact-stage reference path).

    Why: the SIMD loop is latency-bound (each stage waits on the last), and a division in a
    stage's chain would make the step half as slow again. The one division of a step, x of the
    state it ends in, is returned for the caller to keep for the next step: it ends no chain
    in this step, so it overlaps with the work on other balls.
    """
    hx, hy, hz = wx * f_half, wy * f_half, wz * f_half
    ex, ey, ez = wx * f_end, wy * f_end, wz * f_end
    wn = math.sqrt(wx * wx + wy * wy + wz * wz)
    hn, en = wn * f_half, wn * f_end
    q = vx * vx + vy * vy + vz * vz
    s1 = math.sqrt(q)
    a1 = r * wn
    # L = kl s x(s, a); at the later stages L1 + ∂L/∂s (s − s1) + ∂L/∂a (a − a1), a = r|ω|
    # decayed: ∂L/∂s = kl a x², ∂L/∂a = −L x.
    slope1 = kl * x1
    lift1 = slope1 * s1
    dl_ds = slope1 * a1 * x1
    dl_da = -lift1 * x1
    base_h = lift1 - dl_ds * s1 + dl_da * (a1 * f_half - a1)
    base_e = lift1 - dl_ds * s1 + dl_da * (a1 * f_end - a1)
    a1x, a1y, a1z = _acc_sr(vx, vy, vz, wx, wy, wz, s1, kdre * q + kds * wn, slope1, 0.0, kd0, g)
    v2x, v2y, v2z = vx + 0.5 * h * a1x, vy + 0.5 * h * a1y, vz + 0.5 * h * a1z
    q = v2x * v2x + v2y * v2y + v2z * v2z
    s = math.sqrt(q)
    a2x, a2y, a2z = _acc_sr(
        v2x, v2y, v2z, hx, hy, hz, s, kdre * q + kds * hn, dl_ds, base_h, kd0, g
    )
    v3x, v3y, v3z = vx + 0.5 * h * a2x, vy + 0.5 * h * a2y, vz + 0.5 * h * a2z
    q = v3x * v3x + v3y * v3y + v3z * v3z
    s = math.sqrt(q)
    a3x, a3y, a3z = _acc_sr(
        v3x, v3y, v3z, hx, hy, hz, s, kdre * q + kds * hn, dl_ds, base_h, kd0, g
    )
    v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
    q = v4x * v4x + v4y * v4y + v4z * v4z
    s = math.sqrt(q)
    a4x, a4y, a4z = _acc_sr(
        v4x, v4y, v4z, ex, ey, ez, s, kdre * q + kds * en, dl_ds, base_e, kd0, g
    )
    c = h / 6.0
    npx = px + c * (vx + 2.0 * v2x + 2.0 * v3x + v4x)
    npy = py + c * (vy + 2.0 * v2y + 2.0 * v3y + v4y)
    npz = pz + c * (vz + 2.0 * v2z + 2.0 * v3z + v4z)
    nvx = vx + c * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
    nvy = vy + c * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
    nvz = vz + c * (a1z + 2.0 * a2z + 2.0 * a3z + a4z)
    # x of the end state, with the last stage's |v| (v4 = v + h a3 differs from the end
    # velocity by ~h² |da/dt|, ~1e-5 of |v|): a square root fewer per step, and the square
    # root unit is what this loop waits on besides the chain.
    e = r * en + s0 * s
    x_end = 1.0 / e if e > 0.0 else 0.0
    return npx, npy, npz, nvx, nvy, nvz, x_end


@_jit_inline
def _rk4(px, py, pz, vx, vy, vz, wx, wy, wz, h, f_half, f_end, kd, km, g):
    """One RK4 step of length h; f_half, f_end are the spin-decay factors at h/2 and h."""
    hx, hy, hz = wx * f_half, wy * f_half, wz * f_half
    ex, ey, ez = wx * f_end, wy * f_end, wz * f_end
    a1x, a1y, a1z = _acc(vx, vy, vz, wx, wy, wz, kd, km, g)
    v2x, v2y, v2z = vx + 0.5 * h * a1x, vy + 0.5 * h * a1y, vz + 0.5 * h * a1z
    a2x, a2y, a2z = _acc(v2x, v2y, v2z, hx, hy, hz, kd, km, g)
    v3x, v3y, v3z = vx + 0.5 * h * a2x, vy + 0.5 * h * a2y, vz + 0.5 * h * a2z
    a3x, a3y, a3z = _acc(v3x, v3y, v3z, hx, hy, hz, kd, km, g)
    v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
    a4x, a4y, a4z = _acc(v4x, v4y, v4z, ex, ey, ez, kd, km, g)
    c = h / 6.0
    npx = px + c * (vx + 2.0 * v2x + 2.0 * v3x + v4x)
    npy = py + c * (vy + 2.0 * v2y + 2.0 * v3y + v4y)
    npz = pz + c * (vz + 2.0 * v2z + 2.0 * v3z + v4z)
    nvx = vx + c * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
    nvy = vy + c * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
    nvz = vz + c * (a1z + 2.0 * a2z + 2.0 * a3z + a4z)
    return npx, npy, npz, nvx, nvy, nvz


# --------------------------------------------------------------------------------------------
# Scalar event pass
# --------------------------------------------------------------------------------------------


@_jit
def _substep(s, h, c, x):
    """RK4 sub-step of a scalar state s = (p, v, w) (a 9-tuple) by h: (new 9-tuple, its x).

    ``c`` holds the constants (slots ``C_*``, the aerodynamic model among them); ``x`` is the
    spin-ratio model's lift reciprocal of s (:func:`_lift_recip`; carried through unchanged by
    the constant model). Scalar states are tuples, not arrays: the event pass then allocates
    nothing.
    """
    lam = c[C_SPIN_DECAY]
    f_half = math.exp(-lam * 0.5 * h) if lam > 0.0 else 1.0
    f_end = math.exp(-lam * h) if lam > 0.0 else 1.0
    if c[C_AERO] == AERO_SPIN_RATIO:
        a, b, cc, d, e, f, x = _rk4_sr(
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], x, h, f_half, f_end,
            c[C_SR_KD0], c[C_SR_KDRE], c[C_SR_KDS], c[C_SR_KL], c[C_SR_S0], c[C_R], c[C_G],
        )  # fmt: skip
    else:
        a, b, cc, d, e, f = _rk4(
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], h, f_half, f_end,
            c[C_KD], c[C_KM], c[C_G],
        )  # fmt: skip
    return (a, b, cc, d, e, f, s[6] * f_end, s[7] * f_end, s[8] * f_end), x


@_jit
def _with(s, j, value):
    """The 9-tuple s with element j replaced by value (snaps a located coordinate exactly)."""
    return (
        value if j == 0 else s[0],
        value if j == 1 else s[1],
        value if j == 2 else s[2],
        s[3],
        s[4],
        s[5],
        s[6],
        s[7],
        s[8],
    )


@_jit
def _hermite(x0, v0, x1, v1, h, th):
    """A coordinate at θ = τ/h on the cubic Hermite interpolant of one step (x, v at both ends)."""
    t2 = th * th
    t3 = t2 * th
    return (
        (2 * t3 - 3 * t2 + 1) * x0
        + (t3 - 2 * t2 + th) * h * v0
        + (-2 * t3 + 3 * t2) * x1
        + (t3 - t2) * h * v1
    )


@_jit
def _locate(x0, v0, x1, v1, h, target):
    """Time τ ∈ [0, h] at which a coordinate crosses ``target`` within one step.

    The coordinate goes from x0 (velocity v0) to x1 (velocity v1) over the step h. The crossing
    is found on the step's cubic Hermite interpolant, whose error is ~h⁴/384·|p⁗| ≈ 1e-10 m at
    h = 8 ms, far below the RK4 step's own error; the caller then reaches τ with one exact RK4
    sub-step. Safeguarded Newton in the bracket [0, 1] of θ = τ/h, 2-4 iterations, no flight
    evaluations.
    """
    a0 = x0 - target
    a1 = x1 - target
    m0 = h * v0
    m1 = h * v1
    lo, hi = 0.0, 1.0
    g_lo = a0
    th = a0 / (a0 - a1) if a0 != a1 else 0.5
    for _ in range(30):
        t2 = th * th
        t3 = t2 * th
        val = (2 * t3 - 3 * t2 + 1) * a0 + (t3 - 2 * t2 + th) * m0 + (-2 * t3 + 3 * t2) * a1
        val += (t3 - t2) * m1
        if abs(val) < 1e-13:  # m: far below the interpolant's own ~1e-10 m error
            break
        if (val > 0.0) == (g_lo > 0.0):
            lo, g_lo = th, val
        else:
            hi = th
        der = (6 * t2 - 6 * th) * a0 + (3 * t2 - 4 * th + 1) * m0 + (-6 * t2 + 6 * th) * a1
        der += (3 * t2 - 2 * th) * m1
        nxt = th - val / der if der != 0.0 else 0.5 * (lo + hi)
        if not (lo < nxt < hi):
            nxt = 0.5 * (lo + hi)
        done = abs(nxt - th) < 1e-14
        th = nxt
        if done:
            break
    return th * h


@_jit
def _bounce(s, r, e_n, mu, e_slope):
    """The table rebound (docs/physics.md §2) applied to the scalar 9-tuple state s.

    ``e_slope > 0``: the restitution of this impact is e_n − e_slope·|v_z|, clipped to
    [E_N_FLOOR, 1] (``BallParams.restitution``).
    """
    vx, vy, vz, wx, wy = s[3], s[4], s[5], s[6], s[7]
    if e_slope > 0.0:
        e_n = min(1.0, max(E_N_FLOOR, e_n - e_slope * abs(vz)))
    sx = vx - r * wy
    sy = vy + r * wx
    sn = math.sqrt(sx * sx + sy * sy)
    a = 0.4
    if sn > 0.0:
        a_s = mu * (1.0 + e_n) * abs(vz) / sn
        if 1.0 - 2.5 * a_s > 0.0:
            a = a_s
    k = 1.5 * a / r
    return (s[0], s[1], s[2], vx - a * sx, vy - a * sy, -e_n * vz, wx - k * sy, wy + k * sx, s[8])


@_jit
def _finite_in_world(s):
    """The 9-tuple state is finite and its position inside the world box."""
    total = s[3] + s[4] + s[5] + s[6] + s[7] + s[8]  # NaN or inf propagate into the sum
    return math.isfinite(total) and abs(s[0]) < _WORLD and abs(s[1]) < _WORLD and abs(s[2]) < _WORLD


@_jit
def _event_step(i, s, x, dt, t0, c, stop_on_table, ob, oi):
    """Advance ball i by one step of dt from the 9-tuple state s, locating and applying events.

    ``x``: the lift reciprocal of s (spin-ratio model; see :func:`_substep`). ``c`` holds the
    constants (slots ``C_*``); ``ob`` the float outputs (``OB_*``), ``oi`` the integer outputs
    (``OI_*``). Returns (alive, new state, its x).
    """
    r, e_n, mu, e_slope = c[C_R], c[C_E_N], c[C_MU], c[C_E_N_SLOPE]
    half_w, half_l = c[C_HALF_WIDTH], c[C_HALF_LENGTH]
    net_top, net_span, floor_z = c[C_NET_TOP], c[C_NET_HALF_SPAN], c[C_FLOOR_Z]
    y_stop, y_dir = c[C_Y_STOP], c[C_Y_DIR]
    h_left = dt
    t = t0
    for _ in range(16):
        e, x_e = _substep(s, h_left, c, x)
        if not _finite_in_world(e):
            _finish(i, s, t, FlightStatus.DIVERGED, ob, oi)
            return False, s, x
        # The net plane changes nothing unless the ball hits the net: a clearing pass is
        # recorded from the step's Hermite interpolant (accurate to ~1e-10 m) without
        # splitting the step; only events that change the state split it.
        tn = -1.0
        if (s[1] > 0.0 and e[1] <= 0.0) or (s[1] < 0.0 and e[1] >= 0.0):
            tn = _locate(s[1], s[4], e[1], e[4], h_left, 0.0)
        kind = _EV_NONE
        tau = h_left
        if s[2] > r and e[2] <= r:
            tau = _locate(s[2], s[5], e[2], e[5], h_left, r)
            kind = _EV_TABLE
        if y_dir * (s[1] - y_stop) < 0.0 and y_dir * (e[1] - y_stop) >= 0.0:
            tt = _locate(s[1], s[4], e[1], e[4], h_left, y_stop)
            if kind == _EV_NONE or tt < tau:
                kind, tau = _EV_PLANE, tt
        if tn >= 0.0 and (kind == _EV_NONE or tn <= tau):
            th = tn / h_left
            nx = _hermite(s[0], s[3], e[0], e[3], h_left, th)
            nz = _hermite(s[2], s[5], e[2], e[5], h_left, th)
            if oi[i, OI_NET] == 0:
                oi[i, OI_NET] = 1
                ob[i, OB_NET_T] = t + tn
                ob[i, OB_NET_P], ob[i, OB_NET_P + 1], ob[i, OB_NET_P + 2] = nx, 0.0, nz
            if abs(nx) <= net_span and nz < net_top + r:
                s, x = _substep(s, tn, c, x)
                s = _with(s, _Y, 0.0)
                _finish(i, s, t + tn, FlightStatus.NET, ob, oi)
                return False, s, x
        if kind == _EV_NONE:
            if e[2] < floor_z + r:
                _finish(i, e, t + h_left, FlightStatus.FLOOR, ob, oi)
                return False, e, x_e
            return True, e, x_e
        s, x = _substep(s, tau, c, x)
        t += tau
        h_left -= tau
        # A crossing recorded above lies before τ: the new segment starts past the net plane.
        if kind == _EV_TABLE:
            s = _with(s, _Z, r)
            if stop_on_table:
                _finish(i, s, t, FlightStatus.LANDED, ob, oi)
                return False, s, x
            if abs(s[0]) <= half_w and abs(s[1]) <= half_l:
                if oi[i, OI_BOUNCES] == 0:
                    ob[i, OB_BOUNCE_T] = t
                    for j in range(3):
                        ob[i, OB_BOUNCE_P + j] = s[j]
                        ob[i, OB_BOUNCE_V + j] = s[3 + j]
                        ob[i, OB_BOUNCE_W + j] = s[6 + j]
                oi[i, OI_BOUNCES] += 1
                s = _bounce(s, r, e_n, mu, e_slope)
                if c[C_AERO] == AERO_SPIN_RATIO:
                    x = _lift_recip(s[6], s[7], s[8], s[3], s[4], s[5], r, c[C_SR_S0])
        else:
            s = _with(s, _Y, y_stop)
            _finish(i, s, t, FlightStatus.PLANE, ob, oi)
            return False, s, x
        if h_left <= 1e-15:
            return True, s, x
    return True, s, x


@_jit
def _finish(i, s, t, status, ob, oi):
    """Record the end of ball i's flight: its status, time t and 9-tuple state s."""
    oi[i, OI_STATUS] = status
    ob[i, OB_T] = t
    for j in range(3):
        ob[i, OB_P + j] = s[j]
        ob[i, OB_V + j] = s[3 + j]
        ob[i, OB_W + j] = s[6 + j]


@_jit
def _fill_rows(rec, i, first, n_record, px, py, pz):
    for j in range(first, n_record):
        rec[i, j, 0], rec[i, j, 1], rec[i, j, 2] = px, py, pz


# --------------------------------------------------------------------------------------------
# Flight to events
# --------------------------------------------------------------------------------------------


@_jit_inline
def _move_or_flag(
    k, a, b, cc, d, e, f, px, py, pz, vx, vy, vz, alive, flag, r, floor_z, y_stop, y_dir
):
    """Slot k of the SIMD pass, branch-free: take the step's new state (a..f) or flag an event.

    A ball with an event in this step keeps its start-of-step state for the scalar pass.
    Returns 1 if it was flagged, else 0.
    """
    hit_table = (pz[k] > r) & (cc <= r)
    cross_net = ((py[k] > 0.0) & (b <= 0.0)) | ((py[k] < 0.0) & (b >= 0.0))
    cross_stop = (y_dir * (py[k] - y_stop) < 0.0) & (y_dir * (b - y_stop) >= 0.0)
    low = cc < floor_z + r
    # NaN fails the comparison; an infinite velocity shows in p one step later.
    good = a * a + b * b + cc * cc < _WORLD * _WORLD
    live = alive[k] > 0
    fl = live & (hit_table | cross_net | cross_stop | low | (not good))
    move = live & (not fl)
    flag[k] = fl
    px[k] = a if move else px[k]
    py[k] = b if move else py[k]
    pz[k] = cc if move else pz[k]
    vx[k] = d if move else vx[k]
    vy[k] = e if move else vy[k]
    vz[k] = f if move else vz[k]
    return fl


@_jit
def _fly_block(lo, hi, state, c, stop_on_table, dt, n_steps, n_record, ob, oi, rec):
    """Fly balls lo..hi-1 (one cache-resident block) for up to n_steps steps of dt."""
    m = hi - lo
    kd, km, g, lam, r = c[C_KD], c[C_KM], c[C_G], c[C_SPIN_DECAY], c[C_R]
    floor_z, y_stop, y_dir = c[C_FLOOR_Z], c[C_Y_STOP], c[C_Y_DIR]
    aero = c[C_AERO]
    kd0, kdre, kds, kl, s0 = c[C_SR_KD0], c[C_SR_KDRE], c[C_SR_KDS], c[C_SR_KL], c[C_SR_S0]
    px, py, pz = np.empty(m), np.empty(m), np.empty(m)
    vx, vy, vz = np.empty(m), np.empty(m), np.empty(m)
    wx, wy, wz = np.empty(m), np.empty(m), np.empty(m)
    alive = np.ones(m, dtype=np.uint8)
    flag = np.zeros(m, dtype=np.uint8)
    idx = np.arange(lo, hi)  # slot -> ball index; slots are compacted as balls stop
    for k in range(m):
        px[k], py[k], pz[k] = state[lo + k, 0], state[lo + k, 1], state[lo + k, 2]
        vx[k], vy[k], vz[k] = state[lo + k, 3], state[lo + k, 4], state[lo + k, 5]
        wx[k], wy[k], wz[k] = state[lo + k, 6], state[lo + k, 7], state[lo + k, 8]
    # The spin-ratio model keeps each ball's lift reciprocal from one step to the next.
    xs = np.zeros(m)
    if aero == AERO_SPIN_RATIO:
        for k in range(m):
            xs[k] = _lift_recip(wx[k], wy[k], wz[k], vx[k], vy[k], vz[k], r, s0)
    if n_record > 0:
        for k in range(m):
            rec[lo + k, 0, 0], rec[lo + k, 0, 1], rec[lo + k, 0, 2] = px[k], py[k], pz[k]
    f_half = math.exp(-lam * 0.5 * dt)
    f_end = math.exp(-lam * dt)
    n = m  # active slots
    n_alive = m
    n_filled = 1
    for step in range(n_steps):
        if n_alive == 0:
            break
        if 8 * n_alive <= 7 * n and n > 64:
            # Compact: move the balls still flying to the front, so that the SIMD pass no
            # longer spends its time on stopped balls (flights end at very different times).
            j = 0
            for k in range(n):
                if alive[k]:
                    px[j], py[j], pz[j] = px[k], py[k], pz[k]
                    vx[j], vy[j], vz[j] = vx[k], vy[k], vz[k]
                    wx[j], wy[j], wz[j] = wx[k], wy[k], wz[k]
                    xs[j] = xs[k]
                    idx[j] = idx[k]
                    alive[j] = 1
                    j += 1
            n = j
        n_flag = 0
        # SIMD pass over every active ball, branch-free and in place: a ball with an event in
        # this step keeps its start-of-step state for the scalar pass below. Few arrays on
        # purpose: LLVM vectorises only while its runtime alias checks stay few.
        # The model's branch stands outside the loop: each model has its own SIMD loop.
        if aero == AERO_SPIN_RATIO:
            for k in range(n):
                a, b, cc, d, e, f, x_end = _rk4_sr(
                    px[k], py[k], pz[k], vx[k], vy[k], vz[k], wx[k], wy[k], wz[k], xs[k],
                    dt, f_half, f_end, kd0, kdre, kds, kl, s0, r, g,
                )  # fmt: skip
                fl = _move_or_flag(
                    k, a, b, cc, d, e, f, px, py, pz, vx, vy, vz, alive, flag,
                    r, floor_z, y_stop, y_dir,
                )  # fmt: skip
                n_flag += fl
                xs[k] = x_end if (alive[k] > 0) & (not fl) else xs[k]
        else:
            for k in range(n):
                a, b, cc, d, e, f = _rk4(
                    px[k], py[k], pz[k], vx[k], vy[k], vz[k], wx[k], wy[k], wz[k],
                    dt, f_half, f_end, kd, km, g,
                )  # fmt: skip
                n_flag += _move_or_flag(
                    k, a, b, cc, d, e, f, px, py, pz, vx, vy, vz, alive, flag,
                    r, floor_z, y_stop, y_dir,
                )  # fmt: skip
        if lam > 0.0:
            # Spin decay in flight (absent in the paper's model: kept out of the loop above).
            for k in range(n):
                move = (alive[k] > 0) & (flag[k] == 0)
                wx[k] = wx[k] * f_end if move else wx[k]
                wy[k] = wy[k] * f_end if move else wy[k]
                wz[k] = wz[k] * f_end if move else wz[k]
        if n_flag > 0:
            # Scalar pass over the few balls with an event in this step.
            for k in range(n):
                if flag[k]:
                    cur = (px[k], py[k], pz[k], vx[k], vy[k], vz[k], wx[k], wy[k], wz[k])
                    ok, s, xs[k] = _event_step(
                        idx[k], cur, xs[k], dt, step * dt, c, stop_on_table, ob, oi
                    )
                    px[k], py[k], pz[k], vx[k], vy[k], vz[k] = s[0], s[1], s[2], s[3], s[4], s[5]
                    wx[k], wy[k], wz[k] = s[6], s[7], s[8]
                    if not ok:
                        alive[k] = 0
                        n_alive -= 1
                        if n_record > 0:
                            _fill_rows(rec, idx[k], step + 1, n_record, s[0], s[1], s[2])
        if step + 1 < n_record:
            n_filled = step + 2
            for k in range(n):
                if alive[k]:
                    i = idx[k]
                    rec[i, step + 1, 0], rec[i, step + 1, 1], rec[i, step + 1, 2] = (
                        px[k],
                        py[k],
                        pz[k],
                    )
    # Balls still flying: timeout.
    for k in range(n):
        if alive[k]:
            i = idx[k]
            oi[i, OI_STATUS] = FlightStatus.TIMEOUT
            ob[i, OB_T] = n_steps * dt
            ob[i, OB_P], ob[i, OB_P + 1], ob[i, OB_P + 2] = px[k], py[k], pz[k]
            ob[i, OB_V], ob[i, OB_V + 1], ob[i, OB_V + 2] = vx[k], vy[k], vz[k]
            ob[i, OB_W], ob[i, OB_W + 1], ob[i, OB_W + 2] = wx[k], wy[k], wz[k]
            if n_record > 0:
                _fill_rows(rec, i, n_filled, n_record, px[k], py[k], pz[k])


@njit(cache=True, parallel=True)
def fly_parallel(state, c, stop_on_table, dt, n_steps, n_record, ob, oi, rec):
    """Flight to events, threads over blocks of balls (see the module docstring for the slots).

    Args:
        state: (N, 9) p, v, w at the start.
        c: (N_CONST,) constants, slots ``C_*``.
        stop_on_table: end each flight at its first contact with the table plane.
        dt: step, s.
        n_steps: most steps per ball.
        n_record: positions to record per ball.
        ob: (N, N_OUT_FLOAT) float outputs, written (slots ``OB_*``); zeros on entry.
        oi: (N, N_OUT_INT) int32 outputs, written (slots ``OI_*``); zeros on entry.
        rec: (N, n_record, 3) recorded positions, written.
    """
    n = state.shape[0]
    n_blocks = (n + BLOCK - 1) // BLOCK
    for b in prange(n_blocks):
        _fly_block(
            b * BLOCK,
            min(n, (b + 1) * BLOCK),
            state,
            c,
            stop_on_table,
            dt,
            n_steps,
            n_record,
            ob,
            oi,
            rec,
        )


@_jit
def fly_serial(state, c, stop_on_table, dt, n_steps, n_record, ob, oi, rec):
    """:func:`fly_parallel` in one thread (small batches: threads cost more than they save)."""
    n = state.shape[0]
    for lo in range(0, n, BLOCK):
        _fly_block(
            lo, min(n, lo + BLOCK), state, c, stop_on_table, dt, n_steps, n_record, ob, oi, rec
        )


@_jit
def fly_one(i, state, c, stop_on_table, dt, n_steps, n_record, ob, oi, rec):
    """Ball i of :func:`fly_serial`'s arguments alone, as a scalar loop: the same numbers.

    For one ball at a time (the real-time controller) the blocked kernel's vectorised loops
    cost more than their arithmetic (~180 ns a step against ~40). The step, the event tests
    and the event pass are :func:`_fly_block`'s for a block of one ball; keep the two
    together. ``ob[i]`` and ``oi[i]`` must be zero on entry.
    """
    kd, km, g, lam, r = c[C_KD], c[C_KM], c[C_G], c[C_SPIN_DECAY], c[C_R]
    floor_z, y_stop, y_dir = c[C_FLOOR_Z], c[C_Y_STOP], c[C_Y_DIR]
    aero = c[C_AERO]
    kd0, kdre, kds, kl, s0 = c[C_SR_KD0], c[C_SR_KDRE], c[C_SR_KDS], c[C_SR_KL], c[C_SR_S0]
    sr = aero == AERO_SPIN_RATIO
    px, py, pz = state[i, 0], state[i, 1], state[i, 2]
    vx, vy, vz = state[i, 3], state[i, 4], state[i, 5]
    wx, wy, wz = state[i, 6], state[i, 7], state[i, 8]
    xs = _lift_recip(wx, wy, wz, vx, vy, vz, r, s0) if sr else 0.0
    if n_record > 0:
        rec[i, 0, 0], rec[i, 0, 1], rec[i, 0, 2] = px, py, pz
    f_half = math.exp(-lam * 0.5 * dt)
    f_end = math.exp(-lam * dt)
    for step in range(n_steps):
        x_end = xs
        if sr:
            a, b, cc, d, e, f, x_end = _rk4_sr(
                px, py, pz, vx, vy, vz, wx, wy, wz, xs,
                dt, f_half, f_end, kd0, kdre, kds, kl, s0, r, g,
            )  # fmt: skip
        else:
            a, b, cc, d, e, f = _rk4(
                px, py, pz, vx, vy, vz, wx, wy, wz, dt, f_half, f_end, kd, km, g
            )  # fmt: skip
        hit_table = (pz > r) & (cc <= r)
        cross_net = ((py > 0.0) & (b <= 0.0)) | ((py < 0.0) & (b >= 0.0))
        cross_stop = (y_dir * (py - y_stop) < 0.0) & (y_dir * (b - y_stop) >= 0.0)
        low = cc < floor_z + r
        good = a * a + b * b + cc * cc < _WORLD * _WORLD
        if hit_table | cross_net | cross_stop | low | (not good):
            cur = (px, py, pz, vx, vy, vz, wx, wy, wz)
            ok, s, xs = _event_step(i, cur, xs, dt, step * dt, c, stop_on_table, ob, oi)
            px, py, pz, vx, vy, vz = s[0], s[1], s[2], s[3], s[4], s[5]
            wx, wy, wz = s[6], s[7], s[8]
            if not ok:
                if n_record > 0:
                    _fill_rows(rec, i, step + 1, n_record, px, py, pz)
                return
        else:
            px, py, pz, vx, vy, vz = a, b, cc, d, e, f
            xs = x_end
            if lam > 0.0:
                wx, wy, wz = wx * f_end, wy * f_end, wz * f_end
        if step + 1 < n_record:
            rec[i, step + 1, 0], rec[i, step + 1, 1], rec[i, step + 1, 2] = px, py, pz
    oi[i, OI_STATUS] = FlightStatus.TIMEOUT
    ob[i, OB_T] = n_steps * dt
    ob[i, OB_P], ob[i, OB_P + 1], ob[i, OB_P + 2] = px, py, pz
    ob[i, OB_V], ob[i, OB_V + 1], ob[i, OB_V + 2] = vx, vy, vz
    ob[i, OB_W], ob[i, OB_W + 1], ob[i, OB_W + 2] = wx, wy, wz
    if n_record > 0:
        _fill_rows(
            rec, i, n_steps + 1 if n_steps + 1 < n_record else n_record, n_record, px, py, pz
        )


# --------------------------------------------------------------------------------------------
# Free flight for a fixed duration
# --------------------------------------------------------------------------------------------


@_jit_inline
def _advance(px, py, pz, vx, vy, vz, wx, wy, wz, xs, n_steps, h, f_half, f_end, euler, c):
    """n_steps steps of h over one block of component arrays, in place (SIMD over the balls).

    ``euler``: p⁺ = p + h v, v⁺ = v + h a(v, w); else classical RK4. The spin is then scaled by
    f_end (the decay over h; f_half is the decay over h/2, for RK4's middle stages). ``c``: the
    constants (the flight slots ``C_KD``, ``C_KM``, ``C_G``, ``C_R``, ``C_AERO``, ``C_SR_*``).
    ``xs``: the spin-ratio model's lift reciprocal of each ball (:func:`_lift_recip`), kept
    up to date by the RK4 loop.
    """
    m = px.shape[0]
    kd, km, g, r, aero = c[C_KD], c[C_KM], c[C_G], c[C_R], c[C_AERO]
    kd0, kdre, kds, kl, s0 = c[C_SR_KD0], c[C_SR_KDRE], c[C_SR_KDS], c[C_SR_KL], c[C_SR_S0]
    sr = aero == AERO_SPIN_RATIO
    for _ in range(n_steps):
        # One loop per scheme and model (branches outside the loops keep them vectorised).
        if euler and sr:
            for k in range(m):
                q = vx[k] * vx[k] + vy[k] * vy[k] + vz[k] * vz[k]
                sp = math.sqrt(q)
                wn = math.sqrt(wx[k] * wx[k] + wy[k] * wy[k] + wz[k] * wz[k])
                x = _lift_recip(wx[k], wy[k], wz[k], vx[k], vy[k], vz[k], r, s0)
                ax, ay, az = _acc_sr(
                    vx[k], vy[k], vz[k], wx[k], wy[k], wz[k], sp, kdre * q + kds * wn, kl * x,
                    0.0, kd0, g,
                )  # fmt: skip
                px[k] = px[k] + h * vx[k]
                py[k] = py[k] + h * vy[k]
                pz[k] = pz[k] + h * vz[k]
                vx[k] = vx[k] + h * ax
                vy[k] = vy[k] + h * ay
                vz[k] = vz[k] + h * az
        elif euler:
            for k in range(m):
                ax, ay, az = _acc(vx[k], vy[k], vz[k], wx[k], wy[k], wz[k], kd, km, g)
                px[k] = px[k] + h * vx[k]
                py[k] = py[k] + h * vy[k]
                pz[k] = pz[k] + h * vz[k]
                vx[k] = vx[k] + h * ax
                vy[k] = vy[k] + h * ay
                vz[k] = vz[k] + h * az
        elif sr:
            for k in range(m):
                a, b, cc, d, e, f, x_end = _rk4_sr(
                    px[k], py[k], pz[k], vx[k], vy[k], vz[k], wx[k], wy[k], wz[k], xs[k],
                    h, f_half, f_end, kd0, kdre, kds, kl, s0, r, g,
                )  # fmt: skip
                px[k], py[k], pz[k], vx[k], vy[k], vz[k], xs[k] = a, b, cc, d, e, f, x_end
        else:
            for k in range(m):
                a, b, cc, d, e, f = _rk4(
                    px[k], py[k], pz[k], vx[k], vy[k], vz[k], wx[k], wy[k], wz[k],
                    h, f_half, f_end, kd, km, g,
                )  # fmt: skip
                px[k], py[k], pz[k], vx[k], vy[k], vz[k] = a, b, cc, d, e, f
        if f_end != 1.0:
            # Its own loop: the step loop above then keeps few arrays and stays vectorised.
            for k in range(m):
                wx[k] = wx[k] * f_end
                wy[k] = wy[k] * f_end
                wz[k] = wz[k] * f_end


@_jit
def _free_block(lo, hi, state, p_out, v_out, steps, factors, euler, c):
    """Free flight of balls lo..hi-1 (one cache-resident block); see :func:`free_flight_serial`."""
    m = hi - lo
    px, py, pz = np.empty(m), np.empty(m), np.empty(m)
    vx, vy, vz = np.empty(m), np.empty(m), np.empty(m)
    wx, wy, wz = np.empty(m), np.empty(m), np.empty(m)
    for k in range(m):
        px[k], py[k], pz[k] = state[lo + k, 0], state[lo + k, 1], state[lo + k, 2]
        vx[k], vy[k], vz[k] = state[lo + k, 3], state[lo + k, 4], state[lo + k, 5]
        wx[k], wy[k], wz[k] = state[lo + k, 6], state[lo + k, 7], state[lo + k, 8]
    xs = np.zeros(m)
    if c[C_AERO] == AERO_SPIN_RATIO:
        for k in range(m):
            xs[k] = _lift_recip(wx[k], wy[k], wz[k], vx[k], vy[k], vz[k], c[C_R], c[C_SR_S0])
    for j in range(steps.shape[0]):
        h, f_half, f_end = factors[j, 0], factors[j, 1], factors[j, 2]
        _advance(px, py, pz, vx, vy, vz, wx, wy, wz, xs, steps[j], h, f_half, f_end, euler, c)
    for k in range(m):
        p_out[lo + k, 0], p_out[lo + k, 1], p_out[lo + k, 2] = px[k], py[k], pz[k]
        v_out[lo + k, 0], v_out[lo + k, 1], v_out[lo + k, 2] = vx[k], vy[k], vz[k]


@_jit
def free_flight_serial(state, p_out, v_out, steps, factors, euler, c):
    """Free flight (no events) of a batch of balls in one thread.

    The flight is a sequence of legs: leg j is ``steps[j]`` steps of ``factors[j, 0]`` seconds,
    with spin-decay factors ``factors[j, 1]`` (over half a step) and ``factors[j, 2]`` (over a
    step); e.g. the full steps of dt, then one partial step to reach the duration exactly.

    Args:
        state: (N, 9) p, v, w at the start (m, m/s, rad/s).
        p_out: (N, 3) m, written with the positions at the end.
        v_out: (N, 3) m/s, written with the velocities at the end.
        steps: (n_legs,) int64, steps per leg.
        factors: (n_legs, 3) per leg: step h (s), decay factor over h/2, decay factor over h.
        euler: explicit Euler instead of RK4 (the half-step factor is then unused).
        c: (N_CONST,) constants (:func:`flight_constants`); only the flight slots are read.
    """
    n = state.shape[0]
    for lo in range(0, n, BLOCK):
        _free_block(lo, min(n, lo + BLOCK), state, p_out, v_out, steps, factors, euler, c)


@njit(cache=True, parallel=True)
def free_flight_parallel(state, p_out, v_out, steps, factors, euler, c):
    """:func:`free_flight_serial` with threads over blocks of balls (large batches)."""
    n = state.shape[0]
    n_blocks = (n + BLOCK - 1) // BLOCK
    for b in prange(n_blocks):
        _free_block(
            b * BLOCK,
            min(n, (b + 1) * BLOCK),
            state,
            p_out,
            v_out,
            steps,
            factors,
            euler,
            c,
        )
