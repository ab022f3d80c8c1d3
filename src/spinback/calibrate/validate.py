"""Validation on real flights: bounce-point prediction error from the first N samples.

Per data set the recordings are split by alternating index within each class (label) of each
file: even positions calibrate, odd positions are predicted (:func:`split_alternating`). The
calibration is :func:`spinback.calibrate.calibrate` on the even half. The truth is the first
bounce recorded after the N-th sample (:func:`spinback.data.find_bounces`: between-sample
intersection of the fits before and after the contact); test recordings without one are
counted as skipped.

Methods compared (:data:`METHODS`):

* ``calibrated``: physics fit of (p₀, v₀, ω) with the calibrated coefficients; the spin prior is
  the class's mean and spread of spins fitted on the calibration half (:func:`spin_prior`).
* ``per_class``: the drag k_d calibrated per class (window ``"flight"``, k_m at its base value:
  in free flight only k_m·ω is seen, and the fitted spins absorb it), same spin prior rule.
  Spinning balls meet more drag than the constant-coefficient model allows (C_D rises with
  the spin ratio rω/v), so one k_d per spin setting predicts better than one per lab.
* ``table1``: the same with Table 1 coefficients (and the spin prior fitted under them).
* ``no_spin``: calibrated coefficients, ω = 0.
* ``constant_velocity``: a straight line through the N samples, scored at the recorded
  bounce time (it cannot predict the time).

Further methods can be handed in (``validate(..., predictors=...)``, a :data:`BouncePredictor`
each): they receive the calibration half with its calibration and the test recordings cut to
their first N samples, so that they cannot see what they predict. The learned encoder
(:class:`spinback.learning.bounce.EncoderBouncePredictor`, column ``encoder``) is one.

Predicted flights use :data:`RECORDED_TABLE` (a net-free plane): the horizontal placement of
the lab frames is uncertain by up to 0.2 m (spinback.data.frames), so a real net and table edge
would be in uncertain places; the bounce point error does not depend on that placement.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from spinback.calibrate.fit import Calibration, CalibrationConfig, calibrate
from spinback.calibrate.model import RECORDED_TABLE
from spinback.calibrate.predict import constant_velocity_xy, predict_flight, spin_prior
from spinback.data import (
    FIXTURES,
    Bounce,
    FrameTransform,
    Trajectory,
    find_bounces,
    load_trajectories,
)
from spinback.physics import BallParams

FloatArray = NDArray[np.float64]

__all__ = [
    "METHODS",
    "BouncePredictor",
    "ErrorStats",
    "ValidationReport",
    "bounce_errors",
    "coefficients_markdown",
    "errors_markdown",
    "load_datasets",
    "split_alternating",
    "validate",
]

METHODS = ("calibrated", "per_class", "table1", "no_spin", "constant_velocity")

#: A further method of :func:`validate`: (calibration recordings, their calibration, test
#: recordings cut to their first N samples, N) → the predicted first-bounce (x, y) in m, (2,),
#: of each test recording, or None where it predicts none.
BouncePredictor = Callable[
    [Sequence[Trajectory], Calibration, Sequence[Trajectory], int], list[FloatArray | None]
]


@dataclass(frozen=True)
class ErrorStats:
    """Bounce-point error of one method on one class of one data set.

    Attributes:
        dataset: data set name.
        label: class label (``"all"`` for the whole data set).
        method: one of :data:`METHODS` or a predictor's name.
        n: predictions scored.
        n_failed: predictions without a bounce (counted, not scored).
        median_mm: median distance between predicted and recorded (x, y), mm.
        p95_mm: 95th percentile, mm.
    """

    dataset: str
    label: str
    method: str
    n: int
    n_failed: int
    median_mm: float | None
    p95_mm: float | None


@dataclass(frozen=True)
class ValidationReport:
    """Everything :func:`validate` measured.

    Attributes:
        points: samples used per prediction.
        split: how recordings were split.
        methods: the methods compared, in table order.
        calibrations: data set → the calibration on its calibration half.
        rows: error statistics per data set, class and method.
        skipped: data set → test recordings without a recorded bounce after the N samples.
        n_test: data set → test recordings.
    """

    points: int
    split: str
    methods: tuple[str, ...]
    calibrations: dict[str, Calibration]
    rows: tuple[ErrorStats, ...]
    skipped: dict[str, int]
    n_test: dict[str, int]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return {
            "points": self.points,
            "split": self.split,
            "methods": list(self.methods),
            "calibrations": {k: c.to_dict() for k, c in self.calibrations.items()},
            "errors": [r.__dict__ for r in self.rows],
            "skipped": self.skipped,
            "n_test": self.n_test,
        }


def split_alternating(
    trajectories: Sequence[Trajectory],
) -> tuple[list[Trajectory], list[Trajectory]]:
    """(calibration, evaluation): within each (frame, label) group, even → first, odd → second."""
    seen: dict[tuple[str, str | None], int] = {}
    cal: list[Trajectory] = []
    test: list[Trajectory] = []
    for tr in trajectories:
        key = (tr.frame.name, tr.label)
        k = seen.get(key, 0)
        seen[key] = k + 1
        (cal if k % 2 == 0 else test).append(tr)
    return cal, test


def _truth(tr: Trajectory, points: int, r: float) -> Bounce | None:
    if len(tr) <= points:
        return None
    t_last = tr.t[points - 1]
    later = [b for b in find_bounces(tr.t, tr.positions, contact_z=r) if b.t > t_last]
    return later[0] if later else None


def bounce_errors(
    trajectories: Sequence[Trajectory],
    method: str,
    params: BallParams,
    *,
    points: int = 20,
    priors: Mapping[str | None, tuple[np.ndarray, np.ndarray]] | None = None,
) -> list[tuple[str | None, float | None]]:
    """(label, error in m or None for no predicted bounce) per recording with a recorded bounce.

    Args:
        trajectories: world frame.
        method: one of :data:`METHODS` (``calibrated`` and ``table1`` differ only by ``params``).
        params: coefficients of the physics methods.
        points: samples used.
        priors: label → (mean, σ) spin prior (from :func:`spin_prior`); the key None is the
            fallback; without it a zero-mean prior of σ = 100 rad/s.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    out: list[tuple[str | None, float | None]] = []
    for tr in trajectories:
        truth = _truth(tr, points, params.r)
        if truth is None:
            continue
        if method == "constant_velocity":
            xy = constant_velocity_xy(tr, points, truth.t)
        else:
            mean, sigma = np.zeros(3), np.full(3, 100.0)
            if method != "no_spin" and priors:
                mean, sigma = priors.get(tr.label, priors.get(None, (mean, sigma)))
            pred = predict_flight(
                tr,
                params,
                points=points,
                spin_mean=mean,
                spin_sigma=sigma,
                fit_spin=method != "no_spin",
                table=RECORDED_TABLE,
            )
            if pred.bounce_xy is None:
                out.append((tr.label, None))
                continue
            xy = pred.bounce_xy
        out.append((tr.label, float(np.linalg.norm(xy - truth.position[:2]))))
    return out


def _per_class_errors(
    cal_set: Sequence[Trajectory], test_set: Sequence[Trajectory], base: BallParams, points: int
) -> list[tuple[str | None, float | None]]:
    flight_drag = CalibrationConfig(fit=("k_d",), window="flight")
    errs: list[tuple[str | None, float | None]] = []
    for lab in sorted({str(tr.label) for tr in test_set}):
        own = [tr for tr in cal_set if str(tr.label) == lab]
        test = [tr for tr in test_set if str(tr.label) == lab]
        params = calibrate(own, base, flight_drag).params if own else base
        priors = spin_prior(own, params) if own else None
        errs += bounce_errors(test, "calibrated", params, points=points, priors=priors)
    return errs


def _predictor_errors(
    predictor: BouncePredictor,
    cal_set: Sequence[Trajectory],
    calibration: Calibration,
    test_set: Sequence[Trajectory],
    points: int,
) -> list[tuple[str | None, float | None]]:
    r = calibration.params.r
    scored = [(tr, truth) for tr in test_set if (truth := _truth(tr, points, r)) is not None]
    seen = [tr.first(points) for tr, _ in scored]
    predicted = predictor(cal_set, calibration, seen, points)
    if len(predicted) != len(seen):
        raise ValueError(f"a predictor returned {len(predicted)} predictions for {len(seen)}")
    return [
        (tr.label, None if xy is None else float(np.linalg.norm(xy - truth.position[:2])))
        for (tr, truth), xy in zip(scored, predicted, strict=True)
    ]


def _stats(dataset: str, label: str, method: str, errs: list[float | None]) -> ErrorStats:
    ok = np.array([e for e in errs if e is not None])
    return ErrorStats(
        dataset=dataset,
        label=label,
        method=method,
        n=int(ok.size),
        n_failed=sum(e is None for e in errs),
        median_mm=float(1000 * np.median(ok)) if ok.size else None,
        p95_mm=float(1000 * np.percentile(ok, 95)) if ok.size else None,
    )


def validate(
    datasets: Mapping[str, Sequence[Trajectory]],
    *,
    points: int = 20,
    config: CalibrationConfig | None = None,
    base: BallParams | None = None,
    predictors: Mapping[str, BouncePredictor] | None = None,
) -> ValidationReport:
    """Calibrate on half of each data set, predict the other half's bounces from N samples.

    Args:
        datasets: name → recordings (world frame).
        points: samples per prediction.
        config: calibration settings.
        base: Table 1 (default) or another baseline set of coefficients.
        predictors: further methods, name → :data:`BouncePredictor` (columns after
            :data:`METHODS`).

    Returns:
        The report (also holds each data set's calibration).
    """
    base = base or BallParams()
    extra = dict(predictors or {})
    clash = [name for name in extra if name in METHODS]
    if clash:
        raise ValueError(f"predictor names {clash} are taken by built-in methods")
    methods = (*METHODS, *extra)
    rows: list[ErrorStats] = []
    cals: dict[str, Calibration] = {}
    skipped: dict[str, int] = {}
    n_test: dict[str, int] = {}
    for name, trajs in datasets.items():
        cal_set, test_set = split_alternating(trajs)
        calib = calibrate(cal_set, base, config)
        cals[name] = calib
        per_params = {
            "calibrated": (calib.params, spin_prior(cal_set, calib.params)),
            "table1": (base, spin_prior(cal_set, base)),
            "no_spin": (calib.params, None),
            "constant_velocity": (calib.params, None),
        }
        labels = sorted({str(tr.label) for tr in test_set})
        for method in methods:
            if method in extra:
                errs = _predictor_errors(extra[method], cal_set, calib, test_set, points)
            elif method == "per_class":
                errs = _per_class_errors(cal_set, test_set, base, points)
            else:
                params, priors = per_params[method]
                errs = bounce_errors(test_set, method, params, points=points, priors=priors)
            if method == METHODS[0]:
                n_test[name] = len(test_set)
                skipped[name] = len(test_set) - len(errs)
            for lab in labels:
                rows.append(_stats(name, lab, method, [e for lb, e in errs if str(lb) == lab]))
            rows.append(_stats(name, "all", method, [e for _, e in errs]))
    return ValidationReport(
        points=points,
        split="alternating index within each class of each file: even calibrate, odd predict",
        methods=methods,
        calibrations=cals,
        rows=tuple(rows),
        skipped=skipped,
        n_test=n_test,
    )


def load_datasets(
    paths: Sequence[str | Path] | None = None,
    *,
    units: str | None = None,
    frame: FrameTransform | None = None,
) -> dict[str, list[Trajectory]]:
    """Recordings grouped into data sets by the folder of each file.

    Args:
        paths: data files or folders (:func:`spinback.data.load_trajectories`); by default the
            shipped copies: the MPI launcher HDF5 files and the MPI ball-gun zip subset.
        units: the CSV files' position unit (:func:`spinback.data.read_csv`).
        frame: the files' lab frame (:func:`spinback.data.read_frame`).

    Returns:
        folder name → recordings, in the order given.
    """
    if paths is None:
        paths = [FIXTURES / "mpi_ball_prediction", FIXTURES / "mpi_pam_ball_trajectories"]
    out: dict[str, list[Trajectory]] = {}
    for raw in paths:
        path = Path(raw)
        name = path.name if path.is_dir() else path.parent.name
        out.setdefault(name, []).extend(load_trajectories(path, units=units, frame=frame))
    return out


_PUBLISHED = {
    "C_d": "≈ 0.47 (DeepMind sysid)",
    "k_m": "0.0076-0.0081 (two labs)",
    "e_n": "0.88-0.93",
}


def coefficients_markdown(report: ValidationReport, base: BallParams | None = None) -> str:
    """Markdown table: fitted coefficients ± 1σ per data set beside Table 1 and published."""
    base = base or BallParams()
    names = ("C_d", "k_d", "C_m", "k_m", "e_n", "mu")
    table1 = {
        "C_d": base.C_d,
        "k_d": base.k_d,
        "C_m": base.C_m,
        "k_m": base.k_m,
        "e_n": base.e_n,
        "mu": base.mu,
    }
    sets = list(report.calibrations)
    lines = [
        "| coefficient | Table 1 | published | " + " | ".join(sets) + " |",
        "|---|---|---|" + "---|" * len(sets),
    ]
    for n in names:
        cells = []
        for s in sets:
            est = report.calibrations[s].estimates.get(n)
            if est is None:
                cells.append("—")
            else:
                cells.append(f"{est[0]:.4g} ± " + ("n/a" if est[1] is None else f"{est[1]:.2g}"))
        lines.append(
            f"| {n} | {table1[n]:.4g} | {_PUBLISHED.get(n, '—')} | " + " | ".join(cells) + " |"
        )
    for s in sets:
        cal = report.calibrations[s]
        for key, (v, e) in cal.time_scales.items():
            lines.append(f"\nclock factor of {key}: {v:.4f} ± {e:.1g}")
        rms = ", ".join(f"{1000 * x:.1f}" for x in cal.residual_rms)
        lines.append(
            f"\n{s}: {cal.n_trajectories} recordings, {cal.n_points} samples "
            f"({cal.n_outliers} outliers dropped), residual RMS x, y, z = {rms} mm"
        )
    return "\n".join(lines) + "\n"


def errors_markdown(report: ValidationReport) -> str:
    """Markdown table: bounce-point error (median / p95 mm, n) per data set, class and method."""
    methods = report.methods
    head = "| data set | class | n | " + " | ".join(f"{m} median / p95" for m in methods) + " |"
    lines = [head, "|---|---|---|" + "---|" * len(methods)]
    keyed = {(r.dataset, r.label, r.method): r for r in report.rows}
    seen: list[tuple[str, str]] = []
    for r in report.rows:
        if (r.dataset, r.label) not in seen:
            seen.append((r.dataset, r.label))
    for ds, lab in seen:
        cells = []
        n = 0
        for m in methods:
            r = keyed[(ds, lab, m)]
            n = max(n, r.n + r.n_failed)
            if r.median_mm is None or r.p95_mm is None:
                cells.append("—")
            else:
                fail = f" ({r.n_failed} no bounce)" if r.n_failed else ""
                cells.append(f"{r.median_mm:.0f} / {r.p95_mm:.0f}{fail}")
        lab_txt = f"**{lab}**" if lab == "all" else lab
        lines.append(f"| {ds} | {lab_txt} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
