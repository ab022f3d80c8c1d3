"""Every figure of the two studies, drawn as PNG (300 dpi) and PDF files.

The simulation study (:mod:`spinback.experiments.reproduce`): the moving reward during training
(the paper's Figs. 4 and 7), histograms of landing and net-height errors (Figs. 5, 8) and of
spin-estimation errors (Figs. 6, 9). The real-world study (:mod:`spinback.experiments.realworld`):
the deviations of the returns that landed in (Fig. 12) and the learning curve of fine-training.

This is the only module of spinback that imports matplotlib. It draws on
:class:`matplotlib.figure.Figure` objects, never through pyplot, so that no backend is chosen
and no global figure state is touched: drawing needs no display, and a program that imports
spinback keeps its own matplotlib settings. The studies import this module only when they
draw.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.realworld_report import PAPER_REAL, TARGET_ETA

__all__ = [
    "figure_deviations",
    "figure_errors",
    "figure_lead_curve",
    "figure_learning_curve",
    "figure_replay",
    "figure_spin_errors",
    "figure_training",
]

#: Okabe and Ito's colour-blind-safe palette (Okabe & Ito 2008, "Color Universal Design"); it
#: keeps red and green apart, which the common palettes do not.
OKABE_ITO = {
    "orange": "#E69F00",
    "sky blue": "#56B4E9",
    "bluish green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "reddish purple": "#CC79A7",
    "black": "#000000",
}
#: Colours of the simulation study's policies (a policy not named takes the colour cycle's).
_COLOURS = {
    "drl": OKABE_ITO["blue"],
    "traditional": OKABE_ITO["vermillion"],
    "fit": OKABE_ITO["bluish green"],
    "stream-fit": OKABE_ITO["orange"],
    "sb3-td3": OKABE_ITO["reddish purple"],
    "oracle": OKABE_ITO["black"],
}
#: Colours of the real-world study's policies in its own figures (grey when not named).
_REAL_COLOURS = {
    "traditional": OKABE_ITO["vermillion"],
    "drl-sim": OKABE_ITO["orange"],
    "drl-finetuned": OKABE_ITO["blue"],
    "drl-parabolic": OKABE_ITO["sky blue"],
    "fit": OKABE_ITO["bluish green"],
    "oracle": OKABE_ITO["black"],
}
#: dpi of the PNG files (print quality; a PDF of every figure is written beside it).
PNG_DPI = 300


def _save(fig: Figure, path: Path) -> None:
    """Write ``fig`` to ``path`` (PNG, :data:`PNG_DPI`) and to the same name with ``.pdf``."""
    path = Path(path)
    fig.savefig(path, dpi=PNG_DPI)
    fig.savefig(path.with_suffix(".pdf"))


# ----------------------------------------------------------------------------------------------
# The simulation study
# ----------------------------------------------------------------------------------------------


def figure_training(curves: Mapping[str, tuple[np.ndarray, np.ndarray]], path: Path) -> None:
    """Moving reward against training episode, one line per group (Figs. 4 and 7).

    Args:
        curves: group → (episodes (T,), moving reward (T,)).
        path: PNG file to write.
    """
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for group, (episodes, reward) in curves.items():
        ax.plot(episodes, reward, label=group, lw=1.2)
    ax.set_xlabel("training episode")
    ax.set_ylabel("moving reward")
    ax.set_title("Moving reward during training")
    ax.set_ylim(-1.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def figure_lead_curve(
    curve: Sequence[Mapping[str, Any]], path: Path, *, group: str, limit_m: float | None = None
) -> None:
    """Landing error against the decision lead of a streaming window, for one group.

    Args:
        curve: one results object per lead (``lead_s``, ``landing_error_median_all_m``,
            ``landing_within_m``), in increasing lead.
        path: PNG file to write.
        group: the group's name (the title).
        limit_m: m, the estimation limit's median at 150 ms lead, drawn as a marker.
    """
    lead = np.array([r["lead_s"] for r in curve], dtype=float)
    median = np.array(
        [
            np.nan if r["landing_error_median_all_m"] is None else r["landing_error_median_all_m"]
            for r in curve
        ],
        dtype=float,
    )
    fig = Figure(figsize=(9, 3.6))
    left, right = fig.subplots(1, 2)
    left.plot(lead * 1e3, median * 1e3, "o-", color=_COLOURS["stream-fit"], label="stream-fit")
    if limit_m is not None:
        left.plot([150.0], [limit_m * 1e3], "kx", ms=8, label="estimation limit (150 ms)")
    left.set_yscale("log")
    left.set_xlabel("lead before the hit, ms")
    left.set_ylabel("median landing error, mm (failures = misses)")
    left.grid(alpha=0.3, which="both")
    left.legend(fontsize=8)
    for radius, style in (("0.1", "o-"), ("0.2", "s--")):
        frac = [r["landing_within_m"][radius] for r in curve]
        right.plot(lead * 1e3, np.array(frac) * 100, style, label=f"within {radius} m")
    right.set_xlabel("lead before the hit, ms")
    right.set_ylabel("returns landing near the target, %")
    right.set_ylim(0, 101)
    right.grid(alpha=0.3)
    right.legend(fontsize=8)
    fig.suptitle(
        f"Watching longer: {group}, 1 camera frame every "
        f"{1e3 * curve[0]['camera_interval_s']:.0f} ms"
    )
    fig.tight_layout()
    _save(fig, path)


def figure_replay(
    curve: Mapping[float, Mapping[str, tuple[float | None, float | None, int]]],
    path: Path,
    *,
    lead: float | None = None,
) -> None:
    """Recorded balls through the stroke controller: the error of its predicted position at
    the evaluation frame against the decision lead, median and p95, one colour per data set.

    Args:
        curve: lead (s) → data set → (median m, p95 m, recordings scored), as
            :attr:`spinback.experiments.replay.ReplayReport.curve`.
        path: PNG file to write.
        lead: s, a lead to mark (the report's).
    """
    leads = sorted(curve)
    names = sorted({name for per in curve.values() for name in per})
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for j, name in enumerate(names):
        colour = list(OKABE_ITO.values())[j % (len(OKABE_ITO) - 1)]
        rows = [curve[x].get(name, (None, None, 0)) for x in leads]
        median = np.array([np.nan if r[0] is None else r[0] for r in rows], dtype=float)
        p95 = np.array([np.nan if r[1] is None else r[1] for r in rows], dtype=float)
        x = np.array(leads) * 1e3
        ax.plot(x, median * 1e3, "o-", color=colour, label=f"{name}: median")
        ax.plot(x, p95 * 1e3, "s--", color=colour, alpha=0.6, label=f"{name}: p95")
    if lead is not None:
        ax.axvline(lead * 1e3, color="grey", lw=0.8, ls=":")
    ax.axhline(10.0, color="black", lw=0.8, ls=":", label="10 mm")
    ax.set_yscale("log")
    ax.set_xlabel("lead before the evaluation frame, ms")
    ax.set_ylabel("error of the predicted position, mm")
    ax.set_title("Recorded balls through the stroke controller")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def _hist_rows(
    errors: Mapping[str, Mapping[str, EpisodeErrors]],
    columns: Sequence[tuple[str, str]],
    values: Callable[[EpisodeErrors, int], np.ndarray | None],
    path: Path,
    title: str,
    policies: Sequence[str],
) -> None:
    """One row of histograms per group, one column per quantity, one step line per policy.

    Args:
        errors: group → policy → per-episode errors.
        columns: (label, unit) of each column.
        values: the data of one column for one policy, ``values(errors, column index)``
            (None or empty: the policy is left out of that panel).
        path: PNG file to write.
        title: the figure's title.
        policies: which policies to draw, in legend order.
    """
    groups = list(errors)
    fig = Figure(figsize=(3.3 * len(columns), 2.3 * len(groups)))
    axes = fig.subplots(len(groups), len(columns), squeeze=False)
    for i, g in enumerate(groups):
        for j, (label, unit) in enumerate(columns):
            ax = axes[i, j]
            found = {p: values(errors[g][p], j) for p in policies if p in errors[g]}
            data = {p: d for p, d in found.items() if d is not None and d.size}
            if data:
                lo, hi = np.percentile(np.concatenate(list(data.values())), [1, 99])
                if hi <= lo:
                    lo, hi = lo - 1, hi + 1
                bins = np.linspace(lo, hi, 41)
                for p, d in data.items():
                    ax.hist(
                        np.clip(d, lo, hi),
                        bins=bins,
                        histtype="step",
                        lw=1.2,
                        color=_COLOURS.get(p),
                        label=p,
                    )
            ax.set_title(f"{g}: {label}", fontsize=8)
            ax.set_xlabel(unit, fontsize=8)
            ax.set_ylabel("balls (log)", fontsize=8)
            if data:
                ax.set_yscale("log")  # the oracle is a spike at 0: a log axis keeps the rest
            ax.tick_params(labelsize=7)
            if data:
                ax.legend(fontsize=7)  # one per panel: a policy can be missing from one
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)


def figure_errors(
    errors: Mapping[str, Mapping[str, EpisodeErrors]], path: Path, policies: Sequence[str]
) -> None:
    """Histograms of landing error x/y and net-height error per group and policy (Figs. 5, 8).

    Args:
        errors: group → policy → per-episode errors.
        path: PNG file to write.
        policies: which policies to draw.
    """

    def values(e: EpisodeErrors, j: int) -> np.ndarray:
        ok = e.success
        return 1e3 * (e.landing_error[ok, j] if j < 2 else e.net_height_error[ok])

    _hist_rows(
        errors,
        [("landing error x", "mm"), ("landing error y", "mm"), ("net-height error", "mm")],
        values,
        path,
        "Errors of the returns that landed in (actual − desired)",
        policies,
    )


def figure_spin_errors(
    errors: Mapping[str, Mapping[str, EpisodeErrors]], path: Path, policies: Sequence[str]
) -> None:
    """Histograms of the spin-estimation error per axis (Figs. 6, 9).

    Args:
        errors: group → policy → per-episode errors.
        path: PNG file to write.
        policies: which policies to draw (those without a spin estimate are skipped).
    """

    def values(e: EpisodeErrors, j: int) -> np.ndarray | None:
        return None if e.spin_error is None else e.spin_error[:, j]

    _hist_rows(
        errors,
        [("spin error x", "rad/s"), ("spin error y", "rad/s"), ("spin error z", "rad/s")],
        values,
        path,
        "Spin-estimation error at the hitting plane (estimate − truth)",
        policies,
    )


# ----------------------------------------------------------------------------------------------
# The real-world study
# ----------------------------------------------------------------------------------------------


def figure_deviations(errors: Mapping[str, EpisodeErrors], path: Path) -> None:
    """The paper's Fig. 12: per policy, histograms of the landing deviation x, y and the
    net-height error of the returns that landed in, with mean and std.

    Args:
        errors: policy → per-stroke errors.
        path: PNG file to write.
    """
    columns = ("landing deviation x", "landing deviation y", "net-height error")
    policies = list(errors)
    ok = {p: e.success for p, e in errors.items()}
    data = {
        p: [
            1e3 * e.landing_error[ok[p], 0],
            1e3 * e.landing_error[ok[p], 1],
            1e3 * e.net_height_error[ok[p]],
        ]
        for p, e in errors.items()
    }
    fig = Figure(figsize=(10, 2.1 * len(policies)))
    axes = fig.subplots(len(policies), 3, squeeze=False, sharex="col")
    for j in range(3):
        pooled = np.concatenate([data[p][j] for p in policies] + [np.zeros(1)])
        lo, hi = np.percentile(pooled, [1, 99])
        bins = np.linspace(lo - 1.0, hi + 1.0, 41)
        for i, p in enumerate(policies):
            ax = axes[i, j]
            d = data[p][j]
            ax.hist(np.clip(d, bins[0], bins[-1]), bins=bins, color=_REAL_COLOURS.get(p, "grey"))
            ax.axvline(0.0, color="k", lw=0.6)
            if d.size:
                ax.set_title(
                    f"{p}: {columns[j]}\nmean {d.mean():.0f} mm, std "
                    f"{(d.std(ddof=1) if d.size > 1 else 0.0):.0f} mm, n = {d.size}",
                    fontsize=7,
                )
            else:
                ax.set_title(f"{p}: {columns[j]} (no return landed in)", fontsize=7)
            ax.tick_params(labelsize=7)
            if i == len(policies) - 1:
                ax.set_xlabel("mm (actual − desired)", fontsize=7)
    fig.suptitle(
        "Deviations of the returns that landed in (cf. the paper's Fig. 12); the outer bins "
        "hold the values beyond the 1st/99th percentiles",
        fontsize=9,
    )
    fig.tight_layout()
    _save(fig, path)


def figure_learning_curve(
    curve: Sequence[Mapping[str, Any]], baselines: Mapping[str, float], path: Path
) -> None:
    """η of the fine-tuned policy against the real strokes used, beside the baselines.

    Args:
        curve: rounds with ``strokes``, ``eta`` (test η) and ``batch_success`` (the success
            rate of that round's exploring strokes; None for round 0).
        baselines: policy → η on the same test strokes (horizontal lines).
        path: PNG file to write.
    """
    strokes = [r["strokes"] for r in curve]
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.plot(
        strokes, [100 * r["eta"] for r in curve], "o-", color=OKABE_ITO["blue"], label="drl test η"
    )
    played = [(r["strokes"], r["batch_success"]) for r in curve if r["batch_success"] is not None]
    if played:
        xs, ys = zip(*played, strict=True)
        ax.plot(
            xs,
            [100 * y for y in ys],
            "x:",
            color=OKABE_ITO["blue"],
            alpha=0.6,
            label="success of the round's exploring strokes",
        )
    for name, eta in baselines.items():
        ax.axhline(100 * eta, ls="--", lw=1, color=_REAL_COLOURS.get(name, "grey"), label=name)
    ax.axhline(
        100 * TARGET_ETA, ls="-", lw=0.8, color="grey", label=f"target {100 * TARGET_ETA:.0f} %"
    )
    ax.axhline(
        100 * PAPER_REAL["drl"]["eta"],
        ls="-.",
        lw=0.8,
        color=OKABE_ITO["reddish purple"],
        label=f"paper DRL {100 * PAPER_REAL['drl']['eta']:.1f} %",
    )
    ax.set_xlabel("real strokes used for fine-training")
    ax.set_ylabel("η, %")
    ax.set_title("Fine-training in the stand-in world: η against real strokes")
    ax.set_ylim(0, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    _save(fig, path)


# ----------------------------------------------------------------------------------------------
# Seed sweeps
# ----------------------------------------------------------------------------------------------


def figure_sweep(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """η and the median landing error per group and policy: mean over seeds ± 95 % CI.

    Args:
        rows: the aggregate rows of :func:`spinback.experiments.sweep.aggregate` (``group``,
            ``policy``, ``eta_mean``, ``eta_ci95``, ``landing_error_median_m_mean``,
            ``landing_error_median_m_ci95``; None where a value is missing).
        path: PNG file to write.
    """
    groups = list(dict.fromkeys(r["group"] for r in rows))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    index = {(r["group"], r["policy"]): r for r in rows}
    fig = Figure(figsize=(max(7.0, 1.4 * len(groups) + 3), 6.5))
    axes = fig.subplots(2, 1, sharex=True)
    width = 0.8 / max(1, len(policies))
    x = np.arange(len(groups))
    panels = (
        ("eta", 100.0, "η (%)", "success rate"),
        ("landing_error_median_m", 1e3, "median landing error (mm)", "landing error"),
    )
    for ax, (key, scale, label, title) in zip(axes, panels, strict=True):
        for j, policy in enumerate(policies):
            mean, err = [], []
            for group in groups:
                r = index.get((group, policy), {})
                m, c = r.get(f"{key}_mean"), r.get(f"{key}_ci95")
                mean.append(np.nan if m is None else scale * m)
                err.append(0.0 if c is None else scale * c)
            ax.bar(
                x + (j - (len(policies) - 1) / 2) * width,
                mean,
                width,
                yerr=err,
                capsize=3,
                label=policy,
                color=_COLOURS.get(policy),
            )
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0.0)  # an interval of a few seeds may reach below 0
        ax.set_title(f"{title}: mean over seeds ± 95 % CI", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    for ax in axes:
        ax.legend(fontsize=8, ncol=len(policies))
    axes[1].set_xticks(x, groups)
    axes[1].set_xlabel("group")
    fig.tight_layout()
    _save(fig, path)
