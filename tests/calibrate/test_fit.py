"""Calibration recovers known coefficients from synthetic recordings (scipy DOP853 truth)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spinback.calibrate import (
    CalibrationConfig,
    calibrate,
    calibration_window,
    params_from_gains,
)
from spinback.physics import BallParams
from tests.calibrate.reference_flight import synthetic_recordings

TRUTH = params_from_gains(BallParams(), k_d=0.13, k_m=0.0078, e_n=0.90, mu=0.20)


@pytest.fixture(scope="module")
def recordings():
    return synthetic_recordings(TRUTH, np.random.default_rng(11), 10, noise=0.001)


def test_calibration_recovers_coefficients_within_uncertainty(recordings) -> None:
    cal = calibrate([r[0] for r in recordings], BallParams(), CalibrationConfig(noise=0.001))
    assert cal.success and cal.n_trajectories == 10
    truth = {
        "k_d": TRUTH.k_d,
        "k_m": TRUTH.k_m,
        "e_n": TRUTH.e_n,
        "mu": TRUTH.mu,
        "C_d": TRUTH.C_d,
        "C_m": TRUTH.C_m,
    }
    for name, (value, sigma) in cal.estimates.items():
        assert sigma is not None and sigma > 0
        assert abs(value - truth[name]) < 4 * sigma, (name, value, sigma, truth[name])
    assert cal.params.C_d == pytest.approx(TRUTH.C_d, rel=0.02)
    assert cal.params.e_n == pytest.approx(TRUTH.e_n, abs=0.01)
    # Residuals are the noise; the per-recording spins are the true ones (bounce-identified).
    np.testing.assert_allclose(cal.residual_rms, 0.001, rtol=0.2)
    assert cal.noise_fitted == pytest.approx(0.001, rel=0.1)
    true_w = np.array([r[3] for r in recordings])
    across = [0, 2]  # ω_x, ω_z act across the flight
    assert np.median(np.abs(cal.spins[:, across] - true_w[:, across])) < 10.0
    # A calibrate JSON is a BallParams JSON.
    doc = json.loads(json.dumps(cal.to_dict()))
    assert BallParams.from_dict(doc) == cal.params
    assert doc["fit"]["estimates"]["e_n"]["sigma"] > 0


def test_clock_factor_of_untimed_recordings(recordings) -> None:
    clocked = synthetic_recordings(
        TRUTH, np.random.default_rng(12), 6, noise=0.001, samples=60, clock=1.02, nominal_dt=0.01
    )
    cal = calibrate([r[0] for r in clocked], TRUTH, CalibrationConfig(fit=("k_d",), noise=0.001))
    ((factor, sigma),) = cal.time_scales.values()
    assert abs(factor - 1.02) < 4 * sigma and sigma < 0.005
    assert abs(cal.estimates["k_d"][0] - TRUTH.k_d) < 4 * cal.estimates["k_d"][1]


def test_windows_and_config(recordings) -> None:
    traj, t_b, _, _ = next(r for r in recordings if r[1] < r[0].t[-1] - 0.1)
    flight = calibration_window(traj, window="flight")
    assert flight.t[-1] < t_b and len(flight) < len(traj)
    full = calibration_window(traj)
    assert full.t[-1] > t_b
    with pytest.raises(ValueError, match="e_n and mu need window='bounce'"):
        CalibrationConfig(window="flight")
    with pytest.raises(ValueError, match="unknown coefficient"):
        CalibrationConfig(fit=("C_x",))
    with pytest.raises(ValueError, match="at least 8 samples"):
        calibrate([traj.first(5)])


def test_rolling_bounces_leave_mu_unconstrained() -> None:
    # μ = 0.6: the friction impulse μ(1+e_n)|v_z| stops the slip of every one of these balls
    # (a ≥ 2/5), so each bounce ends rolling and the rebound does not depend on μ.
    rolling = TRUTH.replace(mu=0.6)
    rec = synthetic_recordings(rolling, np.random.default_rng(4), 4, noise=0.001, spin_range=0.0)
    cal = calibrate(
        [r[0] for r in rec], rolling, CalibrationConfig(fit=("e_n", "mu"), spin="zero", noise=0.001)
    )
    assert cal.estimates["mu"][1] is None
    assert cal.estimates["e_n"][1] is not None
    assert abs(cal.estimates["e_n"][0] - TRUTH.e_n) < 4 * cal.estimates["e_n"][1]
