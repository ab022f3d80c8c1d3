"""``spinback calibrate-racket``: fit the racket's rebound coefficients to a stroke log → a
BallParams JSON (the given params with the fitted e_r, k_v, k_w)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from spinback.cli._common import (
    ParamsOption,
    check_output,
    console,
    load_params,
    write_json,
)


def main(
    strokes: Annotated[
        list[Path], typer.Option("--strokes", help="Stroke log CSV (repeatable; joined).")
    ],
    out: Annotated[
        Path,
        typer.Option(help="Write the calibration here: a BallParams JSON that --params reads."),
    ],
    params: ParamsOption = None,
    spin_range: Annotated[
        float, typer.Option(min=1.0, help="rad/s, the serves' spin range W (the fit's prior).")
    ] = 100.0,
    noise_mm: Annotated[
        tuple[float, float, float],
        typer.Option(help="mm, the camera's position noise half-widths x y z."),
    ] = (2.0, 2.0, 2.0),
    lead: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            help="s, the lead the log's streaming windows were cut with (omit for the "
            "paper's first frames).",
        ),
    ] = None,
) -> None:
    """Calibrate the racket's rebound coefficients from a stroke log's measured outcomes.

    ``--params`` holds the flight the strokes' states are estimated with and the racket's
    prior (Table 1 by default)."""
    check_output(out, "--out", [*strokes, params])
    from spinback.control.estimate import FitConfig
    from spinback.control.policies import FitPolicy
    from spinback.reality import StrokeLog, calibrate_racket, read_strokes

    ball = load_params(params)
    try:
        log = StrokeLog.concatenate([read_strokes(path) for path in strokes])
        fit = FitConfig.for_window(spin_range, noise_mm, streaming=lead is not None)
        cal = calibrate_racket(log, ball, FitPolicy(ball, fit), lead=lead)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    table = Table(title=f"racket calibration from {cal.strokes} strokes")
    for column in ("coefficient", "fitted ± 1σ", "prior"):
        table.add_column(column)
    for name, c in cal.to_dict()["coefficients"].items():
        fitted = f"{_number(c['fitted'], '.4g')} ± {_number(c['sigma'], '.2g')}"
        table.add_row(name, fitted, _number(c["prior"], ".4g"))
    console.print(table)
    b0 = ", ".join(_number(1e3 * x, ".0f") for x in cal.landing_bias_before)
    b1 = ", ".join(_number(1e3 * x, ".0f") for x in cal.landing_bias_after)
    console.print(f"median landing error (measured − predicted) x, y: ({b0}) → ({b1}) mm")
    console.print(f"wrote {write_json(out, cal.to_dict())}  (use it as --params)")


def _number(x: float | None, spec: str) -> str:
    """``x`` formatted, or "n/a" for a value the calibration could not compute (None, NaN: a
    singular fit has no σ, a log whose predicted returns never land has no bias)."""
    return "n/a" if x is None or not math.isfinite(x) else format(x, spec)
