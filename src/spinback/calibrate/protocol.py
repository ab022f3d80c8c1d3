"""A validation protocol for predicting real bounces: blocked splits, a tuning split for the
model choice, transfer between labs, every method on every split, and the horizon of each
prediction.

**Splits** (:class:`Split`). Recordings next to each other in a file are near twins (one
launcher setting, seconds apart); splitting them alternately puts twins on both sides. Every
split here holds out whole blocks:

* ``class``: per data set, each class (a launcher setting, a ball-gun position: one file or
  folder of one session) in turn is predicted by a calibration on the other classes; classes
  of fewer than :data:`MIN_BLOCK` recordings are held out together as one block.
* ``time``: per data set, the earlier half of every class calibrates and the later half is
  predicted (the block boundary is the only place where neighbours meet).
* ``cross``: everything of one data set calibrates and everything of another is predicted
  (launcher → ball gun and the reverse): another lab, another launcher, another frame.

**The model choice** is made on a tuning split of each split's calibration part, never on its
test part (:func:`select_model`): the last third of every class (in recording order) is held
out, each candidate is calibrated on the rest, and the
one with the smallest median first-bounce error on the held-out third is chosen. Every candidate
is then calibrated on the whole calibration part (candidates: :data:`DEFAULT_MODELS` of
:mod:`spinback.calibrate.models`).

**Methods** (:data:`METHODS`), on every split: ``calibrated`` (the chosen model),
``calibrated:<model>`` (each candidate), ``table1`` (the paper's Table 1), ``published``
(:data:`PUBLISHED`), ``no_spin`` (the chosen model's coefficients, ω = 0), ``constant_velocity``
(a straight line, scored at the recorded bounce time), ``per_class`` (the drag calibrated on the
test recording's own class, where the calibration part has that class) and any handed-in
predictor (the LSTM encoder: :class:`spinback.learning.bounce.EncoderBouncePredictor`). The
physics methods fit (p₀, v₀, ω) to the samples with a spin prior: the mean and spread of the
spins the calibration fitted to the calibration part's recordings (through their bounce, where
spin is best seen), the class's where the calibration part has it, all classes' otherwise; for
``table1`` and ``published``, of the spins fitted to their free flights under those
coefficients (:func:`spinback.calibrate.spin_prior`). Within a
data set the lab's clock factor (fitted by a calibration for recordings without timestamps)
rescales the test recordings' times: each candidate's own (each fits its coefficients together
with a clock factor; on the MPI ball gun they differ by up to 4 %), the chosen model's for the
others (``per_class`` fits each class's drag on that clock); across data sets no factor is
known, and none is used.
For the same reason a cross-set prediction gets no spin prior from the calibration part: a
lab's fitted spins describe its own launcher settings (the MPI ball gun's spread 10-14 rad/s
about one spin), not another lab's, so every physics method there fits ω under the generic
prior of a recording of unknown spin (:data:`TRANSFER_SPIN_RANGE`, as ``spinback replay``).

**What is scored**: the first recorded bounce after the last sample used
(:func:`spinback.data.find_bounces`), the distance in (x, y) to the predicted one, with the
*horizon* of each prediction, the time from its last sample to that bounce. Predictions from the
first N samples (20), and late predictions from the latest N samples that are at least a given
horizon before the first bounce (:data:`HORIZONS`). Statistics per group: median and p95 with
percentile-bootstrap 95 % intervals over the recordings (:func:`bootstrap_ci`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from spinback.calibrate.fit import Calibration, CalibrationConfig, calibrate
from spinback.calibrate.model import RECORDED_TABLE
from spinback.calibrate.models import DEFAULT_MODELS, calibrate_models, candidate
from spinback.calibrate.predict import constant_velocity_xy, predict_flight, spin_prior
from spinback.calibrate.validate import BouncePredictor
from spinback.control.estimate import RECORDED_SPIN_RANGE
from spinback.data import Bounce, Trajectory, find_bounces
from spinback.physics import BallParams

__all__ = [
    "HORIZONS",
    "METHODS",
    "PUBLISHED",
    "TASKS",
    "TRANSFER_SPIN_RANGE",
    "GroupStats",
    "ModelChoice",
    "Prediction",
    "ProtocolReport",
    "Split",
    "blocked_splits",
    "bootstrap_ci",
    "run_protocol",
    "select_model",
    "tuning_split",
]

FloatArray = NDArray[np.float64]

#: Published coefficients of other labs: C_d ≈ 0.47 and k_m ≈ 0.0078 (DeepMind's system
#: identification, 0.0076-0.0081 over two labs; docs/physics.md §2), Table 1's rebound.
PUBLISHED = BallParams(C_d=0.47, C_m=0.0078 * 2 * 0.0027 / (1.29 * 0.001256 * 0.02))

#: What a model choice scores (:func:`select_model`).
TASKS = ("bounce", "lead")

#: s, horizons of the late predictions: the latest N samples earlier than the bounce by this.
HORIZONS = (0.05, 0.1, 0.2)

#: The methods besides ``calibrated:<model>`` and handed-in predictors, in table order.
METHODS = ("calibrated", "table1", "published", "no_spin", "constant_velocity", "per_class")

#: Methods also scored on the late predictions.
LATE_METHODS = ("calibrated", "table1", "published", "constant_velocity")

#: Classes with fewer recordings are held out together in the ``class`` splits.
MIN_BLOCK = 5

#: rad/s, W of the spin prior of a recording from another data set than the calibration's:
#: that of any recording whose spin nothing tells (``spinback replay``'s fit too), namely
#: :data:`~spinback.control.estimate.RECORDED_SPIN_RANGE`.
TRANSFER_SPIN_RANGE = RECORDED_SPIN_RANGE

_MIN_LATE_SAMPLES = 8
_MIN_SPIN_SIGMA = 10.0  # rad/s, floor of a prior's σ (as spin_prior)


@dataclass(frozen=True)
class Split:
    """Recordings that calibrate, and recordings that are predicted.

    Attributes:
        name: e.g. ``"mpi_ball_prediction: class backspin"``.
        kind: ``"class"``, ``"time"`` or ``"cross"`` (module docstring).
        dataset: the data set the test recordings come from.
        calibration: the recordings the coefficients (and the model choice) may use.
        test: the recordings predicted.
    """

    name: str
    kind: str
    dataset: str
    calibration: tuple[Trajectory, ...]
    test: tuple[Trajectory, ...]


@dataclass(frozen=True)
class ModelChoice:
    """The model chosen on a tuning split (:func:`select_model`).

    Attributes:
        chosen: the candidate with the smallest median tuning error.
        tuning_median_mm: candidate → median error of ``task`` on the tuning part, mm (None:
            no prediction for any tuning recording).
        n_fit: recordings the candidates were calibrated on.
        n_tune: tuning recordings scored.
        task: what the error is of (:data:`TASKS`): ``"bounce"``, the first bounce from the
            first ``points`` samples; ``"lead"``, the stroke controller's prediction ``lead_s``
            ahead (:func:`spinback.calibrate.lead.replay_one`).
        lead_s: s, the lead of ``"lead"`` (None for ``"bounce"``).
    """

    chosen: str
    tuning_median_mm: dict[str, float | None]
    n_fit: int
    n_tune: int
    task: str = "bounce"
    lead_s: float | None = None


@dataclass(frozen=True)
class Prediction:
    """One scored prediction of one recording's bounce.

    Attributes:
        split: the split's name.
        kind: the split's kind.
        dataset: the recording's data set.
        method: the method.
        lead: ``"first"`` (the first N samples) or the late horizon in s (``"0.1"``).
        label: the recording's class.
        source: the recording.
        error_m: distance of the predicted bounce (x, y) to the recorded one, m; None if the
            method predicted no bounce.
        horizon_s: time from the last sample used to the recorded bounce, s.
        points: samples used.
    """

    split: str
    kind: str
    dataset: str
    method: str
    lead: str
    label: str | None
    source: str
    error_m: float | None
    horizon_s: float
    points: int


@dataclass(frozen=True)
class GroupStats:
    """Errors of one method on one group of predictions.

    Attributes:
        n: predictions scored; n_failed: predictions without a bounce (not scored).
        median_mm, p95_mm: mm, with ``*_ci`` their bootstrap 95 % intervals (None if n = 0).
        horizon_median_s: s, median horizon of the predictions.
    """

    n: int
    n_failed: int
    median_mm: float | None
    median_ci: tuple[float, float] | None
    p95_mm: float | None
    p95_ci: tuple[float, float] | None
    horizon_median_s: float | None


@dataclass(frozen=True)
class ProtocolReport:
    """Everything :func:`run_protocol` measured.

    Attributes:
        points: samples per first-N prediction.
        methods: the method columns, in order.
        predictions: every scored prediction.
        choices: split name → the model chosen on its tuning split.
        calibrations: split name → candidate → its calibration on the split's calibration part.
        splits: split name → (kind, data set, calibration recordings, test recordings).
        full: data set → candidate → calibration on the whole data set (coefficient tables).
        full_choice: data set → the model chosen on the whole data set's tuning split.
    """

    points: int
    methods: tuple[str, ...]
    predictions: tuple[Prediction, ...]
    choices: dict[str, ModelChoice]
    calibrations: dict[str, dict[str, Calibration]]
    splits: dict[str, tuple[str, str, int, int]]
    full: dict[str, dict[str, Calibration]] = field(default_factory=dict)
    full_choice: dict[str, ModelChoice] = field(default_factory=dict)

    def errors(self, **where: str) -> list[Prediction]:
        """The predictions whose attributes equal the given values (``method="table1"``)."""
        return [p for p in self.predictions if all(getattr(p, k) == v for k, v in where.items())]

    def stats(self, n_boot: int = 2000, seed: int = 0, **where: str) -> GroupStats:
        """:class:`GroupStats` of the predictions selected as in :meth:`errors`."""
        preds = self.errors(**where)
        return group_stats(preds, n_boot=n_boot, seed=seed)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return {
            "points": self.points,
            "methods": list(self.methods),
            "splits": {
                k: {"kind": a, "dataset": b, "n_calibration": c, "n_test": d}
                for k, (a, b, c, d) in self.splits.items()
            },
            "choices": {k: c.__dict__ for k, c in self.choices.items()},
            "full_choice": {k: c.__dict__ for k, c in self.full_choice.items()},
            "calibrations": {
                split: {m: c.to_dict()["fit"]["estimates"] for m, c in cals.items()}  # type: ignore[index]
                for split, cals in self.calibrations.items()
            },
            "full": {
                ds: {m: c.to_dict() for m, c in cals.items()} for ds, cals in self.full.items()
            },
            "predictions": [p.__dict__ for p in self.predictions],
        }


def _by_class(recordings: Sequence[Trajectory]) -> dict[tuple[str, str | None], list[Trajectory]]:
    groups: dict[tuple[str, str | None], list[Trajectory]] = {}
    for tr in recordings:
        groups.setdefault((tr.frame.name, tr.label), []).append(tr)
    return groups


def tuning_split(
    recordings: Sequence[Trajectory], fraction: float = 1.0 / 3.0
) -> tuple[list[Trajectory], list[Trajectory]]:
    """(fit, tune): within each class (frame, label), in recording order, the last ``fraction``
    is held out for tuning (at least one recording of a class of two or more)."""
    fit: list[Trajectory] = []
    tune: list[Trajectory] = []
    for group in _by_class(recordings).values():
        n_tune = min(len(group) - 1, max(1, round(fraction * len(group)))) if len(group) > 1 else 0
        fit += group[: len(group) - n_tune]
        tune += group[len(group) - n_tune :]
    return fit, tune


def blocked_splits(
    datasets: Mapping[str, Sequence[Trajectory]], kinds: Sequence[str] = ("class", "time", "cross")
) -> list[Split]:
    """The splits of the module docstring, in the order class, time, cross."""
    out: list[Split] = []
    if "class" in kinds:
        for name, trajs in datasets.items():
            counts: dict[str, int] = {}
            for tr in trajs:
                counts[str(tr.label)] = counts.get(str(tr.label), 0) + 1
            small = sorted(lab for lab, k in counts.items() if k < MIN_BLOCK)
            blocks = [[lab] for lab in counts if lab not in small] + ([small] if small else [])
            if len(blocks) < 2:
                continue
            for block in blocks:
                test = tuple(tr for tr in trajs if str(tr.label) in block)
                cal = tuple(tr for tr in trajs if str(tr.label) not in block)
                what = f"class {block[0]}" if len(block) == 1 else "classes " + " + ".join(block)
                out.append(Split(f"{name}: {what}", "class", name, cal, test))
    if "time" in kinds:
        for name, trajs in datasets.items():
            cal_t: list[Trajectory] = []
            test_t: list[Trajectory] = []
            for group in _by_class(trajs).values():
                half = math.ceil(len(group) / 2)
                cal_t += group[:half]
                test_t += group[half:]
            out.append(Split(f"{name}: later half", "time", name, tuple(cal_t), tuple(test_t)))
    if "cross" in kinds:
        for source, cal_x in datasets.items():
            for target, test_x in datasets.items():
                if source != target:
                    name = f"{source} → {target}"
                    out.append(Split(name, "cross", target, tuple(cal_x), tuple(test_x)))
    return out


def _truth(tr: Trajectory, t_last: float, r: float) -> Bounce | None:
    later = [b for b in find_bounces(tr.t, tr.positions, contact_z=r) if b.t > t_last]
    return later[0] if later else None


def _rescaled(tr: Trajectory, calibration: Calibration) -> Trajectory:
    """The recording on the lab's calibrated clock (recordings without timestamps of a lab the
    calibration fitted a clock factor for); otherwise unchanged."""
    if tr.nominal_dt is None or tr.frame.name not in calibration.time_scales:
        return tr
    factor = calibration.time_scales[tr.frame.name][0]
    return replace(tr, t=tr.t * factor, nominal_dt=tr.nominal_dt * factor)


_Prior = dict[str | None, tuple[FloatArray, FloatArray]]


def calibration_spin_prior(calibration: Calibration) -> _Prior:
    """Per class label, the mean and σ (floored at 10 rad/s) of the spins a calibration fitted
    to its recordings; the key None holds all recordings together."""
    by_label: dict[str | None, list[FloatArray]] = {None: list(calibration.spins)}
    for lab, w in zip(calibration.labels, calibration.spins, strict=True):
        if lab is not None:
            by_label.setdefault(lab, []).append(w)
    out: _Prior = {}
    for lab, ws in by_label.items():
        arr = np.asarray(ws)
        sd = arr.std(axis=0, ddof=1) if arr.shape[0] > 1 else np.full(3, 100.0)
        out[lab] = (arr.mean(axis=0), np.maximum(sd, _MIN_SPIN_SIGMA))
    return out


def transfer_spin_prior() -> _Prior:
    """The spin prior of a recording from another data set (:data:`TRANSFER_SPIN_RANGE`)."""
    sigma = TRANSFER_SPIN_RANGE / math.sqrt(3.0)
    return {None: (np.zeros(3), np.full(3, sigma))}


def _physics_xy(
    tr: Trajectory, n: int, params: BallParams, priors: _Prior | None, fit_spin: bool
) -> FloatArray | None:
    mean, sigma = np.zeros(3), np.full(3, 100.0)
    if fit_spin and priors:
        mean, sigma = priors.get(tr.label, priors.get(None, (mean, sigma)))
    pred = predict_flight(
        tr,
        params,
        points=n,
        spin_mean=mean,
        spin_sigma=sigma,
        fit_spin=fit_spin,
        table=RECORDED_TABLE,
    )
    return pred.bounce_xy


def _error(xy: FloatArray | None, truth: Bounce) -> float | None:
    return None if xy is None else float(np.linalg.norm(xy - truth.position[:2]))


def select_model(
    recordings: Sequence[Trajectory],
    base: BallParams | None = None,
    config: CalibrationConfig | None = None,
    names: Sequence[str] | None = None,
    points: int = 20,
    *,
    task: str = "bounce",
    lead: float = 0.15,
) -> ModelChoice:
    """Choose a candidate model by its error on a tuning split of ``recordings``.

    The candidates are calibrated on :func:`tuning_split`'s fit part and predict its tuning
    part; the smallest median error wins (ties: the simpler model). A tuning recording that a
    candidate predicts nothing for counts as a miss of 1 m: a model must not win by failing.

    Args:
        recordings: world frame.
        base: the fixed coefficients and Table 1's starting values (Table 1 by default).
        config: calibration settings.
        names: the candidates (:data:`DEFAULT_MODELS` by default).
        points: samples of a ``"bounce"`` prediction.
        task: ``"bounce"``: each tuning recording's first bounce from its first ``points``
            samples (spin prior from the fit part, the lab's calibrated clock), the task of
            ``spinback validate`` and ``spinback predict``. ``"lead"``: the stroke
            controller's prediction of the recording's evaluation frame, decided ``lead``
            seconds before it from the frames before, as ``spinback replay`` scores it (its
            noise, spin prior and window; the recording's own clock, as a robot sees it).
        lead: s, the lead of ``"lead"``.

    Raises:
        ValueError: an unknown ``task``, or a lead that is not seconds >= 0.
    """
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    if task == "lead" and not (math.isfinite(lead) and lead >= 0):
        raise ValueError(f"lead must be seconds >= 0, got {lead!r}")
    if task == "lead":
        # Imported here: `spinback predict` and the bounce task need no controller.
        from spinback.calibrate.lead import replay_one

    names = list(names or DEFAULT_MODELS)
    fit, tune = tuning_split(recordings)
    cals = calibrate_models(fit, base, config, names)
    medians: dict[str, float | None] = {}
    n_tune = 0
    for name, cal in cals.items():
        if task == "lead":
            errs = [replay_one(tr, cal.params, lead=lead).error_m for tr in tune]
        else:
            errs = _bounce_errors(tune, cal, points)
        scored = [e for e in errs if e is not None]
        n_tune = max(n_tune, len(errs))
        medians[name] = (
            1000 * float(np.median(scored + [1.0] * (len(errs) - len(scored)))) if errs else None
        )
    ranked = {n: m for n in names if (m := medians[n]) is not None}
    chosen = min(ranked, key=ranked.__getitem__) if ranked else names[0]
    return ModelChoice(
        chosen=chosen,
        tuning_median_mm=medians,
        n_fit=len(fit),
        n_tune=n_tune,
        task=task,
        lead_s=lead if task == "lead" else None,
    )


def _bounce_errors(tune: Sequence[Trajectory], cal: Calibration, points: int) -> list[float | None]:
    """m, per tuning recording with a bounce after its first ``points`` samples: the first
    bounce's error from those samples (None: no bounce predicted)."""
    priors = calibration_spin_prior(cal)
    errs: list[float | None] = []
    for raw in tune:
        tr = _rescaled(raw, cal)
        if len(tr) <= points or (truth := _truth(tr, tr.t[points - 1], cal.params.r)) is None:
            continue
        errs.append(_error(_physics_xy(tr, points, cal.params, priors, True), truth))
    return errs


def _per_class_params(
    cal_set: Sequence[Trajectory], base: BallParams, clock: Calibration
) -> dict[str, tuple[BallParams, _Prior]]:
    """Per class of the calibration part: the drag k_d calibrated on that class alone, on the
    lab's clock of ``clock`` (one camera, one clock: a class changes the ball's flight, not the
    frame rate), and the spin prior of its free flights under that drag."""
    flight_drag = CalibrationConfig(fit=("k_d",), window="flight", fit_time_scale=False)
    out: dict[str, tuple[BallParams, _Prior]] = {}
    for lab in sorted({str(tr.label) for tr in cal_set}):
        own = [_rescaled(tr, clock) for tr in cal_set if str(tr.label) == lab]
        params = calibrate(own, base, flight_drag).params
        out[lab] = (params, spin_prior(own, params))
    return out


def run_protocol(
    datasets: Mapping[str, Sequence[Trajectory]],
    *,
    points: int = 20,
    base: BallParams | None = None,
    config: CalibrationConfig | None = None,
    models: Sequence[str] | None = None,
    kinds: Sequence[str] = ("class", "time", "cross"),
    horizons: Sequence[float] = HORIZONS,
    predictors: Mapping[str, BouncePredictor] | None = None,
    full: bool = True,
    log: object = None,
) -> ProtocolReport:
    """Run the protocol of the module docstring on ``datasets``.

    Args:
        datasets: data set name → recordings (world frame).
        points: samples of the first-N predictions.
        base: fixed coefficients and the Table 1 baseline (Table 1 by default).
        config: calibration settings (each candidate's ``fit`` replaces its ``fit``).
        models: the candidate models (:data:`spinback.calibrate.DEFAULT_MODELS` by default).
        kinds: the split kinds to run.
        horizons: s, horizons of the late predictions (empty: none).
        predictors: further first-N methods, name → :data:`BouncePredictor`; each receives the
            split's calibration part, the chosen model's calibration and the test recordings
            cut to their first N samples.
        full: also choose and calibrate every candidate on each whole data set (what
            ``spinback calibrate`` reports; the coefficient tables).
        log: a callable taking one line of progress (e.g. ``print``), or None.

    Returns:
        The report.
    """
    base = base or BallParams()
    names = list(models or DEFAULT_MODELS)
    for name in names:
        candidate(name)
    extra = dict(predictors or {})
    clash = [k for k in extra if k in METHODS or k.startswith("calibrated:")]
    if clash:
        raise ValueError(f"predictor names {clash} are taken by built-in methods")
    methods = (*METHODS[:1], *(f"calibrated:{n}" for n in names), *METHODS[1:], *extra)
    say = log if callable(log) else (lambda _line: None)
    preds: list[Prediction] = []
    choices: dict[str, ModelChoice] = {}
    cals_of: dict[str, dict[str, Calibration]] = {}
    split_info: dict[str, tuple[str, str, int, int]] = {}
    for split in blocked_splits(datasets, kinds):
        say(f"{split.name}: {len(split.calibration)} calibrate, {len(split.test)} predicted")
        choice = select_model(split.calibration, base, config, names, points)
        say(f"  chosen on the tuning split: {choice.chosen} {choice.tuning_median_mm}")
        cals = calibrate_models(split.calibration, base, config, names)
        choices[split.name] = choice
        cals_of[split.name] = cals
        n_cal, n_test = len(split.calibration), len(split.test)
        split_info[split.name] = (split.kind, split.dataset, n_cal, n_test)
        new = _predict_split(split, cals, choice.chosen, base, methods, extra, points, horizons)
        preds += new
        summary = group_stats(
            [p for p in new if p.method == "calibrated" and p.lead == "first"], n_boot=0
        )
        say(f"  calibrated: median {summary.median_mm} mm over {summary.n}")
    full_cals: dict[str, dict[str, Calibration]] = {}
    full_choice: dict[str, ModelChoice] = {}
    if full:
        for name, trajs in datasets.items():
            say(f"{name}: all {len(trajs)} recordings")
            full_choice[name] = select_model(trajs, base, config, names, points)
            full_cals[name] = calibrate_models(trajs, base, config, names)
            say(f"  chosen on the tuning split: {full_choice[name].chosen}")
    return ProtocolReport(
        points=points,
        methods=methods,
        predictions=tuple(preds),
        choices=choices,
        calibrations=cals_of,
        splits=split_info,
        full=full_cals,
        full_choice=full_choice,
    )


def _prediction(
    split: Split,
    method: str,
    lead: str,
    tr: Trajectory,
    n: int,
    truth: Bounce,
    xy: FloatArray | None,
) -> Prediction:
    return Prediction(
        split=split.name,
        kind=split.kind,
        dataset=split.dataset,
        method=method,
        lead=lead,
        label=tr.label,
        source=tr.source,
        error_m=_error(xy, truth),
        horizon_s=float(truth.t - tr.t[n - 1]),
        points=n,
    )


def _predict_split(
    split: Split,
    cals: Mapping[str, Calibration],
    chosen_name: str,
    base: BallParams,
    methods: Sequence[str],
    extra: Mapping[str, BouncePredictor],
    points: int,
    horizons: Sequence[float],
) -> list[Prediction]:
    """Every method's predictions of one split's test recordings."""
    chosen = cals[chosen_name]
    transfer = split.kind == "cross"

    def prior_of(cal: Calibration | None, params: BallParams) -> _Prior:
        """The spin prior a physics method predicts the test recordings with (module
        docstring): the calibration part's spins within a data set, the generic one across."""
        if transfer:
            return transfer_spin_prior()
        if cal is not None:
            return calibration_spin_prior(cal)
        return spin_prior(split.calibration, params)

    setups: dict[str, tuple[BallParams, _Prior | None, bool]] = {
        "calibrated": (chosen.params, prior_of(chosen, chosen.params), True),
        "table1": (base, prior_of(None, base), True),
        "published": (PUBLISHED, prior_of(None, PUBLISHED), True),
        "no_spin": (chosen.params, None, False),
    }
    for name, cal in cals.items():
        setups[f"calibrated:{name}"] = (cal.params, prior_of(cal, cal.params), True)
    per_class = None
    if {str(tr.label) for tr in split.test} <= {str(tr.label) for tr in split.calibration}:
        per_class = _per_class_params(split.calibration, base, chosen)
    r = base.r

    def clock_of(method: str) -> Calibration:
        """The calibration whose clock factor a method's prediction runs on: each candidate's
        own (it fitted its coefficients with it), the chosen model's for the others."""
        if method.startswith("calibrated:"):
            return cals[method.removeprefix("calibrated:")]
        return chosen

    tests = [_rescaled(tr, chosen) for tr in split.test]
    out: list[Prediction] = []
    scored = []
    for raw, tr in zip(split.test, tests, strict=True):
        if len(tr) > points and (truth := _truth(tr, tr.t[points - 1], r)) is not None:
            scored.append((raw, tr, truth))
    for method in methods:
        if method in extra:
            seen = [tr.first(points) for _, tr, _ in scored]
            xys = extra[method](split.calibration, chosen, seen, points)
            if len(xys) != len(seen):
                raise ValueError(f"predictor {method!r} returned {len(xys)} for {len(seen)}")
            for (_, tr, truth), xy in zip(scored, xys, strict=True):
                out.append(_prediction(split, method, "first", tr, points, truth, xy))
            continue
        if method == "per_class" and per_class is None:
            continue
        for raw, tr, truth in scored:
            if (clock := clock_of(method)) is not chosen and (
                on_clock := _rescaled(raw, clock)
            ) is not tr:  # the same object: a recording with timestamps, nothing to redo
                tr = on_clock
                # The same bounce, its time on this clock (a clock factor of a few per cent
                # cannot move it across find_bounces' speed threshold).
                truth = _truth(tr, tr.t[points - 1], r) or truth
            xy = _predict(method, tr, points, truth, setups, per_class)
            out.append(_prediction(split, method, "first", tr, points, truth, xy))
    for h in horizons:
        for tr in tests:
            bounces = find_bounces(tr.t, tr.positions, contact_z=r)
            if not bounces:
                continue
            end = int(np.searchsorted(tr.t, bounces[0].t - h, side="right"))
            if end < _MIN_LATE_SAMPLES:
                continue
            # The latest N samples before the cut, as a tracker would use them.
            late = tr.rows(slice(max(0, end - points), end))
            for method in LATE_METHODS:
                xy = _predict(method, late, len(late), bounces[0], setups, per_class)
                out.append(_prediction(split, method, f"{h:g}", late, len(late), bounces[0], xy))
    return out


def _predict(
    method: str,
    tr: Trajectory,
    n: int,
    truth: Bounce,
    setups: Mapping[str, tuple[BallParams, _Prior | None, bool]],
    per_class: Mapping[str, tuple[BallParams, _Prior]] | None,
) -> FloatArray | None:
    prior: _Prior | None
    if method == "constant_velocity":
        return constant_velocity_xy(tr, n, truth.t)
    if method == "per_class":
        assert per_class is not None
        params, prior = per_class[str(tr.label)]
        return _physics_xy(tr, n, params, prior, True)
    params, prior, fit_spin = setups[method]
    return _physics_xy(tr, n, params, prior, fit_spin)


def bootstrap_ci(
    values: NDArray[np.float64],
    stat: Callable[[NDArray[np.float64]], float],
    n_boot: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of ``stat(values)`` over resampled values."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, values.size, size=(n_boot, values.size))
    boots = np.array([stat(values[i]) for i in idx])
    lo, hi = np.percentile(boots, [100 * (1 - level) / 2, 100 * (1 + level) / 2])
    return float(lo), float(hi)


def group_stats(preds: Sequence[Prediction], n_boot: int = 2000, seed: int = 0) -> GroupStats:
    """Median and p95 (mm) of the scored predictions, bootstrap intervals, median horizon."""
    ok = np.array([p.error_m for p in preds if p.error_m is not None]) * 1000.0
    failed = sum(p.error_m is None for p in preds)
    horizon = float(np.median([p.horizon_s for p in preds])) if preds else None
    if ok.size == 0:
        return GroupStats(0, failed, None, None, None, None, horizon)

    def p95(x: NDArray[np.float64]) -> float:
        return float(np.percentile(x, 95))

    med_ci = bootstrap_ci(ok, np.median, n_boot, seed) if n_boot and ok.size > 1 else None
    p95_ci = bootstrap_ci(ok, p95, n_boot, seed) if n_boot and ok.size > 1 else None
    return GroupStats(
        n=int(ok.size),
        n_failed=failed,
        median_mm=float(np.median(ok)),
        median_ci=med_ci,
        p95_mm=p95(ok),
        p95_ci=p95_ci,
        horizon_median_s=horizon,
    )
