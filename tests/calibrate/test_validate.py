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
