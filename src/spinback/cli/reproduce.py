"""``spinback reproduce``: the paper's simulation study → results.json, report.md, figures."""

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
from spinback.experiments.reproduce import (
    StudyConfig,
    default_jobs,
    groups_from_names,
    run_study,
)


def _seed_list(seed: int, seeds: list[int] | None, n_seeds: int | None) -> tuple[int, ...]:
    """The study's seeds from the three options: ``--seeds`` as listed, ``--n-seeds N`` as
    ``seed … seed + N − 1``, neither as ``()`` (one seed, ``--seed``)."""
    if seeds and n_seeds is not None:
        raise ValueError("give either --seeds (the seeds) or --n-seeds (how many), not both")
    if seeds and seed != 0:
        raise ValueError("give either --seed (one seed) or --seeds (several), not both")
    if n_seeds is not None:
        return tuple(range(seed, seed + n_seeds))
    return tuple(seeds or ())


def main(
    out: Annotated[Path, typer.Option(help="Run folder (resumable).")] = Path("runs/paper"),
    episodes: Annotated[
        int,
        typer.Option(
            min=1,
            help="Training episodes per group; fewer than 50,000 also shrinks the encoder "
            "pre-training in proportion (a quick look).",
        ),
    ] = 50_000,
    test_episodes: Annotated[int, typer.Option(min=1, help="Test balls per group.")] = 1_000,
    groups: GroupsOption = None,
    seed: Annotated[int, typer.Option(min=0, help="Run seed (one seed).")] = 0,
    seeds: Annotated[
        list[int] | None,
        typer.Option(
            "--seeds",
            min=0,
            help="Several run seeds, listed (--seeds 0 1 2): each trains and tests every group "
            "in its own seed-K folder; the report gives mean ± 95 % CI over them.",
        ),
    ] = None,
    n_seeds: Annotated[
        int | None,
        typer.Option(
            "--n-seeds",
            min=1,
            help="N seeds counted from --seed (--n-seeds 3: seeds 0, 1, 2); not with --seeds.",
        ),
    ] = None,
    paper_setup: Annotated[
        bool,
        typer.Option(
            "--paper-setup/--no-paper-setup",
            help="Add the paper's set-up: every policy through the parabolic plan, and a DRL "
            "policy trained in it (twice the training time).",
        ),
    ] = True,
    paper_setup_encoder: Annotated[
        str,
        typer.Option(
            "--paper-setup-encoder",
            help="The paper's set-up's DRL learner: physics (spinback's, trained through the "
            "parabolic plan) or paper (the paper's own learner, about 3x the training time).",
        ),
    ] = "physics",
    params: ParamsOption = None,
    train_config: Annotated[
        Path | None,
        typer.Option(help="JSON of TrainConfig fields to change for every group's training."),
    ] = None,
    lead: Annotated[
        float,
        typer.Option(
            min=0.0,
            max=1.9,
            help="Decision lead of the streaming section, s: every frame until LEAD s before "
            "the ball reaches the hitting plane.",
        ),
    ] = 0.15,
    stream_episodes: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Training episodes of the streaming section's learner (default: half of "
            "--episodes, 25,000 at 50,000; its reward is flat after 5,000).",
        ),
    ] = None,
    streaming: Annotated[
        bool,
        typer.Option(
            "--streaming/--no-streaming", help="Add the streaming section and the lead curve."
        ),
    ] = True,
    with_sb3: Annotated[
        bool,
        typer.Option(
            "--with-sb3",
            help="Add Stable-Baselines3 TD3 on the racket action per group (same episodes, "
            "same test balls) as the sb3-td3 column; needs the [baselines] extra.",
        ),
    ] = False,
    jobs: Annotated[
        int,
        typer.Option(
            min=0,
            help="Worker processes for the study's parts (trainings, streaming sections); "
            "0: one per core (at most 8). The numbers do not depend on it.",
        ),
    ] = 0,
) -> None:
    """Train the DRL policy per group, evaluate drl / traditional / fit / oracle, report."""
    check_run_folder(out)
    try:
        overrides = read_json_object(train_config) if train_config is not None else {}
        config = StudyConfig(
            groups=groups_from_names(groups),
            episodes=episodes,
            test_episodes=test_episodes,
            seed=seed,
            seeds=_seed_list(seed, seeds, n_seeds),
            paper_setup=paper_setup,
            paper_setup_encoder=paper_setup_encoder,
            with_sb3=with_sb3,
            train_overrides=overrides,
            stream_lead=lead if streaming else None,
            stream_episodes=stream_episodes,
            lead_curve=StudyConfig.lead_curve if streaming else (),
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    ball = load_params(params)
    command = command_line("reproduce")
    parts = len(config.groups) * len(config.run_seeds)
    with progress_bar() as bar:
        overall = bar.add_task(
            "groups" if parts == len(config.groups) else "seeds × groups", total=parts
        )
        tasks: dict[str, TaskID] = {}

        def progress(event: str, group: str, done: int, total: int) -> None:
            if group not in tasks:
                tasks[group] = bar.add_task(f"{group} training", total=total)
            task = tasks[group]
            if event == "train":
                bar.update(task, completed=done, total=total)
            elif event == "evaluate":
                bar.update(task, description=f"{group} evaluating {done + 1}/{total}")
            elif event == "stream":
                description = bar.tasks[task].description
                bar.update(task, description=f"{description}; streaming done")
            elif event == "skip":
                bar.update(task, description=f"{group} done earlier", completed=total, total=total)
            elif event == "done":
                for label in (group, f"{group} paper set-up"):
                    if label not in tasks:
                        continue
                    if "earlier" not in bar.tasks[tasks[label]].description:
                        bar.update(tasks[label], description=f"{label} done")
                    bar.update(tasks[label], completed=bar.tasks[tasks[label]].total)
                bar.advance(overall)

        try:
            results = run_study(
                out,
                config,
                params=ball,
                command=command,
                progress=progress,
                jobs=jobs or default_jobs(),
            )
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from exc
    first = [r for r in results if r["seed"] == config.seed]
    title = "spinback reproduce: summary" + (
        f" (seed {config.seed}; all seeds in the report)" if len(config.run_seeds) > 1 else ""
    )
    console.print(results_table(first, title=title))
    console.print(f"report: {out / 'report.md'}   results: {out / 'results.json'}")
