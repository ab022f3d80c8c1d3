"""The real-world study over seeds: the summary's means and intervals are those of the seeds'
results, the pooled paired test is the one of the joined test strokes, and bad folder sets are
refused; ``spinback realworld --seeds`` writes one study per seed and the summary."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.realworld_seeds import seeds_markdown, summarize_seeds
from spinback.experiments.realworld_stats import paired_comparison

POLICIES = ("traditional", "drl-sim", "drl-finetuned", "fit", "fit-racket")


def _errors(success: np.ndarray, rng: np.random.Generator) -> EpisodeErrors:
    n = success.size
    landing = np.where(success[:, None], rng.normal(0.0, 0.15, (n, 2)), 0.0)
    return EpisodeErrors(
        success=success,
        failure=np.where(success, 0, 2).astype(np.int8),
        landing_error=landing,
        net_height_error=np.zeros(n),
        reward=success.astype(float),
        spin_error=None,
    )


def _study(folder, seed: int, rates: dict[str, float], n: int = 200) -> dict[str, EpisodeErrors]:
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True)
    base = rng.random(n)
    errors = {p: _errors(base < r, rng) for p, r in rates.items()}
    results = []
    for p, e in errors.items():
        e.save(folder / f"errors_{p}.npz")
        dist = np.linalg.norm(e.landing_error, axis=1)
        results.append(
            {
                "policy": p,
                "eta": float(e.success.mean()),
                "within_0_2_m": float((e.success & (dist <= 0.2)).mean()),
            }
        )
    run = {
        "seed": seed,
        "test_strokes": n,
        "lab": {"lead": 0.15},
        "world_file": "w.json",
        "chosen_round": {"strokes": 50, "stage": "racket"},
        "wall_time_s": 1.0,
    }
    (folder / "results.json").write_text(json.dumps({"run": run, "results": results}))
    return errors


def test_summary_is_the_seeds_means_and_the_pooled_test(tmp_path) -> None:
    rates = [
        {
            "traditional": 0.6,
            "drl-sim": 0.90,
            "drl-finetuned": 0.97,
            "fit": 0.9,
            "fit-racket": 0.96,
        },
        {
            "traditional": 0.6,
            "drl-sim": 0.92,
            "drl-finetuned": 0.96,
            "fit": 0.91,
            "fit-racket": 0.95,
        },
        {
            "traditional": 0.7,
            "drl-sim": 0.91,
            "drl-finetuned": 0.98,
            "fit": 0.9,
            "fit-racket": 0.96,
        },
    ]
    folders = [tmp_path / f"seed-{k}" for k in range(3)]
    all_errors = [_study(f, k, r) for k, (f, r) in enumerate(zip(folders, rates, strict=True))]
    summary = summarize_seeds(folders)
    assert summary["seeds"] == [0, 1, 2] and list(summary["policies"]) == list(POLICIES)
    etas = [float(e["drl-finetuned"].success.mean()) for e in all_errors]
    s = summary["policies"]["drl-finetuned"]["eta"]
    assert s["mean"] == pytest.approx(np.mean(etas))
    half = 4.302653 * np.std(etas, ddof=1) / math.sqrt(3)  # t(0.975, 2 dof)
    assert s["ci"] == pytest.approx([np.mean(etas) - half, np.mean(etas) + half], rel=1e-5)
    pooled = paired_comparison(
        np.concatenate([e["drl-finetuned"].success for e in all_errors]),
        np.concatenate([e["drl-sim"].success for e in all_errors]),
    )
    assert summary["comparisons"]["drl-finetuned vs drl-sim"] == pooled
    assert pooled["a_better"] and summary["target"]["met"]
    text = seeds_markdown(summary)
    assert f"{100 * np.mean(etas):.1f} %" in text and "**Met.**" in text
    assert "streaming, lead 150 ms" in text


def test_bad_folder_sets_are_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="at least one"):
        summarize_seeds([])
    with pytest.raises(ValueError, match=r"no results\.json"):
        summarize_seeds([tmp_path])
    rates = {"drl-sim": 0.9, "drl-finetuned": 0.9, "fit": 0.9}
    _study(tmp_path / "a", 3, rates)
    _study(tmp_path / "b", 3, rates)
    with pytest.raises(ValueError, match="repeat a seed"):
        summarize_seeds([tmp_path / "a", tmp_path / "b"])


def test_realworld_seeds_and_seed_together_are_refused(tmp_path) -> None:
    res = CliRunner().invoke(
        app, ["realworld", "--seeds", "0", "1", "--seed", "3", "--out", str(tmp_path / "x")]
    )
    assert res.exit_code != 0 and "not both" in res.output
    res = CliRunner().invoke(app, ["realworld", "--seeds", "1", "1", "--out", str(tmp_path / "y")])
    assert res.exit_code != 0 and "repeats a seed" in res.output


@pytest.mark.slow
def test_realworld_seeds_writes_each_study_and_the_summary(tmp_path) -> None:
    from tests.tiny import TINY_TRAIN

    train_cfg = tmp_path / "train.json"
    train_cfg.write_text(json.dumps(TINY_TRAIN))
    out = tmp_path / "study"
    args = ["realworld", "--seeds", "0", "1", "--out", str(out), "--strokes", "20"]
    args += ["--stroke-batch", "10", "--validation-strokes", "20", "--test-strokes", "30"]
    args += ["--episodes", "200", "--train-config", str(train_cfg), "--calibration-serves", "12"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"] == [0, 1]
    for k in (0, 1):
        data = json.loads((out / f"seed-{k}" / "results.json").read_text())
        assert data["run"]["seed"] == k
        by = {r["policy"]: r["eta"] for r in data["results"]}
        assert summary["policies"]["drl-sim"]["eta_per_seed"][k] == by["drl-sim"]
    assert "over seeds" in (out / "summary.md").read_text()
