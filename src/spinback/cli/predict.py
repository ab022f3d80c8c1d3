"""``spinback predict``: first bounce, hitting-plane state and spin of a recorded ball."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, TypeGuard

import typer

from spinback.calibrate import HIT_PLANE, predict_flight
from spinback.cli._common import (
    FrameOption,
    ParamsOption,
    TopicOption,
    UnitsOption,
    check_output,
    console,
    json_to_stdout,
    lab_frame,
    lab_units,
    load_params,
    read_json_object,
    write_json,
)
from spinback.cli.main import PREDICT_POINTS
from spinback.data import DataError, read_recording

#: Rows read per point fitted (room for dropped gross outliers).
_ROWS_PER_POINT = 4


def _label_prior(path: Path | None, label: str | None) -> tuple[list[float] | None, list[float]]:
    """Spin prior (mean, σ) of a class from a ``spinback calibrate`` JSON, if it holds one."""
    if path is None or label is None:
        return None, []
    doc = read_json_object(path)
    fit = doc.get("fit", {})
    by_label = fit.get("spin_by_label", {}) if isinstance(fit, dict) else None
    if not isinstance(by_label, dict):
        raise typer.BadParameter(
            f"{path}: its 'fit' section is malformed (expected spin_by_label from spinback "
            "calibrate)",
            param_hint="--params",
        )
    stats = by_label.get(label)
    if stats is None:
        known = ", ".join(sorted(by_label)) or "none"
        raise typer.BadParameter(
            f"{path} has no spin prior for {label!r} (has: {known})", param_hint="--label"
        )
    mean = stats.get("mean") if isinstance(stats, dict) else None
    std = stats.get("std") if isinstance(stats, dict) else None
    if not (_three_numbers(mean) and _three_numbers(std)):
        raise typer.BadParameter(
            f"{path}: the spin prior of {label!r} must hold 'mean' and 'std', three numbers "
            f"each, got {stats!r}",
            param_hint="--params",
        )
    return mean, std


def _three_numbers(x: object) -> TypeGuard[list[float]]:
    return (
        isinstance(x, list)
        and len(x) == 3
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in x)
    )


def main(
    trajectory: Annotated[
        Path,
        typer.Option(
            help="Trajectory CSV (t,x,y,z; world frame unless --frame) or ROS 2 MCAP file."
        ),
    ],
    json_out: Annotated[
        Path, typer.Option("--json", help="Write the prediction JSON here (- for stdout).")
    ],
    points: Annotated[
        int, typer.Option(min=3, help="Samples to fit, from the first.")
    ] = PREDICT_POINTS,
    params: ParamsOption = None,
    label: Annotated[
        str | None,
        typer.Option(help="Class whose spin prior (in --params) to use, e.g. topspin."),
    ] = None,
    spin_sigma: Annotated[
        float, typer.Option(help="σ of the zero-mean spin prior per component, rad/s.")
    ] = 100.0,
    no_spin: Annotated[bool, typer.Option("--no-spin", help="Assume no spin (ω = 0).")] = False,
    noise_mm: Annotated[float, typer.Option(help="σ of one position sample, mm.")] = 2.0,
    hit_plane: Annotated[float, typer.Option(help="y of the hitting plane, m.")] = HIT_PLANE,
    units: UnitsOption = None,
    frame: FrameOption = None,
    topic: TopicOption = None,
) -> None:
    """Fit the first samples with the physics; predict the bounce and the hit state."""
    json_to_stdout(json_out)
    check_output(json_out, "--json", [trajectory, params])
    ball = load_params(params)
    mean, sigma = _label_prior(params, label)
    try:
        # Only the first rows are fitted: a huge recording costs no more than a short one.
        traj = read_recording(
            trajectory,
            units=lab_units(units),
            frame=lab_frame(frame),
            max_rows=_ROWS_PER_POINT * points + 100,
            topic=topic,
        )
        pred = predict_flight(
            traj,
            ball,
            points=points,
            spin_mean=mean,
            spin_sigma=sigma or spin_sigma,
            fit_spin=not no_spin,
            noise=noise_mm / 1000.0,
            hit_plane=hit_plane,
        )
    except (DataError, ValueError, OSError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    result = pred.to_json()
    if trajectory.suffix.lower() == ".mcap":
        console.print(f"read {traj.source} ({traj.frame.notes})")
    if pred.bounce_t is not None and pred.bounce_xy is not None:
        x, y = pred.bounce_xy
        console.print(f"bounce at t = {pred.bounce_t:.4f} s, (x, y) = ({x:.4f}, {y:.4f}) m")
    else:
        console.print("no bounce predicted")
    if pred.hit_t is None or pred.hit_p is None or pred.hit_v is None:
        console.print("the ball does not reach the hitting plane")
    else:
        p, v = (", ".join(f"{c:.3f}" for c in a) for a in (pred.hit_p, pred.hit_v))
        console.print(f"hitting plane at t = {pred.hit_t:.4f} s: p = ({p}) m, v = ({v}) m/s")
    w = ", ".join(f"{c:.1f}" for c in pred.fit.w)
    console.print(f"spin ({w}) rad/s from {pred.points_used} points")
    console.print(f"prediction written to {write_json(json_out, result)}")
