"""Trajectory-fit estimation of the incoming ball: a physics fit of its observed positions.

From K observed positions per ball (N, K, 3), spaced ``obs_dt`` apart, the first at t = 0, we
fit the initial state θ = (p₀, v₀, ω₀) (9 unknowns per ball) by weighted least squares through
the flight model itself (:func:`spinback.physics.fly`, drag + Magnus, table bounce included),
then fly the fitted state through the bounce to the hitting plane. This is the "trajectory-fit"
spin estimation of Nakashima et al., the strong non-learning comparator of the learned estimator.

The fit minimises, per ball,

    ½ Σ_k∈valid Σ_axis ((x_model(t_k; θ) − x_obs,k) / σ_axis)²  +  ½ ‖ω₀‖² / σ_ω²,

by batched Levenberg-Marquardt: all N balls advance together, and each iteration costs one
:func:`~spinback.physics.fly` call for the forward-difference Jacobian (every perturbed column of
every ball stacked into one batch) plus one per trial step. Rows of the observation that are
not finite are dropped frames and are left out of the sum. The start is a quadratic fit in t
per axis (p₀, v₀) with the spin that explains its curvature. If the window holds a bounce, the
pre-bounce frames are fitted first and the whole window from there (the residual is not smooth
across the bounce, and a direct fit can stall in a wrong minimum).

Why a spin prior. Magnus acceleration is k_m ω×v, so the spin component along the velocity
produces no force at all; over a 0.15 s window the velocity turns by only ~g·T/|v| ≈ 0.2 rad,
so that component (mostly ω_y, the flight direction) is seen only through this small turn
(~3 mm of displacement at the end of the window for 100 rad/s). Under millimetre noise the
least-squares problem is then nearly singular in that direction, and the unregularised ω_y
estimate scatters by hundreds of rad/s (measured with ±(1, 1, 3) mm noise: error std 172 rad/s
for W = 100, 219 for W = 300; with the prior 52 and 114, and the x, z errors halve too). The
Tikhonov term pulls ω₀ toward 0 with the scale of the serve's spin distribution: for spin drawn
from U[−W, W]³, σ_ω = W/√3 is the standard deviation of that distribution, so the fit is the
maximum a-posteriori estimate under the Gaussian prior with the same second moments (for the
linearised problem, the minimum mean-square error linear estimator; σ_ω = W or W·√3 measured
worse). Well-observed components (perpendicular to v) are barely affected: their data term is
orders of magnitude stronger than the prior. Noise-free observations with a tiny
``noise_floor`` make the data term dominate in every direction, so the truth is recovered.

Conventions: world frame of docs/physics.md §0; t = 0 at the first observation (the serve);
SI units.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback._util.checks import check_integers, check_positive
from spinback.control.types import HitState
from spinback.physics import BallParams, FlightResult, FlightStatus, Table, fly

__all__ = [
    "ENGINES",
    "RECORDED_SPIN_RANGE",
    "RECORDED_TABLE",
    "STREAM_OUTLIER_SIGMA",
    "FitConfig",
    "FitResult",
    "StateFit",
    "estimate_hit_state",
    "fit_flight_state",
    "fit_initial_state",
    "positions_at",
]

FloatArray = NDArray[np.float64]

# Forward-difference steps for the Jacobian columns (p: m, v: m/s, ω: rad/s). The model is smooth
# between events, so truncation error is negligible; these steps keep round-off below 1e-9 of
# the derivative (positions are O(1) m, carried to ~1e-16 m).
_FD_STEP = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-3, 1e-3, 1e-3])
# The Jacobian columns for p₀ are exactly the identity unless an event (table-plane contact)
# depends on the start height; balls whose modelled centre stays this far above z = r use it.
_EVENT_MARGIN = 0.01  # m
_MAX_POSITION = 10.0  # m, bound on |p| (observations, trial states): the world box is 20 m
_LAMBDA_STALL = 1e6  # relative damping beyond which a rejected step means "at a minimum"
# A fit whose noise-weighted residual per datum (reduced χ²) is at most this explains the
# frames: the noise alone gives about 1, a wrong basin across a bounce tens or more.
_ACCEPT_CHI2 = 4.0
_RAGGED_CHUNK = 256  # balls per chunk when windows differ in length (sorted by length)
#: A net-free table plane of 30 m × 30 m (only its surface z = 0 matters): the table of
#: recorded flights, so that the model bounces where the recording bounced and an uncertain
#: horizontal placement of a lab's frame cannot move a bounce off the table or into a net.
RECORDED_TABLE = Table(length=30.0, width=30.0, net_overhang=0.0).without_net()
#: rad/s, W of the spin prior of a recorded ball whose spin nothing else tells: mean 0 and
#: σ_ω = W/√3 per component (a uniform spin in ±W per axis). ``spinback replay``'s fit and
#: the validation's cross-set predictions use it.
RECORDED_SPIN_RANGE = 300.0


#: The engines of :func:`estimate_hit_state`.
ENGINES = ("numpy", "compiled")
_BALLS_PER_THREAD = 64  # the compiled engine starts a thread per this many balls at least
_SLICES_PER_THREAD = 4  # and hands each thread this many slices of the balls, one at a time

#: Robust standard deviations beyond which the streaming fit drops a frame as an outlier (the
#: setting of ``stream-fit``: a robot's tracker jumps, a second ball).
STREAM_OUTLIER_SIGMA = 5.0


@dataclass(frozen=True)
class FitConfig:
    """Settings of the trajectory fit.

    Attributes:
        noise_halfwidth: (x, y, z) m, half-width of the uniform position noise of the camera
            (the paper's groups: (0.001, 0.001, 0.003) or (0.002, 0.002, 0.005); (0, 0, 0) for
            noise-free). Residuals are weighted by σ_axis = √(halfwidth²/3 + noise_floor²).
        noise_floor: m, standard deviation added in quadrature to the noise (model error, and
            what keeps the weights finite for noise-free data).
        spin_range: W, rad/s, the serve's spin box U[−W, W]³; the Tikhonov prior on ω₀ has
            σ_ω = W/√3 (see the module docstring for why). None removes the prior, which leaves
            the spin along the flight direction nearly unobservable under noise.
        substeps: the flight model integrates with dt = obs_dt / substeps (RK4); 1 matches a
            simulator stepping at obs_dt exactly, more reduces the model's integration error.
        max_iterations: Levenberg-Marquardt iterations (Jacobian evaluations) per ball.
        decrement_tolerance: a ball has converged when the Gauss-Newton decrement
            ½ gᵀ(JᵀJ)⁻¹g (the cost decrease the full step promises, cost in units of the
            noise-weighted χ²/2) is below it: the remaining step is then below
            √(2·tol) posterior standard deviations in every direction (1e-8: 1.4e-4 σ).
        lambda_init: initial Marquardt damping (relative to the diagonal of JᵀJ).
        min_points: balls with fewer valid (finite) observations are not fitted and are
            flagged (``FitResult.enough_points`` False).
        max_speed: m/s, bound on |v| components during the iterations (keeps trial steps sane).
        max_spin: rad/s, bound on |ω| components during the iterations.
        chunk: balls fitted together in one batch (bounds memory: about 10 × chunk flights).
        multi_start: also start each ball from the prior's mean spin (besides the spin its
            curvature explains) and keep the better fit; twice the cost.
        outlier_sigma: after the fit, drop the samples whose residual exceeds this many
            robust standard deviations (1.4826 × median |residual|/σ per axis, at least σ)
            and refit; None keeps every sample.
    """

    noise_halfwidth: tuple[float, float, float] = (0.001, 0.001, 0.003)
    noise_floor: float = 1e-5
    spin_range: float | None = 100.0
    substeps: int = 1
    max_iterations: int = 30
    decrement_tolerance: float = 1e-8
    lambda_init: float = 1e-3
    min_points: int = 4
    max_speed: float = 40.0
    max_spin: float = 2000.0
    chunk: int = 4096
    multi_start: bool = False
    outlier_sigma: float | None = None

    def __post_init__(self) -> None:
        try:
            hw = tuple(float(h) for h in self.noise_halfwidth)
        except (TypeError, ValueError):
            hw = ()
        if len(hw) != 3 or not all(math.isfinite(h) and h >= 0 for h in hw):
            raise ValueError(
                "FitConfig.noise_halfwidth must be three finite values >= 0 m, "
                f"got {self.noise_halfwidth!r}"
            )
        object.__setattr__(self, "noise_halfwidth", hw)
        check_positive(self, ("noise_floor",))
        if self.spin_range is not None and not (
            math.isfinite(self.spin_range) and self.spin_range > 0
        ):
            raise ValueError(
                f"FitConfig.spin_range must be positive or None, got {self.spin_range!r}"
            )
        check_integers(self, ("substeps", "max_iterations", "min_points", "chunk"))
        if self.min_points < 4:
            raise ValueError(
                f"FitConfig.min_points must be at least 4 (9 unknowns), got {self.min_points!r}"
            )
        check_positive(self, ("decrement_tolerance", "lambda_init", "max_speed", "max_spin"))
        if self.outlier_sigma is not None and not (
            math.isfinite(self.outlier_sigma) and self.outlier_sigma > 0
        ):
            raise ValueError(
                f"FitConfig.outlier_sigma must be positive or None, got {self.outlier_sigma!r}"
            )

    @classmethod
    def for_group(
        cls, spin_range: float, noise_mm: tuple[float, float, float], **changes: Any
    ) -> FitConfig:
        """The settings for a serve group: spin box [−W, W]³ and noise ±noise_mm (x, y, z).

        Args:
            spin_range: W, rad/s.
            noise_mm: (3,) mm, half-widths of the uniform position noise (the group's nx, ny,
                nz).
            **changes: other fields to set.
        """
        nx, ny, nz = (float(x) * 1e-3 for x in noise_mm)
        hw = (nx, ny, nz)
        return cls(noise_halfwidth=hw, spin_range=float(spin_range), **changes)

    @classmethod
    def for_window(
        cls, spin_range: float, noise_mm: tuple[float, float, float], *, streaming: bool
    ) -> FitConfig:
        """The settings of the ``fit`` policies for a serve group and a kind of window.

        The spin prior's W is at least 1 rad/s (a spin-free group still gets a finite prior),
        and a streaming window (every frame until the decision) drops outliers beyond
        :data:`STREAM_OUTLIER_SIGMA` robust standard deviations, as a robot's tracker jumps.

        Args:
            spin_range: W, rad/s, the group's serve spin range.
            noise_mm: (3,) mm, the group's noise half-widths.
            streaming: a streaming window (``stream-fit``) rather than the paper's 20 frames.
        """
        fit = cls.for_group(max(float(spin_range), 1.0), noise_mm)
        return dataclasses.replace(fit, outlier_sigma=STREAM_OUTLIER_SIGMA) if streaming else fit

    @property
    def position_sigma(self) -> FloatArray:
        """(3,) m, the standard deviation that weights each axis's residual."""
        hw = np.asarray(self.noise_halfwidth)
        return np.sqrt(hw**2 / 3.0 + self.noise_floor**2)

    @property
    def spin_sigma(self) -> float | None:
        """rad/s, the prior's standard deviation on each spin component (None: no prior)."""
        return None if self.spin_range is None else self.spin_range / math.sqrt(3.0)


@dataclass(frozen=True)
class FitResult:
    """The fitted initial state of each ball (N balls).

    Attributes:
        p0: (N, 3) m, position at t = 0 (the first observation).
        v0: (N, 3) m/s, velocity at t = 0.
        w0: (N, 3) rad/s, spin at t = 0.
        w0_std: (N, 3) rad/s, one-sigma uncertainty of ω₀ from the linearised posterior
            ((JᵀΣ⁻¹J + prior)⁻¹ at the solution, assuming the configured noise); a large value
            is a weakly observed component.
        rms: (N,) m, root-mean-square distance between the fitted and observed positions over
            the valid observations, √(mean_k ‖x_model,k − x_obs,k‖²).
        n_valid: (N,) int, number of valid (finite) observations used.
        enough_points: (N,) bool, n_valid ≥ ``FitConfig.min_points``; balls without are not
            fitted (p0 = their mean valid position or 0, v0 = w0 = 0, rms = 0).
        converged: (N,) bool, Levenberg-Marquardt reached a minimum within max_iterations
            (decrement below tolerance, or no damped step lowers the cost any more).
        iterations: (N,) int, Jacobian evaluations spent on each ball.
        covariance: (N, 9, 9), the linearised posterior covariance of (p₀, v₀, ω₀) under the
            configured noise and prior (units m, m/s, rad/s; zero for a fixed spin); w0_std
            is the root of its spin diagonal.
        reached: (N,) bool, set by :func:`estimate_hit_state`: the fit is usable and its
            predicted flight crosses the hitting plane; None from :func:`fit_initial_state`.
        hit_covariance: (N, 10, 10), set by :func:`estimate_hit_state`: the covariance of the
            predicted hit (t, p, v, ω) at the plane (s, m, m/s, rad/s; p_y is the plane itself
            and has none), propagated linearly from ``covariance``; zero where not reached.
    """

    p0: FloatArray
    v0: FloatArray
    w0: FloatArray
    w0_std: FloatArray
    rms: FloatArray
    n_valid: NDArray[np.int64]
    enough_points: NDArray[np.bool_]
    converged: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    covariance: FloatArray | None = None
    reached: NDArray[np.bool_] | None = None
    hit_covariance: FloatArray | None = None

    @property
    def hit_std(self) -> FloatArray | None:
        """(N, 10) one-sigma uncertainty of the predicted hit (t s, p m, v m/s, ω rad/s), the
        roots of ``hit_covariance``'s diagonal; None before :func:`estimate_hit_state`."""
        if self.hit_covariance is None:
            return None
        return np.sqrt(np.maximum(np.diagonal(self.hit_covariance, axis1=1, axis2=2), 0.0))

    def __len__(self) -> int:
        return int(self.p0.shape[0])

    @property
    def ok(self) -> NDArray[np.bool_]:
        """(N,) bool, the fit is usable: enough points, converged (and reached, when set)."""
        ok = self.enough_points & self.converged
        return ok if self.reached is None else ok & self.reached

    def select(self, index: NDArray) -> FitResult:
        """The results of a subset of balls (boolean mask or integer index)."""
        fields = {
            f.name: getattr(self, f.name)[index]
            for f in dataclasses.fields(self)
            if getattr(self, f.name) is not None
        }
        return FitResult(**fields)


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------


def _check_positions(positions: ArrayLike) -> FloatArray:
    obs = np.asarray(positions, dtype=np.float64)
    if obs.ndim != 3 or obs.shape[2] != 3:
        raise ValueError(f"positions must have shape (N, K, 3), got {obs.shape}")
    if obs.shape[1] < 4:
        raise ValueError(
            f"positions must hold at least K = 4 observations per ball, got K = {obs.shape[1]}"
        )
    with np.errstate(invalid="ignore"):
        far = np.isfinite(obs) & (np.abs(obs) > _MAX_POSITION)
    if far.any():
        bad = tuple(int(i) for i in np.argwhere(far)[0])
        raise ValueError(
            f"positions{list(bad)} = {obs[bad]!r} m lies beyond ±{_MAX_POSITION} m of the table"
        )
    return obs


def _check_obs_dt(obs_dt: float) -> float:
    if isinstance(obs_dt, bool) or not isinstance(obs_dt, int | float | np.floating):
        raise ValueError(f"obs_dt must be a number of seconds, got {obs_dt!r}")
    if not (math.isfinite(obs_dt) and obs_dt > 0):
        raise ValueError(f"obs_dt must be positive and finite, got {obs_dt!r}")
    return float(obs_dt)


# --------------------------------------------------------------------------------------------
# Model and initial guess
# --------------------------------------------------------------------------------------------


def _fit_table(table: Table) -> Table:
    """The table for the fit's flights: same bounce footprint, a net the ball never hits.

    The camera sees where the ball goes; a hypothesis grazing the net during the iterations
    must not stop dead (that would make the residual jump). A net 1 nm high is below every
    flying ball centre (centres are ≥ r above the surface).
    """
    return table.without_net()


def positions_at(
    p0: ArrayLike,
    v0: ArrayLike,
    w0: ArrayLike,
    times: ArrayLike,
    params: BallParams,
    *,
    dt: float = 0.001,
    table: Table | None = None,
) -> FloatArray:
    """Model positions of M balls at given times after their start states.

    The flights are integrated on the grid k·dt (RK4, events located inside the step) and the
    positions interpolated linearly between grid points: the error is below a·dt²/8 ≈ 2e-6 m
    at dt = 1 ms in free flight, and below |Δv|·dt/4 for a sample next to a bounce.

    Args:
        p0: (M, 3) m, start positions.
        v0: (M, 3) m/s, start velocities.
        w0: (M, 3) rad/s, spins.
        times: (M, K) s ≥ 0, sample times relative to each ball's start (pad rows freely).
        params: ball parameters.
        dt: integration grid, s.
        table: the table model (ITTF by default).

    Returns:
        (M, K, 3) m. After a flight ends (floor, net) positions stay at its final point.

    Raises:
        ValueError: times not (M, K), not finite or negative.
    """
    times = np.asarray(times, dtype=np.float64)
    p0 = np.atleast_2d(np.asarray(p0, dtype=np.float64))
    if times.ndim != 2 or times.shape[0] != p0.shape[0]:
        raise ValueError(f"times must be (M, K) with M = {p0.shape[0]}, got {times.shape}")
    if times.size and (not np.all(np.isfinite(times)) or times.min() < 0):
        raise ValueError("times must be finite and non-negative")
    t_end = float(times.max()) if times.size else 0.0
    n_steps = max(1, math.ceil(t_end / dt - 1e-9) + 1)
    res = fly(p0, v0, w0, params, table=table, dt=dt, t_max=n_steps * dt, n_record=n_steps + 1)
    rec = res.positions  # (M, n_steps + 1, 3) at k·dt
    u = times / dt
    k = np.clip(np.floor(u).astype(np.int64), 0, n_steps - 1)
    f = (u - k)[..., None]
    rows = np.arange(rec.shape[0])[:, None]
    return rec[rows, k] * (1.0 - f) + rec[rows, k + 1] * f


def _model_positions(theta: FloatArray, prob: _Problem, rows: NDArray[np.intp]) -> FloatArray:
    """Positions (m, K, 3) m of the flights from θ (m, 9) at the sample times of the balls
    ``rows`` of ``prob``: on the grid t = j·obs_dt exactly, or at their timestamps."""
    if prob.times is not None:
        return positions_at(
            theta[:, 0:3],
            theta[:, 3:6],
            theta[:, 6:9],
            prob.times[rows],
            prob.params,
            dt=prob.obs_dt / prob.substeps,
            table=prob.table,
        )
    k, params, table, substeps = prob.obs.shape[1], prob.params, prob.table, prob.substeps
    dt = prob.obs_dt / substeps
    n_rec = (k - 1) * substeps + 1
    res = fly(
        theta[:, 0:3],
        theta[:, 3:6],
        theta[:, 6:9],
        params,
        table=table,
        dt=dt,
        t_max=(n_rec - 1) * dt,
        n_record=n_rec,
    )
    return res.positions[:, ::substeps]


def _before_bounce(
    obs: FloatArray, valid: NDArray[np.bool_], r: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Balls whose window holds a bounce, and their valid rows before it.

    A free flight's z(t) is concave, so an interior minimum of the observed z within 3 cm of
    the table (z = r) is a bounce; the rows strictly before the lowest frame are the smooth
    pre-bounce part. Only bounces with at least 2 valid rows before them are flagged.

    Returns:
        (bounce (N,) bool, pre (N, K) bool).
    """
    n, k, _ = obs.shape
    z = np.where(valid, obs[:, :, 2], np.inf)
    kmin = np.argmin(z, axis=1)
    zmin = z[np.arange(n), kmin]
    pre = valid & (np.arange(k)[None, :] < kmin[:, None])
    bounce = (kmin < k - 1) & (zmin < r + 0.03) & (pre.sum(axis=1) >= 2)
    return bounce, pre


def _initial_guess(
    obs: FloatArray,
    mask: NDArray[np.bool_],
    obs_dt: float,
    params: BallParams,
    gravity_only: bool = False,
    times: FloatArray | None = None,
) -> FloatArray:
    """θ (N, 9) from a polynomial fit in t per axis over the rows ``mask`` (valid ones only).

    By default a quadratic (p₀, v₀, a), with the spin that explains the fitted acceleration:
    ω = v × (a + k_d‖v‖v + g e_z) / (k_m ‖v‖²), the component perpendicular to v. With
    ``gravity_only`` the acceleration is taken as −g e_z (a line fit of p₀, v₀; spin 0): the
    start for short segments (≥ 2 rows), whose fitted curvature would be mostly noise.
    ``times`` (N, K) s are the sample times (None: t = k·obs_dt).
    """
    n, k = obs.shape[0], obs.shape[1]
    weight = mask.astype(np.float64)
    filled = np.where(mask[:, :, None], obs, 0.0)
    if times is None:
        t = np.arange(k) * obs_dt
        if gravity_only:
            filled[:, :, 2] += np.where(mask, 0.5 * params.g * t**2, 0.0)
        basis = np.stack([np.ones(k), t] if gravity_only else [np.ones(k), t, t**2], axis=1)
        gram = np.einsum("nk,ki,kj->nij", weight, basis, basis)  # (N, n_b, n_b)
        rhs = np.einsum("nk,ki,nka->nia", weight, basis, filled)  # (N, n_b coeffs, 3 axes)
    else:
        t = np.where(mask, times, 0.0)
        if gravity_only:
            filled[:, :, 2] += np.where(mask, 0.5 * params.g * t**2, 0.0)
        ones = np.ones((n, k))
        basis = np.stack([ones, t] if gravity_only else [ones, t, t**2], axis=2)  # (N, K, n_b)
        gram = np.einsum("nk,nki,nkj->nij", weight, basis, basis)
        rhs = np.einsum("nk,nki,nka->nia", weight, basis, filled)
    n_b = gram.shape[1]
    ridge = 1e-12 * np.maximum(np.trace(gram, axis1=1, axis2=2), 1.0)
    gram += ridge[:, None, None] * np.eye(n_b)
    coef = np.linalg.solve(gram, rhs)
    p0, v0 = coef[:, 0], coef[:, 1]
    if gravity_only:
        return np.concatenate([p0, v0, np.zeros_like(p0)], axis=1)
    acc = 2.0 * coef[:, 2]
    t_mid = np.sum(weight * t, axis=1) / np.maximum(weight.sum(axis=1), 1.0)
    v_mid = v0 + acc * t_mid[:, None]
    speed = np.linalg.norm(v_mid, axis=1, keepdims=True)
    aero = acc + params.k_d * speed * v_mid
    aero[:, 2] += params.g
    with np.errstate(divide="ignore", invalid="ignore"):
        w0 = np.cross(v_mid, aero) / (params.k_m * speed**2)
    w0 = np.where(np.isfinite(w0), w0, 0.0)
    return np.concatenate([p0, v0, w0], axis=1)


# --------------------------------------------------------------------------------------------
# Levenberg-Marquardt over a batch
# --------------------------------------------------------------------------------------------


@dataclass
class _Problem:
    """Everything the residual of one chunk needs."""

    obs: FloatArray  # (M, K, 3) with dropped rows set to 0
    valid: NDArray[np.bool_]  # (M, K), the rows that enter the sum
    sigma: FloatArray  # (3,) m, σ_axis
    obs_dt: float  # s: the grid step; with times, the model's step is obs_dt / substeps
    params: BallParams
    table: Table
    substeps: int
    prior: float | FloatArray  # 1/σ_ω (scalar or (3,)), 0 for none
    prior_mean: FloatArray | None = None  # (M, 3) rad/s, the prior's mean (None: 0)
    times: FloatArray | None = None  # (M, K) s, sample times (None: t = k·obs_dt)
    fit_spin: bool = True  # False: ω stays at its start value (no spin columns, no prior)

    def subset(self, rows: NDArray[np.intp], valid: NDArray[np.bool_] | None = None) -> _Problem:
        """The problem of the balls ``rows`` (optionally with other valid rows)."""
        return dataclasses.replace(
            self,
            obs=self.obs[rows],
            valid=self.valid[rows] if valid is None else valid,
            prior_mean=None if self.prior_mean is None else self.prior_mean[rows],
            times=None if self.times is None else self.times[rows],
        )

    def tiled(self, n: int) -> _Problem:
        """The problem repeated n times (n starts of every ball, start-major)."""
        return dataclasses.replace(
            self,
            obs=np.tile(self.obs, (n, 1, 1)),
            valid=np.tile(self.valid, (n, 1)),
            prior_mean=None if self.prior_mean is None else np.tile(self.prior_mean, (n, 1)),
            times=None if self.times is None else np.tile(self.times, (n, 1)),
        )

    def spin_prior_residual(self, theta: FloatArray, idx: NDArray[np.intp]) -> FloatArray:
        """(m, 3) the prior's weighted residual (ω − ω̄)/σ_ω."""
        w = theta[:, 6:9] if self.prior_mean is None else theta[:, 6:9] - self.prior_mean[idx]
        return w * self.prior

    def weight(self, idx: NDArray[np.intp]) -> FloatArray:
        """(m, K, 3) 1/σ_axis on the valid rows of balls ``idx``, 0 on the others."""
        return self.valid[idx][:, :, None] / self.sigma

    def residual(self, theta: FloatArray, idx: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
        """Weighted residuals (m, 3K+3) and model positions (m, K, 3) of balls ``idx``."""
        pos = _model_positions(theta, self, idx)
        return self._stack(pos, theta, idx), pos

    def _stack(self, pos: FloatArray, theta: FloatArray, idx: NDArray[np.intp]) -> FloatArray:
        r_pos = ((pos - self.obs[idx]) * self.weight(idx)).reshape(len(idx), -1)
        return np.concatenate([r_pos, self.spin_prior_residual(theta, idx)], axis=1)

    def jacobian(
        self, theta: FloatArray, r: FloatArray, pos: FloatArray, idx: NDArray[np.intp]
    ) -> FloatArray:
        """Forward-difference Jacobian of the weighted residual at θ (m, 9), transposed:
        (m, 9, 3K+3).

        All perturbed flights of all balls go into one ``fly`` call. The p₀ columns are the
        identity (scaled by the weights) for balls far from any table-plane event, since the
        flight's increments do not depend on the start position.
        """
        m, k = theta.shape[0], self.obs.shape[1]
        near = np.flatnonzero(np.min(pos[:, :, 2], axis=1) < self.params.r + _EVENT_MARGIN)
        rows = [np.arange(m)] * (6 if self.fit_spin else 3)
        cols = [3, 4, 5, 6, 7, 8] if self.fit_spin else [3, 4, 5]
        if near.size:
            rows = [near, near, near, *rows]
            cols = [0, 1, 2, *cols]
        pert = np.concatenate([theta[rr] for rr in rows], axis=0)
        offset = 0
        for rr, j in zip(rows, cols, strict=True):
            pert[offset : offset + len(rr), j] += _FD_STEP[j]
            offset += len(rr)
        pert_pos = _model_positions(pert, self, idx[np.concatenate(rows)])
        # Parameter-major (m, 9, R): each column is written contiguously and JᵀJ is a matmul.
        jac_t = np.zeros((m, 9, r.shape[1]))
        n_pos = 3 * k
        w_flat = self.weight(idx).reshape(m, n_pos)
        # Identity p₀ columns, ∂x_k/∂p₀ = I for every k (overwritten below for balls near
        # the table).
        for axis in range(3):
            jac_t[:, axis, axis:n_pos:3] = w_flat[:, axis::3]
        offset = 0
        for rr, j in zip(rows, cols, strict=True):
            block = pert_pos[offset : offset + len(rr)]
            diff = (block - pos[rr]).reshape(len(rr), -1) / _FD_STEP[j]
            jac_t[rr, j, :n_pos] = diff * w_flat[rr]
            offset += len(rr)
        if self.fit_spin:
            jac_t[:, 6:9, n_pos:] = np.eye(3) * self.prior
        return jac_t


def _clip(theta: FloatArray, config: FitConfig) -> FloatArray:
    """θ with trial values kept where the flight model stays defined (inside the world box)."""
    out = theta.copy()
    out[:, 0:3] = np.clip(out[:, 0:3], -_MAX_POSITION, _MAX_POSITION)
    out[:, 3:6] = np.clip(out[:, 3:6], -config.max_speed, config.max_speed)
    out[:, 6:9] = np.clip(out[:, 6:9], -config.max_spin, config.max_spin)
    return out


def _solve_damped(jtj: FloatArray, g: FloatArray, lam: FloatArray) -> FloatArray:
    """Marquardt step δ = −(JᵀJ + λ diag(JᵀJ))⁻¹ g, batched over (m, 9, 9)."""
    scale = _jacobi_scale(jtj)
    a = jtj * scale[:, :, None] * scale[:, None, :]
    a += (lam[:, None, None] + 1e-14) * np.eye(9)
    return -scale * np.linalg.solve(a, (g * scale)[:, :, None])[:, :, 0]


def _jacobi_scale(a: FloatArray) -> FloatArray:
    """(m, 9) 1/√diag(a): scaling a to unit diagonal makes the solves scale-free."""
    diag = np.diagonal(a, axis1=1, axis2=2)
    return 1.0 / np.sqrt(np.where(diag > 0.0, diag, 1.0))


def _levenberg_marquardt(
    prob: _Problem, theta: FloatArray, config: FitConfig
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], NDArray[np.int64], FloatArray, FloatArray]:
    """Fit every ball of the problem.

    Each iteration evaluates the Jacobian of the balls still active, stops those whose
    Gauss-Newton decrement ½ gᵀ(JᵀJ)⁻¹g is below ``config.decrement_tolerance`` (the step is
    then a negligible fraction of the posterior standard deviation), and tries a Marquardt
    step for the others, raising the damping of a ball until its cost decreases (one batched
    flight per trial) or the damping passes ``_LAMBDA_STALL`` (then it is at a minimum).

    Returns:
        θ (m, 9), model positions (m, K, 3), converged (m,), iterations (m,), the covariance
        (m, 9, 9) of θ at the last Jacobian (the linearised posterior under the stated noise
        and prior), final cost (m,).
    """
    m = theta.shape[0]
    theta = _clip(theta, config)
    r, pos = prob.residual(theta, np.arange(m))
    cost = 0.5 * np.sum(r**2, axis=1)
    lam = np.full(m, config.lambda_init)
    converged = np.zeros(m, dtype=bool)
    iterations = np.zeros(m, dtype=np.int64)
    covariance = np.zeros((m, 9, 9))
    active = np.arange(m)
    for _ in range(config.max_iterations):
        if active.size == 0:
            break
        iterations[active] += 1
        jac_t = prob.jacobian(theta[active], r[active], pos[active], active)
        jtj = jac_t @ np.swapaxes(jac_t, 1, 2)
        grad = (jac_t @ r[active][:, :, None])[:, :, 0]
        cov = _inverse(jtj)
        covariance[active] = cov
        decrement = 0.5 * np.einsum("ni,nij,nj->n", grad, cov, grad)
        flat = decrement <= config.decrement_tolerance
        converged[active[flat]] = True
        pending = np.flatnonzero(~flat)  # positions within ``active``
        while pending.size:
            ids = active[pending]
            step = _solve_damped(jtj[pending], grad[pending], lam[ids])
            trial = _clip(theta[ids] + step, config)
            r_new, pos_new = prob.residual(trial, ids)
            cost_new = 0.5 * np.sum(r_new**2, axis=1)
            better = cost_new < cost[ids]
            acc = ids[better]
            theta[acc], r[acc], pos[acc], cost[acc] = (
                trial[better],
                r_new[better],
                pos_new[better],
                cost_new[better],
            )
            lam[acc] = np.maximum(lam[acc] / 10.0, 1e-15)
            rej = ids[~better]
            lam[rej] *= 10.0
            # Not even a short, nearly steepest-descent step lowers the cost: θ is a minimum
            # at which the model is not smooth (bounce time, sliding/rolling switch) or the
            # cost is at round-off level. The decrement cannot vanish there; it is done.
            at_min = lam[rej] > _LAMBDA_STALL
            converged[rej[at_min]] = True
            pending = pending[~better][~at_min]
        active = active[~converged[active]]
    return theta, pos, converged, iterations, covariance, cost


def _fit_across_bounce(
    prob: _Problem, pre: NDArray[np.bool_], config: FitConfig
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Starting states for balls whose window holds a bounce; returns θ (m, 9), iterations.

    The residual is not smooth across the bounce (its time, the sliding/rolling switch), and
    the post-bounce frames depend strongly on the spin, which a short pre-bounce segment
    determines poorly: from a single start the fit can stall in a wrong minimum. So: a line
    fit under gravity of the pre-bounce rows ``pre`` (M, K), then (with ≥ 4 of them) a fit of
    those smooth rows alone, then the whole window from that state with its own spin. A ball
    whose fit then explains its frames (reduced χ² ≤ :data:`_ACCEPT_CHI2`: residuals of the
    size of the noise) is done; the others are fitted again from the spins 0 and ±σ_ω along
    each axis (all starts in one batch), and the lowest cost wins. The caller polishes the
    result with the rest of the chunk.
    """
    obs_dt, params = prob.obs_dt, prob.params
    theta = _initial_guess(prob.obs, pre, obs_dt, params, gravity_only=True, times=prob.times)
    iters = np.zeros(theta.shape[0], dtype=np.int64)
    long = np.flatnonzero(pre.sum(axis=1) >= 4)
    if long.size:
        stage = prob.subset(long, valid=pre[long])
        theta[long], _, _, iters[long], _, _ = _levenberg_marquardt(stage, theta[long], config)
    if not prob.fit_spin:
        theta[:, 6:9] = 0.0 if prob.prior_mean is None else prob.prior_mean
        return theta, iters
    first, _, _, more, _, cost = _levenberg_marquardt(prob, theta, config)
    iters += more
    n_data = 3 * np.maximum(prob.valid.sum(axis=1), 1)
    again = np.flatnonzero(2.0 * cost / n_data > _ACCEPT_CHI2)
    if again.size == 0:
        return first, iters
    prior = np.broadcast_to(np.asarray(prob.prior, dtype=np.float64), (3,))
    scale = np.where(prior == 0.0, 100.0 / math.sqrt(3.0), 1.0 / np.maximum(prior, 1e-300))
    base = theta[again, :6]
    spins = [np.zeros((again.size, 3))]
    for j in range(3):
        for sign in (1.0, -1.0):
            w = np.zeros((again.size, 3))
            w[:, j] = sign * scale[j]
            spins.append(w)
    n_start, m = len(spins), again.size
    starts = np.concatenate([np.concatenate([base, w], axis=1) for w in spins])
    fitted, _, _, more, _, costs = _levenberg_marquardt(
        prob.subset(again).tiled(n_start), starts, config
    )
    costs = np.concatenate([cost[again][None], costs.reshape(n_start, m)])
    candidates = np.concatenate([first[again][None], fitted.reshape(n_start, m, 9)])
    best = np.argmin(costs, axis=0)
    first[again] = candidates[best, np.arange(m)]
    iters[again] += more.reshape(n_start, m).max(axis=0)
    return first, iters


def _inverse(a: FloatArray) -> FloatArray:
    """Batched inverse of symmetric positive semi-definite (m, 9, 9) matrices.

    Solved with a unit diagonal (Jacobi scaling) and a 1e-14 relative jitter, so that a
    column without information gives a large but finite variance instead of an error.
    """
    scale = _jacobi_scale(a)
    unit = a * scale[:, :, None] * scale[:, None, :] + 1e-14 * np.eye(9)
    return np.linalg.inv(unit) * scale[:, :, None] * scale[:, None, :]


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def fit_initial_state(
    positions: ArrayLike,
    obs_dt: float,
    params: BallParams,
    config: FitConfig | None = None,
    *,
    table: Table | None = None,
    times: ArrayLike | None = None,
    spin_mean: ArrayLike | None = None,
    spin_sigma: ArrayLike | None = None,
    fit_spin: bool = True,
) -> FitResult:
    """Fit the initial position, velocity and spin of each ball to its observed positions.

    Args:
        positions: (N, K, 3) m, observed ball centres (K ≥ 4); a row with any non-finite
            value is a dropped frame (or padding) and is ignored.
        obs_dt: s, interval between observations at t = k·obs_dt (e.g. 0.008, or 0.005 for a
            200 Hz camera). With ``times``, the model's integration step is
            ``obs_dt / config.substeps`` instead.
        params: ball parameters of the flight model.
        config: fit settings (default :class:`FitConfig`: the ±(1, 1, 3) mm, W = 100 group).
        table: table geometry for the bounce (ITTF by default).
        times: (N, K) s ≥ 0, the time of each observation after the fitted state (for
            irregular samples: recordings with dropped frames); None for t = k·obs_dt. Rows
            whose time is not finite are ignored like dropped frames.
        spin_mean: (3,) or (N, 3) rad/s, the prior mean of ω₀ (default 0); the spin itself
            when ``fit_spin`` is False.
        spin_sigma: rad/s, the prior's standard deviation per component (scalar or (3,));
            default ``config.spin_sigma``.
        fit_spin: estimate ω₀; False keeps ω₀ = ``spin_mean`` (a no-spin model with 0).

    Returns:
        A :class:`FitResult`; balls with too few valid observations are flagged
        (``enough_points`` False), never NaN.

    Raises:
        ValueError: positions not (N, K, 3) with K ≥ 4, obs_dt not positive, times or the
            spin prior of the wrong shape.
    """
    config = config or FitConfig()
    table = table or Table()
    obs = _check_positions(positions)
    obs_dt = _check_obs_dt(obs_dt)
    n = obs.shape[0]
    valid, t_obs = _valid_samples(obs, times)
    if t_obs is not None:
        t_obs = np.where(valid, t_obs, 0.0)
        on_grid = _grid_columns(t_obs, valid, obs_dt)
        if on_grid is not None:
            # Stamps on the grid k·obs_dt (a camera's frames, padded or with gaps): the exact
            # grid model, the samples moved to their grid columns.
            obs, valid, t_obs = _to_grid(obs, valid, on_grid)
    n_valid = valid.sum(axis=1).astype(np.int64)
    enough = n_valid >= config.min_points
    mean = None if spin_mean is None else np.broadcast_to(np.asarray(spin_mean, float), (n, 3))
    if spin_sigma is not None:
        sig = np.broadcast_to(np.asarray(spin_sigma, dtype=np.float64), (3,))
        if not np.all(np.isfinite(sig) & (sig > 0)):
            raise ValueError(f"spin_sigma must be positive, got {spin_sigma!r}")
        prior: float | FloatArray = 1.0 / sig
    else:
        prior = 0.0 if config.spin_sigma is None else 1.0 / config.spin_sigma
    if not fit_spin:
        prior = 0.0

    p0 = np.zeros((n, 3))
    v0 = np.zeros((n, 3))
    w0 = np.zeros((n, 3)) if mean is None else mean.copy()
    covariance = np.zeros((n, 9, 9))
    rms = np.zeros(n)
    converged = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=np.int64)
    # Too few points: report the mean of what was seen (finite), flagged.
    with np.errstate(invalid="ignore"):
        seen = np.where(valid[:, :, None], obs, 0.0).sum(axis=1)
    few = ~enough & (n_valid > 0)
    p0[few] = seen[few] / n_valid[few, None]

    fit_table = _fit_table(table)
    todo = np.flatnonzero(enough)
    chunk = config.chunk
    last = np.where(valid.any(axis=1), valid.shape[1] - 1 - np.argmax(valid[:, ::-1], axis=1), 0)
    if times is not None:
        # Windows of different lengths (streaming): fit balls of similar length together,
        # each chunk cut to its longest window, so short windows do not fly the long ones.
        todo = todo[np.argsort(last[todo], kind="stable")]
        chunk = min(chunk, _RAGGED_CHUNK)
    for start in range(0, todo.size, chunk):
        idx = todo[start : start + chunk]
        width = int(last[idx].max()) + 1 if times is not None else valid.shape[1]
        sub_valid = valid[idx, :width]
        sub_obs = np.where(sub_valid[:, :, None], obs[idx, :width], 0.0)
        prob = _Problem(
            obs=sub_obs,
            valid=sub_valid,
            sigma=config.position_sigma,
            obs_dt=obs_dt,
            params=params,
            table=fit_table,
            substeps=config.substeps,
            prior=prior,
            prior_mean=None if mean is None else mean[idx],
            times=None if t_obs is None else t_obs[idx, :width],
            fit_spin=fit_spin,
        )
        theta, pos, conv, iters, cov = _fit_chunk(prob, config)
        p0[idx], v0[idx], w0[idx] = theta[:, 0:3], theta[:, 3:6], theta[:, 6:9]
        covariance[idx] = cov
        used = prob.valid
        n_used = np.maximum(used.sum(axis=1), 1)
        sq = np.sum((pos - sub_obs) ** 2, axis=2) * used
        rms[idx] = np.sqrt(sq.sum(axis=1) / n_used)
        n_valid[idx] = used.sum(axis=1)
        converged[idx] = conv
        iterations[idx] = iters
    if not fit_spin:
        covariance[:, 6:9, :] = 0.0
        covariance[:, :, 6:9] = 0.0
    spin_var = np.maximum(np.diagonal(covariance, axis1=1, axis2=2)[:, 6:9], 0.0)
    return FitResult(
        p0=p0,
        v0=v0,
        w0=w0,
        w0_std=np.sqrt(spin_var),
        rms=rms,
        n_valid=n_valid,
        enough_points=enough,
        converged=converged,
        iterations=iterations,
        covariance=covariance,
    )


def _valid_samples(
    obs: FloatArray, times: ArrayLike | None
) -> tuple[NDArray[np.bool_], FloatArray | None]:
    """(N, K) the samples that enter a fit (finite position, and a finite stamp ≥ 0), and
    the stamps (N, K) s as given (None without ``times``).

    Raises:
        ValueError: times not of the positions' (N, K) shape.
    """
    valid = np.all(np.isfinite(obs), axis=2)
    if times is None:
        return valid, None
    stamps = np.asarray(times, dtype=np.float64)
    if stamps.shape != obs.shape[:2]:
        raise ValueError(f"times must have shape {obs.shape[:2]}, got {stamps.shape}")
    with np.errstate(invalid="ignore"):
        valid &= np.isfinite(stamps) & (stamps >= 0.0)
    return valid, stamps


def _grid_columns(
    times: FloatArray, valid: NDArray[np.bool_], obs_dt: float
) -> NDArray[np.int64] | None:
    """(N, K) the grid column k of each stamp t = k·obs_dt (to 1e-9 of a step), or None if
    any valid stamp is off the grid or two stamps of a ball share a column."""
    u = times / obs_dt
    col = np.rint(u).astype(np.int64)
    if np.any(valid & (np.abs(u - col) > 1e-9)):
        return None
    col = np.where(valid, col, -1)
    ordered = np.sort(col, axis=1)
    if np.any((ordered[:, 1:] == ordered[:, :-1]) & (ordered[:, 1:] >= 0)):
        return None
    return col


def _to_grid(
    obs: FloatArray, valid: NDArray[np.bool_], col: NDArray[np.int64]
) -> tuple[FloatArray, NDArray[np.bool_], None]:
    """The samples moved to their grid columns: (N, K', 3) with K' ≥ 4 the last column + 1."""
    n = obs.shape[0]
    width = max(4, int(col.max()) + 1) if n else 4
    grid = np.full((n, width, 3), np.nan)
    rows, ks = np.nonzero(valid)
    grid[rows, col[rows, ks]] = obs[rows, ks]
    return grid, np.all(np.isfinite(grid), axis=2), None


def _fit_chunk(
    prob: _Problem, config: FitConfig
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], NDArray[np.int64], FloatArray]:
    """Fit every ball of one chunk: starts, the staged fit across a bounce, the final fit,
    and (with ``config.outlier_sigma``) one refit without the outlying samples.

    ``prob.valid`` is narrowed in place to the samples kept.

    Returns:
        θ (m, 9), model positions (m, K, 3), converged (m,), iterations (m,), covariance
        (m, 9, 9).
    """
    obs, params = prob.obs, prob.params
    theta = _initial_guess(obs, prob.valid, prob.obs_dt, params, times=prob.times)
    if not prob.fit_spin:
        theta[:, 6:9] = 0.0 if prob.prior_mean is None else prob.prior_mean
    iters = np.zeros(theta.shape[0], dtype=np.int64)
    bounce, pre = _before_bounce(obs, prob.valid, params.r)
    staged = np.flatnonzero(bounce)
    if staged.size:
        sub = prob.subset(staged)
        theta[staged], iters[staged] = _fit_across_bounce(sub, pre[staged], config)
    if config.multi_start and prob.fit_spin:
        theta, more = _best_of_starts(prob, theta, config)
        iters += more
    theta, pos, conv, more, cov, _ = _levenberg_marquardt(prob, theta, config)
    iters += more
    if config.outlier_sigma is not None:
        e = (pos - obs) / prob.sigma
        e_valid = np.where(prob.valid[:, :, None], np.abs(e), np.nan)
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: no valid sample
            scale = 1.4826 * np.nanmedian(e_valid, axis=1)  # (m, 3), per axis
        limit = config.outlier_sigma * np.maximum(np.nan_to_num(scale, nan=1.0), 1.0)
        bad = prob.valid & np.any(np.abs(e) > limit[:, None, :], axis=2)
        keep = prob.valid & ~bad
        redo = np.flatnonzero(bad.any(axis=1) & (keep.sum(axis=1) >= config.min_points))
        if redo.size:
            prob.valid[redo] = keep[redo]
            sub = prob.subset(redo)
            th, ps, cv, mo, co, _ = _levenberg_marquardt(sub, theta[redo], config)
            theta[redo], pos[redo], conv[redo], cov[redo] = th, ps, cv, co
            iters[redo] += mo
    return theta, pos, conv, iters, cov


def _best_of_starts(
    prob: _Problem, theta: FloatArray, config: FitConfig
) -> tuple[FloatArray, NDArray[np.int64]]:
    """θ (m, 9) of the better of two fits per ball: from ``theta`` (the curvature's spin) and
    from the same p₀, v₀ with the prior's mean spin; and the iterations spent (m,).

    A long, strongly curved flight started from the prior mean can settle in the basin of a
    spurious spin; a short, noisy one started from its curvature can do the same. One batch.
    """
    m = theta.shape[0]
    other = theta.copy()
    other[:, 6:9] = 0.0 if prob.prior_mean is None else prob.prior_mean
    fitted, _, _, iters, _, cost = _levenberg_marquardt(
        prob.tiled(2), np.concatenate([theta, other]), config
    )
    best = np.argmin(cost.reshape(2, m), axis=0)
    return fitted[best * m + np.arange(m)], iters.reshape(2, m).max(axis=0)


@dataclass(frozen=True)
class StateFit:
    """The fitted state of one recorded flight (:func:`fit_flight_state`).

    Attributes:
        t0: s, time of the state (the first sample used).
        p0: (3,) m.
        v0: (3,) m/s.
        w: (3,) rad/s (the prior mean if the spin was not fitted).
        covariance: (9, 9) of (p₀, v₀, ω) under the stated noise and prior (zero rows and
            columns for a fixed spin).
        rms: m, RMS of the position residuals over all axes of the samples kept.
        n_points: samples kept (outliers dropped).
        success: the fit converged.
    """

    t0: float
    p0: FloatArray
    v0: FloatArray
    w: FloatArray
    covariance: FloatArray
    rms: float
    n_points: int
    success: bool


def fit_flight_state(
    t: ArrayLike,
    positions: ArrayLike,
    params: BallParams,
    *,
    noise: float = 0.002,
    spin_mean: ArrayLike | None = None,
    spin_sigma: ArrayLike = 100.0,
    fit_spin: bool = True,
    dt: float = 0.001,
    table: Table | None = None,
    robust: bool = True,
    max_iterations: int = 50,
) -> StateFit:
    """Fit (p₀, v₀, ω) at t[0] to one flight's positions recorded at times t (world frame).

    The same maximum-a-posteriori fit as :func:`fit_initial_state` (one ball, its own
    timestamps), started from the curvature's spin and from the prior mean, the better kept.

    Args:
        t: (K,) s, increasing (irregular spacing allowed), K ≥ 4.
        positions: (K, 3) m.
        params: ball parameters of the model.
        noise: m, standard deviation of a position sample (weights the data term).
        spin_mean: (3,) rad/s, prior mean of ω (0 by default); the fixed spin if not fitted.
        spin_sigma: rad/s, prior standard deviation of each component (scalar or (3,)).
        fit_spin: fit ω; False keeps ω = ``spin_mean`` (the no-spin baseline with 0).
        dt: model integration step, s.
        table: table model of the flight (default: :data:`RECORDED_TABLE`).
        robust: drop samples beyond 5 robust standard deviations (a tracker glitch of a few
            centimetres) and refit; False keeps every sample.
        max_iterations: Levenberg-Marquardt iterations.

    Returns:
        The fitted state.

    Raises:
        ValueError: fewer than 4 samples, shapes, non-finite values, noise ≤ 0.
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(positions, dtype=np.float64)
    if t.ndim != 1 or x.shape != (t.size, 3):
        raise ValueError(f"t must be (K,) and positions (K, 3), got {t.shape} and {x.shape}")
    if t.size < 4:
        raise ValueError(f"a flight fit needs at least 4 samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("t and positions must be finite")
    if not (math.isfinite(noise) and noise > 0):
        raise ValueError(f"noise must be positive, got {noise!r}")
    config = FitConfig(
        noise_halfwidth=(noise * math.sqrt(3.0),) * 3,  # σ = halfwidth/√3 = noise
        noise_floor=1e-12,
        spin_range=None,
        max_iterations=max_iterations,
        multi_start=True,
        outlier_sigma=5.0 if robust else None,
        max_spin=3000.0,
    )
    fit = fit_initial_state(
        x[None],
        dt,
        params,
        config,
        table=table or RECORDED_TABLE,
        times=(t - t[0])[None],
        spin_mean=spin_mean,
        spin_sigma=spin_sigma,
        fit_spin=fit_spin,
    )
    return StateFit(
        t0=float(t[0]),
        p0=fit.p0[0],
        v0=fit.v0[0],
        w=fit.w0[0],
        covariance=fit.covariance[0] if fit.covariance is not None else np.zeros((9, 9)),
        rms=float(fit.rms[0] / math.sqrt(3.0)),
        n_points=int(fit.n_valid[0]),
        success=bool(fit.converged[0]),
    )


def estimate_hit_state(
    positions: ArrayLike,
    obs_dt: float,
    y_hit: float,
    params: BallParams,
    config: FitConfig | None = None,
    *,
    table: Table | None = None,
    times: ArrayLike | None = None,
    engine: str = "numpy",
) -> tuple[HitState, FitResult]:
    """Estimate the ball at the hitting plane: fit the observations, fly through the bounce.

    The fitted state is flown with the full model (drag, Magnus, table rebound, net) until it
    crosses y = y_hit toward +y; the spin there is the spin after the table bounce.

    Two engines run the same algorithm. ``"numpy"`` advances all balls together (this
    module's batched Levenberg-Marquardt); ``"compiled"`` fits one ball at a time in compiled
    code (:mod:`spinback.control._batch_fit`), several times faster on long windows (a
    streaming window through the bounce: about 1 ms a ball in numpy). They agree to the
    fit's tolerance, not bit for bit (see that module).

    Args:
        positions: (N, K, 3) m, observed positions (see :func:`fit_initial_state`).
        obs_dt: s, interval between observations.
        y_hit: m, the hitting plane.
        params: ball parameters.
        config: fit settings.
        table: table geometry (ITTF by default).
        times: (N, K) s, the stamp of each observation (see :func:`fit_initial_state`);
            None for t = k·obs_dt.
        engine: ``"numpy"`` or ``"compiled"``.

    Returns:
        (hit, fit): ``hit`` the estimated :class:`HitState` (t since the first observation;
        for a ball whose predicted flight never reaches the plane, its final state instead,
        finite); ``fit`` the :class:`FitResult` with ``reached`` set: (N,) bool, the fit is
        usable and the predicted flight crosses y = y_hit (``fit.ok`` includes it).

    Raises:
        ValueError: bad positions, obs_dt, y_hit, times or engine.
    """
    if not (isinstance(y_hit, int | float | np.floating) and math.isfinite(y_hit)):
        raise ValueError(f"y_hit must be a finite number of metres, got {y_hit!r}")
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    config = config or FitConfig()
    table = table or Table()
    if engine == "compiled":
        return _estimate_compiled(positions, obs_dt, float(y_hit), params, config, table, times)
    fit = fit_initial_state(positions, obs_dt, params, config, table=table, times=times)
    n = len(fit)
    if n == 0:
        empty = np.zeros((0, 3))
        hit = HitState(np.zeros(0), empty, empty.copy(), empty.copy())
        return hit, dataclasses.replace(fit, reached=np.zeros(0, dtype=bool))
    dt = _check_obs_dt(obs_dt) / config.substeps
    flight = fly(fit.p0, fit.v0, fit.w0, params, table=table, dt=dt, y_stop=float(y_hit))
    # A predicted net contact the camera has already seen the ball past is the fit grazing
    # the net, not the ball: those flights go on through a transparent net.
    seen_net = (flight.status == FlightStatus.NET) & (
        flight.t <= _last_seen(positions, obs_dt, times)
    )
    if seen_net.any():
        rows = np.flatnonzero(seen_net)
        again = fly(
            fit.p0[rows],
            fit.v0[rows],
            fit.w0[rows],
            params,
            table=table.without_net(),
            dt=dt,
            y_stop=float(y_hit),
        )
        flight = _replace_rows(flight, rows, again)
    reached = fit.ok & (flight.status == FlightStatus.PLANE)
    hit = HitState(t=flight.t, p=flight.p, v=flight.v, w=flight.w)
    hit_cov = _hit_covariance(fit, hit, reached, params, table, dt, float(y_hit))
    return hit, dataclasses.replace(fit, reached=reached, hit_covariance=hit_cov)


def _estimate_compiled(
    positions: ArrayLike,
    obs_dt: float,
    y_hit: float,
    params: BallParams,
    config: FitConfig,
    table: Table,
    times: ArrayLike | None,
) -> tuple[HitState, FitResult]:
    """:func:`estimate_hit_state` with ``engine="compiled"``: each ball's valid frames in time
    order, handed to :func:`spinback.control._batch_fit.fit_batch`."""
    # Imported here: the compiled module loads numba's cache (~0.1 s), which a command that
    # never fits should not pay for.
    import numba

    from spinback.control import _batch_fit as bf
    from spinback.control import _realtime as rt
    from spinback.physics._kernel import flight_constants

    obs = _check_positions(positions)
    obs_dt = _check_obs_dt(obs_dt)
    n, k = obs.shape[0], obs.shape[1]
    valid, stamps = _valid_samples(obs, times)
    if stamps is None:
        stamps = np.broadcast_to(np.arange(k) * obs_dt, (n, k))
    order = np.argsort(np.where(valid, stamps, np.inf), axis=1, kind="stable")
    counts = valid.sum(axis=1).astype(np.int64)
    kept = np.take_along_axis(valid, order, axis=1)
    frames = np.zeros((n, k, 4))
    frames[:, :, :3] = np.where(
        kept[:, :, None], np.take_along_axis(obs, order[:, :, None], 1), 0.0
    )
    frames[:, :, 3] = np.where(kept, np.take_along_axis(stamps, order, axis=1), 0.0)
    cf = rt.fit_settings(config, params, obs_dt, config.max_iterations)
    c_fit = flight_constants(params, _fit_table(table), 1e9, 1.0)
    c_hit = flight_constants(params, table, y_hit, 1.0)
    t_last = float(frames[:, :, 3].max(initial=0.0))
    record = rt.record_length(cf, t_last)
    theta = np.zeros((n, 9))
    covariance = np.zeros((n, 9, 9))
    out = np.zeros((n, rt.OUT_SIZE))
    hit_cov = np.zeros((n, 10, 10))
    rms = np.zeros(n)
    flags = np.zeros((n, bf.N_FLAGS), dtype=np.int64)

    def fit_rows(rows: slice) -> None:
        buffers = rt.RealtimeBuffers.allocate(max(k, 4), record)
        bf.fit_batch(
            *(frames[rows], counts[rows], cf, c_fit, c_hit, buffers, config.multi_start),
            *(theta[rows], covariance[rows], out[rows], hit_cov[rows], rms[rows], flags[rows]),
        )

    # numba's threads (one in each worker of a study) over slices of the balls: every ball is
    # fitted on its own, so the numbers do not depend on the split. A few slices per thread,
    # so that a thread that shares its core (a training's updates) takes fewer of them.
    threads = max(1, min(numba.get_num_threads(), n // _BALLS_PER_THREAD))
    if threads == 1:
        fit_rows(slice(0, n))
    else:
        slices = min(_SLICES_PER_THREAD * threads, n // _BALLS_PER_THREAD)
        bounds = np.linspace(0, n, slices + 1).astype(int)
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(fit_rows, [slice(lo, hi) for lo, hi in itertools.pairwise(bounds)]))
    enough = flags[:, bf.FLAG_ENOUGH].astype(bool)
    converged = flags[:, bf.FLAG_CONVERGED].astype(bool)
    reached = enough & converged & (flags[:, bf.FLAG_STATUS] == int(FlightStatus.PLANE))
    hit_cov[~reached] = 0.0
    spin_var = np.maximum(np.diagonal(covariance, axis1=1, axis2=2)[:, 6:9], 0.0)
    fit = FitResult(
        p0=theta[:, 0:3],
        v0=theta[:, 3:6],
        w0=theta[:, 6:9],
        w0_std=np.sqrt(spin_var),
        rms=rms,
        n_valid=flags[:, bf.FLAG_USED].copy(),
        enough_points=enough,
        converged=converged,
        iterations=flags[:, bf.FLAG_ITERATIONS].copy(),
        covariance=covariance,
        reached=reached,
        hit_covariance=hit_cov,
    )
    hit = HitState(
        t=out[:, rt.OUT_T].copy(),
        p=out[:, rt.OUT_P : rt.OUT_P + 3].copy(),
        v=out[:, rt.OUT_V : rt.OUT_V + 3].copy(),
        w=out[:, rt.OUT_W : rt.OUT_W + 3].copy(),
    )
    return hit, fit


def _last_seen(positions: ArrayLike, obs_dt: float, times: ArrayLike | None) -> FloatArray:
    """(N,) s, the time of each ball's last valid observation (0 for a ball without one)."""
    obs = np.asarray(positions, dtype=np.float64)
    valid = np.all(np.isfinite(obs), axis=2)
    if times is None:
        stamps = np.broadcast_to(np.arange(obs.shape[1]) * obs_dt, valid.shape)
    else:
        stamps = np.asarray(times, dtype=np.float64)
        valid &= np.isfinite(stamps)
    return np.max(np.where(valid, stamps, 0.0), axis=1, initial=0.0)


def _replace_rows(flight: FlightResult, rows: NDArray[np.intp], part: FlightResult) -> FlightResult:
    """``flight`` with the balls ``rows`` taken from ``part`` (same dt, as many balls as rows)."""
    fields = {}
    for f in dataclasses.fields(FlightResult):
        if f.name == "dt":
            continue
        value = getattr(flight, f.name).copy()
        value[rows] = getattr(part, f.name)
        fields[f.name] = value
    return FlightResult(dt=flight.dt, **fields)


def _hit_covariance(
    fit: FitResult,
    hit: HitState,
    reached: NDArray[np.bool_],
    params: BallParams,
    table: Table,
    dt: float,
    y_hit: float,
) -> FloatArray:
    """(N, 10, 10) covariance of the predicted hit (t, p, v, ω) from the fit's covariance.

    Linear propagation, Σ_hit = J Σ_θ Jᵀ, with J = ∂(t, p, v, ω)_hit/∂θ by forward
    differences: every perturbed flight of every ball in one ``fly`` call. The crossing of the
    plane is located inside the step, so the map is smooth away from a second table contact.
    Zero for balls whose prediction does not reach the plane (or without a covariance).
    """
    n = len(fit)
    out = np.zeros((n, 10, 10))
    rows = np.flatnonzero(reached)
    if rows.size == 0 or fit.covariance is None:
        return out
    theta = np.concatenate([fit.p0, fit.v0, fit.w0], axis=1)[rows]
    pert = np.repeat(theta, 9, axis=0)
    pert[np.arange(pert.shape[0]), np.tile(np.arange(9), rows.size)] += np.tile(_FD_STEP, rows.size)
    # The nominal flights passed the net; a perturbation of 1e-6 must not stop one on it.
    flight = fly(
        pert[:, 0:3],
        pert[:, 3:6],
        pert[:, 6:9],
        params,
        table=table.without_net(),
        dt=dt,
        y_stop=y_hit,
    )
    base = np.concatenate([hit.t[rows, None], hit.p[rows], hit.v[rows], hit.w[rows]], axis=1)
    moved = np.concatenate([flight.t[:, None], flight.p, flight.v, flight.w], axis=1)
    jac = (moved.reshape(rows.size, 9, 10) - base[:, None, :]) / _FD_STEP[None, :, None]
    ok = (flight.status == FlightStatus.PLANE).reshape(rows.size, 9).all(axis=1)
    jac = np.swapaxes(jac, 1, 2)  # (m, 10 outputs, 9 parameters)
    cov = jac @ fit.covariance[rows] @ np.swapaxes(jac, 1, 2)
    out[rows[ok]] = cov[ok]
    return out
