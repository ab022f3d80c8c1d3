"""Cleaning and segmenting recorded trajectories: dropouts, jumps, and table bounces.

Bounces are not labelled in any of the recordings, so they are found from the height: a local
minimum of z near the contact height, with the ball clearly descending before and ascending
after. The contact itself falls between two samples; it is located by intersecting quadratic
fits of the samples just before and just after the minimum (at 180 Hz the lowest sample is up
to ~5 mm above the true contact, the intersection is within ~1 mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback.data.trajectory import Trajectory

__all__ = [
    "Bounce",
    "dropout_mask",
    "find_bounces",
    "frame_steps",
    "jump_index",
    "per_frame_displacement",
    "split_at_bounces",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Bounce:
    """A table contact found in a recording.

    Attributes:
        index: index of the lowest sample near the contact.
        t: s, estimated contact time (between samples).
        position: (3,) m, estimated ball centre at contact.
        v_in: (3,) m/s, velocity just before contact (from the fit of the samples before).
        v_out: (3,) m/s, velocity just after contact (from the fit of the samples after).
    """

    index: int
    t: float
    position: FloatArray
    v_in: FloatArray
    v_out: FloatArray


def dropout_mask(positions: ArrayLike, velocities: ArrayLike | None = None) -> NDArray[np.bool_]:
    """Rows a tracker filled in without a measurement.

    A row is a dropout when its position is exactly (0, 0, 0), when it repeats the previous
    row's position exactly (a tracker holding its last value: a real moving ball never repeats
    to the last bit), or when its velocity is exactly (0, 0, 0) (the trackers of the MPI data
    write zeros when the velocity estimate is missing).

    Args:
        positions: (T, 3) m.
        velocities: (T, 3) m/s, or None.

    Returns:
        (T,) bool, True for dropout rows.
    """
    p = np.asarray(positions, dtype=np.float64)
    bad = np.all(p == 0.0, axis=1)
    bad[1:] |= np.all(p[1:] == p[:-1], axis=1)
    if velocities is not None:
        bad |= np.all(np.asarray(velocities, dtype=np.float64) == 0.0, axis=1)
    return bad


def jump_index(t: ArrayLike, positions: ArrayLike, factor: float = 2.5) -> int | None:
    """First row reached by an implausible jump, or None.

    A step whose speed |Δp|/Δt exceeds ``factor`` times the median step speed of the recording
    is a jump (a lost track resumed elsewhere, or skipped samples in a recording without
    timestamps, after which the time axis is wrong).

    Args:
        t: (T,) s.
        positions: (T, 3) m.
        factor: threshold relative to the median speed.

    Returns:
        The index of the row after the first jump, or None if there is none.
    """
    t = np.asarray(t, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    if t.size < 3:
        return None
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    limit = factor * float(np.median(speed))
    hits = np.flatnonzero(speed > limit)
    return int(hits[0]) + 1 if hits.size else None


def frame_steps(
    positions: ArrayLike,
    velocities: ArrayLike,
    frame_period: float,
    *,
    iterations: int = 4,
    window: int = 9,
) -> NDArray[np.int64]:
    """Camera frames between consecutive samples of a recording without timestamps.

    The MPI ball-gun recordings are stored "every 10 ms", but |Δp|/|v| between samples
    clusters at 5.5 ms and 11 ms (and a few at 16.5 ms): a ~180 Hz camera read out every second
    frame, sometimes every frame. Each step is therefore a whole number of frames n_i ≥ 1.
    First guess n_i = round(|Δp_i| / (|v̄_i| τ)) from the tracker velocities; then, a few
    times, the per-frame displacement is smoothed along the recording (running median of
    |Δp_i|/n_i, which varies slowly) and n_i = round(|Δp_i| / smoothed) again, so that the
    tracker's velocity noise does not flip a count. Position noise (~2 mm against ~20 mm per
    frame at 4 m/s) does not either.

    Args:
        positions: (T, 3) m, without dropout rows.
        velocities: (T, 3) m/s, the tracker's estimates.
        frame_period: s, the camera's frame period τ.
        iterations: smoothing passes.
        window: samples in the running median.

    Returns:
        (T − 1,) int64, frames per step (≥ 1).
    """
    if not frame_period > 0:
        raise ValueError(f"frame_period must be positive, got {frame_period!r}")
    p = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if ds.size == 0:
        return np.zeros(0, dtype=np.int64)
    speed = np.linalg.norm(0.5 * (v[1:] + v[:-1]), axis=1)
    steps = np.maximum(1, np.rint(ds / np.maximum(speed, 1e-6) / frame_period)).astype(np.int64)
    for _ in range(iterations):
        smooth = per_frame_displacement(ds, steps, window=window)
        steps = np.maximum(1, np.rint(ds / np.maximum(smooth, 1e-9))).astype(np.int64)
    return steps


def per_frame_displacement(
    step_lengths: ArrayLike, steps: ArrayLike, *, window: int = 9
) -> FloatArray:
    """m, per step of a recording: the running median (over ``window`` steps, the ends
    repeated) of the step's length |Δp| divided by its frame count: the displacement per
    camera frame that :func:`frame_steps` rounds each step's count by.

    Args:
        step_lengths: (T − 1,) m, |Δp| of each step.
        steps: (T − 1,) frames per step.
        window: steps in the running median.

    Returns:
        (T − 1,) m.
    """
    per = np.asarray(step_lengths, dtype=np.float64) / np.asarray(steps, dtype=np.float64)
    padded = np.pad(per, window // 2, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(padded, window), axis=1)


def _polyfit(t: FloatArray, p: FloatArray, t0: float) -> FloatArray:
    """Quadratic fit of each coordinate around t0: (3 coefficients high→low, 3 axes)."""
    return np.polyfit(t - t0, p, 2)


def _eval(c: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    pos = c[0] * dt * dt + c[1] * dt + c[2]
    vel = 2.0 * c[0] * dt + c[1]
    return pos, vel


def find_bounces(
    t: ArrayLike,
    positions: ArrayLike,
    *,
    contact_z: float,
    tol: float = 0.04,
    window: int = 6,
    min_speed: float = 0.3,
    min_separation: float = 0.04,
) -> list[Bounce]:
    """Table bounces of one recording (z is up).

    Args:
        t: (T,) s, increasing.
        positions: (T, 3) m.
        contact_z: m, the approximate ball-centre height at contact (r = 0.02 in the world
            frame; in a lab frame, the level of the lowest samples).
        tol: m, a candidate minimum must lie below ``contact_z + tol``.
        window: samples on each side used for the quadratic fits (at least 3 must exist).
        min_speed: m/s, the fits must descend before and ascend after faster than this.
        min_separation: s, of two candidates closer than this only the lower is kept.

    Returns:
        The bounces in time order.
    """
    t = np.asarray(t, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    z = p[:, 2]
    n = z.size
    cand = [
        i
        for i in range(1, n - 1)
        if z[i] <= z[i - 1] and z[i] <= z[i + 1] and z[i] < contact_z + tol
    ]
    kept: list[int] = []
    for i in cand:
        if kept and t[i] - t[kept[-1]] < min_separation:
            if z[i] < z[kept[-1]]:
                kept[-1] = i
            continue
        kept.append(i)
    out: list[Bounce] = []
    for i in kept:
        pre = np.arange(max(0, i - window), i)
        post = np.arange(i + 1, min(n, i + 1 + window))
        if pre.size < 3 or post.size < 3:
            continue
        ti = float(t[i])
        c_pre = _polyfit(t[pre], p[pre], ti)
        c_post = _polyfit(t[post], p[post], ti)
        if _eval(c_pre, 0.0)[1][2] > -min_speed or _eval(c_post, 0.0)[1][2] < min_speed:
            continue
        # Contact: z_pre(τ) = z_post(τ) for τ between the neighbouring samples.
        lo, hi = float(t[i - 1] - ti), float(t[i + 1] - ti)
        roots = np.roots(c_pre[:, 2] - c_post[:, 2])
        roots = roots[np.isreal(roots)].real
        roots = roots[(roots >= lo) & (roots <= hi)]
        tau = float(roots[np.argmin(np.abs(roots))]) if roots.size else 0.0
        p_pre, v_in = _eval(c_pre, tau)
        p_post, v_out = _eval(c_post, tau)
        pos = 0.5 * (p_pre + p_post)
        out.append(Bounce(index=i, t=ti + tau, position=pos, v_in=v_in, v_out=v_out))
    return out


def split_at_bounces(
    trajectory: Trajectory, bounces: list[Bounce] | None = None, *, r: float = 0.02
) -> list[Trajectory]:
    """Cut a world-frame trajectory into its free flights between table bounces.

    Args:
        trajectory: world frame (table surface z = 0).
        bounces: from :func:`find_bounces`; found with ``contact_z = r`` when None.
        r: ball radius, m.

    Returns:
        One trajectory per flight segment (samples strictly between contacts), in time order;
        segments with no sample are left out. ``source`` gains ``#segment k``.
    """
    if bounces is None:
        bounces = find_bounces(trajectory.t, trajectory.positions, contact_z=r)
    edges = [-np.inf, *(b.t for b in bounces), np.inf]
    out = []
    for k in range(len(edges) - 1):
        mask = (trajectory.t > edges[k]) & (trajectory.t < edges[k + 1])
        if mask.any():
            seg = trajectory.rows(mask)
            out.append(seg.replace(source=f"{trajectory.source}#segment {k}"))
    return out
