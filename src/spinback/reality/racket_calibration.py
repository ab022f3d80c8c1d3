"""Calibrating the racket's rebound from the stroke log: what the strokes themselves say.

A serve never touches the racket, so a calibration from serves (:func:`spinback.calibrate.
calibrate`) leaves the racket coefficients of Eqs. (7)-(11) at Table 1's: the normal
restitution e_r, the tangential restitution k_v and the spin transfer k_w. A lab's rubber is not
Table 1's, and every stroke it logs (:mod:`spinback.reality.strokes`) measures it: the logged
frames give the hitting-plane state, the log holds the commanded racket velocity and face, and
the camera measured where the return landed and how high it crossed the net.

:func:`calibrate_racket` fits (e_r, k_v, k_w) of the planner's model to those outcomes by
maximum a posteriori:

    min Σ_landed ρ(‖L̂_i(θ) − L_i‖² / σ_L²) + Σ_crossed ρ((Ĥ_i(θ) − H_i)² / σ_H²)
        + Σ_j ((θ_j − θ_j⁰) / σ_j)²,

with L̂_i(θ), Ĥ_i(θ) the landing point and net-crossing height of the return flown from the
estimated hitting-plane state of stroke i (the lab's own estimator, e.g.
:class:`spinback.control.policies.FitPolicy`), struck with the logged command by the rebound with
θ; L_i, H_i the measured ones; ρ the soft-L1 loss (strokes far off, e.g. a mis-tracked ball, count
linearly); θ⁰ the prior (the params' racket, Table 1's by default) with σ_j of
:class:`RacketFitConfig`. σ_L and σ_H are the scatter of one stroke's outcome about the model's
(robot execution errors, the estimate's errors and the camera's), not the camera's noise.

What the fit absorbs besides the rubber: any systematic error of the strokes that the three
coefficients can mimic (a bias of the estimated incoming speed, a robot that swings slower than
commanded). That is what a lab wants from it (the strokes land where aimed), but the fitted
values are then effective ones, not the rubber's alone.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from spinback._util.checks import check_integer, check_numbers
from spinback.control.types import HitState, StrokeRequest
from spinback.env.episode import TaskConfig, strike
from spinback.physics import BallParams, FlightStatus
from spinback.physics.params import PHYSICAL_RANGES
from spinback.reality.strokes import StrokeLog

__all__ = [
    "RACKET_FIELDS",
    "HitEstimator",
    "RacketCalibration",
    "RacketFitConfig",
    "TooFewStrokesError",
    "calibrate_racket",
    "predict_returns",
]

FloatArray = NDArray[np.float64]

#: The racket coefficients of :class:`~spinback.physics.BallParams` the fit estimates.
RACKET_FIELDS = ("e_r", "k_v", "k_w")


class TooFewStrokesError(ValueError):
    """The log has too few strokes with a measured outcome to calibrate the racket."""


class HitEstimator(Protocol):
    """Anything that estimates the hitting-plane state from a stroke request (FitPolicy)."""

    def estimate(self, request: StrokeRequest) -> tuple[HitState, NDArray[np.bool_]]:
        """(N hitting-plane states, (N,) usable)."""
        ...


@dataclass(frozen=True)
class RacketFitConfig:
    """Settings of :func:`calibrate_racket` (module docstring).

    Attributes:
        landing_sigma: m, scatter of one stroke's landing point about the model's, per axis.
        net_sigma: m, scatter of its net-crossing height.
        prior_sigma: σ of the prior on (e_r, k_v, k_w) about the given params' values (k_w in
            m⁻²). About a sixth of Table 1's values: rubbers differ by that much, and the prior
            keeps a coefficient the strokes barely see (k_w with little spin) near Table 1.
        min_strokes: fewest strokes with a measured landing the fit accepts.
        robust_scale: soft-L1 scale, in σ: a stroke's residual beyond it counts linearly.
    """

    landing_sigma: float = 0.10
    net_sigma: float = 0.05
    prior_sigma: tuple[float, float, float] = (0.1, 0.1, 500.0)
    min_strokes: int = 20
    robust_scale: float = 2.0

    def __post_init__(self) -> None:
        positive = ("landing_sigma", "net_sigma", "robust_scale")
        check_numbers(self, positive, positive=positive)
        sigma = tuple(float(s) for s in self.prior_sigma)
        if len(sigma) != len(RACKET_FIELDS) or not all(math.isfinite(s) and s > 0 for s in sigma):
            raise ValueError(
                "RacketFitConfig.prior_sigma must be 3 positive numbers (e_r, k_v, k_w), got "
                f"{self.prior_sigma!r}"
            )
        object.__setattr__(self, "prior_sigma", sigma)
        object.__setattr__(
            self, "min_strokes", check_integer(self.min_strokes, "min_strokes", minimum=1)
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {**dataclasses.asdict(self), "prior_sigma": list(self.prior_sigma)}


@dataclass(frozen=True)
class RacketCalibration:
    """The result of :func:`calibrate_racket`.

    Attributes:
        params: the given params with the fitted e_r, k_v, k_w.
        prior: the given params (the prior's centre).
        sigma: 1σ of each fitted coefficient (Gauss-Newton at the optimum, prior included).
        strokes: strokes fitted (a measured landing or net crossing, a usable estimate).
        landing_bias_before: (2,) m, median measured − predicted landing under the prior (the
            median: a return that fails lands far off, and the fit is robust to it too).
        landing_bias_after: (2,) m, the same under the fit.
        landing_rms_before: (2,) m, RMS of measured − predicted landing under the prior.
        landing_rms_after: (2,) m, the same under the fit.
        net_bias_before: m, median measured − predicted net-crossing height under the prior.
        net_bias_after: m, the same under the fit.
        config: the settings.
    """

    params: BallParams
    prior: BallParams
    sigma: dict[str, float]
    strokes: int
    landing_bias_before: tuple[float, float]
    landing_bias_after: tuple[float, float]
    landing_rms_before: tuple[float, float]
    landing_rms_after: tuple[float, float]
    net_bias_before: float
    net_bias_after: float
    config: RacketFitConfig

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the fitted and prior coefficients with σ, the residuals, the settings
        (None for a value that could not be computed: no finite landing, a singular fit)."""
        return _finite_or_none(
            {
                "params": self.params.to_dict(),
                "coefficients": {
                    name: {
                        "fitted": float(getattr(self.params, name)),
                        "sigma": self.sigma[name],
                        "prior": float(getattr(self.prior, name)),
                    }
                    for name in RACKET_FIELDS
                },
                "strokes": self.strokes,
                "landing_bias_before_m": list(self.landing_bias_before),
                "landing_bias_after_m": list(self.landing_bias_after),
                "landing_rms_before_m": list(self.landing_rms_before),
                "landing_rms_after_m": list(self.landing_rms_after),
                "net_bias_before_m": self.net_bias_before,
                "net_bias_after_m": self.net_bias_after,
                "config": self.config.to_dict(),
            }
        )


def _finite_or_none(value: Any) -> Any:
    """``value`` with every non-finite float inside it replaced by None (strict JSON)."""
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _with(params: BallParams, theta: Sequence[float] | FloatArray) -> BallParams:
    return params.replace(**{name: float(x) for name, x in zip(RACKET_FIELDS, theta, strict=True)})


def predict_returns(
    hit: HitState,
    velocity: FloatArray,
    normal: FloatArray,
    params: BallParams,
    *,
    dt: float = TaskConfig.return_dt,
    t_max: float = TaskConfig.return_t_max,
) -> tuple[FloatArray, FloatArray]:
    """Landing points and net-crossing heights of N returns under the planner's model.

    Args:
        hit: N hitting-plane states (positions m, velocities m/s, spins rad/s).
        velocity: (N, 3) m/s, racket velocities.
        normal: (N, 3) unit face normals.
        params: the ball and racket model.
        dt: s, RK4 step of the return flights.
        t_max: s, longest return flight.

    Returns:
        ((N, 2) m landing point on the table plane, (N,) m ball-centre height at y = 0); NaN
        where the return never comes down (or never reaches the net plane, or the racket
        misses the ball).
    """
    struck, _, _, flight = strike(
        hit, velocity, normal, np.ones(len(hit.p), dtype=bool), params, dt=dt, t_max=t_max
    )
    landed = struck & (flight.status == FlightStatus.LANDED)
    land = np.where(landed[:, None], flight.p[:, :2], np.nan)
    net = np.where(struck & flight.net_crossed, flight.net_p[:, 2], np.nan)
    return land, net


def calibrate_racket(
    log: StrokeLog,
    params: BallParams,
    estimator: HitEstimator,
    *,
    lead: float | None = None,
    config: RacketFitConfig | None = None,
) -> RacketCalibration:
    """Fit the racket coefficients (e_r, k_v, k_w) to the logged strokes' outcomes.

    Args:
        log: the strokes (frames, commands, measured landings and net heights).
        params: the lab's model (flight and table from its serve calibration); its racket
            coefficients are the prior's centre, and the returned params differ only in them.
        estimator: estimates each stroke's hitting-plane state from its logged frames.
        lead: s, the lead the log's streaming windows were cut with (None: the paper's
            window); :meth:`StrokeLog.request`.
        config: the fit's settings.

    Returns:
        The calibration.

    Raises:
        TooFewStrokesError: fewer than ``config.min_strokes`` strokes with a measured landing and a
            usable estimate.
    """
    config = config or RacketFitConfig()
    hit, usable = estimator.estimate(log.request(lead))
    swung = usable & log.feasible & (log.landed | log.net_crossed)
    rows = np.flatnonzero(swung)
    landed = log.landed[rows]
    crossed = log.net_crossed[rows]
    if int(landed.sum()) < config.min_strokes:
        raise TooFewStrokesError(
            f"the log has {int(landed.sum())} swung strokes with a measured landing and a "
            f"usable estimate; calibrating the racket needs at least {config.min_strokes}"
        )
    sub = hit.select(rows)
    velocity, normal = log.racket_velocity[rows], log.racket_normal[rows]
    measured_land, measured_net = log.landing[rows], log.net_z[rows]
    theta0 = np.array([getattr(params, name) for name in RACKET_FIELDS], dtype=np.float64)
    prior_sigma = np.array(config.prior_sigma)
    # A predicted return that never lands (or crosses) is as far off as this many σ.
    far = 10.0

    def outcome_residuals(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        land, net = predict_returns(sub, velocity, normal, _with(params, theta))
        r_land = (measured_land - land)[landed] / config.landing_sigma
        r_net = (measured_net - net)[crossed] / config.net_sigma
        return np.nan_to_num(r_land, nan=far), np.nan_to_num(r_net, nan=far)

    def residuals(theta: FloatArray) -> FloatArray:
        r_land, r_net = outcome_residuals(theta)
        return np.concatenate([r_land.ravel(), r_net, (theta - theta0) / prior_sigma])

    lo = [PHYSICAL_RANGES[name][0] for name in RACKET_FIELDS]
    hi = [PHYSICAL_RANGES[name][1] for name in RACKET_FIELDS]
    start = np.clip(theta0, lo, hi)
    sol = least_squares(
        residuals,
        start,
        bounds=(lo, hi),
        x_scale=prior_sigma,
        diff_step=1e-4,
        loss="soft_l1",
        f_scale=config.robust_scale,
    )
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac)
        sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        sigma = np.full(len(RACKET_FIELDS), np.nan)

    def summary(theta: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        land, net = predict_returns(sub, velocity, normal, _with(params, theta))
        d_land = (measured_land - land)[landed]
        d_land = d_land[np.isfinite(d_land).all(axis=1)]
        d_net = (measured_net - net)[crossed]
        d_net = d_net[np.isfinite(d_net)]
        if not d_land.size:  # no predicted return lands: nothing to summarise
            return np.full(2, np.nan), np.full(2, np.nan), float("nan")
        return (
            np.median(d_land, axis=0),
            np.sqrt((d_land**2).mean(axis=0)),
            float(np.median(d_net)) if d_net.size else float("nan"),
        )

    bias0, rms0, net0 = summary(theta0)
    bias1, rms1, net1 = summary(sol.x)
    return RacketCalibration(
        params=_with(params, sol.x),
        prior=params,
        sigma={name: float(s) for name, s in zip(RACKET_FIELDS, sigma, strict=True)},
        strokes=int(rows.size),
        landing_bias_before=(float(bias0[0]), float(bias0[1])),
        landing_bias_after=(float(bias1[0]), float(bias1[1])),
        landing_rms_before=(float(rms0[0]), float(rms0[1])),
        landing_rms_after=(float(rms1[0]), float(rms1[1])),
        net_bias_before=net0,
        net_bias_after=net1,
        config=config,
    )
