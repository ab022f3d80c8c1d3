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


def test_calibrate_chooses_a_model_by_its_held_out_error(tmp_path) -> None:
    out = tmp_path / "params.json"
    args = ["calibrate", "--data", TOPSPIN, "--models", "constant,flight_drag", "--out", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "held-out" in res.output
    doc = json.loads(out.read_text())
    model = doc["model"]
    errors = model["held_out"]["median_error_mm"]
    assert set(errors) == {"constant", "flight_drag"} and model["rule"] == "smallest held-out error"
    assert model["chosen"] == min(errors, key=errors.get)
    assert 0 < model["held_out"]["n_held_out"] <= 5  # scored of the last third of 15
    assert BallParams.load(out) == BallParams.from_dict(model["candidates"][model["chosen"]])
    # Named with --model: that one, whatever its held-out error.
    res = CliRunner().invoke(
        app, [*args[:-4], "--models", "constant", "--model", "flight_drag", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["model"]["chosen"] == "flight_drag" and doc["model"]["rule"] == "named with --model"
    res = CliRunner().invoke(app, [*args[:-2], "--model", "quadratic", "--out", str(out)])
    assert res.exit_code != 0 and "unknown model" in res.output


def test_calibrate_for_a_robot_chooses_by_the_error_ahead(tmp_path) -> None:
    out = tmp_path / "params.json"
    args = ["calibrate", "--data", TOPSPIN, "--models", "constant,flight_drag", "--out", str(out)]
    res = CliRunner().invoke(app, [*args, "--task", "lead", "--lead", "0.1"])
    assert res.exit_code == 0, res.output
    assert "100 ms ahead" in res.output
    held_out = json.loads(out.read_text())["model"]["held_out"]
    assert held_out["task"] == "lead" and held_out["lead_s"] == 0.1
    errors = held_out["median_error_mm"]
    chosen = json.loads(out.read_text())["model"]["chosen"]
    assert chosen == min(errors, key=errors.get) and all(0 < e < 100 for e in errors.values())
    res = CliRunner().invoke(app, [*args, "--task", "late"])
    assert res.exit_code != 0 and "'late'" in res.output


def test_validate_tables(tmp_path) -> None:
    md = tmp_path / "tables.md"
    js = tmp_path / "report.json"
    res = CliRunner().invoke(
        app,
        [
            "validate",
            "--data",
            TOPSPIN,
            "--no-encoder",
            "--models",
            "constant",
            "--horizons",
            "0.1",
            "--bootstrap",
            "100",
            "--markdown",
            str(md),
            "--json",
            str(js),
        ],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(js.read_text())
    assert doc["points"] == 20
    assert set(doc["splits"]) == {"mpi_ball_prediction: later half"}  # one class, one data set
    methods = {p["method"] for p in doc["predictions"] if p["lead"] == "first"}
    assert methods == {
        "calibrated",
        "calibrated:constant",
        "table1",
        "published",
        "no_spin",
        "constant_velocity",
        "per_class",
    }
    assert {p["lead"] for p in doc["predictions"]} == {"first", "0.1"}
    text = md.read_text()
    assert "## same set, the later half" in text and "## Coefficients on all of" in text
    res = CliRunner().invoke(app, ["validate", "--data", TOPSPIN, "--splits", "random"])
    assert res.exit_code != 0 and "unknown split kind" in res.output


def test_validate_with_the_encoder(tmp_path) -> None:
    js = tmp_path / "report.json"
    robot = str(fixture_path("mpi_ball_prediction", "no_spin_robot_simple.hdf5"))
    quick = ["--models", "flight_drag", "--horizons", "", "--bootstrap", "0"]
    res = CliRunner().invoke(
        app,
        [
            "validate",
            "--data",
            robot,
            *quick,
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
    enc = [p for p in doc["predictions"] if p["method"] == "encoder"]
    assert len(enc) > 10 and all(p["error_m"] is None or p["error_m"] > 0 for p in enc)
    # Too few calibration flights for the encoder's start-state density: a clear error.
    res = CliRunner().invoke(app, ["validate", "--data", TOPSPIN, *quick])
    assert res.exit_code != 0 and "--no-encoder" in res.output
