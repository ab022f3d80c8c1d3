"""Timestamp-aware physics fit of one recorded flight: (p₀, v₀, ω) from positions at any times.

:func:`spinback.control.estimate.fit_initial_state` fits regularly spaced observations (the
simulator's camera). Real recordings drop frames, so their samples are irregular; this is the
same maximum-a-posteriori fit for arbitrary sample times (one function; to be merged with the
control estimator later). It minimises

    ½ Σ_k ‖(x_model(t_k − t_0; θ) − x_k) / σ‖²  +  ½ ‖(ω − ω̄) / σ_ω‖²

over θ = (p₀, v₀, ω) (or (p₀, v₀) with ω fixed), the model being
:func:`spinback.calibrate.model.simulate_at` (``fly`` on a fine grid, interpolated). The
Gaussian prior on ω is needed because the spin component along the velocity exerts no Magnus
force and is nearly unobservable (see the control estimator's module docstring). Jacobians are
forward differences with every perturbed column flown in one batched ``fly`` call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from spinback.calibrate.model import RECORDED_TABLE, simulate_at
from spinback.data import find_bounces
from spinback.physics import BallParams, Table, acceleration

__all__ = ["FD_STEPS", "StateFit", "fit_flight_state", "initial_guess", "magnus_spin_guess"]

FloatArray = NDArray[np.float64]

#: Forward-difference steps for (p: m, v: m/s, ω: rad/s): far above round-off of an O(1) m
#: state carried to 1e-16, far below the scale on which the model bends.
FD_STEPS = np.array([1e-6] * 6 + [1e-4] * 3)


@dataclass(frozen=True)
class StateFit:
    """A fitted flight state.

    Attributes:
        t0: s, time of the state (the first sample used).
        p0: (3,) m.
        v0: (3,) m/s.
        w: (3,) rad/s (the prior mean if the spin was not fitted).
        covariance: (9, 9) of (p₀, v₀, ω) under the stated noise and prior (zero rows and
            columns for a fixed spin).
        rms: m, RMS of the position residuals (over all axes).
        n_points: samples used.
        success: the optimiser converged.
    """

    t0: float
    p0: FloatArray
    v0: FloatArray
    w: FloatArray
    covariance: FloatArray
    rms: float
    n_points: int
    success: bool


def initial_guess(t: ArrayLike, positions: ArrayLike, n: int = 10) -> tuple[FloatArray, FloatArray]:
    """(p₀, v₀) at t[0] from a quadratic fit of the first ``n`` samples (a line if fewer than 4)."""
    t = np.asarray(t, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    m = min(n, t.size)
    if m < 2:
        return p[0].copy(), np.zeros(3)
    tau = t[:m] - t[0]
    c = np.polyfit(tau, p[:m], 2 if m >= 4 else 1)
    return c[-1].copy(), c[-2].copy()


def magnus_spin_guess(
    t: ArrayLike, positions: ArrayLike, params: BallParams, n: int = 30
) -> FloatArray | None:
    """A closed-form spin guess from the curvature of the first free-flight samples.

    A quadratic fit of the first ``n`` samples before any bounce gives the mean velocity v
    and acceleration a; what drag and gravity do not explain is the Magnus term
    k_m ω×v, whose spin component across v is ω = v × (a − a₀(v)) / (k_m ‖v‖²). The component
    along v exerts no force and is guessed 0. None if fewer than 8 free-flight samples.

    Returns:
        (3,) rad/s, or None.
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(positions, dtype=np.float64)
    bounces = find_bounces(t, x, contact_z=params.r)
    free = int(np.searchsorted(t, bounces[0].t)) if bounces else t.size
    m = min(n, free)
    if m < 8 or params.k_m <= 0:
        return None
    tau = t[:m] - t[:m].mean()
    c = np.polyfit(tau, x[:m], 2)
    v, a = c[1], 2.0 * c[0]
    magnus = a - acceleration(v, np.zeros(3), params)
    return np.cross(v, magnus) / (params.k_m * float(v @ v))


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
    table: Table = RECORDED_TABLE,
    robust: bool = True,
    max_nfev: int = 50,
) -> StateFit:
    """Fit (p₀, v₀, ω) at t[0] to positions recorded at times t (world frame).

    Args:
        t: (K,) s, increasing (irregular spacing allowed).
        positions: (K, 3) m.
        params: ball parameters of the model.
        noise: m, standard deviation of a position sample (weights the data term).
        spin_mean: (3,) rad/s, prior mean of ω (0 by default); the fixed spin if not fitted.
        spin_sigma: rad/s, prior standard deviation of each component (scalar or (3,)).
        fit_spin: fit ω; False keeps ω = ``spin_mean`` (the no-spin baseline with 0).
        dt: model grid, s.
        table: table model of the flight (default: the net-free recorded-flight plane).
        robust: soft-L1 loss with a 3σ knee, so that one bad sample (a tracker glitch of a few
            centimetres) cannot drag the fit; False for plain least squares.
        max_nfev: optimiser budget.

    Returns:
        The fitted state.
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(positions, dtype=np.float64)
    if t.ndim != 1 or x.shape != (t.size, 3):
        raise ValueError(f"t must be (K,) and positions (K, 3), got {t.shape} and {x.shape}")
    if t.size < 3:
        raise ValueError(f"a flight fit needs at least 3 samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("t and positions must be finite")
    if not noise > 0:
        raise ValueError(f"noise must be positive, got {noise!r}")
    w_mean = np.zeros(3) if spin_mean is None else np.asarray(spin_mean, dtype=np.float64)
    w_sigma = np.broadcast_to(np.asarray(spin_sigma, dtype=np.float64), (3,))
    if not np.all(w_sigma > 0):
        raise ValueError(f"spin_sigma must be positive, got {spin_sigma!r}")
    tau = (t - t[0])[None, :]
    n_par = 9 if fit_spin else 6
    steps = FD_STEPS[:n_par]

    def unpack(theta: FloatArray) -> FloatArray:
        """(B, n_par) → (B, 9) states."""
        out = np.empty((theta.shape[0], 9))
        out[:, :n_par] = theta
        if not fit_spin:
            out[:, 6:] = w_mean
        return out

    def model(thetas: FloatArray) -> FloatArray:
        s = unpack(thetas)
        return simulate_at(
            s[:, :3],
            s[:, 3:6],
            s[:, 6:],
            np.repeat(tau, s.shape[0], axis=0),
            params,
            dt=dt,
            table=table,
        )

    def residuals(theta: FloatArray) -> FloatArray:
        r = ((model(theta[None])[0] - x) / noise).ravel()
        if fit_spin:
            r = np.concatenate([r, (theta[6:] - w_mean) / w_sigma])
        return r

    def jacobian(theta: FloatArray) -> FloatArray:
        batch = np.repeat(theta[None], n_par + 1, axis=0)
        batch[1:] += np.diag(steps)
        sim = model(batch)
        jac = ((sim[1:] - sim[0]) / steps[:, None, None]).reshape(n_par, -1).T / noise
        if fit_spin:
            prior = np.zeros((3, n_par))
            prior[:, 6:] = np.diag(1.0 / w_sigma)
            jac = np.vstack([jac, prior])
        return jac

    p_init, v_init = initial_guess(t, x)
    theta0 = np.concatenate([p_init, v_init, w_mean])[:n_par]

    def solve(start: FloatArray, loss: str):  # type: ignore[no-untyped-def]
        return least_squares(
            residuals,
            start,
            jac=jacobian,
            method="trf",
            x_scale="jac",
            loss=loss,
            f_scale=3.0,
            max_nfev=max_nfev,
        )

    # Plain least squares first, the robust loss from its optimum: started from the quadratic
    # guess, the soft-L1 fit of a long flight under a mis-specified model (Table 1 against a
    # real ball) treats most samples as outliers and can settle at a spurious spin.
    sol = solve(theta0, "linear")
    guess = magnus_spin_guess(t, x, params) if fit_spin else None
    if guess is not None:
        # A long, strongly curved flight started from the prior mean can settle in a basin of
        # the opposite spin; a second start from the curvature's spin settles that.
        other = solve(np.concatenate([p_init, v_init, guess]), "linear")
        if other.cost < sol.cost:
            sol = other
    if robust:
        sol = solve(sol.x, "soft_l1")
    jac = jacobian(sol.x)
    cov = np.zeros((9, 9))
    cov[:n_par, :n_par] = np.linalg.pinv(jac.T @ jac)
    state = unpack(sol.x[None])[0]
    resid = model(sol.x[None])[0] - x
    return StateFit(
        t0=float(t[0]),
        p0=state[:3],
        v0=state[3:6],
        w=state[6:],
        covariance=cov,
        rms=float(np.sqrt(np.mean(resid**2))),
        n_points=int(t.size),
        success=bool(sol.success),
    )
