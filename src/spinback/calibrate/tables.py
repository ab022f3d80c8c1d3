"""Markdown tables of a validation protocol's report (:class:`~spinback.calibrate.ProtocolReport`).

One table per split kind for the first-N predictions (rows: each data set pooled over its
splits, then each split; cells: median [95 % CI] / p95 [95 % CI] in mm), one for the late
predictions per horizon, the model chosen on each tuning split, and the coefficients of every
candidate on each whole data set beside Table 1 and the published values.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict

from spinback.calibrate.fit import Calibration
from spinback.calibrate.protocol import LATE_METHODS, PUBLISHED, GroupStats, ProtocolReport
from spinback.physics import BallParams

__all__ = [
    "choices_markdown",
    "coefficients_table",
    "errors_table",
    "late_table",
    "protocol_markdown",
]

KIND_TITLES = {
    "class": "same set, one class (or the small classes together) held out",
    "time": "same set, the later half of every class held out",
    "cross": "cross-set: calibrated on one data set, predicting the other",
}

#: Published values beside the fitted coefficients (docs/physics.md §2).
PUBLISHED_TEXT = {
    "C_d": "≈ 0.47 (DeepMind sysid)",
    "k_m": "0.0076–0.0081 (two labs)",
    "e_n": "0.88–0.93",
}


class _Where(TypedDict, total=False):
    """A selector of predictions (attributes of :class:`~spinback.calibrate.Prediction`)."""

    kind: str
    dataset: str
    split: str


def _cell(st: GroupStats) -> str:
    if st.median_mm is None or st.p95_mm is None:
        return "—"
    med = f"{st.median_mm:.0f}"
    if st.median_ci is not None:
        med += f" [{st.median_ci[0]:.0f}–{st.median_ci[1]:.0f}]"
    p95 = f"{st.p95_mm:.0f}"
    if st.p95_ci is not None:
        p95 += f" [{st.p95_ci[0]:.0f}–{st.p95_ci[1]:.0f}]"
    fail = f" ({st.n_failed} no bounce)" if st.n_failed else ""
    return f"{med} / {p95}{fail}"


def _rows(report: ProtocolReport, kind: str) -> list[tuple[str, _Where]]:
    """(row name, selector) rows of one kind: each data set pooled, then each split."""
    splits = [name for name, info in report.splits.items() if info[0] == kind]
    datasets = list(dict.fromkeys(report.splits[name][1] for name in splits))
    rows: list[tuple[str, _Where]] = []
    for ds in datasets:
        mine = [name for name in splits if report.splits[name][1] == ds]
        if len(mine) > 1:
            rows.append((f"**{ds}, all splits**", {"kind": kind, "dataset": ds}))
        rows += [(name, {"split": name}) for name in mine]
    return rows


def errors_table(
    report: ProtocolReport, kind: str, methods: Sequence[str] | None = None, n_boot: int = 2000
) -> str:
    """First-bounce errors from the first N samples on the splits of one kind."""
    methods = list(methods or report.methods)
    head = "| split | n | horizon s | " + " | ".join(methods) + " |"
    lines = [head, "|---|---|---|" + "---|" * len(methods)]
    for title, where in _rows(report, kind):
        cells, n, horizon = [], 0, None
        for m in methods:
            st = report.stats(n_boot=n_boot, method=m, lead="first", **where)
            n = max(n, st.n + st.n_failed)
            horizon = horizon if st.horizon_median_s is None else st.horizon_median_s
            cells.append(_cell(st))
        if n == 0:
            continue
        h = "—" if horizon is None else f"{horizon:.2f}"
        lines.append(f"| {title} | {n} | {h} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def late_table(report: ProtocolReport, n_boot: int = 2000) -> str:
    """Errors of the late predictions: per horizon, split kind and data set (pooled)."""
    leads = sorted({p.lead for p in report.predictions if p.lead != "first"}, key=float)
    head = "| horizon | split kind | data set | n | " + " | ".join(LATE_METHODS) + " |"
    lines = [head, "|---|---|---|---|" + "---|" * len(LATE_METHODS)]
    kinds = list(dict.fromkeys(info[0] for info in report.splits.values()))
    for lead in leads:
        for kind in kinds:
            datasets = dict.fromkeys(info[1] for info in report.splits.values() if info[0] == kind)
            for ds in datasets:
                stats = [
                    report.stats(n_boot=n_boot, method=m, lead=lead, kind=kind, dataset=ds)
                    for m in LATE_METHODS
                ]
                n = max(st.n + st.n_failed for st in stats)
                if n == 0:
                    continue
                cells = " | ".join(_cell(st) for st in stats)
                lines.append(f"| ≥ {lead} s | {kind} | {ds} | {n} | {cells} |")
    return "\n".join(lines) + "\n"


def choices_markdown(report: ProtocolReport) -> str:
    """The model chosen on each split's tuning split, with every candidate's tuning error."""
    names = list(next(iter(report.choices.values())).tuning_median_mm) if report.choices else []
    head = "| split | calibrate / tune | chosen | " + " | ".join(names) + " |"
    lines = [head, "|---|---|---|" + "---|" * len(names)]
    rows = list(report.choices.items()) + [
        (f"**{ds}, all recordings**", c) for ds, c in report.full_choice.items()
    ]
    for split, c in rows:
        cells = " | ".join(
            "—" if c.tuning_median_mm[n] is None else f"{c.tuning_median_mm[n]:.0f}" for n in names
        )
        lines.append(f"| {split} | {c.n_fit} / {c.n_tune} | {c.chosen} | {cells} |")
    return "\n".join(lines) + "\n"


_COEFFS = ("C_d", "k_d", "C_d_spin", "C_d_re", "C_m", "k_m", "S_0", "e_n", "e_n_slope", "mu")


def coefficients_table(calibrations: dict[str, Calibration], base: BallParams | None = None) -> str:
    """Fitted coefficients ± 1σ of each model (columns) beside Table 1 and published values."""
    base = base or BallParams()
    names = list(calibrations)
    table1 = {"k_d": base.k_d, "k_m": base.k_m, "S_0": None, "C_d_spin": 0.0, "C_d_re": 0.0}
    lines = [
        "| coefficient | Table 1 | published | " + " | ".join(names) + " |",
        "|---|---|---|" + "---|" * len(names),
    ]
    for coef in _COEFFS:
        cells = []
        for n in names:
            est = calibrations[n].estimates.get(coef)
            if est is None:
                value = getattr(calibrations[n].params, coef, None) if coef != "k_d" else None
                fixed = "—" if value is None or coef in ("k_d", "k_m", "S_0") else f"({value:.4g})"
                cells.append(fixed)
            else:
                sigma = "n/a" if est[1] is None else f"{est[1]:.2g}"
                cells.append(f"{est[0]:.4g} ± {sigma}")
        t1 = table1.get(coef, getattr(base, coef, None))
        t1_text = "—" if t1 is None else f"{t1:.4g}"
        lines.append(
            f"| {coef} | {t1_text} | {PUBLISHED_TEXT.get(coef, '—')} | " + " | ".join(cells) + " |"
        )
    noise = " | ".join(f"{1000 * calibrations[n].noise_fitted:.2f}" for n in names)
    lines.append(f"| fitted noise, mm | — | — | {noise} |")
    return "\n".join(lines) + "\n"


def protocol_markdown(report: ProtocolReport, n_boot: int = 2000) -> str:
    """All tables of the report, with a line on what each is."""
    parts = [
        f"# Bounce prediction on real flights (first {report.points} samples; late predictions)\n",
        "Cells: median [95 % bootstrap CI] / p95 [95 % CI] of the first-bounce (x, y) error, mm. "
        "`horizon s`: median time from the last sample used to the bounce. Published "
        f"coefficients: C_d = {PUBLISHED.C_d}, k_m = {PUBLISHED.k_m:.4f}.\n",
    ]
    kinds = list(dict.fromkeys(info[0] for info in report.splits.values()))
    for kind in kinds:
        parts.append(f"## {KIND_TITLES.get(kind, kind)}\n")
        parts.append(errors_table(report, kind, n_boot=n_boot))
    if any(p.lead != "first" for p in report.predictions):
        parts.append(
            f"## Late predictions: the latest {report.points} samples at least the horizon "
            "before the bounce\n"
        )
        parts.append(late_table(report, n_boot=n_boot))
    parts.append("## Model chosen on each tuning split (median tuning error, mm)\n")
    parts.append(choices_markdown(report))
    for ds, cals in report.full.items():
        chosen = report.full_choice[ds].chosen if ds in report.full_choice else "—"
        parts.append(f"## Coefficients on all of {ds} (chosen: {chosen})\n")
        parts.append(coefficients_table(cals))
    return "\n".join(parts)
