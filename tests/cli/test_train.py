"""``spinback train`` through the CLI runner: a tiny run, its resume, and bad options."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.learning.config import TrainConfig

TINY = {
    "encoder_samples": 600,
    "encoder_holdout": 100,
    "encoder_steps": 20,
    "encoder_head_steps": 20,
    "encoder_batch": 64,
    "warmup_episodes": 100,
    "episodes_per_batch": 100,
    "updates_per_batch": 10,
    "batch_size": 64,
    "checkpoint_every": 100,
    "log_window": 100,
}


def _train(tmp_path, *extra: str):
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps(TINY))
    args = ["train", "--group", "100-1-1-3", "--episodes", "300", "--seed", "2"]
    args += ["--out", str(tmp_path / "run"), "--config", str(config), *extra]
    return CliRunner().invoke(app, args)


def test_train_writes_a_run_folder_and_a_rerun_resumes(tmp_path) -> None:
    res = _train(tmp_path)
    assert res.exit_code == 0, res.output
    run = tmp_path / "run"
    saved = TrainConfig.load(run / "config.json")
    assert (saved.group, saved.episodes, saved.seed) == ("100-1-1-3", 300, 2)
    assert saved.encoder_steps == TINY["encoder_steps"]
    assert json.loads((run / "result.json").read_text())["episodes"] == 300
    assert (run / "policy.pt").is_file() and (run / "log.csv").is_file()
    assert "moving reward" in res.output and "parameters" in res.output
    log = (run / "log.csv").read_text()
    again = _train(tmp_path)  # the same command on a finished folder changes nothing
    assert again.exit_code == 0, again.output
    assert (run / "log.csv").read_text() == log


def test_train_refuses_another_config_in_the_same_folder(tmp_path) -> None:
    assert _train(tmp_path).exit_code == 0
    res = CliRunner().invoke(
        app, ["train", "--episodes", "301", "--out", str(tmp_path / "run"), "--seed", "2"]
    )
    assert res.exit_code != 0
    assert "different config" in res.output


def test_train_rejects_a_bad_group_and_unknown_config_fields(tmp_path) -> None:
    res = CliRunner().invoke(app, ["train", "--group", "fast", "--out", str(tmp_path / "r")])
    assert res.exit_code != 0 and "bad group name" in res.output
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"learning_rate": 1.0}))
    res = CliRunner().invoke(app, ["train", "--out", str(tmp_path / "r"), "--config", str(bad)])
    assert res.exit_code != 0 and "learning_rate" in res.output
    assert not (tmp_path / "r").exists()
