"""``spinback finetune`` through the CLI runner (a local app: main.py registers it separately)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from spinback.cli import finetune as finetune_cli
from spinback.experiments.online import ExploringPolicy
from spinback.learning.config import TrainConfig
from spinback.learning.policy import DrlPolicy
from spinback.learning.train import train
from spinback.reality import CameraConfig, RealityConfig, RealWorld, write_strokes
from tests.tiny import TINY_TRAIN

app = typer.Typer()
app.command("finetune")(finetune_cli.main)
app.command("noop")(lambda: None)  # two commands, so that the command name is given as here


def _flat(output: str) -> str:
    """The output with rich's error-box borders and line wrapping taken out."""
    return " ".join(output.replace("│", " ").split())


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A tiny pre-trained run and two logged sessions of it at the table (8 ms camera)."""
    root = tmp_path_factory.mktemp("cli_finetune")
    run = root / "run"
    train(
        TrainConfig(
            group="100-2-2-2",
            target_mode="random",
            episodes=200,
            **TINY_TRAIN,
        ),
        run,
    )
    world = RealWorld(RealityConfig(camera=CameraConfig(rate_hz=125.0)))
    explorer = ExploringPolicy(DrlPolicy.load(run), 0.2, np.random.default_rng(0))
    logs = []
    for i in range(2):
        log, _ = world.play(explorer, 30, np.random.default_rng(10 + i), first_id=100 * i)
        logs.append(root / f"session{i}.csv")
        write_strokes(logs[-1], log)
    return run, logs


def test_finetune_command_writes_a_loadable_run(session, tmp_path) -> None:
    run, logs = session
    out = tmp_path / "tuned"
    args = ["finetune", "--checkpoint", str(run), "--out", str(out), "--updates", "80"]
    for log in logs:
        args += ["--strokes", str(log)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "fine-trained on 60 strokes" in res.output and "critic MSE" in res.output
    DrlPolicy.load(out)
    info = json.loads((out / "finetune.json").read_text())
    assert info["config"]["updates"] == 80 and info["stroke_ids"] == [0, 129]


def test_finetune_command_refuses_a_log_without_spin(session, tmp_path) -> None:
    run, logs = session
    rows = list(csv.reader(logs[0].read_text().splitlines()))
    keep = [j for j, name in enumerate(rows[0]) if not name.startswith("spin_")]
    bad = tmp_path / "nospin.csv"
    bad.write_text("\n".join(",".join(row[j] for j in keep) for row in rows) + "\n")
    res = CliRunner().invoke(
        app,
        ["finetune", "--checkpoint", str(run), "--strokes", str(bad), "--out", str(tmp_path / "o")],
    )
    assert res.exit_code != 0
    assert "cannot be credited to a spin action" in _flat(res.output)
    assert not (tmp_path / "o").exists()


def test_finetune_command_names_a_broken_log(session, tmp_path) -> None:
    run, _ = session
    bad = tmp_path / "broken.csv"
    bad.write_text("stroke,y_hit\n1,2\n")
    res = CliRunner().invoke(
        app,
        ["finetune", "--checkpoint", str(run), "--strokes", str(bad), "--out", str(tmp_path / "o")],
        env={"COLUMNS": "300"},  # the path on one line of the error box
    )
    assert res.exit_code != 0 and "broken.csv" in res.output


def test_a_rerun_cleans_a_killed_runs_temporaries_and_a_mixed_folder_is_refused(
    session, tmp_path
) -> None:
    from spinback._util import manifest

    run, logs = session
    out = tmp_path / "tuned"
    args = ["finetune", "--checkpoint", str(run), "--out", str(out), "--updates", "20"]
    args += ["--strokes", str(logs[0])]
    assert CliRunner().invoke(app, args).exit_code == 0
    (out / ".policy.pt.killed.tmp").write_bytes(b"half")  # a kill inside a write
    again = CliRunner().invoke(app, [*args[:-2], "--strokes", str(logs[1])])
    assert again.exit_code == 0, again.output
    assert not (out / ".policy.pt.killed.tmp").exists()
    DrlPolicy.load(out)
    # A kill after the new checkpoint.pt but before the new policy.pt: the folder mixes runs.
    (out / "checkpoint.pt").write_bytes((run / "checkpoint.pt").read_bytes())
    with pytest.raises(
        ValueError, match=r"checkpoint\.pt is not the file its manifest\.json lists"
    ):
        DrlPolicy.load(out)
    manifest.begin(out)  # ... and while a fine-tuning writes, the folder is marked incomplete
    with pytest.raises(ValueError, match="is incomplete"):
        DrlPolicy.load(out)
