"""The report holds the numbers it is given; figures are non-empty PNGs."""

from __future__ import annotations

import numpy as np

from spinback.experiments.figures import figure_errors, figure_spin_errors, figure_training
from spinback.experiments.metrics import summarize
from spinback.experiments.report import markdown_report
from tests.experiments.test_metrics import _errors


def test_markdown_tables_hold_the_results() -> None:
    rows = [
        summarize(_errors(), policy="drl", group="100-1-1-3", seed=0),
        summarize(_errors(spin=False), policy="traditional", group="100-1-1-3", seed=0),
    ]
    text = markdown_report(rows, figures=["figures/a.png"], run={"command": "x", "seed": 0})
    assert "| 100-1-1-3 | 89.0 % | 60.0 % | 60.0 % |" in text
    assert "| 100-1-1-3 | drl | 10 / 0 | 20 / 20 |" in text
    assert "![a](figures/a.png)" in text


def test_figures_are_written(tmp_path) -> None:
    errs = {"100-0-0-0": {"drl": _errors(), "oracle": _errors(spin=False)}}
    figure_errors(errs, tmp_path / "e.png", ["drl", "oracle"])
    figure_spin_errors(errs, tmp_path / "s.png", ["drl", "oracle"])
    figure_training({"100-0-0-0": (np.arange(10), np.linspace(-1, 0.9, 10))}, tmp_path / "t.png")
    for name in ("e.png", "s.png", "t.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def _paired(a_only: int, b_only: int, setup: str = "spinback") -> dict:
    """A paired test of drl against fit on 40 balls: ``a_only`` balls only drl returns,
    ``b_only`` only fit; the rest both return, drl 1 cm farther."""
    from spinback.experiments.stats import compare
    from tests.experiments.test_stats import _errors as paired_errors

    n = 40
    a = np.ones(n, dtype=bool)
    b = np.ones(n, dtype=bool)
    a[a_only : a_only + b_only] = False
    b[:a_only] = False
    test = compare(
        [paired_errors(a, np.full(n, 0.06))],
        [paired_errors(b, np.full(n, 0.05))],
        names=("drl", "fit"),
    )
    return {"setup": setup, "group": "100-1-1-3", "seeds": [0], **test}


def test_the_paired_sentences_follow_the_numbers() -> None:
    rows = [summarize(_errors(), policy="drl", group="100-1-1-3", seed=0)]
    run = {"command": "x", "seed": 0, "seeds": [0]}
    fewer = markdown_report(rows, figures=[], run=run, paired_tests=[_paired(0, 12)])
    assert "fit returns more balls than drl (exact McNemar p = 0.00049; 0 balls" in fewer
    assert "fit lands closer to the target than drl (Wilcoxon signed-rank" in fewer
    assert "median difference drl − fit 10.0 mm over the 28 balls both returned" in fewer
    more = markdown_report(rows, figures=[], run=run, paired_tests=[_paired(12, 0)])
    assert "drl returns more balls than fit (exact McNemar p = 0.00049; 12 balls" in more
    even = markdown_report(rows, figures=[], run=run, paired_tests=[_paired(3, 4)])
    assert "drl and fit do not differ in returns (exact McNemar p = 1; 3 balls" in even
    assert "returns more balls" not in even


def test_the_paper_setup_table_sits_beside_the_papers_eta() -> None:
    from spinback.experiments.reproduce import seed_summary

    ours = [
        summarize(_errors(), policy=p, group="100-1-1-3", seed=s)
        for s in (0, 1)
        for p in ("drl", "fit")
    ]
    paper = [dict(r, eta=r["eta"] - 0.1 * r["seed"]) for r in ours]
    summary = seed_summary(ours, "spinback") + seed_summary(paper, "paper")
    setups = {
        "spinback": {
            "planners": {"drl": "aerodynamic", "fit": "aerodynamic"},
            "solvers": {"drl": "minnorm", "fit": "minnorm"},
            "drl_train_planner": "aerodynamic",
        },
        "paper": {
            "planners": {"drl": "parabolic", "fit": "parabolic"},
            "solvers": {"drl": "minnorm", "fit": "minnorm"},
            "drl_train_planner": "parabolic",
            "drl_encoder": "physics",
            "drl_actor_prior_weight": 0.0,
            "drl_residual_floor": 100.0,
        },
    }
    run = {"command": "x", "seed": 0, "seeds": [0, 1], "setups": setups}
    text = markdown_report(
        ours[:2], figures=[], run=run, seed_summary=summary, paired_tests=[_paired(0, 12, "paper")]
    )
    section = text.split("## The paper's set-up, side by side")[1]
    # η 0.6 and 0.5 over two seeds: 55.0 ± 12.706 · 0.0707 / √2 · 100 = 63.5 %.
    assert "| 100-1-1-3 | paper | 89.0 % | 55.0 ± 63.5 % | 55.0 ± 63.5 % |" in section
    assert "| 100-1-1-3 | spinback | — | 60.0 ± 0.0 % | 60.0 ± 0.0 % |" in section
    assert (
        "drl and fit plan with the parabolic planner; its DRL policy is trained with "
        'planner = "parabolic"' in section
    )
    assert "reaching at least 100 rad/s per axis and a prior weight β = 0" in section
    assert "### Paired tests, the paper's set-up" in section and "fit returns more balls" in section
    assert "## Over the seeds: mean ± 95 % confidence interval" in text
