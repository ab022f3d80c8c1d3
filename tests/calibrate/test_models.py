"""Candidate models: fitted in turn from each other's optimum, recovered from synthetic flights of
a known model, chosen by their error on held-out recordings."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from spinback.calibrate import (
    NO_SATURATION,
    CalibrationConfig,
    calibrate,
    calibrate_models,
    candidate,
    params_from_gains,
    select_model,
    tuning_split,
)
from spinback.calibrate.lead import replay_one
from spinback.physics import BallParams
from tests.calibrate.reference_flight import synthetic_recordings

#: Drag that rises with the spin ratio, a lift that does not saturate (the spin_drag family).
TRUTH = params_from_gains(
    BallParams(aero="spin_ratio", S_0=NO_SATURATION, C_d_spin=0.6), k_d=0.10, k_m=0.0040
)


@pytest.fixture(scope="module")
def recordings():
    rng = np.random.default_rng(21)
    low = synthetic_recordings(TRUTH, rng, 9, noise=0.001, spin_range=40.0, label="low")
    high = synthetic_recordings(TRUTH, rng, 9, noise=0.001, spin_range=200.0, label="high")
    return [r[0] for r in low + high]


@pytest.fixture(scope="module")
def fitted(recordings):
    return calibrate_models(
        recordings, BallParams(), CalibrationConfig(noise=0.001), ["constant", "spin_drag"]
    )


def test_the_richer_model_recovers_the_truth_and_fits_better(fitted) -> None:
    const, spin = fitted["constant"], fitted["spin_drag"]
    assert spin.params.aero == "spin_ratio" and spin.params.S_0 == NO_SATURATION
    value, sigma = spin.estimates["C_d_spin"]
    assert sigma is not None and abs(value - TRUTH.C_d_spin) < 4 * sigma + 0.05
    assert spin.estimates["k_m"][0] == pytest.approx(TRUTH.k_m, rel=0.1)
    assert spin.noise_fitted < 0.8 * const.noise_fitted  # the constant model cannot fit it
    assert spin.noise_fitted == pytest.approx(0.001, rel=0.25)


def test_a_warm_start_lands_on_the_same_optimum(recordings, fitted) -> None:
    spin = fitted["spin_drag"]
    config = dataclasses.replace(CalibrationConfig(noise=0.001), fit=candidate("spin_drag").fit)
    again = calibrate(recordings, spin.params, config, start=spin)
    for name in ("k_d", "k_m", "C_d_spin", "e_n"):
        assert again.estimates[name][0] == pytest.approx(spin.estimates[name][0], rel=1e-3)
    with pytest.raises(ValueError, match="same recordings"):
        calibrate(recordings[:-1], spin.params, config, start=spin)


def test_the_held_out_error_chooses_the_model(recordings) -> None:
    choice = select_model(
        recordings, BallParams(), CalibrationConfig(noise=0.001), ["constant", "spin_drag"]
    )
    errors = choice.tuning_median_mm
    assert choice.chosen == "spin_drag"
    assert errors["spin_drag"] is not None and errors["constant"] is not None
    assert errors["spin_drag"] < errors["constant"]
    assert choice.n_tune == 6 and choice.n_fit == 12  # the last third of each class held out


def test_the_controllers_error_ahead_chooses_the_model_for_a_robot(recordings) -> None:
    choice = select_model(
        recordings,
        BallParams(),
        CalibrationConfig(noise=0.001),
        ["constant", "spin_drag"],
        task="lead",
        lead=0.15,
    )
    assert choice.task == "lead" and choice.lead_s == 0.15
    assert choice.n_tune == 6 and choice.n_fit == 12  # the same tuning split as "bounce"
    errors = choice.tuning_median_mm
    assert choice.chosen == "spin_drag"
    assert errors["spin_drag"] is not None and errors["constant"] is not None
    # The calibrated true family predicts the held-out balls as well as the true coefficients
    # do through the same controller; the constant model cannot follow their drag.
    _, tune = tuning_split(recordings)
    truth = 1000 * np.median([replay_one(tr, TRUTH, lead=0.15).error_m for tr in tune])
    assert errors["spin_drag"] < 1.5 * truth < errors["constant"]


def test_a_model_choice_names_a_bad_task_or_lead(recordings) -> None:
    with pytest.raises(ValueError, match="'late'"):
        select_model(recordings, names=["constant"], task="late")
    with pytest.raises(ValueError, match=r"-0\.1"):
        select_model(recordings, names=["constant"], task="lead", lead=-0.1)


def test_candidates_are_named_and_nested() -> None:
    from spinback.calibrate import CANDIDATES, DEFAULT_MODELS

    names = [m.name for m in CANDIDATES]
    assert set(DEFAULT_MODELS) <= set(names)
    for model in CANDIDATES:
        CalibrationConfig(fit=model.fit, window=model.window)  # every fit is a valid config
    bounce = [m for m in CANDIDATES if m.window == "bounce"]
    for simpler, richer in itertools.pairwise(bounce):
        assert set(simpler.fit) <= set(richer.fit), (simpler.name, richer.name)
    with pytest.raises(ValueError, match="unknown model 'quadratic'"):
        candidate("quadratic")
    with pytest.raises(ValueError, match="unknown model"):
        calibrate_models([], names=["quadratic"])


def test_inverse_saturation_converts_both_ways() -> None:
    base = BallParams(aero="spin_ratio")
    assert params_from_gains(base, **{"1/S_0": 0.5}).S_0 == 2.0
    assert params_from_gains(base, **{"1/S_0": 0.0}).S_0 == NO_SATURATION
