"""The physics prior of the physics-informed learner: the trajectory fit of each ball.

The paper's encoder learns the ball's flight from 40,000 examples and still misses the hitting
point by centimetres without noise; the actor's "relative spin" then absorbs that miss instead
of estimating spin. The physics-informed learner starts from what the physics already knows:
the MAP trajectory fit of :mod:`spinback.control.estimate` (the ``fit`` policy's estimator),
flown through the bounce to the hitting plane, with its linearised posterior covariance. The
learner then only has to learn what the fit gets wrong:

* the LSTM reads the fit's per-frame residuals (observed − fitted position, in units of the
  noise), the frames' validity and their times, and its head predicts the hit state's error
  (:func:`residual_targets`);
* the actor's spin is the fit's spin plus a correction bounded by a few posterior standard
  deviations (:func:`spin_of_action`), so that it can refine the estimate where the data allow
  and cannot wander where they do not.

:func:`physics_prior` computes everything the learner needs from the frames (with the fit's
compiled engine, in training and in deployment alike); nothing here reads the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback.control.estimate import FitConfig, estimate_hit_state, positions_at
from spinback.control.types import HitState
from spinback.physics import BallParams, Table

__all__ = [
    "FEATURE_NAMES",
    "INPUT_CHANNELS",
    "PhysicsPrior",
    "physics_prior",
    "prior_of_fit",
    "spin_of_action",
]

FloatArray = NDArray[np.float64]

#: The per-ball features the agent's state carries beside the LSTM's: the fit's hit-plane
#: state (m, m/s, s), its spin (rad/s), the log of its spin uncertainty (log rad/s) and
#: whether the fit is usable (0/1).
FEATURE_NAMES = (
    "x",
    "z",
    "vx",
    "vy",
    "vz",
    "t",
    "wx",
    "wy",
    "wz",
    "log_sigma_wx",
    "log_sigma_wy",
    "log_sigma_wz",
    "usable",
)
#: Channels per frame of the LSTM's input: residual x, y, z (units of the noise σ), the
#: frame's validity (0/1) and its time since the first frame (units of 0.5 s).
INPUT_CHANNELS = 5

_RESIDUAL_CLIP = 10.0  # σ: a residual beyond this is an outlier; its size carries no more
_TIME_SCALE = 0.5  # s
_SIGMA_FLOOR = 1e-3  # rad/s: the log of a spin uncertainty below this carries no information


@dataclass(frozen=True)
class PhysicsPrior:
    """The trajectory fit of N balls, as the physics-informed learner uses it.

    Attributes:
        hit: the fit's hitting-plane state (t s since the first frame, p m, v m/s, ω rad/s
            after the bounce).
        spin_std: (N, 3) rad/s, the one-sigma uncertainty of the hit spin (the fit's
            linearised posterior, propagated through the bounce).
        usable: (N,) bool, the fit converged and its flight reaches the hitting plane.
        inputs: (N, K, :data:`INPUT_CHANNELS`) float32, the LSTM's input per frame.
        lengths: (N,) int, frames up to the last valid one (the LSTM reads these).
        features: (N, len(:data:`FEATURE_NAMES`)), the raw features (unstandardised).
    """

    hit: HitState
    spin_std: FloatArray
    usable: NDArray[np.bool_]
    inputs: NDArray[np.float32]
    lengths: NDArray[np.int64]
    features: FloatArray

    def __len__(self) -> int:
        return int(self.usable.shape[0])

    def select(self, index: NDArray) -> PhysicsPrior:
        """The prior of a subset of balls (boolean mask or integer index)."""
        return PhysicsPrior(
            hit=self.hit.select(index),
            spin_std=self.spin_std[index],
            usable=self.usable[index],
            inputs=self.inputs[index],
            lengths=self.lengths[index],
            features=self.features[index],
        )


def physics_prior(
    positions: ArrayLike,
    obs_dt: float,
    y_hit: float,
    params: BallParams,
    fit: FitConfig,
    *,
    times: ArrayLike | None = None,
    frames: int | None = None,
) -> PhysicsPrior:
    """Fit every ball's frames and describe the fit for the learner.

    Args:
        positions: (N, K, 3) m, observed positions (NaN rows: dropped or not yet seen).
        obs_dt: s, the frame interval (the stamps when ``times`` is None: k·obs_dt).
        y_hit: m, the hitting plane.
        params: the ball parameters the fit models.
        fit: the fit's settings (the group's noise and spin range).
        times: (N, K) s, each frame's stamp (NaN past a ball's last frame), or None.
        frames: keep only each ball's last ``frames`` frames in the LSTM's input (a long
            streaming window: the fit has summarised the rest), right-aligned so that every
            ball's input ends with its last frame (shorter balls are padded in front with
            invalid frames); None keeps all K.

    Returns:
        The :class:`PhysicsPrior`.

    Raises:
        ValueError: bad positions, obs_dt, y_hit or times (from the fit).
    """
    pos = np.asarray(positions, dtype=np.float64)
    # The compiled engine: the same fit, 1.6-2× faster on a streaming window through the
    # bounce (docs/performance.md), which made up half of the streaming learner's training.
    hit, result = estimate_hit_state(
        pos, obs_dt, y_hit, params, fit, times=times, engine="compiled"
    )
    hit_std = result.hit_std
    spin_std = np.zeros((pos.shape[0], 3)) if hit_std is None else hit_std[:, 7:10]
    return prior_of_fit(
        pos,
        obs_dt,
        params,
        fit,
        hit,
        (result.p0, result.v0, result.w0),
        spin_std,
        result.ok,
        times=times,
        frames=frames,
    )


def prior_of_fit(
    positions: ArrayLike,
    obs_dt: float,
    params: BallParams,
    fit: FitConfig,
    hit: HitState,
    start: tuple[FloatArray, FloatArray, FloatArray],
    spin_std: FloatArray,
    usable: NDArray[np.bool_],
    *,
    times: ArrayLike | None = None,
    frames: int | None = None,
    model: FloatArray | None = None,
) -> PhysicsPrior:
    """The learner's description of trajectory fits already made (:func:`physics_prior`
    without the fit: a real-time caller hands its own compiled fit of the same frames).

    Args:
        positions: (N, K, 3) m, the fitted frames (NaN rows: dropped or not yet seen).
        obs_dt: s, the frame interval.
        params: the ball parameters the fit models.
        fit: the fit's settings (its noise and substeps).
        hit: the fit's hitting-plane state (t s since the first frame, p, v, ω).
        start: the fitted state at the first frame, p₀ (N, 3) m, v₀ (N, 3) m/s, ω₀ (N, 3)
            rad/s.
        spin_std: (N, 3) rad/s, the one-sigma uncertainty of the hit spin.
        usable: (N,) bool, the fit converged and reaches the hitting plane.
        times: (N, K) s, each frame's stamp, or None (k·obs_dt).
        frames: as :func:`physics_prior`'s.
        model: (N, K, 3) m, the fitted flights at the frames, where the caller has them
            (None: flown here from ``start``).

    Returns:
        The :class:`PhysicsPrior`.
    """
    pos = np.asarray(positions, dtype=np.float64)
    p0, v0, w0 = start
    n, k = pos.shape[:2]
    stamps = (
        np.broadcast_to(np.arange(k) * float(obs_dt), (n, k))
        if times is None
        else np.asarray(times, dtype=np.float64)
    )
    valid = np.isfinite(pos).all(axis=2) & np.isfinite(stamps)
    safe_times = np.where(np.isfinite(stamps), stamps, 0.0)
    if model is None:
        model = positions_at(
            p0,
            v0,
            w0,
            np.maximum(safe_times, 0.0),
            params,
            dt=float(obs_dt) / fit.substeps,
            table=Table().without_net(),
        )
    sigma = fit.position_sigma
    residual = np.where(valid[..., None], (pos - model) / sigma, 0.0)
    residual = np.nan_to_num(np.clip(residual, -_RESIDUAL_CLIP, _RESIDUAL_CLIP))
    inputs = np.concatenate(
        [residual, valid[..., None], np.where(valid, safe_times, 0.0)[..., None] / _TIME_SCALE],
        axis=2,
    ).astype(np.float32)
    lengths = np.where(valid.any(axis=1), k - np.argmax(valid[:, ::-1], axis=1), 1)
    if frames is not None:
        inputs, lengths = _last_frames(inputs, lengths, frames)
    features = np.column_stack(
        [
            hit.p[:, 0],
            hit.p[:, 2],
            hit.v,
            hit.t,
            hit.w,
            np.log(np.maximum(spin_std, _SIGMA_FLOOR)),
            usable.astype(np.float64),
        ]
    )
    features = np.where(np.isfinite(features), features, 0.0)
    return PhysicsPrior(
        hit=hit,
        spin_std=spin_std,
        usable=usable,
        inputs=inputs,
        lengths=lengths.astype(np.int64),
        features=features,
    )


def spin_of_action(
    prior: PhysicsPrior, action: ArrayLike, sigmas: float, floor: float = 0.0
) -> FloatArray:
    """The actor's spin: the fit's hit spin plus a bounded correction.

    ω = ω̂ + (sigmas · σ̂_ω + floor) ⊙ a, per axis, for the actor's a ∈ [−1, 1]³: the actor
    moves the spin within ``sigmas`` posterior standard deviations of the fit's (plus
    ``floor`` rad/s, a systematic correction the posterior does not know of, such as the
    parabolic planner's missing drag).

    Args:
        prior: the fit of N balls.
        action: (N, 3), the actor's output in [−1, 1].
        sigmas: how many standard deviations a = ±1 moves the spin.
        floor: rad/s, the least half-width of the correction.

    Returns:
        (N, 3) rad/s.
    """
    a = np.asarray(action, dtype=np.float64)
    return prior.hit.w + (sigmas * prior.spin_std + floor) * a


def _last_frames(
    inputs: NDArray[np.float32], lengths: NDArray[np.int64], frames: int
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Each ball's last ``frames`` input frames, right-aligned; zeros (invalid) in front."""
    n = inputs.shape[0]
    idx = lengths[:, None] - frames + np.arange(frames)[None, :]
    present = idx >= 0
    out = inputs[np.arange(n)[:, None], np.maximum(idx, 0)]
    out[~present] = 0.0
    return out, np.full(n, frames, dtype=np.int64)
