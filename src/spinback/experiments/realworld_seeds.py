"""The real-world study over seeds: mean ± 95 % interval per policy, paired tests pooled.

Each seed is one study folder (:func:`spinback.experiments.realworld.run_realworld`: its own
calibration, pre-training, fine-tuning strokes, validation and test strokes). Over the seeds:

* per policy, η and the share within 0.2 m of the target: mean, std and 95 % t-interval over
  the seeds (:func:`spinback.experiments.realworld_stats.seed_summary`);
* paired comparisons, pooled: every seed's test strokes joined, each stroke paired with the same
  stroke of the other policy (McNemar's exact test, :func:`~spinback.experiments.
  realworld_stats.paired_comparison`);
* the target over the seeds: mean final η ≥ the target, the pooled paired comparison with the
  pre-trained policy significant, the mean above ``fit``'s.

Reads only the folders' ``results.json`` and ``errors_<policy>.npz``; writes nothing itself
(:func:`seeds_markdown` is the summary's text).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.realworld import within
from spinback.experiments.realworld_report import POLICIES, TARGET_ETA, TARGET_STROKES
from spinback.experiments.realworld_stats import paired_comparison, seed_summary

__all__ = ["PAIRS", "seeds_markdown", "summarize_seeds"]

#: The pooled paired comparisons (a, b) and on what: η, or landing within 0.2 m.
PAIRS = (
    ("drl-finetuned", "drl-sim", "eta"),
    ("drl-finetuned", "fit", "eta"),
    ("drl-finetuned", "fit-racket", "eta"),
    ("fit-racket", "fit", "eta"),
    ("drl-finetuned", "drl-sim", "within_0_2_m"),
    ("drl-parabolic", "traditional", "eta"),
)


def summarize_seeds(folders: Sequence[str | Path]) -> dict[str, Any]:
    """The summary of finished study folders, one per seed (module docstring).

    Raises:
        ValueError: no folder, a folder without results, or two folders of one seed.
    """
    if not folders:
        raise ValueError("summarize_seeds needs at least one study folder")
    runs, seeds = [], []
    for folder in map(Path, folders):
        path = folder / "results.json"
        if not path.is_file():
            raise ValueError(f"{folder}: no results.json (the study has not finished)")
        data = json.loads(path.read_text())
        runs.append((folder, data))
        seeds.append(int(data["run"]["seed"]))
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"the folders repeat a seed: {seeds}")
    by_policy: dict[str, dict[str, list[float]]] = {}
    for _, data in runs:
        for r in data["results"]:
            entry = by_policy.setdefault(r["policy"], {"eta": [], "within_0_2_m": []})
            entry["eta"].append(float(r["eta"]))
            entry["within_0_2_m"].append(float(r["within_0_2_m"]))
    everywhere = [p for p, v in by_policy.items() if len(v["eta"]) == len(runs)]
    order = [p for p in POLICIES if p in everywhere] + sorted(set(everywhere) - set(POLICIES))
    policies: dict[str, dict[str, Any]] = {
        p: {
            "eta": seed_summary(by_policy[p]["eta"]),
            "within_0_2_m": seed_summary(by_policy[p]["within_0_2_m"]),
            "eta_per_seed": by_policy[p]["eta"],
        }
        for p in order
    }
    paired = {p for a, b, _ in PAIRS if a in policies and b in policies for p in (a, b)}
    errors = {
        (folder, p): EpisodeErrors.load(folder / f"errors_{p}.npz")
        for folder, _ in runs
        for p in sorted(paired)
    }
    comparisons: dict[str, Any] = {}
    for a, b, what in PAIRS:
        if a not in policies or b not in policies:
            continue
        xs, ys = [], []
        for folder, _ in runs:
            ea, eb = errors[folder, a], errors[folder, b]
            xs.append(ea.success if what == "eta" else within(ea))
            ys.append(eb.success if what == "eta" else within(eb))
        key = f"{a} vs {b}" if what == "eta" else f"within 0.2 m: {a} vs {b}"
        comparisons[key] = paired_comparison(np.concatenate(xs), np.concatenate(ys))
    final = policies.get("drl-finetuned")
    versus = comparisons.get("drl-finetuned vs drl-sim")
    strokes = [int(data["run"]["chosen_round"]["strokes"]) for _, data in runs]
    target: dict[str, Any] | None = None
    if final is not None and "fit" in policies:
        checks = {
            "eta_reached": final["eta"]["mean"] >= TARGET_ETA,
            "within_strokes": max(strokes) <= TARGET_STROKES,
            "above_pretrained": bool(versus and versus["a_better"]),
            "above_fit": final["eta"]["mean"] > policies["fit"]["eta"]["mean"],
        }
        target = {"eta": TARGET_ETA, "strokes": TARGET_STROKES, **checks}
        target["met"] = all(checks.values())
    first = runs[0][1]["run"]
    return {
        "seeds": seeds,
        "folders": [str(f) for f, _ in runs],
        "test_strokes_per_seed": [int(d["run"]["test_strokes"]) for _, d in runs],
        "lead_s": (first.get("lab") or {}).get("lead"),
        "world_file": first.get("world_file"),
        "chosen_strokes": strokes,
        "chosen_stages": [d["run"]["chosen_round"].get("stage") for _, d in runs],
        "policies": policies,
        "comparisons": comparisons,
        "target": target,
        "wall_time_s": [d["run"].get("wall_time_s") for _, d in runs],
    }


def _pct_ci(s: Mapping[str, Any]) -> str:
    if s["ci"] is None:
        return f"{100 * s['mean']:.1f} %"
    return f"{100 * s['mean']:.1f} % [{100 * s['ci'][0]:.1f}, {100 * s['ci'][1]:.1f}]"


def seeds_markdown(summary: Mapping[str, Any]) -> str:
    """The summary as markdown, every number from it."""
    seeds = summary["seeds"]
    lead = summary["lead_s"]
    window = "the paper's first frames" if lead is None else f"streaming, lead {1e3 * lead:g} ms"
    lines = [
        "# spinback: the real-robot study over seeds",
        "",
        f"Seeds {', '.join(map(str, seeds))} ({len(seeds)} studies, "
        f"{', '.join(map(str, summary['test_strokes_per_seed']))} test strokes); camera window: "
        f"{window}; world: {Path(summary['world_file'] or 'given as an object').name}. "
        "Mean over the seeds with its 95 % t-interval; paired comparisons pool every seed's "
        "test strokes (McNemar's exact test).",
        "",
        "| policy | η | within 0.2 m | η per seed |",
        "|---|---|---|---|",
    ]
    for p, s in summary["policies"].items():
        per_seed = " / ".join(f"{100 * x:.1f}" for x in s["eta_per_seed"])
        lines.append(f"| {p} | {_pct_ci(s['eta'])} | {_pct_ci(s['within_0_2_m'])} | {per_seed} |")
    lines += ["", "## Paired comparisons (all seeds' test strokes)", ""]
    lines += ["| comparison | a − b [95 % CI] | a only / b only | p | a better |"]
    lines += ["|---|---|---|---|---|"]
    for key, c in summary["comparisons"].items():
        lo, hi = c["difference_ci"]
        lines.append(
            f"| {key} | {100 * c['difference']:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] points "
            f"| {c['a_only']} / {c['b_only']} | {c['p_value']:.2g} | "
            f"{'yes' if c['a_better'] else 'no'} |"
        )
    chosen = ", ".join(
        f"{n} ({stage})"
        for n, stage in zip(summary["chosen_strokes"], summary["chosen_stages"], strict=True)
    )
    lines += ["", f"Rounds chosen on validation, strokes (stage) per seed: {chosen}."]
    target = summary.get("target")
    if target:
        lines += [
            "",
            f"## Target: mean final η ≥ {100 * target['eta']:.0f} % within {target['strokes']} "
            "strokes, significantly above drl-sim (pooled) and above fit",
            "",
            f"**{'Met' if target['met'] else 'Not met'}.** η ≥ target: "
            f"{'yes' if target['eta_reached'] else 'no'}; within the strokes: "
            f"{'yes' if target['within_strokes'] else 'no'}; significantly above drl-sim: "
            f"{'yes' if target['above_pretrained'] else 'no'}; above fit: "
            f"{'yes' if target['above_fit'] else 'no'}.",
        ]
    return "\n".join(lines) + "\n"
