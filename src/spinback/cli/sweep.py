"""``spinback sweep``: the study per (group, seed) on Ray or a process pool, mean ± 95 % CI."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from spinback.cli._common import (
    GroupsOption,
    ParamsOption,
    check_run_folder,
    command_line,
    console,
    load_params,
    progress_bar,
    read_json_object,
)
from spinback.experiments.reproduce import groups_from_names
from spinback.experiments.sweep import BACKENDS, SweepConfig, format_mean_ci, parse_seeds, run_sweep


def main(
    out: Annotated[Path, typer.Option(help="Sweep folder (resumable).")] = Path("runs/sweep"),
    groups: GroupsOption = None,
    seeds: Annotated[
        list[str] | None,
        typer.Option("--seeds", help="Seeds: N, N-M (inclusive) or N,M,... (default 0-9)."),
    ] = None,
    episodes: Annotated[
        int,
        typer.Option(
            min=1,
            help="Training episodes per cell; fewer than 50,000 also shrinks the encoder "
            "pre-training in proportion (a quick look).",
        ),
    ] = 50_000,
    test_episodes: Annotated[
        int, typer.Option(min=1, help="Test balls per cell and policy.")
    ] = 1_000,
    train_config: Annotated[
        Path | None,
        typer.Option(help="JSON of TrainConfig fields to change for every cell's training."),
    ] = None,
    sb3: Annotated[
        bool,
        typer.Option(
            "--sb3/--no-sb3",
            help="Also train Stable-Baselines3 TD3 (sb3-td3) in every cell, same budget.",
        ),
    ] = False,
    ray: Annotated[
        str | None,
        typer.Option(
            "--ray",
            help="Address of a Ray cluster (ray.init(address=...), e.g. auto or "
            "ray://head:10001); without it the cells run locally.",
        ),
    ] = None,
    backend: Annotated[
        str,
        typer.Option(
            help=f"Where the cells run: {', '.join(BACKENDS)} (auto: a local Ray when it is "
            "installed, else a process pool)."
        ),
    ] = "auto",
    workers: Annotated[
        int | None,
        typer.Option(min=1, help="Cells at a time on a local backend (default: the CPUs)."),
    ] = None,
    params: ParamsOption = None,
) -> None:
    """Train and evaluate every (group, seed) cell on Ray or a process pool; mean ± 95 % CI."""
    check_run_folder(out)
    try:
        overrides = read_json_object(train_config) if train_config is not None else {}
        config = SweepConfig(
            groups=groups_from_names(groups),
            seeds=parse_seeds(seeds or ["0-9"]),
            episodes=episodes,
            test_episodes=test_episodes,
            train_overrides=overrides,
            sb3=sb3,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    ball = load_params(params)
    with progress_bar() as bar:
        task = bar.add_task("cells", total=len(config.groups) * len(config.seeds))

        def progress(event: str, cell: str, done: int, total: int) -> None:
            verb = "done earlier" if event == "skip" else "done"
            bar.update(task, completed=done, total=total, description=f"cells ({cell} {verb})")

        rows = run_sweep(
            out,
            config,
            params=ball,
            backend=backend,
            address=ray,
            workers=workers,
            command=command_line("sweep"),
            progress=progress,
        )
    table = Table(title="spinback sweep: mean over seeds ± 95 % CI")
    for col in ("group", "policy", "seeds", "η", "median landing error"):
        table.add_column(col, justify="left" if col in ("group", "policy") else "right")
    for r in rows:
        table.add_row(
            r["group"],
            r["policy"],
            str(len(r["seeds"])),
            format_mean_ci(r["eta_mean"], r["eta_ci95"], 100, "%", 1),
            format_mean_ci(
                r["landing_error_median_m_mean"], r["landing_error_median_m_ci95"], 1e3, "mm", 1
            ),
        )
    console.print(table)
    console.print(f"report: {out / 'report.md'}   results: {out / 'results.json'}")
