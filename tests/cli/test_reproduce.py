"""A tiny ``spinback reproduce`` through the CLI runner: schema, report numbers, figures, resume."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from spinback.cli.main import app
from tests.cli.test_evaluate import KEYS
from tests.tiny import TINY_TRAIN


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    cfg = out / "train.json"
    cfg.write_text(json.dumps(TINY_TRAIN))
    args = [
        "reproduce",
        "--out",
        str(out / "run"),
        "--episodes",
        "200",
        "--test-episodes",
        "60",
        "--groups",
        "100-0-0-0",
        "--groups",
        "300-1-1-3",
        "--train-config",
        str(cfg),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return out / "run", args


def test_results_json_schema(study) -> None:
    run_dir, _ = study
    data = json.loads((run_dir / "results.json").read_text())
    assert {"command", "seed", "episodes", "test_episodes", "wall_time_s", "versions"} <= set(
        data["run"]
    )
    rows = data["results"]
    assert {(r["group"], r["policy"]) for r in rows} == {
        (g, p) for g in ("100-0-0-0", "300-1-1-3") for p in ("drl", "traditional", "fit", "oracle")
    }
    for r in rows:
        assert set(r) == KEYS and r["episodes"] == 60
        assert 0.0 <= r["eta"] <= 1.0


def test_report_holds_the_numbers_and_figures_exist(study) -> None:
    run_dir, _ = study
    rows = json.loads((run_dir / "results.json").read_text())["results"]
    report = (run_dir / "report.md").read_text()
    for r in rows:
        if r["policy"] == "oracle":
            assert f"{100 * r['eta']:.1f} %" in report
    figures = sorted((run_dir / "figures").glob("*.png"))
    assert len(figures) == 3
    for f in figures:
        assert f.stat().st_size > 5000 and f.name in report


def test_second_run_does_not_retrain(study) -> None:
    run_dir, args = study
    before = {p: p.stat().st_mtime_ns for p in run_dir.glob("groups/*/train/*.pt")}
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "done earlier" in res.output
    after = {p: p.stat().st_mtime_ns for p in run_dir.glob("groups/*/train/*.pt")}
    assert before and before == after


def test_other_settings_on_the_same_folder_are_refused(study) -> None:
    _, args = study
    changed = [*args]
    changed[changed.index("--test-episodes") + 1] = "61"
    res = CliRunner().invoke(app, changed)
    assert res.exit_code != 0 and "other settings" in res.output
