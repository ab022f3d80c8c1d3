"""The validation protocol: blocked splits, the tuning split, statistics, and one small run."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.calibrate import (
    blocked_splits,
    bootstrap_ci,
    protocol_markdown,
    run_protocol,
    tuning_split,
)
from spinback.data import Trajectory
from spinback.data.trajectory import FrameTransform
from spinback.physics import BallParams
from tests.calibrate.reference_flight import synthetic_recordings


def _fake(dataset: str, label: str, k: int) -> Trajectory:
    frame = FrameTransform(name=dataset)
    return Trajectory(
        t=np.arange(3) * 0.01, positions=np.zeros((3, 3)), label=label, frame=frame, source=f"{k}"
    )


def _datasets() -> dict[str, list[Trajectory]]:
    a = [_fake("a", "top", k) for k in range(6)] + [_fake("a", "back", k) for k in range(6, 16)]
    a += [_fake("a", "tiny1", 16), _fake("a", "tiny2", 17)]
    b = [_fake("b", "gun", k) for k in range(7)]
    return {"a": a, "b": b}


def test_class_splits_hold_out_whole_classes_and_group_the_small_ones() -> None:
    splits = [s for s in blocked_splits(_datasets(), ("class",))]
    assert [s.name for s in splits] == ["a: class top", "a: class back", "a: classes tiny1 + tiny2"]
    for s in splits:
        held = {tr.label for tr in s.test}
        assert not held & {tr.label for tr in s.calibration}
        assert len(s.test) + len(s.calibration) == 18
    # b has one class only: no class split for it.
    assert all(s.dataset == "a" for s in splits)


def test_time_splits_are_contiguous_and_cross_splits_go_both_ways() -> None:
    (ta, tb) = blocked_splits(_datasets(), ("time",))
    for split in (ta, tb):
        for label in {tr.label for tr in split.test}:
            cal = [int(tr.source) for tr in split.calibration if tr.label == label]
            test = [int(tr.source) for tr in split.test if tr.label == label]
            assert max(cal) < min(test)  # the earlier half calibrates, never interleaved
    assert len(tb.calibration) == 4 and len(tb.test) == 3
    cross = blocked_splits(_datasets(), ("cross",))
    assert [(s.name, s.dataset) for s in cross] == [("a → b", "b"), ("b → a", "a")]
    assert len(cross[0].calibration) == 18 and len(cross[0].test) == 7


def test_tuning_split_holds_out_the_last_third_of_each_class() -> None:
    fit, tune = tuning_split(_datasets()["a"])
    assert [tr.source for tr in tune] == ["4", "5", "13", "14", "15"]
    assert len(fit) + len(tune) == 18
    assert {"16", "17"} <= {tr.source for tr in fit}  # a class of one stays in the fit part


def test_bootstrap_interval_covers_the_median_and_narrows_with_n() -> None:
    rng = np.random.default_rng(0)
    small, big = rng.lognormal(3, 0.5, 20), rng.lognormal(3, 0.5, 2000)
    lo, hi = bootstrap_ci(small, np.median, 1000)
    assert lo <= np.median(small) <= hi
    lo2, hi2 = bootstrap_ci(big, np.median, 1000)
    assert hi2 - lo2 < (hi - lo) / 3


@pytest.fixture(scope="module")
def report():
    rng = np.random.default_rng(5)
    truth = BallParams(C_d=0.42, C_m=0.6, e_n=0.92, mu=0.22)
    lab = [r[0] for r in synthetic_recordings(truth, rng, 8, noise=0.001, label="one")]
    lab += [r[0] for r in synthetic_recordings(truth, rng, 8, noise=0.001, label="two")]
    seen_by: list[int] = []

    def first_points(cal_set, calibration, test_set, points):  # a predictor that peeks nothing
        seen_by.extend(len(tr) for tr in test_set)
        return [tr.positions[-1, :2] for tr in test_set]

    rep = run_protocol(
        {"lab": lab},
        models=["constant"],
        kinds=("class", "time"),
        horizons=(0.1,),
        predictors={"last_sample": first_points},
        full=False,
    )
    return rep, seen_by


def test_every_method_on_every_split(report) -> None:
    rep, seen_by = report
    assert set(rep.splits) == {"lab: class one", "lab: class two", "lab: later half"}
    first = [p for p in rep.predictions if p.lead == "first"]
    for split in rep.splits:
        methods = {p.method for p in first if p.split == split}
        expected = {"calibrated", "calibrated:constant", "table1", "published", "no_spin"}
        expected |= {"constant_velocity", "last_sample"}
        if split == "lab: later half":
            expected.add("per_class")  # its classes are in the calibration part
        assert methods == expected, split
    assert set(seen_by) == {20}  # the handed-in predictor saw the first 20 samples only
    # The true model is in the family: the calibrated physics beats the straight line.
    cal = rep.stats(n_boot=200, method="calibrated", lead="first")
    line = rep.stats(n_boot=200, method="constant_velocity", lead="first")
    assert cal.median_mm is not None and line.median_mm is not None
    assert cal.median_mm < line.median_mm / 3
    assert cal.median_ci is not None and cal.median_ci[0] <= cal.median_mm <= cal.median_ci[1]


def test_horizons_are_reported(report) -> None:
    rep, _ = report
    firsts = [p.horizon_s for p in rep.predictions if p.lead == "first"]
    late = [p for p in rep.predictions if p.lead == "0.1"]
    assert min(firsts) > 0.1 and late
    assert all(0.1 <= p.horizon_s < 0.1 + 0.007 for p in late)  # the last sample before t_b − h
    near = rep.stats(n_boot=0, method="calibrated", lead="0.1")
    far = rep.stats(n_boot=0, method="calibrated", lead="first")
    assert near.median_mm is not None and far.median_mm is not None
    assert near.median_mm < far.median_mm  # closer to the bounce, smaller errors


def test_tables_and_json(report) -> None:
    import json

    rep, _ = report
    md = protocol_markdown(rep, n_boot=100)
    assert "## same set, one class" in md and "## Late predictions" in md
    assert "| lab: class one |" in md and "calibrated:constant" in md
    doc = json.loads(json.dumps(rep.to_dict()))
    assert doc["choices"]["lab: later half"]["chosen"] == "constant"
    assert len(doc["predictions"]) == len(rep.predictions)


def _first_bounce_errors(recordings: list[Trajectory], predicted: list[np.ndarray]) -> list[float]:
    """m, (x, y) distance of each prediction to the recording's first bounce after sample 20."""
    from spinback.data import find_bounces

    out = []
    for tr, xy in zip(recordings, predicted, strict=True):
        bounce = next(b for b in find_bounces(tr.t, tr.positions, contact_z=0.02) if b.t > tr.t[19])
        out.append(float(np.hypot(*(xy - bounce.position[:2]))))
    return out


def test_a_cross_set_prediction_takes_no_spin_prior_from_the_other_lab() -> None:
    """Lab a's launcher hardly spins its balls, lab b's spins them up to 250 rad/s: a's fitted
    spins (σ at the 10 rad/s floor) say nothing of b's, so a → b predicts under the generic
    prior, and that beats predicting b's bounces under a's own spin prior."""
    from spinback.calibrate.predict import predict_flight
    from spinback.calibrate.protocol import (
        TRANSFER_SPIN_RANGE,
        calibration_spin_prior,
        transfer_spin_prior,
    )
    from spinback.control.estimate import RECORDED_TABLE

    rng = np.random.default_rng(11)
    truth = BallParams(C_d=0.42, C_m=0.6, e_n=0.92, mu=0.22)
    a = [r[0] for r in synthetic_recordings(truth, rng, 8, spin_range=5.0, label="quiet")]
    b = [r[0] for r in synthetic_recordings(truth, rng, 8, spin_range=250.0, label="spun")]
    rep = run_protocol(
        {"a": a, "b": b}, models=["constant"], kinds=("cross",), horizons=(), full=False
    )
    mean, sigma = transfer_spin_prior()[None]
    assert np.all(mean == 0.0) and np.allclose(sigma, TRANSFER_SPIN_RANGE / np.sqrt(3.0))
    cal = rep.calibrations["a → b"]["constant"]
    own_mean, own_sigma = calibration_spin_prior(cal)[None]
    assert np.all(own_sigma < 20.0)  # a's prior is narrow: the case the rule is for
    predicted: dict[str, list[np.ndarray]] = {"generic": [], "own": []}
    for tr in b:
        for key, m, sd in (("generic", mean, sigma), ("own", own_mean, own_sigma)):
            pred = predict_flight(
                tr, cal.params, points=20, spin_mean=m, spin_sigma=sd, table=RECORDED_TABLE
            )
            assert pred.bounce_xy is not None
            predicted[key].append(pred.bounce_xy)
    reported = [
        p.error_m for p in rep.predictions if p.split == "a → b" and p.method == "calibrated"
    ]
    generic = _first_bounce_errors(b, predicted["generic"])
    assert reported == pytest.approx(generic, abs=1e-12)
    assert np.median(generic) < 0.5 * np.median(_first_bounce_errors(b, predicted["own"]))


def _on_clock(tr: Trajectory, factor: float) -> Trajectory:
    """An untimed recording on a clock ``factor`` times its nominal one."""
    assert tr.nominal_dt is not None
    return tr.replace(t=tr.t * factor, nominal_dt=tr.nominal_dt * factor)


def _bounces_from_20(
    recordings: list[Trajectory], params: BallParams, spin: tuple[np.ndarray, np.ndarray]
) -> list[np.ndarray]:
    """(2,) m, each recording's first bounce predicted from its first 20 samples."""
    from spinback.calibrate.predict import predict_flight
    from spinback.control.estimate import RECORDED_TABLE

    out = []
    for tr in recordings:
        pred = predict_flight(
            tr, params, points=20, spin_mean=spin[0], spin_sigma=spin[1], table=RECORDED_TABLE
        )
        assert pred.bounce_xy is not None
        out.append(pred.bounce_xy)
    return out


def test_each_candidate_predicts_on_its_own_clock_and_per_class_drag_on_the_labs() -> None:
    """Recordings without timestamps, taken on a clock 2 % slower than they say: each candidate
    fits its own clock factor with its coefficients, and its column is its prediction on that
    clock, not on the chosen model's; per-class drag is fitted and predicts on the chosen
    model's clock."""
    from spinback.calibrate import CalibrationConfig, calibrate, spin_prior
    from spinback.calibrate.protocol import calibration_spin_prior
    from spinback.data import find_bounces

    rng = np.random.default_rng(3)
    truth = BallParams(C_d=0.42, C_m=0.6, e_n=0.92, mu=0.22)
    lab = [
        r[0]
        for r in synthetic_recordings(
            truth, rng, 12, noise=0.001, nominal_dt=1 / 180, clock=1.02, label="one"
        )
    ]
    rep = run_protocol(
        {"lab": lab}, models=["constant", "flight_drag"], kinds=("time",), horizons=(), full=False
    )
    cals = rep.calibrations["lab: later half"]
    factors = {name: next(iter(cal.time_scales.values()))[0] for name, cal in cals.items()}
    assert abs(factors["constant"] - factors["flight_drag"]) > 1e-3  # two clocks to tell apart
    # The later half, those with a recorded bounce after their first 20 samples (the scored).
    test = [
        tr
        for tr in lab[6:]
        if any(b.t > tr.t[19] for b in find_bounces(tr.t, tr.positions, contact_z=0.02))
    ]
    assert len(test) >= 3

    def reported(method: str) -> list[float | None]:
        return [p.error_m for p in rep.predictions if p.method == method and p.lead == "first"]

    for name, cal in cals.items():
        on_own = [_on_clock(tr, factors[name]) for tr in test]
        expected = _bounces_from_20(on_own, cal.params, calibration_spin_prior(cal)[None])
        assert reported(f"calibrated:{name}") == pytest.approx(
            _first_bounce_errors(test, expected), abs=1e-12
        ), name
    # Each class's drag is fitted on the lab's clock (the chosen model's), one camera's clock.
    lab_clock = factors[rep.choices["lab: later half"].chosen]
    own = [_on_clock(tr, lab_clock) for tr in lab[:6]]
    drag = calibrate(
        own, None, CalibrationConfig(fit=("k_d",), window="flight", fit_time_scale=False)
    ).params
    on_lab = [_on_clock(tr, lab_clock) for tr in test]
    expected = _bounces_from_20(on_lab, drag, spin_prior(own, drag)["one"])
    assert reported("per_class") == pytest.approx(_first_bounce_errors(test, expected), abs=1e-12)
