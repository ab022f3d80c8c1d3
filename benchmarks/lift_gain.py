"""The lift of the MPI launcher's balls against the published Magnus gain, at their spin ratios.

Run: ``.venv/bin/python benchmarks/lift_gain.py [--per-class 20]``.

The fitted constant Magnus gain k_m (a = k_m ω × v) comes out 3-7 times below the published
0.0076-0.0081, and the question is whether lift that depends on the spin ratio S = rω/|v| explains
it. A constant k_m is a lift coefficient linear in S: C_L = k_m S / (K r), K = ρA/2m. So the two
agree only if the launcher's balls have the published values' S (≈ 0.2, the DeepMind rallies'
median), or if C_L stops growing with S.

Per launcher class (one HDF5 file: one wheel setting), each recording's free flight before its
first bounce is fitted by least squares (scipy's DOP853-class ``solve_ivp``, rtol 1e-9) with
g = 9.81 m/s², quadratic drag k_d |v| v, and a Magnus term c (e_y × v), e_y the launcher's
lateral axis (the axis of top- and backspin): c = k_m ω_y is what the flight shows. The lift
coefficient is then C_L = |c| |v| / (K |v|²), model-free in the spin.

The spin itself is not recorded. Its upper bound comes from the wheel speeds (``launch_param``
rpm): a ball leaving two wheels of surface speeds v_t, v_b without slip has |v| = (v_t + v_b)/2
and ω = (v_t − v_b)/(2r), so S_max = |v_t − v_b|/(v_t + v_b), whatever the wheels' radius (the
three-wheel launcher is treated as its top pair against its bottom wheel). Slip lowers the
spin: the true S is below S_max, and the k_m this spin gives is a lower bound.

One line per class goes to stdout: the fitted drag C_D, c, |v|, the fit's RMS residual, the
wheel speeds, S_max, C_L and k_m at S_max; then the published gain's C_L at S = 0.2.

``--ball-gun`` adds where the low gain comes from, on the MPI ball-gun recordings (a few
minutes): :func:`spinback.calibrate.calibrate` of the constant model on the free flights only
(``window="flight"``: k_d, k_m), of the constant model through the first bounce (k_d, k_m, e_n,
μ), and of the spin-ratio lift through the bounce (k_d, k_m, 1/S_0, e_n, μ) started from a lift
that saturates late (S_0 = 3, the candidate's start) and early (S_0 = 0.3). One line each: the
fitted gains, S_0, the lift the model gives at S = 0.2 and 0.7, and the residual RMS.
"""

from __future__ import annotations

import argparse
import json
import math

import h5py
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from spinback.data.readers import fixture_path
from spinback.physics import BallParams

#: m/s², gravity of the fit.
G = 9.81
#: The published Magnus gains, 1/1 (a = k_m ω × v): two labs (DeepMind's sysid, Table 1 era).
PUBLISHED_K_M = (0.0076, 0.0081)
#: The published values' spin ratio (median of the DeepMind rallies' recorded states).
PUBLISHED_S = 0.2
CLASSES = ("mn5008_backspin", "mn5008_no_spin", "mn5008_topspin", "no_spin_robot_simple")


def _flight(theta: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Positions (K, 3) of the flight (p0, v0, k_d, c) at times t (lab frame, z up)."""
    p0, v0, k_d, c = theta[0:3], theta[3:6], theta[6], theta[7]
    axis = np.array([0.0, c, 0.0])

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        v = y[3:]
        return np.concatenate([v, -k_d * np.linalg.norm(v) * v + np.cross(axis, v) - [0, 0, G]])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.r_[p0, v0], t_eval=t, rtol=1e-9, atol=1e-11)
    return sol.y[:3].T


def _first_bounce(z: np.ndarray, below: float = 0.85) -> int:
    """Index of the first local minimum of z under ``below`` m (the table is at ≈ 0.76 m)."""
    dz = np.diff(z)
    minima = np.flatnonzero((dz[:-1] <= 0) & (dz[1:] > 0) & (z[1:-1] < below)) + 1
    return int(minima[0]) if minima.size else len(z)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-class", type=int, default=20, help="recordings fitted per class")
    parser.add_argument("--ball-gun", action="store_true", help="also the ball-gun calibrations")
    args = parser.parse_args()
    ball = BallParams()
    k_aero = ball.rho * ball.A / (2.0 * ball.m)
    for name in CLASSES:
        with h5py.File(fixture_path("mpi_ball_prediction", f"{name}.hdf5"), "r") as f:
            group = f["originals"]
            keys = sorted(group, key=int)[: args.per_class]
            recs = [
                (group[k]["time_stamps"][:], group[k]["positions"][:], group[k]["launch_param"][:])
                for k in keys
            ]
        fits = []
        for t, p, _ in recs:
            n = _first_bounce(p[:, 2]) - 3  # clear of the contact
            if n < 15:
                continue
            t, p = t[:n] - t[0], p[:n]
            v0 = (p[4] - p[0]) / (t[4] - t[0])
            sol = least_squares(
                lambda th, t=t, p=p: (_flight(th, t) - p).ravel(),
                np.r_[p[0], v0, 0.12, 0.0],
                x_scale=np.r_[[0.01] * 3, [0.1] * 3, 0.01, 0.1],
            )
            rms = math.sqrt(float(np.mean(sol.fun**2)))
            fits.append((sol.x[6], sol.x[7], float(np.linalg.norm(sol.x[3:6])), rms))
        a = np.array(fits)
        k_d, c, speed, rms = (float(np.median(a[:, i])) for i in range(4))
        wheels = recs[0][2]
        top, bottom = (wheels[2] + wheels[3]) / 2.0, wheels[4]
        s_max = abs(top - bottom) / (top + bottom)
        c_l = abs(c) / (k_aero * speed)
        k_m = abs(c) / (s_max * speed / ball.r) if s_max > 0 else None
        print(
            json.dumps(
                {
                    "class": name,
                    "recordings": len(fits),
                    "C_D": round(k_d / k_aero, 3),
                    "c_1_per_s": round(c, 3),
                    "speed_m_s": round(speed, 2),
                    "rms_mm": round(1e3 * rms, 2),
                    "rpm_top_bottom": [round(float(top)), round(float(bottom))],
                    "S_max": round(s_max, 2),
                    "C_L": round(c_l, 3),
                    "k_m_at_S_max": None if k_m is None else round(k_m, 4),
                }
            )
        )
    published = [round(k / (k_aero * ball.r) * PUBLISHED_S, 3) for k in PUBLISHED_K_M]
    print(json.dumps({"published_k_m": PUBLISHED_K_M, "C_L_at_S_0.2": published}))
    if args.ball_gun:
        _ball_gun()


def _lift(params: BallParams, s: float) -> float:
    """C_L of the params' lift at spin ratio s."""
    if params.aero == "spin_ratio":
        return params.C_m * s / (1.0 + s / params.S_0)
    return params.C_m * s


def _median_mm(values: np.ndarray) -> float | None:
    """Median in mm of the finite values (None if there are none)."""
    finite = values[np.isfinite(values)]
    return round(1e3 * float(np.median(finite)), 2) if finite.size else None


def _ball_gun() -> None:
    """The ball gun's lift from its free flights and through its bounce (module docstring)."""
    from spinback.calibrate import CalibrationConfig, calibrate, load_datasets

    recordings = load_datasets()["mpi_pam_ball_trajectories"]
    table1 = BallParams()
    runs = (
        ("constant, free flight", table1, CalibrationConfig(window="flight", fit=("k_d", "k_m"))),
        ("constant, through the bounce", table1, CalibrationConfig()),
    )
    saturating = ("k_d", "k_m", "1/S_0", "e_n", "mu")
    runs += tuple(
        (
            f"spin ratio, through the bounce, start S_0 = {s0:g}",
            table1.replace(aero="spin_ratio", S_0=s0),
            CalibrationConfig(fit=saturating),
        )
        for s0 in (3.0, 0.3)
    )
    for name, base, config in runs:
        cal = calibrate(recordings, base, config=config)
        fitted = cal.params
        print(
            json.dumps(
                {
                    "ball_gun": name,
                    "recordings": cal.n_trajectories,
                    "k_m": round(cal.estimates["k_m"][0], 4),
                    "C_d": round(fitted.C_d, 3),
                    "S_0": None if fitted.aero == "constant" else round(fitted.S_0, 3),
                    "C_L_at_S_0.2": round(_lift(fitted, 0.2), 3),
                    "C_L_at_S_0.7": round(_lift(fitted, 0.7), 3),
                    "residual_rms_mm": [round(1e3 * x, 2) for x in cal.residual_rms],
                    "per_recording_rms_median_mm": _median_mm(cal.per_trajectory_rms),
                }
            )
        )


if __name__ == "__main__":
    main()
