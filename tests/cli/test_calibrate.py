"""``spinback calibrate`` and ``spinback validate`` through the CLI runner."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.data import fixture_path
from spinback.physics import BallParams

TOPSPIN = str(fixture_path("mpi_ball_prediction", "mn5008_topspin.hdf5"))


def test_calibrate_writes_a_ballparams_json(tmp_path) -> None:
    out = tmp_path / "params.json"
    res = CliRunner().invoke(
        app,
        [
            "calibrate",
            "--data",
            TOPSPIN,
            "--half",
            "calibration",
            "--fit",
            "k_d,k_m,e_n",
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "C_d" in res.output and "residual RMS" in res.output
    params = BallParams.load(out)  # every command's --params reads it
    doc = json.loads(out.read_text())
    assert params.C_d == doc["fit"]["estimates"]["C_d"]["value"]
    assert doc["fit"]["n_trajectories"] == 8  # even indices of 15
    assert {"mean", "std", "n"} <= set(doc["fit"]["spin_by_label"]["topspin"])
    assert 0.3 < params.C_d < 0.7 and 0.8 < params.e_n <= 1.0


def test_calibrate_reports_bad_input(tmp_path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n")
    res = CliRunner().invoke(app, ["calibrate", "--data", str(bad), "--out", str(tmp_path / "p")])
    assert res.exit_code != 0
    assert "missing column" in res.output and not (tmp_path / "p").exists()
    res = CliRunner().invoke(
        app, ["calibrate", "--data", TOPSPIN, "--fit", "k_q", "--out", str(tmp_path / "p")]
    )
    assert res.exit_code != 0 and "unknown coefficient" in res.output


def test_validate_tables(tmp_path) -> None:
    md = tmp_path / "tables.md"
    js = tmp_path / "report.json"
    res = CliRunner().invoke(
        app,
        ["validate", "--data", TOPSPIN, "--no-encoder", "--markdown", str(md), "--json", str(js)],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(js.read_text())
    assert doc["points"] == 20 and "mpi_ball_prediction" in doc["calibrations"]
    methods = {e["method"] for e in doc["errors"]}
    assert methods == {"calibrated", "per_class", "table1", "no_spin", "constant_velocity"}
    assert "| coefficient |" in md.read_text() and "| data set |" in md.read_text()


def test_validate_with_the_encoder(tmp_path) -> None:
    js = tmp_path / "report.json"
    robot = str(fixture_path("mpi_ball_prediction", "no_spin_robot_simple.hdf5"))
    res = CliRunner().invoke(
        app,
        [
            "validate",
            "--data",
            robot,
            "--encoder-flights",
            "500",
            "--encoder-steps",
            "200",
            "--json",
            str(js),
        ],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(js.read_text())
    assert doc["methods"][-1] == "encoder"
    (row,) = [e for e in doc["errors"] if e["method"] == "encoder" and e["label"] == "all"]
    assert row["n"] > 10 and row["median_mm"] > 0
    # Too few calibration flights for the encoder's start-state density: a clear error.
    res = CliRunner().invoke(app, ["validate", "--data", TOPSPIN])
    assert res.exit_code != 0 and "--no-encoder" in res.output
