"""Calibration of the physics to recorded flights: k_d, k_m (C_d, C_m) and the table rebound
(e_n, μ), with the flight state and spin of every recording as nuisance parameters.

Model. Each recording is cut to its calibration window (:func:`calibration_window`: from the
first sample through the first bounce until the ball leaves the table or bounces again) and
modelled as one flight from an unknown start state (p₀, v₀) with a constant spin ω, flown by
:func:`spinback.physics.fly` (the same RK4 flight and table rebound the simulator uses) through
its table contact. The globals θ_g = (k_d, k_m, e_n, μ, optionally the spin decay rate λ of
``BallParams.spin_decay``) are shared by every recording; ω (the spin at the first sample) is
per recording (``spin="trajectory"``), per class label (``spin="label"``: one launcher setting,
one spin), or zero (``spin="zero"``). Recordings without timestamps
(``Trajectory.nominal_dt``) get one time-scale factor per data set (the true sample or frame
period over the nominal one); g is known, so gravity calibrates the clock.

Estimator. Maximum a posteriori under Gaussian position noise σ and a weak Gaussian prior on ω
(σ_ω = 300 rad/s per component by default; it only pins the spin component along the velocity,
which exerts no force):

    ½ Σ_i Σ_k ‖(x_model,ik − x_ik)/σ‖² + ½ Σ ‖ω/σ_ω‖².

Solved by scipy ``least_squares`` (trust region) with a block-sparse Jacobian from forward
differences: all per-recording columns are flown as one batch, each global as one more batch.
One pass drops samples whose residual exceeds ``outlier_sigma`` robust standard deviations
(tracker glitches), then the fit is repeated from its optimum.

Why spin and k_m separate. In flight only the product k_m·ω is seen. The bounce sees r·ω
directly (the contact-point slip is v_xy − r ω×e_z) and changes ω by an amount fixed in
absolute units, so flights *through* a bounce identify ω, hence k_m; flights without a bounce
constrain k_d only. The covariance reports how well each is determined.

Uncertainties: the covariance is (JᵀJ)⁻¹ at the optimum, scaled by the reduced χ² of the data
term (so that a wrong σ does not change them). It is the Laplace approximation; it does not
include model error beyond what the residual scatter shows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import scipy.sparse as sp
    from scipy.optimize import OptimizeResult

from spinback.calibrate.model import simulate_at
from spinback.control.estimate import fit_flight_state
from spinback.data import Trajectory, check_flight, drop_gross_outliers, find_bounces
from spinback.physics import BallParams

__all__ = [
    "GLOBALS",
    "NO_SATURATION",
    "Calibration",
    "CalibrationConfig",
    "calibrate",
    "calibration_window",
    "params_from_gains",
]

FloatArray = NDArray[np.float64]

#: Forward-difference steps of each recording's state (p: m, v: m/s, ω: rad/s): far above
#: round-off of an O(1) m state carried to 1e-16, far below the scale on which the model bends.
FD_STEPS = np.array([1e-6] * 6 + [1e-4] * 3)

#: Fittable global coefficients, with their forward-difference steps and bounds. k_d and k_m
#: are the gains of C_d and C_m (for ``aero="spin_ratio"``: the drag at Re_ref without spin and
#: the lift slope at S → 0); 1/S_0 is the lift's saturation, 0 for none (S_0 is then
#: :data:`NO_SATURATION`); the others are the BallParams fields of the same name.
GLOBALS: dict[str, tuple[float, float, float]] = {
    "k_d": (1e-6, 0.0, 1.0),
    "k_m": (1e-7, 0.0, 0.1),
    "e_n": (1e-6, 0.3, 1.0),
    "mu": (1e-6, 0.0, 2.0),
    "spin_decay": (1e-5, 0.0, 10.0),
    "1/S_0": (1e-4, 0.0, 20.0),
    "C_d_spin": (1e-5, 0.0, 5.0),
    "C_d_re": (1e-5, -3.0, 3.0),
    "e_n_slope": (1e-6, 0.0, 0.3),
}
_TS_STEP, _TS_BOUNDS = 1e-6, (0.7, 1.4)

#: S_0 of a lift that does not saturate where balls fly (S ≲ 1): C_L = C_m S to 1e-9.
NO_SATURATION = 1e9


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of :func:`calibrate`.

    Attributes:
        fit: which globals to fit (names of :data:`GLOBALS`); the others keep the base value.
        window: ``"bounce"`` models each recording through its first bounce
            (:func:`calibration_window`); ``"flight"`` only up to it (free flight: e_n and μ
            cannot be fitted, and k_m only through the spin prior, since flight sees k_m·ω).
        spin: ``"trajectory"`` (one ω per recording), ``"label"`` (one per class label and data
            set) or ``"zero"``.
        noise: m, σ of one position sample (only the relative weight of the prior depends on
            it: uncertainties are rescaled by the fitted residual scatter).
        spin_sigma: rad/s, prior σ of each spin component.
        fit_time_scale: fit one clock factor per data set for recordings without timestamps.
        outlier_sigma: samples beyond this many robust σ are dropped after the first pass.
        dt: model integration grid, s.
        max_nfev: optimiser budget per pass.
    """

    fit: tuple[str, ...] = ("k_d", "k_m", "e_n", "mu")
    window: Literal["bounce", "flight"] = "bounce"
    spin: Literal["trajectory", "label", "zero"] = "trajectory"
    noise: float = 0.002
    spin_sigma: float = 300.0
    fit_time_scale: bool = True
    outlier_sigma: float = 5.0
    dt: float = 0.001
    max_nfev: int = 200

    def __post_init__(self) -> None:
        unknown = [n for n in self.fit if n not in GLOBALS]
        if unknown:
            raise ValueError(f"CalibrationConfig.fit: unknown coefficient(s) {unknown}")
        if self.window not in ("bounce", "flight"):
            raise ValueError(
                f"CalibrationConfig.window must be bounce or flight, got {self.window!r}"
            )
        if self.window == "flight" and {"e_n", "mu"} & set(self.fit):
            raise ValueError("CalibrationConfig: e_n and mu need window='bounce'")
        if self.spin not in ("trajectory", "label", "zero"):
            raise ValueError(
                f"CalibrationConfig.spin must be trajectory/label/zero, got {self.spin!r}"
            )
        for name in ("noise", "spin_sigma", "outlier_sigma", "dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CalibrationConfig.{name} must be positive")


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes:
        params: the calibrated BallParams (C_d, C_m, e_n, mu replaced where fitted).
        estimates: name → (value, 1-σ) for each fitted global (k_d, k_m, e_n, mu) and the
            derived C_d, C_m; σ is None for a coefficient the data do not constrain at all
            (μ when every bounce ends rolling: the rebound then does not depend on μ).
        correlation: (G, G) correlation of the fitted globals, in ``names`` order; NaN on
            the row and column of a coefficient the data do not constrain (null in JSON).
        names: the fitted globals.
        time_scales: data set → (factor, 1-σ) for recordings without timestamps.
        residual_rms: m, RMS of the position residuals per axis (x, y, z), inliers.
        noise_fitted: m, the position σ implied by the residuals (√reduced χ² · σ).
        per_trajectory_rms: m, RMS residual of each recording (inliers).
        n_trajectories: recordings used.
        n_points: samples used (inliers).
        n_outliers: samples dropped as outliers.
        sources: the recordings' sources, in fit order.
        spins: (N, 3) rad/s, fitted spin of each recording (its group's for ``"label"``).
        labels: class label of each recording.
        success: the optimiser converged.
        config: the settings of the fit.
        states: (N, 6) fitted start states (p₀ m, v₀ m/s) of the recordings, in fit order
            (a later fit of the same recordings can start from them: ``calibrate(start=...)``).
    """

    params: BallParams
    estimates: dict[str, tuple[float, float | None]]
    correlation: FloatArray
    names: tuple[str, ...]
    time_scales: dict[str, tuple[float, float]]
    residual_rms: FloatArray
    noise_fitted: float
    per_trajectory_rms: FloatArray
    n_trajectories: int
    n_points: int
    n_outliers: int
    sources: tuple[str, ...]
    spins: FloatArray
    labels: tuple[str | None, ...]
    success: bool
    config: CalibrationConfig = field(default_factory=CalibrationConfig)
    states: FloatArray | None = None

    def spin_statistics(self) -> dict[str, dict[str, list[float]]]:
        """Per label: mean and standard deviation of the fitted spins (rad/s), a prior for
        predicting balls of that class."""
        out: dict[str, dict[str, list[float]]] = {}
        for lab in sorted({str(x) for x in self.labels}):
            sel = np.array([str(x) == lab for x in self.labels])
            w = self.spins[sel]
            out[lab] = {
                "mean": w.mean(axis=0).tolist(),
                "std": (w.std(axis=0, ddof=1) if w.shape[0] > 1 else np.zeros(3)).tolist(),
                "n": [float(w.shape[0])],
            }
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: ``{"params": ..., "fit": ...}`` (``BallParams.load`` reads ``params``)."""
        return {
            "params": self.params.to_dict(),
            "fit": {
                "estimates": {k: {"value": v, "sigma": s} for k, (v, s) in self.estimates.items()},
                "correlation": {
                    "names": list(self.names),
                    "matrix": [
                        [float(x) if np.isfinite(x) else None for x in row]
                        for row in self.correlation
                    ],
                },
                "time_scales": {
                    k: {"value": v, "sigma": s} for k, (v, s) in self.time_scales.items()
                },
                "residual_rms_m": self.residual_rms.tolist(),
                "noise_fitted_m": self.noise_fitted,
                "n_trajectories": self.n_trajectories,
                "n_points": self.n_points,
                "n_outliers": self.n_outliers,
                "success": self.success,
                "config": {
                    "fit": list(self.config.fit),
                    "window": self.config.window,
                    "spin": self.config.spin,
                    "noise_m": self.config.noise,
                    "spin_sigma_rad_s": self.config.spin_sigma,
                    "fit_time_scale": self.config.fit_time_scale,
                    "outlier_sigma": self.config.outlier_sigma,
                },
                "spin_by_label": self.spin_statistics(),
                "trajectories": [
                    {"source": s, "label": lab, "rms_m": float(r), "spin": w.tolist()}
                    for s, lab, r, w in zip(
                        self.sources, self.labels, self.per_trajectory_rms, self.spins, strict=True
                    )
                ],
            },
        }


def params_from_gains(base: BallParams, **gains: float) -> BallParams:
    """BallParams with fitted globals set (:data:`GLOBALS` names), converting k_d → C_d and
    k_m → C_m with the base's ρ, A, m, r; the other names are BallParams fields."""
    changes: dict[str, float] = {}
    for name, value in gains.items():
        if name == "k_d":
            changes["C_d"] = value * 2.0 * base.m / (base.rho * base.A)
        elif name == "k_m":
            changes["C_m"] = value * 2.0 * base.m / (base.rho * base.A * base.r)
        elif name == "1/S_0":
            changes["S_0"] = 1.0 / value if value > 1.0 / NO_SATURATION else NO_SATURATION
        elif name in GLOBALS:
            changes[name] = value
        else:
            raise ValueError(f"unknown coefficient {name!r}")
    return base.replace(**changes)


def _checked(fitted: BallParams, base: BallParams) -> BallParams:
    """The fitted coefficients, refused where they leave the physical ranges of BallParams."""
    values = {k: v for k, v in fitted.to_dict().items() if k != "allow_unphysical"}
    try:
        return BallParams(**values, allow_unphysical=base.unphysical_allowed)
    except ValueError as exc:
        raise ValueError(
            f"calibrate: the fit ran outside a real ball's coefficients ({exc}); the "
            "recordings are probably not table-tennis flights in the world frame (metres, "
            "seconds, z up from the table surface)"
        ) from exc


def _gain(base: BallParams, name: str) -> float:
    """The base value of a fittable global (a :data:`GLOBALS` name; k_d and k_m are derived)."""
    if name not in GLOBALS:
        raise ValueError(f"unknown coefficient {name!r}")
    if name == "1/S_0":
        return 1.0 / base.S_0
    return float(getattr(base, name))


def calibration_window(
    trajectory: Trajectory, r: float = 0.02, window: Literal["bounce", "flight"] = "bounce"
) -> Trajectory:
    """The part of a recording the calibration models as one flight.

    ``"bounce"``: from the first sample, through the first table bounce (if any), up to (not
    including) the second contact or the first sample below the table plane after the bounce
    (the ball has passed the end of the table), whichever comes first. ``"flight"``: the
    samples before the first bounce.
    """
    bounces = find_bounces(trajectory.t, trajectory.positions, contact_z=r)
    if not bounces:
        return trajectory
    if window == "flight":
        return trajectory.rows(trajectory.t < bounces[0].t)
    end = len(trajectory)
    if len(bounces) > 1:
        end = int(np.searchsorted(trajectory.t, bounces[1].t))
    after = np.flatnonzero((trajectory.t > bounces[0].t + 0.02) & (trajectory.positions[:, 2] < r))
    if after.size:
        end = min(end, int(after[0]))
    return trajectory.rows(slice(0, end))


class _Problem:
    """The stacked least-squares problem (see the module docstring)."""

    def __init__(
        self, trajs: Sequence[Trajectory], base: BallParams, config: CalibrationConfig
    ) -> None:
        self.base = base
        # The iterates may pass outside the physical ranges; the answer is checked (_result).
        self.unchecked = base.replace(allow_unphysical=True)
        self.config = config
        self.trajs = list(trajs)
        n = len(self.trajs)
        self.n = n
        k_max = max(len(tr) for tr in self.trajs)
        self.tau = np.zeros((n, k_max))
        self.x = np.zeros((n, k_max, 3))
        self.valid = np.zeros((n, k_max), dtype=bool)
        for i, tr in enumerate(self.trajs):
            k = len(tr)
            self.tau[i, :k] = tr.t - tr.t[0]
            self.x[i, :k] = tr.positions
            self.valid[i, :k] = True
        # Time-scale groups: recordings without timestamps, one factor per data set.
        ts_keys: list[str] = []
        self.ts_of = np.full(n, -1)
        if config.fit_time_scale:
            for i, tr in enumerate(self.trajs):
                if tr.nominal_dt is not None:
                    key = tr.frame.name
                    if key not in ts_keys:
                        ts_keys.append(key)
                    self.ts_of[i] = ts_keys.index(key)
        self.ts_keys = ts_keys
        # Spin groups.
        if config.spin == "trajectory":
            self.spin_keys = [str(i) for i in range(n)]
            self.spin_of = np.arange(n)
        elif config.spin == "label":
            keys = [f"{tr.frame.name}|{tr.label}" for tr in self.trajs]
            self.spin_keys = sorted(set(keys))
            self.spin_of = np.array([self.spin_keys.index(k) for k in keys])
        else:
            self.spin_keys = []
            self.spin_of = np.full(n, -1)
        self.names = tuple(config.fit)
        g, q, s = len(self.names), len(ts_keys), len(self.spin_keys)
        self.i_ts = g
        self.i_state = g + q
        self.i_spin = g + q + 6 * n
        self.n_par = g + q + 6 * n + 3 * s
        self.set_mask(self.valid)

    def set_mask(self, mask: NDArray[np.bool_]) -> None:
        self.mask = mask
        self.mask3 = np.repeat(mask[:, :, None], 3, axis=2)
        self.n_data = int(self.mask3.sum())
        self.row_of = np.full(self.mask3.shape, -1)
        self.row_of[self.mask3] = np.arange(self.n_data)
        self.n_prior = 3 * len(self.spin_keys)

    # -- parameter vector ------------------------------------------------------------------
    def params(self, theta: FloatArray) -> BallParams:
        return params_from_gains(
            self.unchecked, **dict(zip(self.names, theta[: len(self.names)], strict=True))
        )

    def unpack(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(states (N, 6), spins (N, 3), time factors (N,))."""
        states = theta[self.i_state : self.i_spin].reshape(self.n, 6)
        if self.spin_keys:
            spins = theta[self.i_spin :].reshape(-1, 3)[self.spin_of]
        else:
            spins = np.zeros((self.n, 3))
        scale = np.ones(self.n)
        has = self.ts_of >= 0
        scale[has] = theta[self.i_ts + self.ts_of[has]]
        return states, spins, scale

    def simulate(
        self,
        theta: FloatArray,
        states: FloatArray | None = None,
        spins: FloatArray | None = None,
        scale: FloatArray | None = None,
        params: BallParams | None = None,
    ) -> FloatArray:
        s0, w0, c0 = self.unpack(theta)
        states = s0 if states is None else states
        spins = w0 if spins is None else spins
        scale = c0 if scale is None else scale
        reps = states.shape[0] // self.n
        times = (
            np.tile(self.tau * scale[:, None], (reps, 1)) if reps > 1 else self.tau * scale[:, None]
        )
        return simulate_at(
            states[:, :3],
            states[:, 3:],
            spins,
            times,
            params or self.params(theta),
            dt=self.config.dt,
        )

    def residuals(self, theta: FloatArray) -> FloatArray:
        sim = self.simulate(theta)
        r = ((sim - self.x) / self.config.noise)[self.mask3]
        if self.spin_keys:
            r = np.concatenate([r, theta[self.i_spin :] / self.config.spin_sigma])
        return r

    def jacobian(self, theta: FloatArray) -> sp.csr_matrix:
        import scipy.sparse as sp  # scipy only when calibrating: `spinback predict` starts fast

        n, noise = self.n, self.config.noise
        states, spins, scale = self.unpack(theta)
        base = self.simulate(theta)
        rows_all = self.row_of[self.mask3]
        traj_of_entry = np.broadcast_to(np.arange(n)[:, None, None], self.mask3.shape)[self.mask3]
        r_idx, c_idx, vals = [], [], []
        # Per-recording columns: 6 state components and 3 spin components, one batch.
        n_comp = 9 if self.spin_keys else 6
        big_s = np.tile(states, (n_comp, 1))
        big_w = np.tile(spins, (n_comp, 1))
        for j in range(n_comp):
            blk = slice(j * n, (j + 1) * n)
            if j < 6:
                big_s[blk, j] += FD_STEPS[j]
            else:
                big_w[blk, j - 6] += FD_STEPS[j]
        sim = self.simulate(theta, states=big_s, spins=big_w).reshape(n_comp, n, *base.shape[1:])
        for j in range(n_comp):
            d = ((sim[j] - base) / (FD_STEPS[j] * noise))[self.mask3]
            if j < 6:
                cols = self.i_state + 6 * traj_of_entry + j
            else:
                cols = self.i_spin + 3 * self.spin_of[traj_of_entry] + (j - 6)
            r_idx.append(rows_all)
            c_idx.append(cols)
            vals.append(d)
        # Globals: one batch each.
        for g, name in enumerate(self.names):
            h = GLOBALS[name][0]
            if theta[g] + h > GLOBALS[name][2]:
                h = -h  # backward difference at an upper bound (e_n ≤ 1 is enforced)
            th = theta.copy()
            th[g] += h
            d = ((self.simulate(th) - base) / (h * noise))[self.mask3]
            r_idx.append(rows_all)
            c_idx.append(np.full(d.size, g))
            vals.append(d)
        # Time factors.
        for q in range(len(self.ts_keys)):
            members = self.ts_of == q
            sc = scale.copy()
            sc[members] += _TS_STEP
            d = (self.simulate(theta, scale=sc) - base) / (_TS_STEP * noise)
            sel = self.mask3 & members[:, None, None]
            r_idx.append(self.row_of[sel])
            c_idx.append(np.full(int(sel.sum()), self.i_ts + q))
            vals.append(d[sel])
        # Spin prior rows.
        if self.spin_keys:
            k = np.arange(self.n_prior)
            r_idx.append(self.n_data + k)
            c_idx.append(self.i_spin + k)
            vals.append(np.full(self.n_prior, 1.0 / self.config.spin_sigma))
        shape = (self.n_data + self.n_prior, self.n_par)
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(r_idx), np.concatenate(c_idx))), shape=shape
        )

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        lo = np.full(self.n_par, -np.inf)
        hi = np.full(self.n_par, np.inf)
        for g, name in enumerate(self.names):
            lo[g], hi[g] = GLOBALS[name][1], GLOBALS[name][2]
        q = len(self.ts_keys)
        lo[self.i_ts : self.i_ts + q], hi[self.i_ts : self.i_ts + q] = _TS_BOUNDS
        return lo, hi


def calibrate(
    trajectories: Sequence[Trajectory],
    base: BallParams | None = None,
    config: CalibrationConfig | None = None,
    *,
    start: Calibration | None = None,
) -> Calibration:
    """Fit the flight and table-rebound coefficients to recorded flights (world frame).

    Args:
        trajectories: recordings; each is cut to :func:`calibration_window`. Recordings with
            fewer than 8 samples in their window are skipped.
        base: coefficients not fitted (ρ, A, m, r, g, racket) and the starting values
            (Table 1 by default).
        config: settings.
        start: an earlier calibration of the same recordings (another model, the same window
            and spin grouping): its fitted states, spins and clock factors start this fit
            instead of a state fit of each recording under ``base``.

    Returns:
        The calibration (uncertainties, residuals, per-recording spins).

    Before the fit, each recording loses its gross outliers (samples metres off the path,
    :func:`~spinback.data.gross_outliers`; counted in ``n_outliers``), and each window must be
    a flight near the table (:func:`~spinback.data.check_flight`).

    Raises:
        ValueError: no usable recording; a window that is no flight (a DataError naming it);
            fitted coefficients outside the physical ranges of BallParams (unless ``base``
            allows unphysical values).
    """
    base = base or BallParams()
    config = config or CalibrationConfig()
    n_gross = 0
    windows = []
    for tr in trajectories:
        clean, dropped = drop_gross_outliers(tr)
        n_gross += dropped
        window = calibration_window(clean, base.r, config.window)
        check_flight(window)
        windows.append(window)
    windows = [w for w in windows if len(w) >= 8]
    if not windows:
        raise ValueError("calibrate: no recording with at least 8 samples")
    prob = _Problem(windows, base, config)
    theta = _initial_theta(prob, base, config)
    if start is not None:
        _warm_start(theta, prob, start)
    lo, hi = prob.bounds()
    theta = np.clip(theta, lo, hi)
    sol = _solve(prob, theta, lo, hi)
    # Outlier pass: drop samples beyond outlier_sigma robust σ, refit from the optimum.
    e = (prob.simulate(sol.x) - prob.x) / config.noise
    scale = 1.4826 * np.median(np.abs(e[prob.valid]), axis=0)  # per axis: along-track is worse
    bad = np.any(np.abs(e) > config.outlier_sigma * scale, axis=2) & prob.valid
    n_out = int(bad.sum())
    if n_out:
        prob.set_mask(prob.valid & ~bad)
        sol = _solve(prob, sol.x, lo, hi)
    return _result(prob, sol, n_out + n_gross)


def _initial_theta(prob: _Problem, base: BallParams, config: CalibrationConfig) -> FloatArray:
    theta = np.zeros(prob.n_par)
    for g, name in enumerate(prob.names):
        theta[g] = _gain(base, name)
    theta[prob.i_ts : prob.i_ts + len(prob.ts_keys)] = 1.0
    spins = np.zeros((prob.n, 3))
    for i, tr in enumerate(prob.trajs):
        bounces = find_bounces(tr.t, tr.positions, contact_z=base.r)
        pre = tr.t < bounces[0].t if bounces else np.ones(len(tr), dtype=bool)
        if pre.sum() < 5:
            pre = np.ones(len(tr), dtype=bool)
        fit = fit_flight_state(
            tr.t[pre],
            tr.positions[pre],
            base,
            noise=config.noise,
            spin_sigma=config.spin_sigma,
            fit_spin=config.spin != "zero",
            dt=config.dt,
        )
        theta[prob.i_state + 6 * i : prob.i_state + 6 * i + 6] = np.concatenate([fit.p0, fit.v0])
        spins[i] = fit.w
    for g in range(len(prob.spin_keys)):
        theta[prob.i_spin + 3 * g : prob.i_spin + 3 * g + 3] = spins[prob.spin_of == g].mean(axis=0)
    return theta


def _warm_start(theta: FloatArray, prob: _Problem, start: Calibration) -> None:
    """Overwrite the nuisance part of θ (clocks, states, spins) with an earlier fit's optimum."""
    same = (
        start.states is not None
        and start.sources == tuple(tr.source for tr in prob.trajs)
        and start.config.window == prob.config.window
        and start.config.spin == prob.config.spin
    )
    if not same:
        raise ValueError("calibrate: start= must be a calibration of the same recordings")
    for q, key in enumerate(prob.ts_keys):
        if key in start.time_scales:
            theta[prob.i_ts + q] = start.time_scales[key][0]
    theta[prob.i_state : prob.i_spin] = np.asarray(start.states).ravel()
    if prob.spin_keys:
        for g in range(len(prob.spin_keys)):
            theta[prob.i_spin + 3 * g : prob.i_spin + 3 * g + 3] = start.spins[prob.spin_of == g][0]


def _solve(prob: _Problem, theta: FloatArray, lo: FloatArray, hi: FloatArray) -> OptimizeResult:
    from scipy.optimize import least_squares  # scipy only when calibrating

    return least_squares(
        prob.residuals,
        theta,
        jac=prob.jacobian,
        bounds=(lo, hi),
        method="trf",
        tr_solver="lsmr",
        x_scale="jac",
        max_nfev=prob.config.max_nfev,
    )


def _result(prob: _Problem, sol: OptimizeResult, n_out: int) -> Calibration:
    theta = sol.x
    jac = prob.jacobian(theta)
    info = (jac.T @ jac).toarray()
    cov = np.linalg.pinv(info)
    sim = prob.simulate(theta)
    resid = sim - prob.x
    data_r = (resid / prob.config.noise)[prob.mask3]
    dof = max(1, prob.n_data - prob.n_par)
    chi2 = float(data_r @ data_r) / dof
    cov *= chi2
    g = len(prob.names)
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    estimates: dict[str, tuple[float, float | None]] = {}
    for k, name in enumerate(prob.names):
        # A coefficient the data do not touch (μ when every bounce rolls) has a zero column.
        seen = info[k, k] > 1e-12 * max(1.0, float(np.max(np.diag(info))))
        estimates[name] = (float(theta[k]), float(sig[k]) if seen else None)
    params = _checked(prob.params(theta), prob.base)
    for gain, coef, per in (
        ("k_d", "C_d", prob.base.rho * prob.base.A / (2.0 * prob.base.m)),
        ("k_m", "C_m", prob.base.rho * prob.base.A * prob.base.r / (2.0 * prob.base.m)),
    ):
        if gain in estimates:
            s_gain = estimates[gain][1]
            estimates[coef] = (getattr(params, coef), None if s_gain is None else s_gain / per)
    if "1/S_0" in estimates:
        kappa, s_kappa = estimates["1/S_0"]
        # S_0 = 1/κ: σ_S0 = σ_κ/κ² (no σ where the lift does not saturate at all).
        estimates["S_0"] = (
            params.S_0,
            None if s_kappa is None or kappa <= 1.0 / NO_SATURATION else s_kappa / kappa**2,
        )
    block = cov[:g, :g]
    d = np.sqrt(np.clip(np.diag(block), 1e-300, None))
    corr = block / np.outer(d, d) if g else np.zeros((0, 0))
    # A coefficient the data do not constrain has no correlation with anything (its row of
    # the pseudo-inverse is round-off): NaN there, null in the JSON.
    free = np.array([estimates[name][1] is None for name in prob.names], dtype=bool)
    corr[free, :] = np.nan
    corr[:, free] = np.nan
    time_scales = {
        key: (float(theta[prob.i_ts + q]), float(sig[prob.i_ts + q]))
        for q, key in enumerate(prob.ts_keys)
    }
    m3 = prob.mask3
    per_axis = np.sqrt(np.array([np.mean(resid[..., a][m3[..., a]] ** 2) for a in range(3)]))
    # NaN for a recording with no sample in the window (e.g. a free-flight fit of a recording
    # that starts at its bounce), without numpy's empty-mean warning.
    per_traj = np.array(
        [np.sqrt(np.mean(resid[i][m3[i]] ** 2)) if m3[i].any() else np.nan for i in range(prob.n)]
    )
    states, spins, _ = prob.unpack(theta)
    return Calibration(
        params=params,
        estimates=estimates,
        correlation=corr,
        names=prob.names,
        time_scales=time_scales,
        residual_rms=per_axis,
        noise_fitted=float(prob.config.noise * math.sqrt(chi2)),
        per_trajectory_rms=per_traj,
        n_trajectories=prob.n,
        n_points=int(prob.mask.sum()),
        n_outliers=n_out,
        sources=tuple(tr.source for tr in prob.trajs),
        spins=spins.copy(),
        labels=tuple(tr.label for tr in prob.trajs),
        success=bool(sol.success),
        config=prob.config,
        states=states.copy(),
    )
