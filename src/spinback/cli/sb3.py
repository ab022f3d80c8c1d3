"""``spinback sb3``: the Stable-Baselines3 TD3 baseline per group → results.json, report.md."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import TaskID

from spinback.cli._common import (
    GroupsOption,
    ParamsOption,
    check_run_folder,
    command_line,
    console,
    load_params,
    progress_bar,
    read_json_object,
    results_table,
)
from spinback.experiments.reproduce import groups_from_names


def main(
    out: Annotated[Path, typer.Option(help="Run folder (resumable).")] = Path("runs/sb3"),
    episodes: Annotated[
        int,
        typer.Option(
            min=1, help="Training episodes per group (the study's budget; the paper: 50,000)."
        ),
    ] = 50_000,
    test_episodes: Annotated[
        int, typer.Option(min=1, help="Test balls per group (the study's seeded balls).")
    ] = 1_000,
    groups: GroupsOption = None,
    seed: Annotated[int, typer.Option(min=0, help="Run seed (the study's: same test balls).")] = 0,
    params: ParamsOption = None,
    train_config: Annotated[
        Path | None,
        typer.Option(
            help="JSON of TrainConfig fields the study changes (batch, updates, warm-up): "
            "TD3 gets the same budget."
        ),
    ] = None,
) -> None:
    """Train Stable-Baselines3 TD3 on the racket action per group; score it as sb3-td3."""
    check_run_folder(out)
    try:
        from spinback.experiments.sb3_baseline import Sb3Config, run_sb3_baseline
    except ImportError as exc:
        raise typer.BadParameter(str(exc)) from exc
    try:
        overrides = read_json_object(train_config) if train_config is not None else {}
        config = Sb3Config(
            groups=groups_from_names(groups),
            episodes=episodes,
            test_episodes=test_episodes,
            seed=seed,
            train_overrides=overrides,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    ball = load_params(params)
    with progress_bar() as bar:
        tasks: dict[str, TaskID] = {}

        def progress(event: str, group: str, done: int, total: int) -> None:
            if group not in tasks:
                tasks[group] = bar.add_task(f"{group} TD3", total=total)
            task = tasks[group]
            if event == "train":
                bar.update(task, completed=done, total=total)
            elif event == "skip":
                bar.update(task, description=f"{group} done earlier", completed=total, total=total)
            elif event == "done":
                bar.update(task, description=f"{group} done", completed=bar.tasks[task].total)

        results = run_sb3_baseline(
            out, config, params=ball, command=command_line("sb3"), progress=progress
        )
    console.print(results_table(results, title="spinback sb3: summary"))
    console.print(f"report: {out / 'report.md'}   results: {out / 'results.json'}")
