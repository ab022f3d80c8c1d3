"""The real-data validation on a small shipped subset: split, report, tables."""

from __future__ import annotations

import pytest

from spinback.calibrate import (
    METHODS,
    coefficients_markdown,
    errors_markdown,
    load_datasets,
    split_alternating,
    validate,
)
from spinback.data import fixture_path


def test_split_alternates_within_each_class() -> None:
    trajs = load_datasets([fixture_path("mpi_ball_prediction", "mn5008_topspin.hdf5")])
    (recs,) = trajs.values()
    cal, test = split_alternating(recs)
    assert [tr.source for tr in cal] == [tr.source for tr in recs[0::2]]
    assert [tr.source for tr in test] == [tr.source for tr in recs[1::2]]


@pytest.fixture(scope="module")
def report():
    data = load_datasets([fixture_path("mpi_ball_prediction", "mn5008_topspin.hdf5")])
    return validate(data, points=20)


def test_validation_report_on_real_topspin_balls(report) -> None:
    assert list(report.calibrations) == ["mpi_ball_prediction"]
    rows = {(r.label, r.method): r for r in report.rows}
    assert set(rows) == {(lab, m) for lab in ("topspin", "all") for m in METHODS}
    # 7 test balls; those whose bounce the tracker missed are skipped, not scored.
    assert report.n_test["mpi_ball_prediction"] == 7
    scored = rows[("all", "calibrated")]
    assert scored.n + scored.n_failed == 7 - report.skipped["mpi_ball_prediction"] >= 3
    # Physics with a fitted spin beats a straight line, and ignoring the spin, by far.
    cv = rows[("all", "constant_velocity")].median_mm
    no_spin = rows[("all", "no_spin")].median_mm
    for m in ("calibrated", "per_class", "table1"):
        assert rows[("all", m)].median_mm < 0.25 * cv
        assert rows[("all", m)].median_mm < 0.5 * no_spin


def test_markdown_tables(report) -> None:
    coef = coefficients_markdown(report)
    assert "| C_d | 0.5 |" in coef and "mpi_ball_prediction" in coef
    err = errors_markdown(report)
    assert err.count("\n") == 4 and "**all**" in err


def test_a_handed_in_predictor_sees_only_the_first_points() -> None:
    data = load_datasets([fixture_path("mpi_ball_prediction", "mn5008_topspin.hdf5")])
    calls = []

    def last_seen_point(cal_set, calibration, test_set, points):
        calls.append((len(cal_set), calibration, [len(tr) for tr in test_set], points))
        return [tr.positions[-1, :2] for tr in test_set]

    report = validate(data, points=12, predictors={"last_point": last_seen_point})
    ((n_cal, calibration, lengths, points),) = calls
    (recs,) = data.values()
    assert points == 12 and set(lengths) == {12} and n_cal == len(split_alternating(recs)[0])
    assert calibration is report.calibrations["mpi_ball_prediction"]
    assert report.methods == (*METHODS, "last_point")
    assert "last_point median / p95" in errors_markdown(report)
    with pytest.raises(ValueError, match="taken by built-in"):
        validate(data, predictors={"table1": last_seen_point})
    with pytest.raises(ValueError, match="0 predictions"):
        validate(data, predictors={"none": lambda *_: []})
