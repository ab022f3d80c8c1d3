"""The racket calibration from the stroke log: it recovers a known rubber from exact strokes,
stays at its prior where the strokes say nothing, removes the landing bias of a lab whose
racket is not Table 1's, and refuses a log too short to fit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spinback.control.estimate import FitConfig
from spinback.control.policies import FitPolicy, OraclePolicy
from spinback.control.types import HitState, StrokeRequest
from spinback.physics import BallParams
from spinback.reality import (
    REALITY_BALL,
    RacketFitConfig,
    RealityConfig,
    RealWorld,
    RobotConfig,
    TooFewStrokesError,
    calibrate_racket,
    predict_returns,
)

#: A world whose strokes are exact: no robot errors, the true state known to the estimator.
EXACT_ROBOT = RobotConfig(
    velocity_gain=1.0, velocity_error=0.0, normal_error_deg=0.0, timing_error=0.0
)


class TruthEstimator:
    """Hands back the true hitting-plane states of the strokes (an oracle's estimate)."""

    def __init__(self, truth: HitState) -> None:
        self.truth = truth

    def estimate(self, request: StrokeRequest) -> tuple[HitState, np.ndarray]:
        assert len(request.target) == len(self.truth.p)
        return self.truth, np.ones(len(self.truth.p), dtype=bool)


def _exact_strokes(n: int, seed: int):
    world = RealWorld(RealityConfig(robot=EXACT_ROBOT))
    rng = np.random.default_rng(seed)
    balls = world.serve(n, rng)
    truth = world.request(balls, reveal_truth=True).truth
    # Strokes planned with Table 1's racket, so that they miss in the world's.
    decision = OraclePolicy(REALITY_BALL.replace(e_r=0.73, k_v=0.615, k_w=2570.0)).decide(
        world.request(balls, reveal_truth=True)
    )
    log, _ = world.execute(balls, decision.command, rng)
    return world, log, truth


def test_recovers_the_worlds_racket_from_exact_strokes() -> None:
    world, log, truth = _exact_strokes(150, seed=3)
    prior = REALITY_BALL.replace(e_r=0.73, k_v=0.615, k_w=2570.0)
    cal = calibrate_racket(
        log, prior, TruthEstimator(truth), config=RacketFitConfig(landing_sigma=0.005)
    )
    assert cal.params.e_r == pytest.approx(world.config.ball.e_r, abs=0.01)
    assert cal.params.k_v == pytest.approx(world.config.ball.k_v, abs=0.02)
    assert cal.params.k_w == pytest.approx(world.config.ball.k_w, rel=0.1)
    # Everything else is the prior's.
    assert dataclasses.replace(cal.params, e_r=0.73, k_v=0.615, k_w=2570.0) == prior
    # The strokes, off by centimetres under the prior, land where the fit predicts.
    assert max(abs(b) for b in cal.landing_bias_before) > 0.02
    assert max(abs(b) for b in cal.landing_bias_after) < 0.005
    assert cal.landing_rms_after[1] < 0.25 * cal.landing_rms_before[1]
    for name in ("e_r", "k_v", "k_w"):
        assert 0.0 < cal.sigma[name] < np.inf


def test_predicted_returns_are_the_worlds_outcomes_under_its_own_racket() -> None:
    world, log, truth = _exact_strokes(40, seed=4)
    land, net = predict_returns(truth, log.racket_velocity, log.racket_normal, world.config.ball)
    landed = log.landed & np.isfinite(land).all(axis=1)
    assert landed.sum() > 20
    # The camera's outcome noise (a few mm) is all that separates them.
    noise = np.asarray(world.config.camera.outcome_noise_mm) * 1e-3
    assert np.abs(land[landed] - log.landing[landed]).max() <= noise[:2].max() + 1e-6
    crossed = log.net_crossed & np.isfinite(net)
    assert np.abs(net[crossed] - log.net_z[crossed]).max() <= noise[2] + 1e-6


def test_a_tight_prior_keeps_the_coefficients() -> None:
    _, log, truth = _exact_strokes(60, seed=5)
    prior = REALITY_BALL.replace(e_r=0.73, k_v=0.615, k_w=2570.0)
    tight = RacketFitConfig(prior_sigma=(1e-6, 1e-6, 1e-3))
    cal = calibrate_racket(log, prior, TruthEstimator(truth), config=tight)
    assert cal.params.e_r == pytest.approx(0.73, abs=1e-5)
    assert cal.params.k_v == pytest.approx(0.615, abs=1e-5)
    assert cal.params.k_w == pytest.approx(2570.0, abs=1e-2)


def test_removes_the_landing_bias_in_the_model_error_world() -> None:
    """The lab knows the flight, not the rubber or the robot; its own fit estimates the states."""
    from spinback.reality.world_file import default_world

    world = RealWorld(default_world())
    table1 = BallParams()
    params = world.config.ball.replace(e_r=table1.e_r, k_v=table1.k_v, k_w=table1.k_w)
    fit = FitConfig.for_window(100.0, (2.0, 2.0, 2.0), streaming=False)
    log, _ = world.play(FitPolicy(params, fit), 120, np.random.default_rng(8))
    cal = calibrate_racket(log, params, FitPolicy(params, fit))
    # The rubber is livelier than Table 1's: the strokes land long (y more negative).
    assert cal.landing_bias_before[1] < -0.08
    assert abs(cal.landing_bias_after[1]) < 0.25 * abs(cal.landing_bias_before[1])
    assert abs(cal.net_bias_after) < abs(cal.net_bias_before)
    assert cal.params.e_r > table1.e_r
    assert cal.strokes <= len(log) and cal.to_dict()["coefficients"]["e_r"]["prior"] == 0.73


def test_too_few_strokes_are_refused() -> None:
    _, log, truth = _exact_strokes(12, seed=6)
    with pytest.raises(TooFewStrokesError, match="at least 20"):
        calibrate_racket(log, BallParams(), TruthEstimator(truth))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("landing_sigma", 0.0),
        ("net_sigma", -1.0),
        ("prior_sigma", (0.1, 0.1)),
        ("prior_sigma", (0.1, 0.0, 1.0)),
        ("min_strokes", 0),
        ("robust_scale", float("nan")),
    ],
)
def test_bad_settings_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field.split("_")[0]):
        RacketFitConfig(**{field: value})


def test_to_dict_is_strict_json_when_nothing_could_be_summarised() -> None:
    """A calibration whose summaries are NaN (no predicted landing, a singular fit) still
    writes strict JSON: None where there is no number."""
    import json

    _, log, truth = _exact_strokes(30, seed=7)
    cal = calibrate_racket(log, BallParams(), TruthEstimator(truth))
    broken = dataclasses.replace(
        cal,
        sigma={"e_r": float("nan"), "k_v": 0.1, "k_w": 1.0},
        landing_bias_before=(float("nan"), float("nan")),
        net_bias_after=float("inf"),
    )
    data = json.loads(json.dumps(broken.to_dict(), allow_nan=False))
    assert data["coefficients"]["e_r"]["sigma"] is None
    assert data["landing_bias_before_m"] == [None, None] and data["net_bias_after_m"] is None
    assert data["coefficients"]["k_v"]["sigma"] == 0.1
