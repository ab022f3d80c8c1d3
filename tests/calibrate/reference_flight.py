"""Independent truth for the calibration tests: recorded flights from scipy's DOP853.

Positions at arbitrary sample times through one table bounce, integrated by
``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10) with its dense output and a contact event,
the rebound applied with :func:`spinback.physics.table_rebound` (the contact map, tested
against the reference vectors in tests/physics). Nothing here uses ``fly``.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from spinback.data import Trajectory
from spinback.physics import BallParams, table_rebound


def _rhs(params: BallParams, w: np.ndarray):
    def f(_t: float, y: np.ndarray) -> np.ndarray:
        v = y[3:]
        a = -params.k_d * np.linalg.norm(v) * v + params.k_m * np.cross(w, v)
        a[2] -= params.g
        return np.concatenate([v, a])

    return f


def flight_positions(p0, v0, w, params: BallParams, times) -> tuple[np.ndarray, float, np.ndarray]:
    """Positions (K, 3) at ``times`` (s from the start), and the contact time and position."""
    times = np.asarray(times, dtype=float)
    w = np.asarray(w, dtype=float)

    def contact(_t, s):
        return s[2] - params.r

    contact.terminal = True
    contact.direction = -1.0
    t_end = float(times[-1]) + 0.01
    y0 = np.concatenate([p0, v0]).astype(float)
    kw = {"method": "DOP853", "rtol": 1e-10, "atol": 1e-12, "dense_output": True}
    first = solve_ivp(_rhs(params, w), (0.0, t_end), y0, events=[contact], **kw)
    out = np.empty((times.size, 3))
    if not first.t_events[0].size:
        return first.sol(times)[:3].T, np.inf, np.full(3, np.nan)
    t_b = float(first.t_events[0][0])
    s_b = first.y_events[0][0]
    before = times <= t_b
    if before.any():
        out[before] = first.sol(times[before])[:3].T
    if not before.all():
        v_out, w_out = table_rebound(s_b[3:], w, params)
        y1 = np.concatenate([s_b[:3], v_out])
        second = solve_ivp(_rhs(params, w_out), (t_b, t_end), y1, **kw)
        out[~before] = second.sol(times[~before])[:3].T
    return out, t_b, s_b[:3]


def synthetic_recordings(
    params: BallParams,
    rng: np.random.Generator,
    n: int,
    *,
    samples: int = 110,
    noise: float = 0.001,
    clock: float = 1.0,
    nominal_dt: float | None = None,
    spin_range: float = 120.0,
    label: str = "synthetic",
) -> list[tuple[Trajectory, float, np.ndarray, np.ndarray]]:
    """Launcher-like recordings (world frame, ~180 Hz with irregular steps, one bounce).

    With ``nominal_dt`` the recording gets no real timestamps: sample k is stamped k·nominal_dt
    while it was taken at k·nominal_dt·clock (a wrong clock the calibration must find).

    Returns:
        (trajectory, true contact time, true contact position, true spin) per recording.
    """
    out = []
    for _ in range(n):
        p0 = np.array([rng.uniform(-0.2, 0.2), -1.37, rng.uniform(0.25, 0.35)])
        v0 = np.array([rng.uniform(-0.3, 0.3), rng.uniform(4.5, 6.0), rng.uniform(1.2, 2.2)])
        w = rng.uniform(-spin_range, spin_range, 3)
        if nominal_dt is None:
            stamps = np.concatenate([[0.0], np.cumsum(rng.uniform(0.0045, 0.0065, samples - 1))])
            true_t = stamps
        else:
            stamps = np.arange(samples) * nominal_dt
            true_t = stamps * clock
        x, t_b, p_b = flight_positions(p0, v0, w, params, true_t)
        x = x + rng.normal(0.0, noise, x.shape)
        traj = Trajectory(
            t=stamps, positions=x, label=label, nominal_dt=nominal_dt, source="synthetic"
        )
        out.append((traj, t_b / clock, p_b, w))
    return out
