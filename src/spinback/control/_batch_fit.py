"""The trajectory fit of many balls from a cold start, compiled: ``estimate_hit_state``'s
algorithm ball by ball, without numpy's per-call overhead.

:func:`spinback.control.estimate.estimate_hit_state` fits a batch in numpy: every iteration
is a handful of array calls over the balls still active, which for long windows (a streaming
window of 60-200 frames through the bounce) costs about 1 ms per ball, most of it overhead.
This module runs the same algorithm for one ball at a time on the compiled single-ball
pieces of the stroke controller (:mod:`spinback.control._realtime`: the flight model on the
frames, the forward-difference Jacobian, Levenberg-Marquardt with its damping, convergence
test and covariance, the outlier rule, the flight to the hitting plane and the hit's
covariance), started as the batched fit starts:

1. the quadratic start per axis with the spin that explains its curvature;
2. a window that holds a bounce (its lowest frame is within 3 cm of the table and not the
   last one, with ≥ 2 frames before it): a line fit under gravity of the frames before it,
   a fit of those alone (with ≥ 4 of them), the whole window from there, and, if that does
   not explain the frames (reduced χ² > 4), seven more starts (spin 0 and ±σ_ω along each
   axis), the lowest cost winning;
3. with ``multi_start``, the better of the fits from that state and from it with spin 0;
4. the final fit, one refit without the outlying frames, the flight to the plane.

The numbers agree with the batched fit to the fit's tolerance, not bit for bit: the same
minimum, reached by flights that stop at each ball's own last frame rather than at the
chunk's, with exact identity columns of the Jacobian where the batched quotients give them
to ~1e-10, and a bounce test on the ball's own last frame.
"""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np

from spinback.control._realtime import (
    _ACCEPT_CHI2,
    _PIVOTS,
    CF_G,
    CF_LAMBDA,
    CF_MIN_POINTS,
    CF_OBS_DT,
    CF_OUTLIER,
    CF_PRIOR,
    CF_R,
    KERNEL_SOURCE,
    OUT_SIZE,
    _count,
    _decide,
    _initial_guess,
    _jit,
    _last_used,
    _lu_solve,
    _on_grid,
    fresh_fit,
    hit_flight,
    hit_out,
    track_sources,
)
from spinback.control._realtime import __file__ as _realtime_source

__all__ = ["FLAG_CONVERGED", "FLAG_COV_OK", "FLAG_ENOUGH", "N_FLAGS", "fit_batch"]

# Integer outputs per ball (``flags``).
FLAG_ENOUGH = 0  #: enough frames for a fit
FLAG_CONVERGED = 1  #: the final Levenberg-Marquardt converged
FLAG_STATUS = 2  #: FlightStatus of the flight to the plane
FLAG_COV_OK = 3  #: the hit's covariance was propagated
FLAG_ITERATIONS = 4  #: Jacobians evaluated, all stages
FLAG_USED = 5  #: frames in the final fit (outliers dropped)
N_FLAGS = 6

_BOUNCE_Z = 0.03  # m above z = r: a lowest frame this low is a bounce (estimate._before_bounce)


@_jit
def _line_guess(frames, used, span, cf, theta, sc):
    """θ from a line fit in t per axis under gravity (p₀, v₀; a = −g e_z; spin 0) over the
    frames in ``used`` (``estimate._initial_guess(gravity_only=True)``)."""
    gram = sc[0:4].reshape((2, 2))
    lu = sc[4:8].reshape((2, 2))
    rhs, x = sc[8:10], sc[10:12]
    for i in range(2):
        for j in range(2):
            gram[i, j] = 0.0
    for k in range(span + 1):
        if used[k]:
            t = frames[k, 3]
            gram[0, 0] += 1.0
            gram[0, 1] += t
            gram[1, 1] += t * t
    gram[1, 0] = gram[0, 1]
    ridge = 1e-12 * max(gram[0, 0] + gram[1, 1], 1.0)
    gram[0, 0] += ridge
    gram[1, 1] += ridge
    half_g = 0.5 * cf[CF_G]
    for a in range(3):
        rhs[0] = 0.0
        rhs[1] = 0.0
        for k in range(span + 1):
            if used[k]:
                t = frames[k, 3]
                z = frames[k, a] + (half_g * t * t if a == 2 else 0.0)
                rhs[0] += z
                rhs[1] += t * z
        _lu_solve(gram, rhs, 2, x, lu, sc[_PIVOTS : _PIVOTS + 2])
        theta[a] = x[0]
        theta[3 + a] = x[1]
        theta[6 + a] = 0.0


@_jit
def _fit(theta, used, span, grid, frames, cf, c_fit, b):
    """A fit from θ with fresh damping (:func:`~spinback.control._realtime.fresh_fit`):
    (cost, iterations, at a minimum with its Jacobian in ``b``: it converged on the decrement
    at its last Jacobian, so that ``b.jac`` and the flights of ``b`` are those of θ)."""
    cost, _, conv, done, fresh, _ = fresh_fit(theta, frames, used, span, grid, cf, c_fit, b)
    return cost, done, conv and fresh


@_jit
def _across_bounce(frames, used, pre, span, grid, theta, start, trial, cf, c_fit, b):
    """θ for a window with a bounce (step 2 of the module docstring); ``pre`` holds the frames
    before the lowest one. Returns (iterations spent, the cost at θ, whether ``b`` holds θ's
    converged Jacobian: the whole-window fit explained the frames at once)."""
    n_pre = _count(pre, span + 1)
    last_pre = _last_used(pre, span)
    _line_guess(frames, pre, last_pre, cf, theta, b.scratch)
    iters = 0
    if n_pre >= 4:
        _, done, _ = _fit(theta, pre, last_pre, grid, frames, cf, c_fit, b)
        iters += done
    for j in range(9):
        start[j] = theta[j]
    cost, done, ready = _fit(theta, used, span, grid, frames, cf, c_fit, b)
    iters += done
    n_data = 3.0 * max(_count(used, span + 1), 1)
    if 2.0 * cost / n_data <= _ACCEPT_CHI2:
        return iters, cost, ready
    prior = cf[CF_PRIOR]
    scale = 100.0 / math.sqrt(3.0) if prior == 0.0 else 1.0 / prior
    most = 0
    for s in range(7):
        for j in range(6):
            trial[j] = start[j]
        for j in range(3):
            trial[6 + j] = 0.0
        if s > 0:
            trial[6 + (s - 1) // 2] = scale if s % 2 == 1 else -scale
        c, done, _ = _fit(trial, used, span, grid, frames, cf, c_fit, b)
        most = max(most, done)
        if c < cost:
            cost = c
            for j in range(9):
                theta[j] = trial[j]
    return iters + most, cost, False


@_jit
def _one(frames, n, cf, c_fit, c_hit, b, pre, start, trial, multi_start):
    """Fit one ball's frames 0..n − 1 (all in the fit at first) and fly it to the plane.

    Returns (enough, converged, status, covariance ok, iterations, frames used); θ is left in
    ``b.theta``, its covariance in ``b.cov``, the hit in ``b.out`` and its covariance in
    ``b.hit_cov``.
    """
    used, theta = b.used, b.theta
    span = n - 1
    for k in range(n):
        used[k] = 1
    if n < int(cf[CF_MIN_POINTS]):
        # Too few frames: the mean of what was seen, at rest, flagged (as the batched fit).
        for j in range(9):
            theta[j] = 0.0
        for k in range(n):
            for a in range(3):
                theta[a] += frames[k, a] / n
        for i in range(9):
            for j in range(9):
                b.cov[i, j] = 0.0
        for i in range(10):
            for j in range(10):
                b.hit_cov[i, j] = 0.0
        status, t_end = hit_flight(theta, cf, c_hit, b)
        hit_out(t_end, b)
        return False, False, status, False, 0, n
    grid = _on_grid(frames, used, span, cf[CF_OBS_DT])
    _initial_guess(frames, used, span, cf, theta, b.scratch)
    iters = 0
    kmin = 0
    zmin = math.inf
    for k in range(n):
        if frames[k, 2] < zmin:
            zmin = frames[k, 2]
            kmin = k
    for k in range(n):
        pre[k] = 1 if k < kmin else 0
    # The final fit starts from θ's converged Jacobian when a stage left it in ``b``: its
    # first iteration would fly the same flights again and stop on the same decrement.
    cost, ready = math.nan, False
    if kmin < span and zmin < cf[CF_R] + _BOUNCE_Z and kmin >= 2:
        done, cost, ready = _across_bounce(
            frames, used, pre, span, grid, theta, start, trial, cf, c_fit, b
        )
        iters += done
    if multi_start:
        for j in range(9):
            trial[j] = theta[j]
        for j in range(3):
            trial[6 + j] = 0.0
        cost, done, _ = _fit(theta, used, span, grid, frames, cf, c_fit, b)
        c, more, _ = _fit(trial, used, span, grid, frames, cf, c_fit, b)
        if c < cost:
            for j in range(9):
                theta[j] = trial[j]
        iters += max(done, more)
        ready = False  # the winner's Jacobian is not the last one flown
    _, conv, status, cov_ok, more = _decide(
        frames,
        used,
        n,
        theta,
        cost if ready else math.nan,
        ready,
        cf[CF_LAMBDA],
        cf[CF_OUTLIER] > 0.0,
        cf,
        c_fit,
        c_hit,
        b,
    )
    return True, conv, status, cov_ok, iters + more, _count(used, n)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def fit_batch(
    frames, counts, cf, c_fit, c_hit, b, multi_start, theta, cov, hit, hit_cov, rms, flags
):
    """Fit every ball and fly it to the hitting plane.

    Args:
        frames: (N, K, 4) each ball's frames (x, y, z m; t s after the fitted state), in time
            order, the first ``counts[i]`` rows valid.
        counts: (N,) int, frames per ball.
        cf, c_fit, c_hit: the fit's settings and the flight constants of the fit's table and
            of the hit flight (:mod:`spinback.control._realtime`).
        b: :class:`~spinback.control._realtime.RealtimeBuffers` for K frames (one per
            thread: the function releases the GIL, and threads over slices of the balls
            give the same numbers).
        multi_start: step 3 of the module docstring.
        theta, cov, hit, hit_cov, rms, flags: outputs (N, 9), (N, 9, 9), (N, OUT_SIZE),
            (N, 10, 10), (N,) m and (N, N_FLAGS) int.
    """
    pre = np.zeros(frames.shape[1], dtype=np.uint8)
    start = np.zeros(9)
    trial = np.zeros(9)
    for i in range(frames.shape[0]):
        n = counts[i]
        fr = frames[i]
        enough, conv, status, cov_ok, iters, n_used = _one(
            fr, n, cf, c_fit, c_hit, b, pre, start, trial, multi_start
        )
        theta[i] = b.theta
        cov[i] = b.cov
        hit_cov[i] = b.hit_cov
        for j in range(OUT_SIZE):
            hit[i, j] = b.out[j]
        sq = 0.0
        if enough:
            for k in range(n):
                if b.used[k]:
                    for a in range(3):
                        e = b.pos[0, k, a] - fr[k, a]
                        sq += e * e
        rms[i] = math.sqrt(sq / max(n_used, 1)) if enough else 0.0
        flags[i, FLAG_ENOUGH] = enough
        flags[i, FLAG_CONVERGED] = conv
        flags[i, FLAG_STATUS] = status
        flags[i, FLAG_COV_OK] = cov_ok
        flags[i, FLAG_ITERATIONS] = iters
        flags[i, FLAG_USED] = n_used


# fit_batch carries the code of the controller's pieces and of the flight kernel.
track_sources((fit_batch,), (KERNEL_SOURCE, Path(_realtime_source)))
