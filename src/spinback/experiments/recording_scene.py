"""What a picture of one recorded ball shows: the samples (the truth), the first samples the
physics fitted, the flight it predicts from them, the predicted and the recorded bounce and
the predicted and the recorded ball at the hitting plane (``spinback predict``'s prediction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from spinback.calibrate import HIT_PLANE, predict_flight
from spinback.calibrate.model import PREDICTION_DT, PREDICTION_T_MAX
from spinback.data import Trajectory, drop_gross_outliers, find_bounces
from spinback.physics import BallParams, Table, fly

__all__ = ["RecordingScene", "recording_scene"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RecordingScene:
    """One recording and its prediction (world frame, m; times on the recording's clock, s).

    Attributes:
        t: (T,) the sample times.
        samples: (T, 3) the recorded ball centres.
        fitted: (K, 3) the samples the prediction was fitted to (gross outliers dropped).
        predicted_t: (M,) times of the predicted flight.
        predicted: (M, 3) the predicted flight from the first fitted sample, through its
            bounce, to the hitting plane (or the end of the recording's span).
        bounce_predicted: (3,) the predicted first table contact, or None.
        bounce_recorded: (3,) the recorded first bounce, or None.
        hit_predicted: (3,) the predicted ball at the hitting plane, or None.
        hit_recorded: (3,) the recorded ball there (interpolated between samples), or None.
        hit_plane: y of the hitting plane.
        caption: the title line (source, points fitted, spin, bounce error).
        table: the table drawn.
    """

    t: FloatArray
    samples: FloatArray
    fitted: FloatArray
    predicted_t: FloatArray
    predicted: FloatArray
    bounce_predicted: FloatArray | None
    bounce_recorded: FloatArray | None
    hit_predicted: FloatArray | None
    hit_recorded: FloatArray | None
    hit_plane: float
    caption: str
    table: Table


def _plane_crossing(t: FloatArray, p: FloatArray, y: float) -> FloatArray | None:
    """The recorded ball where it first crosses y (toward +y), linearly between samples."""
    ahead = np.flatnonzero((p[:-1, 1] < y) & (p[1:, 1] >= y))
    if ahead.size == 0:
        return None
    k = int(ahead[0])
    s = (y - p[k, 1]) / (p[k + 1, 1] - p[k, 1])
    return p[k] + s * (p[k + 1] - p[k])


def recording_scene(
    trajectory: Trajectory,
    params: BallParams,
    *,
    points: int = 20,
    spin_sigma: float = 100.0,
    fit_spin: bool = True,
    noise: float = 0.002,
    hit_plane: float = HIT_PLANE,
) -> RecordingScene:
    """The scene of ``trajectory`` predicted from its first ``points`` samples.

    Args:
        trajectory: world frame.
        params: ball parameters of the prediction.
        points: samples to fit (at least 3).
        spin_sigma: rad/s, σ of the zero-mean spin prior per component.
        fit_spin: estimate the spin (False: the no-spin model).
        noise: m, σ of a position sample.
        hit_plane: m, y of the hitting plane.

    Raises:
        ValueError (a DataError for samples that are no flight): as
        :func:`~spinback.calibrate.predict_flight`.
    """
    table = Table()
    pred = predict_flight(
        trajectory,
        params,
        points=points,
        spin_sigma=spin_sigma,
        fit_spin=fit_spin,
        noise=noise,
        hit_plane=hit_plane,
        table=table,
    )
    fit = pred.fit
    fitted = drop_gross_outliers(trajectory)[0].first(points).positions
    # Fly as far as the prediction reaches: the hitting plane, else the recording's span.
    span = float(trajectory.t[-1]) - fit.t0 + 0.05
    t_max = min(PREDICTION_T_MAX, pred.hit_t - fit.t0 + PREDICTION_DT if pred.hit_t else span)
    t_max = max(t_max, 2 * PREDICTION_DT)
    flight = fly(
        fit.p0,
        fit.v0,
        fit.w,
        params,
        table=table,
        dt=PREDICTION_DT,
        t_max=t_max,
        y_stop=hit_plane,
        y_direction=1,
        n_record=math.ceil(t_max / PREDICTION_DT) + 1,
    )
    k = min(flight.positions.shape[1], math.floor(float(flight.t[0]) / PREDICTION_DT + 1e-9) + 1)
    predicted = np.vstack([flight.positions[0, :k], flight.p[0][None, :]])
    predicted_t = fit.t0 + np.append(np.arange(k) * PREDICTION_DT, float(flight.t[0]))
    bounces = find_bounces(trajectory.t, trajectory.positions, contact_z=params.r)
    bounce_recorded = bounces[0].position.copy() if bounces else None
    bounce_predicted = None
    if pred.bounce_xy is not None:
        bounce_predicted = np.array([*pred.bounce_xy, params.r])
    w = ", ".join(f"{c:.0f}" for c in fit.w)
    caption = f"{trajectory.source} · {pred.points_used} points fitted · spin ({w}) rad/s"
    if bounce_predicted is not None and bounce_recorded is not None:
        error = 1e3 * float(np.hypot(*(bounce_predicted[:2] - bounce_recorded[:2])))
        caption += f" · bounce error {error:.0f} mm"
    return RecordingScene(
        t=np.asarray(trajectory.t),
        samples=np.asarray(trajectory.positions),
        fitted=fitted,
        predicted_t=predicted_t,
        predicted=predicted,
        bounce_predicted=bounce_predicted,
        bounce_recorded=bounce_recorded,
        hit_predicted=None if pred.hit_p is None else pred.hit_p.copy(),
        hit_recorded=_plane_crossing(trajectory.t, trajectory.positions, hit_plane),
        hit_plane=hit_plane,
        caption=caption,
        table=table,
    )
