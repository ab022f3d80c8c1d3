"""``spinback replay``: recordings through the stroke controller, frame by frame → errors."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def main(
    data: Annotated[
        list[Path],
        typer.Option(help="Recording file or folder (.csv, .hdf5, .zip, .mcap); repeat for more."),
    ],
    lead: Annotated[float, typer.Option(min=0.0, help="Decision lead, s.")] = 0.15,
    params: Annotated[
        Path | None, typer.Option(help="BallParams JSON (from spinback calibrate).")
    ] = None,
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the report JSON.")] = None,
    figure: Annotated[
        Path | None, typer.Option(help="Write the error-against-lead figure (PNG).")
    ] = None,
    half: Annotated[
        str, typer.Option(help="all, or calibration (even) / evaluation (odd) of the split.")
    ] = "all",
    leads: Annotated[
        str, typer.Option(help="Comma-separated leads of the curve, s.")
    ] = "0.05,0.1,0.15,0.2,0.25,0.3,0.35,0.4",
    window: Annotated[
        float | None,
        typer.Option(min=0.0, help="The controller's sliding window, s (0: every frame)."),
    ] = None,
    noise_mm: Annotated[float, typer.Option(min=0.01, help="σ of one position sample, mm.")] = 2.0,
    spin_range: Annotated[
        float, typer.Option(min=1.0, help="W of the spin prior (σ = W/√3), rad/s.")
    ] = 300.0,
) -> None:
    """Replay recordings through the stroke controller, frame by frame; score its predictions."""
    from rich.table import Table

    from spinback.calibrate import load_datasets, split_alternating
    from spinback.cli._common import console, load_params, write_json
    from spinback.data import DataError
    from spinback.experiments.replay import RECORDED_WINDOW, replay

    ball = load_params(params)
    try:
        curve_leads = tuple(float(x) for x in leads.split(",") if x.strip())
        datasets = load_datasets(data)
        if half != "all":
            if half not in ("calibration", "evaluation"):
                raise ValueError(f"--half must be all, calibration or evaluation, got {half!r}")
            pick = 0 if half == "calibration" else 1
            datasets = {k: split_alternating(v)[pick] for k, v in datasets.items()}
        report = replay(
            datasets,
            ball,
            lead=lead,
            leads=curve_leads,
            noise=noise_mm / 1000.0,
            spin_range=spin_range,
            window=RECORDED_WINDOW if window is None else (window or None),
        )
    except (DataError, ValueError, FileNotFoundError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    names = sorted({r.dataset for r in report.recordings})
    table = Table(title="error of the predicted position at the evaluation frame, mm")
    table.add_column("lead ms", justify="right")
    for name in names:
        table.add_column(f"{name} median / p95 (n)", justify="right")
    for value in sorted(report.curve):
        cells = []
        for name in names:
            med, p95, n = report.curve[value].get(name, (None, None, 0))
            cells.append(
                "—" if med is None or p95 is None else f"{1e3 * med:.1f} / {1e3 * p95:.1f} ({n})"
            )
        table.add_row(f"{1e3 * value:.0f}", *cells)
    console.print(table)
    for name in names:
        s = report.summary(name)
        undecided = [r for r in report.recordings if r.dataset == name and r.reason]
        console.print(
            f"{name}: {s['decided']}/{s['recordings']} decided at {1e3 * lead:.0f} ms lead"
            + (f"; no decision: {undecided[0].reason} ({len(undecided)})" if undecided else "")
        )
    lat = report.latency.summary()
    if lat["update_n"]:
        console.print(
            "latency (µs, median / p99 / max): update "
            f"{lat['update_median_us']:.0f} / {lat['update_p99_us']:.0f} / "
            f"{lat['update_max_us']:.0f} ({lat['update_n']}); decision "
            + (
                f"{lat['decision_median_us']:.0f} / {lat['decision_p99_us']:.0f} / "
                f"{lat['decision_max_us']:.0f} ({lat['decision_n']})"
                if lat["decision_n"]
                else "none"
            )
        )
    if json_out is not None:
        write_json(json_out, report.to_dict())
        console.print(f"report written to {json_out}")
    if figure is not None:
        from spinback.experiments.figures import figure_replay

        figure_replay(report.curve, figure, lead=lead)
        console.print(f"figure written to {figure}")
