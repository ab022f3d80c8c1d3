"""``spinback train``: pre-train the encoder and train the agent of one group (resumable)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from spinback.cli._common import (
    ParamsOption,
    check_run_folder,
    console,
    load_params,
    read_json_object,
)

#: The options' values when neither the option nor the --config file gives one.
_DEFAULTS: dict[str, Any] = {
    "group": "100-0-0-0",
    "episodes": 50_000,
    "seed": 0,
    "encoder": "physics",
    "lead": None,
}


def _resolved(options: dict[str, Any], base: dict[str, Any], config: Path | None) -> dict[str, Any]:
    """group, episodes and seed: the option's value, else the config file's, else the default;
    an option that contradicts the file is refused, naming both."""
    out = {}
    for name, value in options.items():
        if value is not None and name in base and base[name] != value:
            raise typer.BadParameter(
                f"--{name} {value} contradicts {config}'s {name!r}: {base[name]!r}; give it in "
                "one place only",
                param_hint=f"--{name}",
            )
        out[name] = value if value is not None else base.get(name, _DEFAULTS[name])
    return out


def main(
    out: Annotated[Path, typer.Option(help="Run folder (re-run the command on it to resume).")],
    group: Annotated[
        str | None,
        typer.Option(
            help="Group W-nx-ny-nz, e.g. 100-1-1-3 [default: the config's, or 100-0-0-0]."
        ),
    ] = None,
    episodes: Annotated[
        int | None,
        typer.Option(
            min=1, help="Training episodes of the agent [default: the config's, or 50000]."
        ),
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option(min=0, help="Run seed (all randomness) [default: the config's, or 0]."),
    ] = None,
    params: ParamsOption = None,
    config: Annotated[
        Path | None,
        typer.Option(help="TrainConfig JSON of further hyperparameters (any subset of fields)."),
    ] = None,
    encoder: Annotated[
        str | None,
        typer.Option(
            help="physics (the fit's estimate, learned corrections) or paper (the paper's LSTM, "
            "with the sizes it was tuned with) [default: the config's, or physics]."
        ),
    ] = None,
    lead: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            max=2.0,
            help="Streaming window: every frame until LEAD s before the hit (physics encoder) "
            "[default: the config's, or the paper's 20 frames].",
        ),
    ] = None,
) -> None:
    """Train the DRL policy of one group; evaluate it with `evaluate --policy drl --checkpoint`."""
    # torch stays out of `spinback --help`
    from spinback.learning.config import PAPER_SETTINGS, TrainConfig
    from spinback.learning.train import train

    check_run_folder(out)
    ball = load_params(params)
    try:
        base: dict[str, Any] = read_json_object(config) if config is not None else {}
        options = {
            "group": group,
            "episodes": episodes,
            "seed": seed,
            "encoder": encoder,
            "lead": lead,
        }
        resolved = _resolved(options, base, config)
        preset = PAPER_SETTINGS if resolved["encoder"] == "paper" else {}
        cfg = TrainConfig.from_dict({**preset, **base, **resolved})
    except (OSError, ValueError) as exc:
        raise typer.BadParameter(str(exc)) from exc

    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=False) as bar:
        tasks: dict[str, Any] = {}

        def progress(phase: str, done: int, total: int, info: dict[str, float]) -> None:
            if phase not in tasks:
                label = "encoder steps" if phase == "encoder" else "episodes"
                tasks[phase] = bar.add_task(label, total=total, info="")
            text = ""
            if "moving_reward" in info:
                text = (
                    f"moving reward {info['moving_reward']:+.3f}  "
                    f"success {100 * info['moving_success']:.1f}%"
                )
            bar.update(tasks[phase], completed=done, info=text)

        try:
            result = train(cfg, out, params=ball, progress=progress)
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from exc
        except KeyboardInterrupt:
            console.print(f"interrupted: re-run the same command to resume from {out}")
            raise typer.Exit(130) from None

    enc = result.encoder
    console.print(
        f"trained {result.episodes} episodes of {cfg.group} in {result.wall_s['total']:.0f} s; "
        f"moving reward {result.moving_reward:+.3f}, success {100 * result.moving_success:.1f}%"
    )
    console.print(
        f"encoder (held out): hit position error mean {100 * enc['position_mean']:.1f} cm, "
        f"p95 {100 * enc['position_p95']:.1f} cm; velocity mean {enc['velocity_mean']:.3f} m/s, "
        f"p95 {enc['velocity_p95']:.3f} m/s"
    )
    counts = result.parameters
    console.print(
        f"parameters: LSTM {counts['lstm']} + actor {counts['actor']} + critics "
        f"{counts['critics']} = {counts['lstm_actor_critics']} (paper 22,981); "
        f"with the encoder head {counts['total']}"
    )
    console.print(
        f"run folder: {out}  (evaluate: spinback evaluate --policy drl --checkpoint {out})"
    )
