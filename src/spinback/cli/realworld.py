"""``spinback realworld``: the real-robot study in the stand-in world → results.json, report.md."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from spinback._util.io import atomic_write_text
from spinback.cli._common import (
    check_run_folder,
    command_line,
    console,
    load_params,
    progress_bar,
    read_json_object,
    results_table,
    write_json,
)
from spinback.experiments.realworld import RealWorldStudyConfig, run_realworld
from spinback.physics import BallParams
from spinback.reality import RealWorld
from spinback.reality.world_file import DEFAULT_WORLD, load_world


def main(
    out: Annotated[Path, typer.Option(help="Study folder.")] = Path("runs/realworld"),
    strokes: Annotated[
        int,
        typer.Option(
            min=1, help="Real strokes of fine-training (the paper tested on 292 strokes)."
        ),
    ] = 292,
    seed: Annotated[int, typer.Option(min=0, help="Run seed.")] = 0,
    seeds: Annotated[
        list[int] | None,
        typer.Option(
            help="Several seeds: one study per seed in OUT/seed-K, then OUT/summary.json and "
            "summary.md (mean ± 95 % CI, paired tests pooled over the seeds)."
        ),
    ] = None,
    checkpoint: Annotated[
        Path | None,
        typer.Option(help="Pre-trained run to start from (default: pre-train in simulation)."),
    ] = None,
    stroke_batch: Annotated[
        int, typer.Option(min=1, help="Strokes per fine-tuning round (learning-curve step).")
    ] = 50,
    test_strokes: Annotated[int, typer.Option(min=1, help="Test strokes per policy.")] = 500,
    validation_strokes: Annotated[
        int,
        typer.Option(min=1, help="Validation strokes (the final round is chosen on these)."),
    ] = 200,
    world: Annotated[
        Path | None,
        typer.Option(
            help="World JSON of the stand-in world (default: the shipped model-error world)."
        ),
    ] = None,
    group: Annotated[
        str, typer.Option(help="Simulation group of the pre-training, W-nx-ny-nz.")
    ] = "100-2-2-2",
    episodes: Annotated[int, typer.Option(min=1, help="Pre-training episodes.")] = 50_000,
    calibration_serves: Annotated[
        int,
        typer.Option(
            min=0,
            help="Serves the camera records to calibrate the physics first (0: Table 1; "
            "not used with --params).",
        ),
    ] = 100,
    racket_strokes: Annotated[
        int,
        typer.Option(
            min=0,
            help="The first fine-tuning strokes, whose log calibrates the racket before the "
            "actor is fine-tuned on the rest (0: no racket calibration).",
        ),
    ] = 100,
    train_config: Annotated[
        Path | None,
        typer.Option(help="JSON of TrainConfig fields to change for the pre-training."),
    ] = None,
    finetune_config: Annotated[
        Path | None, typer.Option(help="JSON of FinetuneConfig fields.")
    ] = None,
    params: Annotated[
        Path | None, typer.Option(help="BallParams JSON of the simulation and the planners.")
    ] = None,
    lab: Annotated[
        Path | None,
        typer.Option(
            help="JSON of what the lab knows of its camera (LabCamera fields: rate_hz, "
            "n_points, noise_mm, drop_prob, latency, lead)."
        ),
    ] = None,
    lead: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            help="Stream: the camera watches each ball until this many seconds before it "
            "reaches the hitting plane (pre-training, fit and traditional too; default: the "
            "paper's first n_points frames). The lab's lead (LabCamera.lead).",
        ),
    ] = None,
) -> None:
    """Pre-train, fine-train online in the stand-in world, compare five policies, report."""
    check_run_folder(out)
    try:
        fields = {}
        if train_config is not None:
            fields["train_overrides"] = read_json_object(train_config)
        if finetune_config is not None:
            fields["finetune"] = read_json_object(finetune_config)
        if lab is not None:
            fields["lab"] = read_json_object(lab)
        if lead is not None:
            stated = fields.get("lab", {})
            if stated.get("lead") is not None and stated["lead"] != lead:
                raise ValueError(f"--lead {lead} and --lab's lead {stated['lead']} differ")
            fields["lab"] = {**stated, "lead": lead}
        if seeds and seed != 0:
            raise ValueError("give either --seed (one seed) or --seeds (several), not both")
        if seeds and len(set(seeds)) != len(seeds):
            raise ValueError(f"--seeds repeats a seed: {seeds}")
        config = RealWorldStudyConfig(
            strokes=strokes,
            stroke_batch=stroke_batch,
            test_strokes=test_strokes,
            validation_strokes=validation_strokes,
            seed=seed,
            group=group,
            episodes=episodes,
            calibration_serves=calibration_serves,
            racket_strokes=racket_strokes,
            **fields,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    ball = None if params is None else load_params(params)  # None: the study calibrates
    world_file = DEFAULT_WORLD if world is None else world
    try:
        the_world = RealWorld(load_world(world_file))
    except (OSError, ValueError) as exc:
        raise typer.BadParameter(str(exc), param_hint="--world") from exc
    command = command_line("realworld")
    if not seeds:
        payload = _study(out, config, checkpoint, ball, the_world, world_file, command)
        _print_study(out, payload)
        return
    from dataclasses import replace

    from spinback.experiments.realworld_seeds import seeds_markdown, summarize_seeds

    folders = []
    for k in seeds:
        folder = out / f"seed-{k}"
        console.print(f"seed {k}: {folder}")
        payload = _study(
            folder, replace(config, seed=k), checkpoint, ball, the_world, world_file, command
        )
        _print_study(folder, payload)
        folders.append(folder)
    summary = summarize_seeds(folders)
    write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", seeds_markdown(summary))
    console.print(seeds_markdown(summary))
    console.print(f"summary: {out / 'summary.md'}   {out / 'summary.json'}")


def _study(
    out: Path,
    config: RealWorldStudyConfig,
    checkpoint: Path | None,
    ball: BallParams | None,
    the_world: RealWorld,
    world_file: Path,
    command: str,
) -> dict[str, Any]:
    """One study, with its progress bars (a bad setting found on the way is a BadParameter)."""
    with progress_bar() as bar:
        tasks: dict[str, int] = {}
        labels = {
            "calibrate": "calibration",
            "pretrain": "pre-training (episodes)",
            "evaluate": "policies evaluated",
            "finetune": "real strokes",
        }

        def progress(event: str, done: int, total: int) -> None:
            if event not in tasks:
                tasks[event] = bar.add_task(labels.get(event, event), total=total)
            bar.update(tasks[event], completed=done, total=total)

        try:
            return run_realworld(
                out,
                config,
                checkpoint=checkpoint,
                params=ball,
                world=the_world,
                world_file=world_file,
                command=command,
                progress=progress,
            )
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from exc


def _print_study(out: Path, payload: dict[str, Any]) -> None:
    """The study's table, learning curve, target and where its files are."""
    console.print(results_table(payload["results"], title="spinback realworld: test strokes"))
    curve = " → ".join(
        f"{c['strokes']}: {100 * c['validation_eta']:.1f} / {100 * c['eta']:.1f} %"
        for c in payload["learning_curve"]
    )
    console.print(f"learning curve (strokes: validation / test η): {curve}")
    target = payload["run"]["target"]
    console.print(
        f"target: final test η ≥ {100 * target['eta']:.0f} % within {target['strokes']} "
        f"strokes, significantly above drl-sim and above fit: "
        f"{'met' if target['met'] else 'not met'}"
    )
    console.print(f"report: {out / 'report.md'}   results: {out / 'results.json'}")
