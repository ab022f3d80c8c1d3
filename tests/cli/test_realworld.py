"""``spinback realworld`` through the CLI runner (a local app: main.py registers it separately)."""

from __future__ import annotations

import json

import typer
from typer.testing import CliRunner

from spinback.cli import realworld as realworld_cli
from spinback.experiments.realworld import POLICIES
from spinback.reality import RealityConfig, save_world, world_to_dict
from tests.experiments.test_realworld import TINY_TRAIN

app = typer.Typer()
app.command("realworld")(realworld_cli.main)
app.command("noop")(lambda: None)  # two commands, so that the command name is given as here


def test_realworld_command_writes_the_study(tmp_path) -> None:
    train_cfg = tmp_path / "train.json"
    train_cfg.write_text(json.dumps(TINY_TRAIN))
    tune_cfg = tmp_path / "tune.json"
    tune_cfg.write_text(json.dumps({"updates": 40}))
    out = tmp_path / "study"
    world = tmp_path / "plain_world.json"
    save_world(RealityConfig(), world)
    args = [
        "realworld",
        "--world",
        str(world),
        "--validation-strokes",
        "20",
        "--strokes",
        "20",
        "--stroke-batch",
        "10",
        "--test-strokes",
        "30",
        "--episodes",
        "200",
        "--seed",
        "1",
        "--out",
        str(out),
        "--train-config",
        str(train_cfg),
        "--finetune-config",
        str(tune_cfg),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    data = json.loads((out / "results.json").read_text())
    # fit-racket is there when the racket stage had enough returns to calibrate.
    calibrated = data["run"]["racket_calibration"] is not None
    assert [r["policy"] for r in data["results"]] == [
        p for p in POLICIES if p != "fit-racket" or calibrated
    ]
    assert data["run"]["seed"] == 1 and data["run"]["finetune_config"]["updates"] == 40
    assert [c["strokes"] for c in data["learning_curve"]] == [0, 10, 20]
    assert "learning curve" in res.output and "target" in res.output
    report = (out / "report.md").read_text()
    assert "`plain_world.json`" in report and "exact extrinsics" in report
    assert data["run"]["world"] == world_to_dict(RealityConfig())


def test_realworld_command_refuses_bad_settings(tmp_path) -> None:
    bad = tmp_path / "train.json"
    bad.write_text(json.dumps({"group": "100-0-0-0"}))
    res = CliRunner().invoke(
        app, ["realworld", "--out", str(tmp_path / "s"), "--train-config", str(bad)]
    )
    assert res.exit_code != 0 and "may not set group" in " ".join(
        res.output.replace("│", " ").split()
    )
    res = CliRunner().invoke(app, ["realworld", "--out", str(tmp_path / "s"), "--strokes", "0"])
    assert res.exit_code != 0
    bad_world = tmp_path / "world.json"
    bad_world.write_text(json.dumps({"camera": {"fps": 100}}))
    res = CliRunner().invoke(
        app, ["realworld", "--out", str(tmp_path / "s"), "--world", str(bad_world)]
    )
    flat = " ".join(res.output.replace("│", " ").split())
    assert res.exit_code != 0 and "unknown CameraConfig field(s): fps" in flat
    bad_lab = tmp_path / "lab.json"
    bad_lab.write_text(json.dumps({"fps": 100}))
    res = CliRunner().invoke(
        app, ["realworld", "--out", str(tmp_path / "s"), "--lab", str(bad_lab)]
    )
    flat = " ".join(res.output.replace("│", " ").split())
    assert res.exit_code != 0 and "unknown LabCamera field(s): fps" in flat
