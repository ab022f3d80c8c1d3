"""A tiny ``spinback reproduce`` through the CLI runner: schema, report numbers, figures, resume."""

from __future__ import annotations

import json
import math
import shutil

import pytest
from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.cli.reproduce import _seed_list
from spinback.experiments.metrics import FAILURE_NAMES
from spinback.experiments.reproduce import POLICIES
from spinback.experiments.stats import mean_ci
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
        "--jobs",
        "2",
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return out / "run", args


def test_the_numbers_do_not_depend_on_the_worker_processes(study, tmp_path) -> None:
    """The fixture's study ran its parts in 2 workers; in one process it is the same study."""
    run_dir, args = study
    serial = tmp_path / "serial"
    changed = [*args]
    changed[changed.index("--out") + 1] = str(serial)
    changed[changed.index("--jobs") + 1] = "1"
    res = CliRunner().invoke(app, changed)
    assert res.exit_code == 0, res.output
    a, b = (json.loads((d / "results.json").read_text()) for d in (run_dir, serial))
    for key in ("results", "paper_setup", "streaming", "lead_curve", "seed_summary"):
        assert a[key] == b[key], key
    assert a["paired_tests"] == b["paired_tests"]
    # The figures too: drawn in spawned processes with 2 jobs, in this one with 1.
    pngs = sorted(p.name for p in (run_dir / "figures").glob("*.png"))
    assert pngs == sorted(p.name for p in (serial / "figures").glob("*.png"))
    assert len(pngs) == 4
    for name in pngs:
        assert (run_dir / "figures" / name).read_bytes() == (serial / "figures" / name).read_bytes()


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
    assert data["run"]["seeds"] == [0] and data["run"]["seed"] == 0
    paper = data["paper_setup"]
    assert {(r["group"], r["policy"]) for r in paper} == {(r["group"], r["policy"]) for r in rows}
    assert all(set(r) == KEYS for r in paper)
    # The traditional policy already plans like the paper: one evaluation serves both set-ups.
    trad = [r for r in rows if r["policy"] == "traditional"]
    assert trad == [r for r in paper if r["policy"] == "traditional"]
    assert data["run"]["setups"]["paper"]["planners"] == dict.fromkeys(POLICIES, "parabolic")
    assert data["run"]["setups"]["spinback"]["planners"]["fit"] == "aerodynamic"
    assert set(data["run"]["paper_setup_training_time_s"]) == {"100-0-0-0", "300-1-1-3"}
    tests = data["paired_tests"]
    assert {(t["setup"], t["group"], t["a"], t["b"]) for t in tests} == {
        (s, g, "drl", b)
        for s in ("spinback", "paper")
        for g in ("100-0-0-0", "300-1-1-3")
        for b in ("fit", "traditional")
    } | {("streaming", g, "drl", "stream-fit") for g in ("100-0-0-0", "300-1-1-3")}
    # One seed: each summary row is that seed's number, without an interval.
    by = {(r["group"], r["policy"]): r for r in rows}
    for r in data["seed_summary"]:
        if r["setup"] == "spinback":
            assert r["eta_mean"] == by[r["group"], r["policy"]]["eta"] and r["eta_ci95"] is None


def test_report_holds_the_numbers_and_figures_exist(study) -> None:
    run_dir, _ = study
    rows = json.loads((run_dir / "results.json").read_text())["results"]
    report = (run_dir / "report.md").read_text()
    for r in rows:
        if r["policy"] == "oracle":
            assert f"{100 * r['eta']:.1f} %" in report
    figures = sorted((run_dir / "figures").glob("*.png"))
    assert len(figures) == 4
    for f in figures:
        assert f.stat().st_size > 5000 and f.name in report


def _tables(report: str) -> dict[str, list[dict[str, str]]]:
    """The report's markdown tables, each row as column header → cell, by section heading (a
    second table under one heading is keyed ``heading #2``)."""
    tables: dict[str, list[list[str]]] = {}
    heading, key, in_table = "", "", False
    for line in report.splitlines():
        if line.startswith("## "):
            heading, key = line[3:], line[3:]
        is_row = line.startswith("|")
        if is_row and not in_table and key in tables:
            key = f"{heading} #2"
        if is_row and not line.startswith("|---"):
            tables.setdefault(key, []).append([c.strip() for c in line.strip("|").split("|")])
        in_table = is_row
    return {h: [dict(zip(t[0], r, strict=True)) for r in t[1:]] for h, t in tables.items()}


def _table(tables: dict[str, list[dict[str, str]]], heading: str) -> list[dict[str, str]]:
    (name,) = [h for h in tables if h.startswith(heading) and "#" not in h]
    return tables[name]


def _mm(x: float | None) -> str:
    return "—" if x is None else f"{1e3 * x:.0f}"


def test_report_cells_are_the_results(study) -> None:
    """Every drl / traditional / fit cell of the four tables is results.json's number, in the
    row of its group (and policy) and the column of its policy (or quantity)."""
    run_dir, _ = study
    rows = json.loads((run_dir / "results.json").read_text())["results"]
    tables = _tables((run_dir / "report.md").read_text())
    eta = {r["group"]: r for r in _table(tables, "η")}
    landing = {(r["group"], r["policy"]): r for r in _table(tables, "Landing-error")}
    spin = {r["group"]: r for r in _table(tables, "Spin-estimation error")}
    failures = {r["group"]: r for r in _table(tables, "Failures")}
    assert set(eta) == set(spin) == set(failures) == {"100-0-0-0", "300-1-1-3"}
    checked = 0
    for r in rows:
        g, p = r["group"], r["policy"]
        if p not in ("drl", "traditional", "fit"):
            continue
        assert eta[g][p] == f"{100 * r['eta']:.1f} %", (g, p)
        mean = r["landing_error_mean_m"] or [None, None]
        std = r["landing_error_std_m"] or [None, None]
        assert landing[g, p]["landing mean x / y"] == f"{_mm(mean[0])} / {_mm(mean[1])}"
        assert landing[g, p]["landing std x / y"] == f"{_mm(std[0])} / {_mm(std[1])}"
        assert landing[g, p]["landing median dist"] == _mm(r["landing_error_median_m"])
        assert landing[g, p]["net-height mean / std"] == (
            f"{_mm(r['net_height_error_mean_m'])} / {_mm(r['net_height_error_std_m'])}"
        )
        spin_std = r["spin_error_std_rad_s"]
        assert spin[g][p] == (
            "—" if spin_std is None else " / ".join(f"{v:.0f}" for v in spin_std)
        ), (g, p)
        assert failures[g][p] == " / ".join(str(r["failures"][k]) for k in FAILURE_NAMES)
        checked += 1
    assert checked == 6


def test_streaming_section_is_the_results(study) -> None:
    """The streaming rows and the lead curve are in results.json and in the report, cell for
    cell; stream-fit beats fit's paper-window landing precision in the noisy group."""
    run_dir, _ = study
    data = json.loads((run_dir / "results.json").read_text())
    stream = data["streaming"]
    assert {(r["group"], r["policy"]) for r in stream} == {
        (g, p) for g in ("100-0-0-0", "300-1-1-3") for p in ("drl", "stream-fit", "oracle")
    }
    assert all(r["lead_s"] == 0.15 and r["episodes"] == 60 for r in stream)
    # The streaming learner trains half the study's 200 episodes (StudyConfig.stream_episodes).
    assert data["run"]["stream_episodes"] == 100
    for group in ("100-0-0-0", "300-1-1-3"):
        log = run_dir / "seed-0" / "groups" / group / "stream" / "train" / "log.csv"
        assert log.read_text().splitlines()[-1].split(",")[0] == "100"
    report = (run_dir / "report.md").read_text()
    assert "The streaming drl trained for 100 episodes on this window." in report
    tables = _tables(report)
    rows = {(r["group"], r["policy"]): r for r in _table(tables, "Streaming")}
    for r in stream:
        cell = rows[r["group"], r["policy"]]
        assert cell["η"] == f"{100 * r['eta']:.1f} %"
        assert cell["median landing error, mm"] == f"{1e3 * r['landing_error_median_all_m']:.1f}"
    assert [r["lead_s"] for r in data["lead_curve"]] == [0.05, 0.1, 0.15, 0.2, 0.3, 0.4]
    fit = {r["group"]: r for r in data["results"] if r["policy"] == "fit"}["300-1-1-3"]
    sfit = {r["group"]: r for r in stream if r["policy"] == "stream-fit"}["300-1-1-3"]
    assert sfit["landing_error_median_all_m"] < 0.2 * fit["landing_error_median_all_m"]


def test_second_run_does_not_retrain(study) -> None:
    run_dir, args = study
    before = {p: p.stat().st_mtime_ns for p in run_dir.rglob("train/*.pt")}
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "done earlier" in res.output
    after = {p: p.stat().st_mtime_ns for p in run_dir.rglob("train/*.pt")}
    assert before and before == after
    assert {p.relative_to(run_dir).parts[:4] for p in before} == {
        ("seed-0", "groups", g, part)
        for g in ("100-0-0-0", "300-1-1-3")
        for part in ("train", "paper", "stream")
    }


def test_other_settings_on_the_same_folder_are_refused(study) -> None:
    _, args = study
    changed = [*args]
    changed[changed.index("--test-episodes") + 1] = "61"
    res = CliRunner().invoke(app, changed)
    assert res.exit_code != 0 and "other settings" in res.output


def test_a_bad_paper_setup_encoder_is_refused_by_name(tmp_path) -> None:
    args = ["reproduce", "--out", str(tmp_path / "run"), "--paper-setup-encoder", "lstm"]
    res = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    assert res.exit_code == 2 and "paper_setup_encoder must be 'physics' or 'paper'" in res.output
    assert "'lstm'" in res.output and not (tmp_path / "run").exists()


def test_the_paired_sentences_are_the_paired_tests(study) -> None:
    """Each paired test's p-values are in the report, in the line of its group."""
    run_dir, _ = study
    tests = json.loads((run_dir / "results.json").read_text())["paired_tests"]
    report = (run_dir / "report.md").read_text()
    spinback, paper = report.split("## The paper's set-up, side by side")
    for t in tests:
        text = spinback if t["setup"] == "spinback" else paper
        lines = [
            line
            for line in text.splitlines()
            if line.startswith(f"- {t['group']}: ") and f" {t['b']} " in line.replace(";", " ")
        ]
        assert lines, t
        p = t["success"]["p"]
        shown = "p < 0.0001" if p < 1e-4 else f"p = {p:.2g}"
        assert any(f"exact McNemar {shown}" in line for line in lines)
        verdict = "do not differ in returns" if not t["success"]["differ"] else "returns more"
        assert any(verdict in line for line in lines)


def test_the_paper_setup_table_is_there(study) -> None:
    run_dir, _ = study
    report = (run_dir / "report.md").read_text()
    tables = _tables(report)
    rows = {(r["group"], r["set-up"]): r for r in tables["The paper's set-up, side by side"]}
    assert rows["300-1-1-3", "paper"]["paper (DRL)"] == "83.3 %"
    assert rows["300-1-1-3", "spinback"]["paper (DRL)"] == "—"
    paper = json.loads((run_dir / "results.json").read_text())["paper_setup"]
    for r in paper:
        assert rows[r["group"], "paper"][r["policy"]] == f"{100 * r['eta']:.1f} %"
    assert 'trained with planner = "parabolic"' in report


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    out = tmp_path_factory.mktemp("seeds")
    cfg = out / "train.json"
    cfg.write_text(json.dumps(TINY_TRAIN))
    args = [
        "reproduce",
        "--out",
        str(out / "run"),
        "--episodes",
        "200",
        "--test-episodes",
        "40",
        "--groups",
        "100-0-0-0",
        "--seeds",
        "0",
        "1",
        "--no-paper-setup",
        "--train-config",
        str(cfg),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return out / "run", args


def test_two_seeds_give_their_mean_and_interval(two_seeds) -> None:
    run_dir, _ = two_seeds
    data = json.loads((run_dir / "results.json").read_text())
    assert data["run"]["seeds"] == [0, 1] and data["paper_setup"] == []
    rows = data["results"]
    assert sorted({r["seed"] for r in rows}) == [0, 1] and len(rows) == 2 * len(POLICIES)
    for s in data["seed_summary"]:
        if s["setup"] != "spinback":
            continue  # the streaming section's rows: test_the_streaming_section_runs_per_seed
        etas = [r["eta"] for r in rows if r["policy"] == s["policy"]]
        mean, half = mean_ci(etas)
        assert s["seeds"] == [0, 1] and s["eta_mean"] == pytest.approx(mean)
        assert s["eta_ci95"] == pytest.approx(half) and math.isfinite(s["eta_ci95"])
        within = [r["landing_within_m"]["0.2"] for r in rows if r["policy"] == s["policy"]]
        assert s["landing_within_0.2_m_ci95"] == pytest.approx(mean_ci(within)[1])
    # The two seeds are two studies: other balls, another DRL policy.
    oracle = [r for r in rows if r["policy"] == "oracle"]
    assert oracle[0]["landing_error_median_all_m"] != oracle[1]["landing_error_median_all_m"]
    report = (run_dir / "report.md").read_text()
    summary = _table(_tables(report), "Over the seeds")
    fit = next(r for r in data["seed_summary"] if r["policy"] == "fit")
    (cell,) = [r["η"] for r in summary if r["policy"] == "fit"]
    assert cell == f"{100 * fit['eta_mean']:.1f} ± {100 * fit['eta_ci95']:.1f} %"
    assert "balls of the 2 seeds (0, 1) pooled" in report


def test_the_streaming_section_runs_per_seed(two_seeds) -> None:
    run_dir, _ = two_seeds
    data = json.loads((run_dir / "results.json").read_text())
    rows = data["streaming"]
    assert {(r["seed"], r["policy"]) for r in rows} == {
        (s, p) for s in (0, 1) for p in ("drl", "stream-fit", "oracle")
    }
    assert (run_dir / "seed-1" / "groups" / "100-0-0-0" / "stream" / "train").is_dir()
    summary = {r["policy"]: r for r in data["seed_summary"] if r["setup"] == "streaming"}
    etas = [r["eta"] for r in rows if r["policy"] == "stream-fit"]
    mean, half = mean_ci(etas)
    assert summary["stream-fit"]["seeds"] == [0, 1]
    assert summary["stream-fit"]["eta_mean"] == pytest.approx(mean)
    assert summary["stream-fit"]["eta_ci95"] == pytest.approx(half)
    (test,) = [t for t in data["paired_tests"] if t["setup"] == "streaming"]
    assert (test["a"], test["b"], test["seeds"]) == ("drl", "stream-fit", [0, 1])
    assert test["balls"] == 2 * 40
    report = (run_dir / "report.md").read_text()
    assert "### Paired tests, streaming" in report
    # The streaming table is the first seed's; the interval rows are under "Over the seeds".
    cells = [r for r in _table(_tables(report), "Over the seeds") if r["set-up"] == "streaming"]
    assert {r["policy"] for r in cells} == {"drl", "stream-fit", "oracle"}


def test_resume_skips_the_finished_seed_folders(two_seeds) -> None:
    """A study stopped after seed 0: the re-run keeps seed 0 and makes seed 1 again, the same."""
    run_dir, args = two_seeds
    before = json.loads((run_dir / "results.json").read_text())["results"]
    seed0 = {p: p.stat().st_mtime_ns for p in (run_dir / "seed-0").rglob("*.pt")}
    shutil.rmtree(run_dir / "seed-1")
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "seed 0 100-0-0-0 done earlier" in res.output
    assert {p: p.stat().st_mtime_ns for p in (run_dir / "seed-0").rglob("*.pt")} == seed0
    assert (run_dir / "seed-1" / "groups" / "100-0-0-0" / "evaluation.json").exists()
    after = json.loads((run_dir / "results.json").read_text())["results"]
    assert after == before


def test_seed_options() -> None:
    assert _seed_list(0, None, None) == ()
    assert _seed_list(0, [2, 5], None) == (2, 5)
    assert _seed_list(0, None, 3) == (0, 1, 2)
    assert _seed_list(4, None, 2) == (4, 5)
    for seed, seeds, n in ((0, [1], 2), (3, [1, 2], None)):
        with pytest.raises(ValueError):
            _seed_list(seed, seeds, n)
    res = CliRunner().invoke(app, ["reproduce", "--seeds", "1", "1", "--out", "/nonexistent/x"])
    assert res.exit_code != 0 and "differ" in res.output
