"""Independent truth for the calibration tests: recorded flights from scipy's DOP853.

Positions at arbitrary sample times through one table bounce come from the tests' one reference
flight, :func:`tests.physics.reference.flight_positions` (``solve_ivp`` DOP853, rtol 1e-10, and
:func:`spinback.physics.table_rebound`; nothing here uses ``fly``).
"""

from __future__ import annotations

import numpy as np

from spinback.data import Trajectory
from spinback.physics import BallParams
from tests.physics.reference import flight_positions

__all__ = ["flight_positions", "lab_states", "synthetic_recordings"]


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


def lab_states(rng: np.random.Generator, n: int = 30) -> np.ndarray:
    """(n, 9) launcher-like start states (p₀ m, v₀ m/s, ω rad/s) as in synthetic_recordings."""
    p0 = np.column_stack(
        [rng.uniform(-0.2, 0.2, n), rng.uniform(-1.4, -1.3, n), rng.uniform(0.25, 0.35, n)]
    )
    v0 = np.column_stack(
        [rng.uniform(-0.3, 0.3, n), rng.uniform(4.5, 6, n), rng.uniform(1.2, 2.2, n)]
    )
    w = rng.uniform(-100, 100, (n, 3))
    return np.hstack([p0, v0, w])
