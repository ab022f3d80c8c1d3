"""Seed sweeps: the seeds' syntax, the interval over seeds, and tiny sweeps on a process pool
and on a local Ray (same cells, same numbers), resumed without running a cell again."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.experiments.sweep import (
    SweepConfig,
    aggregate,
    parse_seeds,
    resolve_backend,
    run_sweep,
)
from tests.tiny import TINY_TRAIN

HAS_RAY = importlib.util.find_spec("ray") is not None
GROUP = "100-0-0-0"


def test_seeds_ranges_lists_and_bad_values() -> None:
    assert parse_seeds(["0-3"]) == (0, 1, 2, 3)
    assert parse_seeds(["2,0-1", "7", "1"]) == (2, 0, 1, 7)
    for bad in (["3-1"], ["a"], ["-1"], ["1.5"], [""]):
        with pytest.raises(ValueError, match="seed"):
            parse_seeds(bad)


def test_config_refuses_bad_cells() -> None:
    with pytest.raises(ValueError, match="seed"):
        SweepConfig(groups=(GROUP,), seeds=(-1,))
    with pytest.raises(ValueError, match="group"):
        SweepConfig(groups=(), seeds=(0,))
    with pytest.raises(ValueError, match="may not set"):
        SweepConfig(groups=(GROUP,), train_overrides={"seed": 3})
    assert SweepConfig(groups=(GROUP, GROUP), seeds=(1, 1, 0)).seeds == (1, 0)


def test_backends() -> None:
    assert resolve_backend("auto", None) == ("ray" if HAS_RAY else "process")
    assert resolve_backend("serial", None) == "serial"
    with pytest.raises(ValueError, match="ray backend"):
        resolve_backend("process", "auto")
    with pytest.raises(ValueError, match="backend must be"):
        resolve_backend("spark", None)


def _cells(values: dict[int, tuple[float, float | None]]) -> list[dict]:
    return [
        {
            "group": GROUP,
            "seed": s,
            "results": [{"policy": "fit", "eta": eta, "landing_error_median_m": median}],
        }
        for s, (eta, median) in values.items()
    ]


def test_the_interval_covers_the_true_mean_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(3)
    trials, covered = 2000, 0
    for _ in range(trials):
        x = rng.normal(0.6, 0.1, size=5)
        row = aggregate(_cells({s: (float(v), 0.01) for s, v in enumerate(x)}), ["fit"])[0]
        covered += abs(row["eta_mean"] - 0.6) <= row["eta_ci95"]
    assert 0.93 <= covered / trials <= 0.97


def test_aggregate_leaves_out_missing_medians_and_one_seed_has_no_interval() -> None:
    rows = aggregate(_cells({0: (0.5, 0.02), 1: (0.0, None), 2: (0.7, 0.04)}), ["drl", "fit"])
    assert [r["policy"] for r in rows] == ["fit"]  # no drl results: no row
    row = rows[0]
    assert row["seeds"] == [0, 1, 2] and row["landing_error_median_m_values"][1] is None
    assert row["landing_error_median_m_mean"] == pytest.approx(0.03)
    assert row["eta_mean"] == pytest.approx(0.4)
    one = aggregate(_cells({4: (0.5, 0.02)}), ["fit"])[0]
    assert one["eta_mean"] == 0.5 and one["eta_ci95"] is None


def _tiny(tmp_path, backend: str) -> tuple:
    cfg = tmp_path / "train.json"
    cfg.write_text(json.dumps(TINY_TRAIN))
    out = tmp_path / "sweep"
    args = ["sweep", "--out", str(out), "--groups", GROUP, "--seeds", "0-1", "--episodes", "200"]
    args += ["--test-episodes", "40", "--train-config", str(cfg), "--backend", backend]
    args += ["--workers", "2"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return out, json.loads((out / "results.json").read_text()), args


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory):
    return _tiny(tmp_path_factory.mktemp("pool"), "process")


def test_a_tiny_sweep_on_the_process_pool(pool_sweep) -> None:
    out, data, _ = pool_sweep
    assert data["run"]["backend"] == "process" and data["run"]["cells_run"] == 2
    rows = data["aggregate"]
    assert [r["policy"] for r in rows] == ["drl", "traditional", "fit", "oracle"]
    for r in rows:
        assert r["group"] == GROUP and r["seeds"] == [0, 1]
        assert len(r["eta_values"]) == 2 and 0.0 <= r["eta_mean"] <= 1.0
        assert r["eta_mean"] == pytest.approx(np.mean(r["eta_values"]))
    # Each cell is the study of its seed: its rows are those of the cell's own results.json.
    for cell in data["cells"]:
        study = json.loads(
            (out / "cells" / GROUP / f"seed-{cell['seed']}" / "study" / "results.json").read_text()
        )
        assert cell["results"] == study["results"]
        assert {r["seed"] for r in cell["results"]} == {cell["seed"]}
    report = (out / "report.md").read_text()
    oracle = rows[-1]
    assert f"{100 * oracle['eta_mean']:.1f}" in report
    assert (out / "figures" / "sweep.png").stat().st_size > 5000


def test_a_finished_sweep_resumes_without_running_a_cell(pool_sweep) -> None:
    out, data, args = pool_sweep
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    again = json.loads((out / "results.json").read_text())
    assert again["run"]["cells_run"] == 0 and again["aggregate"] == data["aggregate"]
    other = [a if a != "200" else "300" for a in args]  # other cell settings: refused
    res = CliRunner().invoke(app, other)
    assert res.exit_code == 2 and "other settings" in res.output


def test_serial_backend_gives_the_cell_of_the_pool(pool_sweep, tmp_path) -> None:
    _, data, _ = pool_sweep
    config = SweepConfig(
        groups=(GROUP,), seeds=(1,), episodes=200, test_episodes=40, train_overrides=TINY_TRAIN
    )
    rows = run_sweep(tmp_path / "one", config, backend="serial")
    assert [r["eta_values"][0] for r in rows] == [r["eta_values"][1] for r in data["aggregate"]]


@pytest.mark.skipif(not HAS_RAY, reason="Ray is not installed (pip install 'spinback[sweep]')")
def test_a_tiny_sweep_on_local_ray_gives_the_pools_numbers(pool_sweep, tmp_path) -> None:
    _, pool, _ = pool_sweep
    _, data, _ = _tiny(tmp_path, "ray")
    assert data["run"]["backend"] == "ray" and data["run"]["cells_run"] == 2
    assert data["aggregate"] == pool["aggregate"]


def test_a_failed_cell_keeps_the_others_and_a_rerun_runs_only_it(tmp_path, monkeypatch) -> None:
    from spinback.experiments import sweep

    calls: list[int] = []

    def fake(out, group, seed, config, params):
        calls.append(seed)
        if seed == 1 and len(calls) < 4:
            raise ValueError("cell 1 broke")
        eta = 0.1 * (seed + 1)
        row = {"policy": "drl", "eta": eta, "landing_error_median_m": 0.05}
        return {"group": group, "seed": seed, "results": [row], "training_time_s": {}}

    monkeypatch.setattr(sweep, "run_cell", fake)
    config = SweepConfig(groups=(GROUP,), seeds=(0, 1, 2))
    with pytest.raises(ValueError, match="cell 1 broke"):
        run_sweep(tmp_path, config, backend="serial")
    assert sorted(p.name for p in (tmp_path / "cells" / GROUP).glob("*.json")) == [
        "seed-0.json",
        "seed-2.json",
    ]
    rows = run_sweep(tmp_path, config, backend="serial")
    assert calls == [0, 1, 2, 1]
    (row,) = rows
    assert row["seeds"] == [0, 1, 2] and row["eta_mean"] == pytest.approx(0.2)


def test_the_command_refuses_bad_seeds_and_backends(tmp_path) -> None:
    out = str(tmp_path / "s")
    res = CliRunner().invoke(app, ["sweep", "--out", out, "--groups", GROUP, "--seeds", "3-1"])
    assert res.exit_code == 2 and "runs backwards" in res.output
    res = CliRunner().invoke(app, ["sweep", "--out", out, "--groups", GROUP, "--backend", "spark"])
    assert res.exit_code == 2 and "backend must be" in res.output
    assert not (tmp_path / "s" / "cells").exists()
