"""The simulation study's report: markdown tables with the paper's figures beside ours.

The study's figures are drawn by :mod:`spinback.experiments.figures`; their names
(``figure_errors``, ``figure_spin_errors``, ``figure_training``) are importable from here too,
loaded on first use so that importing the report loads no plotting library.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from spinback.experiments.stats import MISS_DISTANCE_M

__all__ = [
    "PAPER_ETA",
    "PAPER_NOISY",
    "STREAM_LIMIT_MEDIAN_M",
    "WINDOW_LIMIT_MEDIAN_M",
    "markdown_report",
]

#: η of the paper's DRL policy in simulation (§IV-B, §IV-C), per group.
PAPER_ETA = {
    "100-0-0-0": 1.0,
    "300-0-0-0": 0.995,
    "100-1-1-3": 0.89,
    "100-2-2-5": 0.835,
    "300-1-1-3": 0.833,
    "300-2-2-5": 0.739,
}
#: The paper's error spreads under noise (§IV-C: "around" these, for all four noisy groups).
PAPER_NOISY = {
    "landing_std_x": 0.32,
    "landing_std_y": 0.26,
    "net_std": 0.13,
    "spin_std_x": 42.0,
    "spin_std_z": 54.0,
}
#: Fig. 6 (noise-free groups): spin error "mostly within ±40 rad/s (±3σ)" for x and z,
#: "±150 rad/s" about y, i.e. σ ≈ 13 and 50 rad/s.
PAPER_NOISE_FREE_SPIN_STD = (40 / 3, 150 / 3, 40 / 3)

#: m, the estimation limit's median landing error with the paper's 20-frame window, and when
#: every frame until 150 ms before the hit is seen (docs/limits.md; noise-free groups: 0).
WINDOW_LIMIT_MEDIAN_M = {
    "100-1-1-3": 0.074,
    "100-2-2-5": 0.091,
    "300-1-1-3": 0.124,
    "300-2-2-5": 0.173,
}
STREAM_LIMIT_MEDIAN_M = {
    "100-1-1-3": 0.0034,
    "100-2-2-5": 0.0063,
    "300-1-1-3": 0.0040,
    "300-2-2-5": 0.0075,
}

_POLICY_ORDER = ("drl", "traditional", "fit", "stream-fit", "oracle")
#: Figures of the study, served from :mod:`spinback.experiments.figures` (:func:`__getattr__`).
_FIGURES = frozenset(("figure_errors", "figure_spin_errors", "figure_training"))


def __getattr__(name: str) -> Any:
    """The study's figure functions, imported from :mod:`spinback.experiments.figures` on
    first use (the plotting library loads only when a figure is drawn)."""
    if name in _FIGURES:
        from spinback.experiments import figures

        return getattr(figures, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _noisy(group: str) -> bool:
    return any(float(x) > 0 for x in group.split("-")[1:])


def _fmt(x: float | None, scale: float = 1.0, digits: int = 0) -> str:
    return "—" if x is None else f"{scale * x:.{digits}f}"


def _by_group(results: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Mapping[str, Any]]]:
    out: dict[str, dict[str, Mapping[str, Any]]] = {}
    for r in results:
        out.setdefault(r["group"], {})[r["policy"]] = r
    return out


def _policies(results: Sequence[Mapping[str, Any]]) -> list[str]:
    present = {r["policy"] for r in results}
    return [p for p in _POLICY_ORDER if p in present] + sorted(present - set(_POLICY_ORDER))


def _policy_table(
    groups: Mapping[str, Mapping[str, Mapping[str, Any]]],
    policies: Sequence[str],
    key: str,
    cell: Callable[[Any], str],
) -> list[str]:
    """A group × policy markdown table of one results field: ``cell(value)``, "—" if absent."""
    lines = ["| group | " + " | ".join(policies) + " |", "|---|" + "---|" * len(policies)]
    for g, by in groups.items():
        values = [by.get(p, {}).get(key) for p in policies]
        cells = ["—" if value is None else cell(value) for value in values]
        lines.append(f"| {g} | " + " | ".join(cells) + " |")
    return lines


def _precision_cell(r: Mapping[str, Any]) -> str:
    """'median mm / % within 0.1 m / % within 0.2 m' over all test balls of one result."""
    within = r.get("landing_within_m") or {}
    median = r.get("landing_error_median_all_m")
    median_text = "miss" if median is None else f"{1e3 * median:.1f}"
    return (
        f"{median_text} / {_fmt(within.get('0.1'), 100, 1)} % / {_fmt(within.get('0.2'), 100, 1)} %"
    )


def _limit(table: Mapping[str, float], group: str) -> str:
    if group in table:
        return f"{1e3 * table[group]:.1f}"
    return "0" if not _noisy(group) else "—"


def _streaming_lines(
    streaming: Sequence[Mapping[str, Any]],
    lead_curve: Sequence[Mapping[str, Any]],
    tests: Sequence[Mapping[str, Any]] = (),
    stream_episodes: int | None = None,
) -> list[str]:
    """The streaming section: each policy on the test balls seen until the decision (one
    seed's), its paired tests, the lead curve; ``stream_episodes`` the streaming learner's
    training episodes (None: not said)."""
    if not streaming:
        return []
    lead = streaming[0]["lead_s"]
    interval = streaming[0]["camera_interval_s"]
    groups = _by_group(streaming)
    policies = _policies(streaming)
    lines = [
        "",
        f"## Streaming: every frame until {1e3 * lead:.0f} ms before the hit",
        "",
        f"The same test balls, seen by the same camera (one frame every {1e3 * interval:.0f} ms, "
        "the group's noise) from the serve until the ball is "
        f"{1e3 * lead:.0f} ms from the hitting plane, bounce included where it comes "
        "earlier. Median landing error over all test balls, a failed return counted as a "
        "miss; the limit is the estimation limit's median (docs/limits.md)."
        + (
            f" The streaming drl trained for {stream_episodes:,} episodes on this window."
            if stream_episodes
            else ""
        ),
        "",
        "| group | policy | η | median landing error, mm | within 0.1 / 0.2 m | "
        "landing std x / y, mm | net std, mm | spin std x / y / z, rad/s | limit, mm |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for g, by in groups.items():
        for p in policies:
            if p not in by:
                continue
            r = by[p]
            within = r["landing_within_m"]
            std = r["landing_error_std_m"] or [None, None]
            spin = r["spin_error_std_rad_s"]
            spin_text = "—" if spin is None else " / ".join(f"{v:.1f}" for v in spin)
            median = r["landing_error_median_all_m"]
            lines.append(
                f"| {g} | {p} | {_fmt(r['eta'], 100, 1)} % | "
                f"{'miss' if median is None else f'{1e3 * median:.1f}'} | "
                f"{_fmt(within['0.1'], 100, 1)} / {_fmt(within['0.2'], 100, 1)} % | "
                f"{_fmt(std[0], 1e3)} / {_fmt(std[1], 1e3)} | "
                f"{_fmt(r['net_height_error_std_m'], 1e3)} | {spin_text} | "
                f"{_limit(STREAM_LIMIT_MEDIAN_M, g)} |"
            )
    paired = _paired_lines(tests, "streaming")
    if paired:
        lines += ["", "### Paired tests, streaming", *paired]
    if lead_curve:
        group = lead_curve[0]["group"]
        lines += [
            "",
            f"Lead curve, {group}, {lead_curve[0]['episodes']} test balls per lead "
            "(figures/lead_curve.png):",
            "",
            "| lead, ms | η | median landing error, mm | within 0.1 / 0.2 m |",
            "|---|---|---|---|",
        ]
        for r in lead_curve:
            median = r["landing_error_median_all_m"]
            within = r["landing_within_m"]
            lines.append(
                f"| {1e3 * r['lead_s']:.0f} | {_fmt(r['eta'], 100, 1)} % | "
                f"{'miss' if median is None else f'{1e3 * median:.1f}'} | "
                f"{_fmt(within['0.1'], 100, 1)} / {_fmt(within['0.2'], 100, 1)} % |"
            )
    return lines


#: What a planner makes of the spin a policy gives it (docs/physics.md §1-§2).
_PLANNER_MEANING = {
    "parabolic": (
        "the paper's racket-motion module: a drag-free parabola through the hit point, the net "
        "point and the target (Eqs. 12-13 as corrected), with no spin in the flight; the racket "
        "is asked to leave zero outgoing spin and the spin it does leave is not in the plan. A "
        "policy's spin enters only through the racket rebound, so a learned spin is a "
        '"relative spin" that also absorbs the drag and Magnus force the plan leaves out, not '
        "a spin estimate"
    ),
    "aerodynamic": (
        "drag and Magnus, the plan flown with the spin the racket leaves (solved together "
        "with the racket by Newton); the racket is asked to leave zero outgoing spin. A "
        "policy's spin is a spin estimate: right, it carries the ball to the target"
    ),
}


def _balls(n: int) -> str:
    return f"{n} ball" if n == 1 else f"{n} balls"


def _p(p: float) -> str:
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.2g}"


def _comparison(test: Mapping[str, Any]) -> str:
    """One sentence, from the numbers, on what the paired tests say of a pair of policies."""
    a, b = test["a"], test["b"]
    s, land = test["success"], test["landing"]
    counts = f"{_balls(s['a_only'])} returned only by {a}, {s['b_only']} only by {b}"
    if s["differ"]:
        more, fewer = (a, b) if s["a_only"] > s["b_only"] else (b, a)
        success = f"{more} returns more balls than {fewer} (exact McNemar {_p(s['p'])}; {counts})"
    else:
        success = f"{a} and {b} do not differ in returns (exact McNemar {_p(s['p'])}; {counts})"
    median = land["median_difference_both_returned_m"]
    diff = (
        ""
        if median is None
        else f"; median difference {a} − {b} {1e3 * median:.1f} mm over the "
        f"{_balls(land['both_returned'])} both returned"
    )
    if land["differ"]:
        closer, farther = (
            (a, b) if land["rank_sum_a_farther"] < land["rank_sum_b_farther"] else (b, a)
        )
        landing = (
            f"{closer} lands closer to the target than {farther} "
            f"(Wilcoxon signed-rank {_p(land['p'])}{diff})"
        )
    else:
        landing = (
            f"they do not differ in landing distance (Wilcoxon signed-rank {_p(land['p'])}{diff})"
        )
    return f"{success}; {landing}."


def _paired_lines(tests: Sequence[Mapping[str, Any]], setup: str) -> list[str]:
    """The paired tests of one set-up: how they were made, then one line per group and pair."""
    rows = [t for t in tests if t["setup"] == setup]
    if not rows:
        return []
    seeds = rows[0]["seeds"]
    pooled = (
        f"the balls of the {len(seeds)} seeds ({', '.join(map(str, seeds))}) pooled, each "
        "seed's policies on that seed's balls"
        if len(seeds) > 1
        else f"seed {seeds[0]}"
    )
    lines = [
        "",
        f"Paired on the same test balls ({rows[0]['balls']} per group; {pooled}), two-sided, "
        f"a difference called one at p < {rows[0]['alpha']:g} (each of the {2 * len(rows)} "
        "tests alone, uncorrected for their number). Returns: exact McNemar (a binomial test "
        "on the balls only one policy returned); landing distance from the target: Wilcoxon "
        f"signed-rank, a failed return counted at {MISS_DISTANCE_M:g} m.",
        "",
    ]
    lines += [f"- {t['group']}: {_comparison(t)}" for t in rows]
    return lines


def _ci_cell(mean: float | None, half: float | None, scale: float, digits: int, unit: str) -> str:
    if mean is None:
        return "—"
    text = f"{scale * mean:.{digits}f}"
    return f"{text} ± {scale * half:.{digits}f}{unit}" if half is not None else f"{text}{unit}"


def _eta_ci(r: Mapping[str, Any]) -> str:
    return _ci_cell(r["eta_mean"], r["eta_ci95"], 100, 1, " %")


def _median_ci(r: Mapping[str, Any]) -> str:
    return _ci_cell(
        r["landing_error_median_all_mean_m"], r["landing_error_median_all_ci95_m"], 1e3, 1, ""
    )


def _within_ci(r: Mapping[str, Any]) -> str:
    return _ci_cell(r["landing_within_0.2_m_mean"], r["landing_within_0.2_m_ci95"], 100, 1, " %")


def _seed_lines(summary: Sequence[Mapping[str, Any]], run: Mapping[str, Any]) -> list[str]:
    """Mean ± 95 % interval over the seeds, per set-up, group and policy."""
    if not summary:
        return []
    seeds = summary[0]["seeds"]
    lines = ["", "## Over the seeds: mean ± 95 % confidence interval", ""]
    if len(seeds) == 1:
        return [
            *lines,
            f"One seed ({seeds[0]}): no interval over training seeds "
            "(`spinback reproduce --seeds 0 1 2` gives one).",
        ]
    lines += [
        f"Seeds {', '.join(map(str, seeds))}: each trains its own DRL policies and draws its "
        f"own {run.get('test_episodes', '?')} test balls per group. Mean over the "
        f"{len(seeds)} seeds ± the half-width of the 95 % Student-t interval "
        f"(t with {len(seeds) - 1} degree{'s' if len(seeds) > 2 else ''} of freedom × "
        f"s / √{len(seeds)}). The median landing "
        "error is over all balls, a failed return a miss; '—' where a seed has none (over "
        "half its returns failed).",
        "",
        "| set-up | group | policy | η | median landing error, mm | within 0.2 m |",
        "|---|---|---|---|---|---|",
    ]
    for r in summary:
        lines.append(
            f"| {r['setup']} | {r['group']} | {r['policy']} | {_eta_ci(r)} | "
            f"{_median_ci(r)} | {_within_ci(r)} |"
        )
    return lines


def _policy_list(names: Sequence[str]) -> str:
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


#: What each DRL encoder is, for the set-up paragraph (the TrainConfig.encoder values).
_ENCODER_MEANING = {
    "physics": 'physics-informed encoder (encoder = "physics": the trajectory fit\'s estimate, '
    "an LSTM over its residuals, the actor correcting the fit's spin within its uncertainty)",
    "paper": "paper's encoder (encoder = \"paper\": the LSTM over the raw positions, the actor's "
    "spin within ±spin_bound_factor × W)",
}


def _setup_paragraph(setups: Mapping[str, Any]) -> str:
    """What differs between the two set-ups, read off their planners and solvers."""
    parts = []
    for setup, title in (("spinback", "spinback's set-up"), ("paper", "the paper's set-up")):
        info = setups.get(setup)
        if not info:
            continue
        by_planner: dict[str, list[str]] = {}
        for policy, planner in info["planners"].items():
            by_planner.setdefault(planner, []).append(policy)
        plans = " and ".join(
            f"{_policy_list(ps)} plan{'s' if len(ps) == 1 else ''} with the {planner} planner"
            for planner, ps in by_planner.items()
        )
        solvers = sorted(set(info["solvers"].values()))
        encoder = info.get("drl_encoder")
        encoder_text = f" and the {_ENCODER_MEANING.get(encoder, encoder)}" if encoder else ""
        floor = info.get("drl_residual_floor")
        if floor:  # the physics learner's settings for a plan that is not the world's flight
            encoder_text += (
                f", here with a correction reaching at least {floor:g} rad/s per axis and a "
                f"prior weight β = {info.get('drl_actor_prior_weight', 0.0):g}"
            )
        parts.append(
            f"In {title}, {plans}; its DRL policy is trained with planner = "
            f'"{info["drl_train_planner"]}"{encoder_text}, and every racket is solved by the '
            f"{_policy_list(solvers)} inverse solver."
        )
    planners = sorted({p for info in setups.values() for p in info["planners"].values()})
    parts += [f"The {p} planner: {_PLANNER_MEANING[p]}." for p in planners if p in _PLANNER_MEANING]
    parts.append(
        "The paper's set-up is the like-for-like row for the paper's own η (its DRL policy "
        "deployed through that module); spinback's shows the same balls planned with the "
        "flight model the world actually flies."
    )
    return " ".join(parts)


def _paper_setup_lines(
    summary: Sequence[Mapping[str, Any]],
    tests: Sequence[Mapping[str, Any]],
    run: Mapping[str, Any],
) -> list[str]:
    """The two set-ups side by side: η and landing precision (mean over the seeds)."""
    summary = [r for r in summary if r["setup"] in ("paper", "spinback")]
    if not any(r["setup"] == "paper" for r in summary):
        return []
    seeds = summary[0]["seeds"]
    table: dict[str, dict[str, dict[str, Mapping[str, Any]]]] = {}
    for r in summary:
        table.setdefault(r["group"], {}).setdefault(r["setup"], {})[r["policy"]] = r
    policies = _policies(summary)
    over = (
        f"mean ± 95 % interval over seeds {', '.join(map(str, seeds))}"
        if len(seeds) > 1
        else (f"seed {seeds[0]}")
    )
    lines = [
        "",
        "## The paper's set-up, side by side",
        "",
        _setup_paragraph(run.get("setups") or {}),
        "",
        f"η ({over}); the paper's DRL η beside the row of its set-up:",
        "",
        "| group | set-up | paper (DRL) | " + " | ".join(policies) + " |",
        "|---|---|---|" + "---|" * len(policies),
    ]
    for g, by_setup in table.items():
        for setup in ("paper", "spinback"):
            if setup not in by_setup:
                continue
            by = by_setup[setup]
            paper = _fmt(PAPER_ETA.get(g), 100, 1) + " %" if setup == "paper" else "—"
            cells = [_eta_ci(by[p]) if p in by else "—" for p in policies]
            lines.append(f"| {g} | {setup} | {paper} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Median landing error over all balls, mm / within 0.2 m ({over}):",
        "",
        "| group | set-up | " + " | ".join(policies) + " |",
        "|---|---|" + "---|" * len(policies),
    ]
    for g, by_setup in table.items():
        for setup in ("paper", "spinback"):
            if setup not in by_setup:
                continue
            by = by_setup[setup]
            cells = [
                f"{_median_ci(by[p])} / {_within_ci(by[p])}" if p in by else "—" for p in policies
            ]
            lines.append(f"| {g} | {setup} | " + " | ".join(cells) + " |")
    paired = _paired_lines(tests, "paper")
    if paired:
        lines += ["", "### Paired tests, the paper's set-up", *paired]
    return lines


def markdown_report(
    results: Sequence[Mapping[str, Any]],
    *,
    figures: Sequence[str],
    run: Mapping[str, Any],
    streaming: Sequence[Mapping[str, Any]] = (),
    lead_curve: Sequence[Mapping[str, Any]] = (),
    paper_setup: Sequence[Mapping[str, Any]] = (),
    seed_summary: Sequence[Mapping[str, Any]] = (),
    paired_tests: Sequence[Mapping[str, Any]] = (),
) -> str:
    """The report as markdown: one table per metric (paper beside ours), figures, how it ran.

    Args:
        results: the results objects (docs/architecture.md), one per group × policy.
        figures: figure file names relative to the report (``figures/...png``).
        run: how the run was made: ``command``, ``seed``, ``wall_time_s``, ``machine``,
            ``episodes``, ``test_episodes``, ``versions`` (and optional ``training_time_s``:
            group → seconds, ``streaming_time_s``, ``stream_episodes``).
        streaming: the streaming section's results objects of the tables' seed (none: no
            section); its mean ± interval over the seeds is in ``seed_summary``.
        lead_curve: ``stream-fit``'s results objects at each lead of the curve.
        paper_setup: the results objects of the paper's set-up (of the tables' seed).
        seed_summary: the mean ± 95 % interval rows over the seeds
            (:func:`spinback.experiments.reproduce.seed_summary`), both set-ups.
        paired_tests: the paired tests (:func:`spinback.experiments.stats.compare` with
            ``setup``, ``group`` and ``seeds``).

    Returns:
        The markdown text.
    """
    groups = _by_group(results)
    policies = _policies(results)
    lines = ["# spinback: the paper's simulation study, reproduced", ""]
    lines += [
        f"Each group: the DRL policy trained for {run.get('episodes', '?')} episodes, then every "
        f"policy evaluated on the same {run.get('test_episodes', '?')} seeded test balls. "
        "η is the fraction of returns that clear the net and land first inside the opponent's "
        "half; error statistics are over those returns (actual minus desired). "
        "The paper's numbers are its DRL policy's.",
    ]
    seeds = run.get("seeds") or []
    if len(seeds) > 1:
        lines += [
            "",
            f"The study ran {len(seeds)} seeds ({', '.join(map(str, seeds))}); the per-group "
            f"tables (the streaming section's included) are seed "
            f"{results[0]['seed'] if results else '?'}'s, the mean ± 95 % interval over all "
            "seeds, the streaming section's included, is under 'Over the seeds'; the paired "
            "tests pool every seed's balls.",
        ]
    lines += [
        "",
        "## η, landing within the table",
        "",
        "| group | paper (DRL) | " + " | ".join(policies) + " |",
        "|---|---|" + "---|" * len(policies),
    ]
    for g, by in groups.items():
        cells = [_fmt(by[p]["eta"], 100, 1) + " %" if p in by else "—" for p in policies]
        lines.append(f"| {g} | {_fmt(PAPER_ETA.get(g), 100, 1)} % | " + " | ".join(cells) + " |")
    spinback_tests = _paired_lines(paired_tests, "spinback")
    if spinback_tests:
        lines += ["", "## Paired tests, spinback's set-up", *spinback_tests]
    lines += [
        "",
        "## Landing-error and net-height-error spread (std, mm)",
        "",
        "Paper, noisy groups: landing std ≈ 320 mm (x), 260 mm (y); net height ≈ 130 mm.",
        "",
        "| group | policy | landing mean x / y | landing std x / y | landing median dist | "
        "net-height mean / std |",
        "|---|---|---|---|---|---|",
    ]
    for g, by in groups.items():
        for p in policies:
            if p not in by:
                continue
            r = by[p]
            mean = r["landing_error_mean_m"] or [None, None]
            std = r["landing_error_std_m"] or [None, None]
            lines.append(
                f"| {g} | {p} | {_fmt(mean[0], 1e3)} / {_fmt(mean[1], 1e3)} | "
                f"{_fmt(std[0], 1e3)} / {_fmt(std[1], 1e3)} | "
                f"{_fmt(r['landing_error_median_m'], 1e3)} | "
                f"{_fmt(r['net_height_error_mean_m'], 1e3)} / "
                f"{_fmt(r['net_height_error_std_m'], 1e3)} |"
            )
    lines += [
        "",
        "## Spin-estimation error (std, rad/s), x / y / z",
        "",
        "Paper: noise-free ≈ 13 / 50 / 13 (Fig. 6, ±3σ read off as ±40 / ±150 / ±40); "
        "noisy ≈ 42 / – / 54 (Fig. 9). The traditional method's 'error' is its constant "
        "spin minus the truth.",
        "",
    ]
    lines += _policy_table(
        groups, policies, "spin_error_std_rad_s", lambda spin: " / ".join(f"{v:.0f}" for v in spin)
    )
    lines += ["", "## Failures (count of net / long / wide / short / no-hit)", ""]
    lines += _policy_table(groups, policies, "failures", lambda f: " / ".join(str(f[k]) for k in f))
    lines += [
        "",
        "## Landing precision over all test balls (paper window)",
        "",
        "Median landing distance from the target (a failed return counted as a miss) / "
        "fraction within 0.1 m / within 0.2 m. The limit is the estimation limit's median "
        "for the first 20 frames (docs/limits.md).",
        "",
        "| group | " + " | ".join(policies) + " | limit, mm |",
        "|---|" + "---|" * (len(policies) + 1),
    ]
    for g, by in groups.items():
        cells = [_precision_cell(by[p]) if p in by else "—" for p in policies]
        lines.append(f"| {g} | " + " | ".join(cells) + f" | {_limit(WINDOW_LIMIT_MEDIAN_M, g)} |")
    lines += _seed_lines(seed_summary, run)
    lines += _paper_setup_lines(seed_summary, paired_tests, run)
    lines += _streaming_lines(
        streaming, lead_curve, paired_tests, stream_episodes=run.get("stream_episodes")
    )
    lines += ["", "## Figures", ""]
    lines += [f"![{Path(f).stem}]({f})" for f in figures]
    lines += ["", "## How this run was made", ""]
    lines.append(f"- command: `{run.get('command', '?')}`")
    lines.append(f"- seed: {run.get('seed', '?')}")
    wall = run.get("wall_time_s")
    lines.append(
        f"- wall time: {wall:.0f} s" if isinstance(wall, int | float) else "- wall time: ?"
    )
    if len(seeds) > 1:
        lines.append(f"- seeds: {', '.join(map(str, seeds))} (training times summed over them)")
    for g, t in (run.get("training_time_s") or {}).items():
        lines.append(f"- training time {g}: {t:.0f} s")
    for g, t in (run.get("paper_setup_training_time_s") or {}).items():
        lines.append(f"- training time {g}, the paper's set-up: {t:.0f} s")
    if isinstance(run.get("streaming_time_s"), int | float) and streaming:
        lines.append(
            f"- streaming sections (training and evaluation, summed over the groups and seeds): "
            f"{run['streaming_time_s']:.0f} s"
        )
    lines.append(f"- machine: {run.get('machine', '?')}")
    for name, version in (run.get("versions") or {}).items():
        lines.append(f"- {name} {version}")
    return "\n".join(lines) + "\n"
