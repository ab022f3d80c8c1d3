"""``spinback validate``: bounce-prediction error on real flights under a blocked protocol."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from spinback._util.io import atomic_write_text
from spinback.calibrate import (
    DEFAULT_MODELS,
    BouncePredictor,
    CalibrationConfig,
    TooFewFlightsError,
    load_datasets,
    protocol_markdown,
    run_protocol,
)
from spinback.cli._common import (
    FrameOption,
    UnitsOption,
    check_output,
    console,
    json_to_stdout,
    lab_frame,
    lab_units,
    load_params,
    write_json,
)
from spinback.data import DataError


def _floats(text: str, option: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise typer.BadParameter(f"not a list of numbers: {text!r}", param_hint=option) from exc


def main(
    data: Annotated[
        list[Path] | None,
        typer.Option(help="Data files/folders (grouped by folder); default: shipped copies."),
    ] = None,
    points: Annotated[int, typer.Option(min=3, help="Samples per first-N prediction.")] = 20,
    params: Annotated[
        Path | None, typer.Option(help="Baseline coefficients (default Table 1).")
    ] = None,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Write the report JSON (- for stdout).")
    ] = None,
    markdown: Annotated[Path | None, typer.Option(help="Write the tables (markdown).")] = None,
    models: Annotated[
        str, typer.Option(help="Candidate models, comma-separated (spinback.calibrate.CANDIDATES).")
    ] = ",".join(DEFAULT_MODELS),
    splits: Annotated[
        str,
        typer.Option(help="Split kinds: class (classes held out), time (later halves), cross."),
    ] = "class,time,cross",
    horizons: Annotated[
        str, typer.Option(help="s, horizons of the late predictions, comma-separated ('' none).")
    ] = "0.05,0.1,0.2",
    bootstrap: Annotated[int, typer.Option(min=0, help="Bootstrap resamples of the CIs.")] = 2000,
    encoder: Annotated[
        bool,
        typer.Option(
            help="Add the LSTM encoder, pre-trained on flights simulated from each split's "
            "calibration part (about 20-40 s per split on 2 cores; needs torch)."
        ),
    ] = True,
    encoder_flights: Annotated[
        int, typer.Option(min=100, help="Simulated flights per split for the encoder.")
    ] = 20_000,
    encoder_steps: Annotated[
        int,
        typer.Option(min=0, help="Encoder training steps (then half as many for its head)."),
    ] = 2_000,
    seed: Annotated[int, typer.Option(min=0, help="Seeds the encoder's flights and weights.")] = 0,
    units: UnitsOption = None,
    frame: FrameOption = None,
) -> None:
    """Predict held-out recordings' first bounces: blocked, tuning and cross-set splits.

    Every method's first-bounce error from the first N samples and from late samples, with
    bootstrap CIs; the model choice is made on the tuning split only.
    """
    json_to_stdout(json_out)
    check_output(json_out, "--json", [*(data or []), params])
    check_output(markdown, "--markdown", [*(data or []), params, json_out])
    if data is None and (units is not None or frame is not None):
        raise typer.BadParameter("--units and --frame describe --data files; give --data too")
    lab_u, lab_f = lab_units(units), lab_frame(frame)
    base = load_params(params)
    names = tuple(m.strip() for m in models.split(",") if m.strip())
    kinds = tuple(k.strip() for k in splits.split(",") if k.strip())
    unknown = [k for k in kinds if k not in ("class", "time", "cross")]
    if unknown:
        raise typer.BadParameter(f"unknown split kind(s) {unknown}", param_hint="--splits")
    predictors: dict[str, BouncePredictor] = {}
    if encoder:
        # torch stays out of `spinback --help`
        from spinback.learning.bounce import BounceEncoderConfig, EncoderBouncePredictor

        predictors["encoder"] = EncoderBouncePredictor(
            BounceEncoderConfig(
                flights=encoder_flights,
                steps=encoder_steps,
                head_steps=encoder_steps // 2,
                seed=seed,
            )
        )
    try:
        report = run_protocol(
            load_datasets(data, units=lab_u, frame=lab_f),
            points=points,
            base=base,
            config=CalibrationConfig(),
            models=names,
            kinds=kinds,
            horizons=_floats(horizons, "--horizons"),
            predictors=predictors,
            log=lambda line: console.print(line, markup=False, highlight=False),
        )
    except TooFewFlightsError as exc:
        raise typer.BadParameter(f"{exc} (--no-encoder leaves the encoder out)") from exc
    except (DataError, ValueError, FileNotFoundError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    tables = protocol_markdown(report, n_boot=bootstrap)
    console.print(tables, markup=False, highlight=False)
    if json_out is not None:
        console.print(f"report written to {write_json(json_out, report.to_dict())}")
    if markdown is not None:
        atomic_write_text(markdown, tables)
        console.print(f"tables written to {markdown}")
