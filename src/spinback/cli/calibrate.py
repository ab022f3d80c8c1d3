"""``spinback calibrate``: fit the candidate flight models to recorded flights, choose one by
its error on held-out recordings (or as named) → a BallParams JSON."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from spinback.calibrate import (
    DEFAULT_MODELS,
    Calibration,
    CalibrationConfig,
    ModelChoice,
    calibrate,
    calibrate_models,
    candidate,
    select_model,
    split_alternating,
)
from spinback.cli._common import (
    FrameOption,
    TopicOption,
    UnitsOption,
    check_output,
    console,
    lab_frame,
    lab_units,
    load_params,
    write_json,
)
from spinback.data import DataError, Trajectory, load_trajectories
from spinback.physics import BallParams

_PUBLISHED = {"C_d": "≈ 0.47", "k_m": "0.0076-0.0081", "e_n": "0.88-0.93"}


def main(
    data: Annotated[
        list[Path],
        typer.Option(help="Recording file or folder (.csv, .hdf5, .zip, .mcap); repeat for more."),
    ],
    out: Annotated[Path, typer.Option(help="Write the calibrated BallParams JSON here.")],
    params: Annotated[
        Path | None, typer.Option(help="Starting and fixed coefficients (default Table 1).")
    ] = None,
    model: Annotated[
        str,
        typer.Option(
            help="auto: the candidate with the smallest held-out error of --task; or a "
            "candidate's name (spinback.calibrate.CANDIDATES)."
        ),
    ] = "auto",
    task: Annotated[
        str,
        typer.Option(
            help="What auto chooses by: bounce (the first bounce from the first --points "
            "samples) or lead (the stroke controller's prediction --lead s ahead, as "
            "spinback replay scores it: calibrating for a robot)."
        ),
    ] = "bounce",
    lead: Annotated[float, typer.Option(min=0.0, help="s, the lead of --task lead.")] = 0.15,
    models: Annotated[str, typer.Option(help="The candidates fitted, comma-separated.")] = ",".join(
        DEFAULT_MODELS
    ),
    fit: Annotated[
        str | None,
        typer.Option(
            help="Instead of the candidates: one fit of these globals (comma-separated, e.g. "
            "k_d,k_m,e_n,mu,spin_decay) of the --params model, with --window."
        ),
    ] = None,
    window: Annotated[
        str, typer.Option(help="With --fit: bounce (through the first bounce) or flight.")
    ] = "bounce",
    spin: Annotated[
        str, typer.Option(help="Spin nuisance: trajectory, label (one per class) or zero.")
    ] = "trajectory",
    label: Annotated[
        list[str] | None, typer.Option(help="Use only recordings of this class; repeatable.")
    ] = None,
    half: Annotated[
        str, typer.Option(help="all, or calibration (even) / evaluation (odd) of the split.")
    ] = "all",
    points: Annotated[
        int, typer.Option(min=3, help="Samples per held-out first-bounce prediction.")
    ] = 20,
    noise_mm: Annotated[float, typer.Option(help="σ of one position sample, mm.")] = 2.0,
    units: UnitsOption = None,
    frame: FrameOption = None,
    topic: TopicOption = None,
) -> None:
    """Calibrate the flight and table-rebound coefficients; print them with uncertainties."""
    check_output(out, "--out", [*data, params])
    base = load_params(params)
    try:
        trajs = load_trajectories(data, units=lab_units(units), frame=lab_frame(frame), topic=topic)
        if label:
            trajs = [tr for tr in trajs if tr.label in label]
        if half != "all":
            if half not in ("calibration", "evaluation"):
                raise ValueError(f"--half must be all, calibration or evaluation, got {half!r}")
            trajs = split_alternating(trajs)[0 if half == "calibration" else 1]
        if fit is not None:
            # --window and --spin are plain strings here; CalibrationConfig checks their values.
            config = CalibrationConfig(
                fit=tuple(f.strip() for f in fit.split(",") if f.strip()),
                window=window,  # type: ignore[arg-type]
                spin=spin,  # type: ignore[arg-type]
                noise=noise_mm / 1000.0,
            )
            result = calibrate(trajs, base, config)
            doc = result.to_dict()
        else:
            result, doc = _choose(trajs, base, model, models, spin, noise_mm, points, task, lead)
    except (DataError, ValueError, FileNotFoundError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    _print_estimates(result, base)
    write_json(out, doc)
    console.print(f"parameters written to {out}")


def _choose(
    trajs: list[Trajectory],
    base: BallParams,
    model: str,
    models: str,
    spin: str,
    noise_mm: float,
    points: int,
    task: str,
    lead: float,
) -> tuple[Calibration, dict[str, object]]:
    names = [m.strip() for m in models.split(",") if m.strip()]
    if model != "auto" and model not in names:
        candidate(model)  # a clear error for an unknown name
        names.append(model)
    # --spin is a plain string here; CalibrationConfig checks its value.
    config = CalibrationConfig(spin=spin, noise=noise_mm / 1000.0)  # type: ignore[arg-type]
    choice = select_model(trajs, base, config, names, points, task=task, lead=lead)
    cals = calibrate_models(trajs, base, config, names)
    chosen = choice.chosen if model == "auto" else model
    _print_models(choice, cals, chosen)
    result = cals[chosen]
    doc = result.to_dict()
    doc["model"] = {
        "chosen": chosen,
        "rule": "smallest held-out error" if model == "auto" else "named with --model",
        "held_out": {
            "split": "the last third of every class, in recording order",
            "task": choice.task,
            "lead_s": choice.lead_s,
            "points": points,
            "n_fit": choice.n_fit,
            "n_held_out": choice.n_tune,
            "median_error_mm": choice.tuning_median_mm,
        },
        "candidates": {
            name: {
                "description": candidate(name).description,
                "estimates": {k: {"value": v, "sigma": s} for k, (v, s) in c.estimates.items()},
                "noise_fitted_m": c.noise_fitted,
                "params": c.params.to_dict(),
            }
            for name, c in cals.items()
        },
    }
    return result, doc


def _print_models(choice: ModelChoice, cals: dict[str, Calibration], chosen: str) -> None:
    what = (
        f"error {1000 * choice.lead_s:.0f} ms ahead (replay)"
        if choice.task == "lead" and choice.lead_s is not None
        else "first-bounce error"
    )
    table = Table(
        title=f"candidate models: held-out {what} ({choice.n_tune} recordings, "
        f"fitted on {choice.n_fit})"
    )
    for col in ("model", "held-out median mm", "fitted noise mm (all)", "chosen"):
        table.add_column(col)
    for name, cal in cals.items():
        err = choice.tuning_median_mm.get(name)
        table.add_row(
            name,
            "—" if err is None else f"{err:.1f}",
            f"{1000 * cal.noise_fitted:.2f}",
            "←" if name == chosen else "",
        )
    console.print(table)


def _print_estimates(result: Calibration, base: BallParams) -> None:
    table = Table(title=f"calibration on {result.n_trajectories} recordings")
    for col in ("coefficient", "fitted ± 1σ", "base (Table 1)", "published"):
        table.add_column(col)
    for name, (value, sigma) in result.estimates.items():
        base_value = {"k_d": base.k_d, "k_m": base.k_m, "1/S_0": 1.0 / base.S_0}.get(name)
        if base_value is None:
            base_value = getattr(base, name)
        table.add_row(
            name,
            f"{value:.5g} ± " + ("not constrained" if sigma is None else f"{sigma:.2g}"),
            f"{base_value:.5g}",
            _PUBLISHED.get(name, "—"),
        )
    for key, (value, sigma) in result.time_scales.items():
        table.add_row(f"clock factor ({key})", f"{value:.5f} ± {sigma:.1g}", "1", "—")
    console.print(table)
    rms = ", ".join(f"{1000 * x:.2f}" for x in result.residual_rms)
    console.print(
        f"residual RMS x, y, z: {rms} mm; {result.n_points} samples, "
        f"{result.n_outliers} outliers dropped; converged: {result.success}"
    )
