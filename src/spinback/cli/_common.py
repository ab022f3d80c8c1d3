"""Helpers shared by the command modules: parameter files, results tables, JSON output."""

from __future__ import annotations

import functools
import json
import shlex
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Annotated, Any, ParamSpec, TypeVar

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from spinback._util.io import atomic_write_text, check_output_file, check_output_folder, read_json
from spinback.data import CSV_UNITS, DataError, FrameTransform, read_frame
from spinback.physics import BallParams, PhysicsError

console = Console(width=None if sys.stdout.isatty() else 160)


def progress_bar() -> Progress:
    """The progress display of the long commands: description, bar, done/total, elapsed."""
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    )


P = ParamSpec("P")
R = TypeVar("R")


def user_errors(command: Callable[P, R]) -> Callable[P, R]:
    """Turn the errors that bad input causes deep in a command into a message, not a traceback.

    ValueError (every spinback validation), OSError (a file that cannot be read or written),
    PhysicsError (a flight that diverged: the message names the ball and the likely cause) and
    MemoryError become an ``Invalid value:`` message with exit status 2, like typer's own
    checks; typer's errors and exits pass through unchanged.
    """

    @functools.wraps(command)
    def run(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return command(*args, **kwargs)
        except (typer.TyperException, typer.Exit, typer.Abort):
            raise
        except PhysicsError as exc:
            raise typer.BadParameter(f"the simulation cannot fly this ball: {exc}") from exc
        except MemoryError as exc:
            raise typer.BadParameter(
                "out of memory: the settings or the input are too large for this machine"
            ) from exc
        except (ValueError, OSError) as exc:
            raise typer.BadParameter(str(exc)) from exc

    return run


def check_output(path: Path | None, option: str, inputs: Iterable[Path | None] = ()) -> None:
    """Check a result file before the work: refuse a folder, a path under a file, an unwritable
    folder or one of the command's inputs (it would be overwritten), naming ``option``."""
    if path is None or str(path) == "-":  # "-": stdout, nothing to check
        return
    files: list[Path] = []
    for source in inputs:
        if source is None:
            continue
        source = Path(source)
        files.extend(sorted(source.iterdir()) if source.is_dir() else [source])
    try:
        check_output_file(path, "the file", files)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint=option) from exc


def check_run_folder(path: Path, option: str = "--out") -> None:
    """Check a run folder before the work: a folder (or none yet) that can be written."""
    try:
        check_output_folder(path, "the folder")
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint=option) from exc


def command_line(name: str) -> str:
    """The command as the user typed it (recorded in reports)."""
    return f"spinback {name} " + shlex.join(sys.argv[2:]) if len(sys.argv) > 1 else ""


def load_params(path: Path | None) -> BallParams:
    """Table 1 parameters, or those of a ``BallParams`` JSON (``spinback calibrate``)."""
    if path is None:
        return BallParams()
    try:
        return BallParams.load(path)
    except (OSError, ValueError) as exc:
        raise typer.BadParameter(str(exc), param_hint="--params") from exc


#: ``--units``: the position unit of a lab's CSV files.
UnitsOption = Annotated[
    str | None,
    typer.Option(
        "--units",
        help="Position unit of CSV files without units in their header: m or mm (default m; "
        "a file in millimetres is refused with a hint).",
    ),
]
#: ``--frame``: a lab frame (docs/cli.md).
FrameOption = Annotated[
    Path | None,
    typer.Option(
        "--frame",
        help="FRAME.json: the rigid transform from the recordings' lab frame into the world "
        "frame (rotation and translation; docs/cli.md).",
    ),
]

#: ``--params``: the ball parameters of a run (a calibration's output).
ParamsOption = Annotated[
    Path | None, typer.Option(help="BallParams JSON (from spinback calibrate).")
]
#: ``--groups``: the study's groups, several values after one flag.
GroupsOption = Annotated[
    list[str] | None,
    typer.Option("--groups", help="Groups W-nx-ny-nz (one flag, several values)."),
]

#: ``--topic``: the topic of a ROS 2 MCAP file.
TopicOption = Annotated[
    str | None,
    typer.Option(
        "--topic",
        help="Topic of a .mcap file's geometry_msgs/msg/PointStamped ball positions "
        "(default: its only PointStamped topic).",
    ),
]


def lab_units(units: str | None) -> str | None:
    """``--units`` checked."""
    if units is not None and units not in CSV_UNITS:
        raise typer.BadParameter(f"{units!r} is not {' or '.join(CSV_UNITS)}", param_hint="--units")
    return units


def lab_frame(path: Path | None) -> FrameTransform | None:
    """The transform of ``--frame FRAME.json`` (None without one)."""
    if path is None:
        return None
    try:
        return read_frame(path)
    except DataError as exc:
        raise typer.BadParameter(str(exc), param_hint="--frame") from exc


def read_json_object(path: Path) -> dict[str, Any]:
    """A JSON object from a file the user gave us (parsed and checked, never executed)."""
    try:
        data = read_json(Path(path))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read a JSON object ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def json_to_stdout(path: Path | None) -> bool:
    """True when ``path`` is ``-`` (``--json -``): the JSON goes to stdout, so from now on every
    message of the command goes to stderr."""
    if path is not None and str(path) == "-":
        console.stderr = True
        return True
    return False


def write_json(path: Path, data: Any) -> str:
    """Write ``data`` as indented JSON, atomically; to stdout for ``-``.

    Returns:
        Where it went, for the command's message (``stdout`` or the path).
    """
    text = json.dumps(data, indent=2) + "\n"
    if str(path) == "-":
        typer.echo(text, nl=False)
        return "stdout"
    atomic_write_text(path, text)
    return str(path)


def _mm(x: float | list[float] | None) -> str:
    if x is None:
        return "—"
    if isinstance(x, list):
        return " / ".join(f"{1e3 * v:.0f}" for v in x)
    return f"{1e3 * x:.0f}"


def results_table(rows: list[dict[str, Any]], title: str) -> Table:
    """A rich table of results objects (docs/architecture.md), one row per policy × group."""
    table = Table(title=title)
    for col in (
        "group",
        "policy",
        "η",
        "landing mean x/y mm",
        "landing std x/y mm",
        "net mean/std mm",
        "spin std x/y/z rad/s",
        "reward",
    ):
        table.add_column(col, justify="right" if col not in ("group", "policy") else "left")
    for r in rows:
        spin = r.get("spin_error_std_rad_s")
        table.add_row(
            r["group"],
            r["policy"],
            f"{100 * r['eta']:.1f} %",
            _mm(r["landing_error_mean_m"]),
            _mm(r["landing_error_std_m"]),
            f"{_mm(r['net_height_error_mean_m'])} / {_mm(r['net_height_error_std_m'])}",
            "—" if spin is None else " / ".join(f"{v:.0f}" for v in spin),
            f"{r['mean_reward']:.3f}",
        )
    return table
