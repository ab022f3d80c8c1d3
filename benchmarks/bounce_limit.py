"""The noise limit of the validation's task: a recorded ball's first bounce from its first samples.

Run: ``.venv/bin/python benchmarks/bounce_limit.py [--points 20] [--noise-mm 2]``.

``spinback validate`` scores a prediction of each recording's first bounce (x, y) made from its
first ``--points`` samples. How well can any estimator do that, if the model were exact? The
same computation as docs/limits.md, on the shipped recordings:

* per data set, the constant model calibrated on all of its recordings
  (:func:`spinback.calibrate.calibrate`) and its spin priors per class
  (:func:`spinback.calibrate.protocol.calibration_spin_prior`: the mean and spread of the
  fitted spins of that class, or of all when the class is not known);
* per recording, its state θ = (p₀, v₀, ω) fitted to every sample before its first bounce,
  the stand-in for the truth;
* J = ∂(the first ``--points`` positions)/∂θ and A = ∂(bounce x, y)/∂θ by central
  differences, the Fisher information I = JᵀJ/σ² plus the spin prior diag(1/σ_ω²), and the
  bounce's covariance A I⁻¹ Aᵀ;
* the median (and p95) radial error of the pooled Gaussians (4,000 draws per recording), for
  three priors: the class's own (the class is in the calibration), the set's pooled one (the
  class is held out: an optimistic floor, since a held-out class's spins still enter this
  pooled prior's spread, and its mean is not shifted away from them), and the generic one of a
  recording from another data set (the cross-set splits:
  :data:`spinback.calibrate.protocol.TRANSFER_SPIN_RANGE`);
* and, since a prior that is not centred on a recording's spin biases its estimate, the same
  at each recording's own fitted spin: the linearised MAP estimate's bounce error has the mean
  A (I + P)⁻¹ P (μ − θ) (P: the prior's precision, μ its mean) and the covariance
  A (I + P)⁻¹ I (I + P)⁻¹ Aᵀ. The first form averages over spins spread as the prior; this one
  holds for the recorded balls' spins (their pre-bounce fits' estimates).

It also prints the median RMS residual of the pre-bounce fits, an upper estimate of the
samples' noise per axis to give ``--noise-mm``. The figures are a floor set by the noise and
the spin's observability, not by the model; the measured errors of ``spinback validate`` add
the model's error to it.
"""

from __future__ import annotations

import argparse

import numpy as np

from spinback.calibrate import calibrate, load_datasets
from spinback.calibrate.protocol import calibration_spin_prior, transfer_spin_prior
from spinback.control.estimate import RECORDED_TABLE, fit_flight_state, positions_at
from spinback.data import Trajectory, drop_gross_outliers, find_bounces
from spinback.physics import BallParams, FlightStatus, fly

_STEPS = np.array([1e-5] * 6 + [1e-2] * 3)  # m, m/s, rad/s: central-difference steps of θ


def _perturbed(theta: np.ndarray) -> np.ndarray:
    """(19, 9): θ, then θ ± one step per parameter."""
    rows = [theta]
    for j in range(9):
        for sign in (1.0, -1.0):
            row = theta.copy()
            row[j] += sign * _STEPS[j]
            rows.append(row)
    return np.array(rows)


def _differences(values: np.ndarray) -> np.ndarray:
    """(19, M) values of :func:`_perturbed`'s rows → (M, 9) central differences."""
    return ((values[1::2] - values[2::2]) / (2.0 * _STEPS[:, None])).T


def _bounce_covariances(
    tr: Trajectory, params: BallParams, points: int, noise: float, priors: dict
) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], float] | None:
    """Under the class's prior, the pooled one and the generic one of another data set's
    recordings: the bounce's (2, 2) posterior covariance, and the (2,) mean and (2, 2)
    covariance of its MAP error at the recording's fitted spin (module docstring); and the RMS
    residual (m, per axis) of the state fitted to the samples before the bounce."""
    bounces = find_bounces(tr.t, tr.positions, contact_z=params.r)
    if not bounces:
        return None
    before = tr.t < bounces[0].t
    if before.sum() < points + 2:
        return None
    own = priors.get(tr.label, priors[None])
    fit = fit_flight_state(
        tr.t[before], tr.positions[before], params, noise=noise, spin_mean=own[0],
        spin_sigma=own[1],
    )  # fmt: skip
    theta = np.concatenate([fit.p0, fit.v0, fit.w])
    states = _perturbed(theta)
    times = np.broadcast_to(tr.t[:points] - tr.t[0], (len(states), points))
    pos = positions_at(states[:, :3], states[:, 3:6], states[:, 6:], times, params)
    jac = _differences(pos.reshape(len(states), -1))  # (3·points, 9)
    land = fly(
        states[:, :3], states[:, 3:6], states[:, 6:], params, table=RECORDED_TABLE,
        stop_on_table=True, dt=0.001,
    )  # fmt: skip
    if not np.all(land.status == FlightStatus.LANDED):
        return None
    a = _differences(land.p[:, :2])  # (2, 9)
    info = jac.T @ jac / noise**2
    out = []
    for mean, sigma in (own, priors[None], transfer_spin_prior()[None]):
        prior = np.zeros((9, 9))
        prior[6:, 6:] = np.diag(1.0 / np.asarray(sigma, dtype=float) ** 2)
        h = np.linalg.inv(info + prior)
        offset = np.zeros(9)  # μ − θ: the prior holds the spin only
        offset[6:] = np.asarray(mean, dtype=float) - theta[6:]
        out.append((a @ h @ a.T, a @ h @ prior @ offset, a @ h @ info @ h @ a.T))
    return out, float(fit.rms)


def _radial_draws(
    rng: np.random.Generator, gaussians: list[tuple[np.ndarray, np.ndarray]]
) -> np.ndarray:
    """m, |e| of 4,000 draws of e ~ N(mean, cov) per (mean (2,), cov (2, 2)), pooled."""
    return np.concatenate(
        [np.linalg.norm(rng.multivariate_normal(m, c, 4000), axis=1) for m, c in gaussians]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=20, help="samples the prediction sees")
    parser.add_argument("--noise-mm", type=float, default=2.0, help="σ of a position sample")
    args = parser.parse_args()
    noise = args.noise_mm / 1000.0
    rng = np.random.default_rng(0)
    for name, recordings in load_datasets().items():
        recordings = [drop_gross_outliers(tr)[0] for tr in recordings]
        cal = calibrate(recordings)
        priors = calibration_spin_prior(cal)
        covs = [
            _bounce_covariances(tr, cal.params, args.points, noise, priors) for tr in recordings
        ]
        kept = [c[0] for c in covs if c is not None]
        rms = np.median([c[1] for c in covs if c is not None])
        print(f"{name}: the pre-bounce fits' residual, median RMS per axis {1e3 * rms:.2f} mm")
        kinds = ("the class's own", "the pooled (class held out)", "the generic (cross-set)")
        for k, prior in enumerate(kinds):
            spread = _radial_draws(rng, [(np.zeros(2), c[k][0]) for c in kept])
            at_own = _radial_draws(rng, [(c[k][1], c[k][2]) for c in kept])
            print(
                f"{name}: {len(kept)} recordings, {args.points} samples, σ = {args.noise_mm:g} mm, "
                f"spin prior {prior}: median {1e3 * np.median(spread):.1f} mm, "
                f"p95 {1e3 * np.percentile(spread, 95):.1f} mm; at the recordings' spins: "
                f"median {1e3 * np.median(at_own):.1f} mm, "
                f"p95 {1e3 * np.percentile(at_own, 95):.1f} mm"
            )


if __name__ == "__main__":
    main()
