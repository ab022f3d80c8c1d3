"""Command-line conventions: --version, -h, python -m spinback, --json -, several values after
one flag, clean boolean flags."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import typer
from typer.testing import CliRunner

import spinback
from spinback.cli._app import expand_repeated
from spinback.cli.main import app

COMMANDS = ["evaluate", "reproduce", "calibrate", "predict", "validate", "train", "finetune"]
COMMANDS += ["realworld", "view", "sweep", "sb3", "calibrate-racket"]


def test_version_and_short_help() -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout.strip() == f"spinback {spinback.__version__}"
    assert runner.invoke(app, ["-h"]).stdout == runner.invoke(app, ["--help"]).stdout
    short = runner.invoke(app, ["evaluate", "-h"])
    assert (
        short.exit_code == 0 and short.stdout == runner.invoke(app, ["evaluate", "--help"]).stdout
    )


def test_python_dash_m() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "spinback", "--version"], capture_output=True, text=True, check=True
    )
    assert res.stdout.strip() == f"spinback {spinback.__version__}"


def test_json_dash_writes_stdout_and_messages_to_stderr() -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["evaluate", "--episodes", "5", "--json", "-"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)  # nothing but the JSON on stdout
    assert data["policy"] == "oracle" and data["episodes"] == 5
    assert "oracle on 100-0-0-0" in res.stderr and "written to stdout" in res.stderr
    # The next command prints its messages to stdout again.
    again = runner.invoke(app, ["evaluate", "--episodes", "5"])
    assert "oracle on 100-0-0-0" in again.stdout


def _params(command: str, args: list[str]) -> dict:
    click_app = typer.main.get_command(app)
    group_ctx = click_app.make_context("spinback", [command])
    cmd = click_app.get_command(group_ctx, command)  # type: ignore[attr-defined]
    return cmd.make_context(command, args).params


def test_several_values_after_one_flag() -> None:
    one = _params("reproduce", ["--groups", "100-0-0-0", "300-2-2-5", "--seed", "3"])
    repeated = _params("reproduce", ["--groups", "100-0-0-0", "--groups", "300-2-2-5"])
    assert one["groups"] == repeated["groups"] == ["100-0-0-0", "300-2-2-5"]
    assert one["seed"] == 3
    assert _params("reproduce", ["--groups=100-0-0-0", "300-2-2-5"])["groups"] == one["groups"]
    data = _params("calibrate", ["--data", "a.csv", "b.csv", "--out", "p.json", "--label", "x"])
    assert [str(p) for p in data["data"]] == ["a.csv", "b.csv"] and data["label"] == ["x"]
    assert expand_repeated(["--g", "a", "--", "b"], {"--g"}) == ["--g", "a", "--", "b"]
    assert expand_repeated(["--g", "-1", "x"], {"--g"}) == ["--g", "-1", "--g", "x"]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_shows_clean_flags(command: str) -> None:
    res = CliRunner().invoke(app, [command, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    assert "--no-no-" not in res.stdout and "<bool>" not in res.stdout
    assert "list[" not in res.stdout


def test_units_and_frame_need_data_files() -> None:
    res = CliRunner().invoke(app, ["validate", "--units", "mm"], env={"COLUMNS": "200"})
    assert res.exit_code != 0 and "give --data too" in res.output
