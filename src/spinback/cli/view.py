"""``spinback view``: an interactive HTML page of test episodes or of a recording (plotly)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from spinback.cli._common import (
    FrameOption,
    TopicOption,
    UnitsOption,
    check_output,
    console,
    lab_frame,
    lab_units,
    load_params,
    read_json_object,
)

#: The most episodes one page holds (each is a few dozen traces; a browser slows beyond).
MAX_PAGE_EPISODES = 100
#: Episodes shown when none is chosen: the first this many.
DEFAULT_EPISODES = 10


def _study(folder: Path, group: str | None) -> tuple[Any, int, int]:
    """(params, seed, test episodes) of a ``spinback reproduce`` folder."""
    from spinback.physics import BallParams

    doc = read_json_object(folder / "study.json")
    study, params = doc.get("study"), doc.get("params")
    if not isinstance(study, dict) or not isinstance(params, dict):
        raise typer.BadParameter(
            f"{folder / 'study.json'} is not a study's settings (spinback reproduce)",
            param_hint="--study",
        )
    if group is None:
        raise typer.BadParameter("--study needs --group (one of the study's)", param_hint="--group")
    if group not in study.get("groups", [group]):
        known = ", ".join(study.get("groups", []))
        raise typer.BadParameter(
            f"the study has no group {group} (has {known})", param_hint="--group"
        )
    return BallParams.from_dict(params), int(study["seed"]), int(study["test_episodes"])


def _run_group(run: Path) -> str | None:
    """The group a training run was trained on (its config.json), if it says."""
    config = run / "config.json"
    if not config.is_file():
        return None
    group = read_json_object(config).get("group")
    return group if isinstance(group, str) else None


def _episodes_page(
    *,
    out: Path,
    policy: str | None,
    group: str | None,
    run: Path | None,
    study: Path | None,
    episodes: int | None,
    seed: int | None,
    params: Path | None,
    index: list[int] | None,
    worst: int | None,
    outcome: str | None,
    limit: int | None,
) -> None:
    from spinback.experiments.episodes import OUTCOMES, select_episodes, stroke_test_balls
    from spinback.experiments.evaluate import DEFAULT_LEAD, make_policy, run_params
    from spinback.experiments.metrics import summarize
    from spinback.experiments.viewer import episodes_figure, write_html

    if outcome is not None and outcome not in OUTCOMES:
        raise typer.BadParameter(
            f"{outcome!r} is not one of {', '.join(OUTCOMES)}", param_hint="--outcome"
        )
    ball = load_params(params)
    n_episodes, eval_seed = 1000, 0
    checkpoint = run
    if study is not None:
        study_ball, eval_seed, n_episodes = _study(study, group)
        ball = ball if params is not None else study_ball
        if policy == "drl" and run is None:
            checkpoint = study / "groups" / str(group) / "train"
    if run is not None:
        if policy not in (None, "drl"):
            raise typer.BadParameter(f"--run is a drl policy, not {policy}", param_hint="--policy")
        policy = "drl"
        group = group or _run_group(run)
    policy = policy or "fit"
    if policy == "drl":
        if checkpoint is None:
            raise typer.BadParameter("policy drl needs --run RUN (or --study)", param_hint="--run")
        if params is None:
            try:
                ball = run_params(checkpoint)  # the world it was trained for
            except ValueError as exc:
                raise typer.BadParameter(str(exc), param_hint="--run") from exc
    group = group or "100-0-0-0"
    n_episodes = episodes or n_episodes
    eval_seed = eval_seed if seed is None else seed
    chosen = make_policy(policy, group, ball, checkpoint=checkpoint)
    with console.status(f"stroking {n_episodes} test balls of {group} with {policy}"):
        played = stroke_test_balls(
            chosen,
            group,
            episodes=n_episodes,
            seed=eval_seed,
            params=ball,
            lead=DEFAULT_LEAD if policy == "stream-fit" else None,
        )
    picked = select_episodes(
        played.errors, index=index or (), worst=worst, outcome=outcome, limit=limit
    )
    if not index and worst is None and limit is None:
        picked = picked[:DEFAULT_EPISODES]
    if picked.size == 0:
        raise typer.BadParameter(f"no episode of outcome {outcome!r} among {n_episodes}")
    if picked.size > MAX_PAGE_EPISODES:
        raise typer.BadParameter(
            f"{picked.size} episodes is more than one page holds ({MAX_PAGE_EPISODES}); "
            "use --limit or --worst"
        )
    results = summarize(played.errors, policy=played.policy, group=played.group, seed=eval_seed)
    console.print(
        f"{played.policy} on {played.group}, seed {eval_seed}: η = {100 * results['eta']:.1f} % "
        f"of {n_episodes} test balls"
    )
    labels = []
    for i in picked.tolist():
        reward = float(played.errors.reward[i])
        labels.append(f"episode {i} · {played.outcome(i)} · reward {reward:+.2f}")
        console.print(f"  {labels[-1]}")
    figure = episodes_figure(
        [played.scene(i) for i in picked.tolist()],
        labels,
        title=f"{played.policy} on {played.group} · seed {eval_seed}",
    )
    console.print(f"page written to {write_html(figure, out)}")


def _recording_page(
    *,
    out: Path,
    trajectory: Path,
    record: int,
    points: int,
    params: Path | None,
    no_spin: bool,
    noise_mm: float,
    units: str | None,
    frame: Path | None,
    topic: str | None,
) -> None:
    from spinback.data import load_trajectories
    from spinback.experiments.recording_scene import recording_scene
    from spinback.experiments.viewer import recording_figure, write_html

    ball = load_params(params)
    recordings = load_trajectories(
        trajectory, units=lab_units(units), frame=lab_frame(frame), topic=topic
    )
    if not 0 <= record < len(recordings):
        raise typer.BadParameter(
            f"{trajectory} holds {len(recordings)} recording(s); --record counts from 0",
            param_hint="--record",
        )
    recording = recordings[record]
    scene = recording_scene(
        recording, ball, points=points, fit_spin=not no_spin, noise=noise_mm / 1000.0
    )
    console.print(scene.caption)
    figure = recording_figure(scene, title=f"{trajectory.name} · recording {record}")
    console.print(f"page written to {write_html(figure, out)}")


def main(
    out: Annotated[Path, typer.Option(help="Write the HTML page here (self-contained).")],
    policy: Annotated[
        str | None,
        typer.Option(
            help="Policy of the episodes: oracle, traditional, fit, stream-fit, drl (default fit; "
            "drl with --run)."
        ),
    ] = None,
    group: Annotated[
        str | None,
        typer.Option(help="Group W-nx-ny-nz, e.g. 100-1-1-3 (default: the run's, else 100-0-0-0)."),
    ] = None,
    run: Annotated[
        Path | None,
        typer.Option(help="Run folder of a trained DRL policy (spinback train): policy drl."),
    ] = None,
    study: Annotated[
        Path | None,
        typer.Option(help="A spinback reproduce folder: its seed, test balls and params."),
    ] = None,
    episodes: Annotated[
        int | None, typer.Option(min=1, help="Test balls stroked (default 1000, or the study's).")
    ] = None,
    seed: Annotated[
        int | None, typer.Option(min=0, help="Seed of the test balls (default 0, or the study's).")
    ] = None,
    index: Annotated[
        list[int] | None, typer.Option(help="Show these episodes (0-based), e.g. --index 3 17.")
    ] = None,
    worst: Annotated[
        int | None, typer.Option(min=1, help="Show the episodes of lowest reward, worst first.")
    ] = None,
    outcome: Annotated[
        str | None,
        typer.Option(
            help="Show only success, failed, or one failure: net, long, wide, short, no_hit."
        ),
    ] = None,
    limit: Annotated[
        int | None, typer.Option(min=1, help=f"At most this many (default {DEFAULT_EPISODES}).")
    ] = None,
    params: Annotated[
        Path | None,
        typer.Option(help="BallParams JSON (default Table 1, a run's own, or the study's)."),
    ] = None,
    trajectory: Annotated[
        Path | None,
        typer.Option(help="Instead of episodes: a recording (.csv, .mcap, .hdf5, .zip)."),
    ] = None,
    record: Annotated[
        int, typer.Option(min=0, help="Which recording of a file that holds several (0-based).")
    ] = 0,
    points: Annotated[int, typer.Option(min=3, help="Samples of the recording fitted.")] = 20,
    no_spin: Annotated[bool, typer.Option("--no-spin", help="Predict without spin.")] = False,
    noise_mm: Annotated[float, typer.Option(min=0.01, help="σ of one position sample, mm.")] = 2.0,
    units: UnitsOption = None,
    frame: FrameOption = None,
    topic: TopicOption = None,
) -> None:
    """Write an interactive HTML page of test episodes or of a recording and its prediction."""
    check_output(out, "--out", [params, trajectory])
    from spinback.experiments.viewer import check_plotly

    check_plotly()  # before minutes of simulation, not after
    if trajectory is not None:
        episode_options = {
            "--run": run,
            "--study": study,
            "--index": index or None,
            "--worst": worst,
            "--outcome": outcome,
        }
        given = [name for name, value in episode_options.items() if value is not None]
        if given:
            raise typer.BadParameter(
                f"{', '.join(given)} choose episodes; --trajectory shows a recording",
                param_hint="--trajectory",
            )
        _recording_page(
            out=out,
            trajectory=trajectory,
            record=record,
            points=points,
            params=params,
            no_spin=no_spin,
            noise_mm=noise_mm,
            units=units,
            frame=frame,
            topic=topic,
        )
        return
    _episodes_page(
        out=out,
        policy=policy,
        group=group,
        run=run,
        study=study,
        episodes=episodes,
        seed=seed,
        params=params,
        index=index,
        worst=worst,
        outcome=outcome,
        limit=limit,
    )
