"""The ``spinback`` command line: one thin module per command, registered here.

Nothing below ``cli`` prints or parses arguments; each command module turns options into a
library call and prints its result with rich. ``spinback --version``, ``-h`` as ``--help``,
and ``python -m spinback`` as ``spinback``; a repeatable option takes several values after one
flag (``--groups A B``; :mod:`spinback.cli._app`); ``--json -`` writes the JSON to stdout and
everything else to stderr (docs/cli.md). Bad input deep in a command becomes a message, not a
traceback (:func:`spinback.cli._common.user_errors`).

Commands are imported when they run: ``spinback --help`` reads only the one-line summaries
below, so that it needs neither numpy, numba nor torch (tests/cli/test_main.py checks that
each summary is its command's own).
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Annotated, Any

import typer
from typer.core import TyperCommand

from spinback import __version__
from spinback.cli._app import SpinbackCommand, SpinbackGroup

#: name → (module of the command's ``main``, its one-line summary). One line per command.
COMMANDS: dict[str, tuple[str, str]] = {
    "evaluate": (
        "spinback.cli.evaluate",
        "Evaluate a policy and print η, landing and net-height errors, spin errors.",
    ),
    "reproduce": (
        "spinback.cli.reproduce",
        "Train the DRL policy per group, evaluate drl / traditional / fit / oracle, report.",
    ),
    "calibrate": (
        "spinback.cli.calibrate",
        "Calibrate the flight and table-rebound coefficients; print them with uncertainties.",
    ),
    "calibrate-racket": (
        "spinback.cli.calibrate_racket",
        "Calibrate the racket's rebound coefficients from a stroke log's measured outcomes.",
    ),
    "predict": (
        "spinback.cli.predict",
        "Fit the first samples with the physics; predict the bounce and the hit state.",
    ),
    "validate": (
        "spinback.cli.validate",
        "Predict held-out recordings' first bounces: blocked, tuning and cross-set splits.",
    ),
    "train": (
        "spinback.cli.train",
        "Train the DRL policy of one group; evaluate it with `evaluate --policy drl --checkpoint`.",
    ),
    "finetune": (
        "spinback.cli.finetune",
        "Fine-train the actor and critics on the logged strokes, as a lab would after a session.",
    ),
    "realworld": (
        "spinback.cli.realworld",
        "Pre-train, fine-train online in the stand-in world, compare five policies, report.",
    ),
    "replay": (
        "spinback.cli.replay",
        "Replay recordings through the stroke controller, frame by frame; score its predictions.",
    ),
    "view": (
        "spinback.cli.view",
        "Write an interactive HTML page of test episodes or of a recording and its prediction.",
    ),
    "sweep": (
        "spinback.cli.sweep",
        "Train and evaluate every (group, seed) cell on Ray or a process pool; mean ± 95 % CI.",
    ),
    "sb3": (
        "spinback.cli.sb3",
        "Train Stable-Baselines3 TD3 on the racket action per group; score it as sb3-td3.",
    ),
}


class _LazyCommand(TyperCommand):
    """A command known by its summary until it is run (or its own help is asked for)."""

    def __init__(self, name: str, module: str, summary: str) -> None:
        super().__init__(name, help=summary, short_help=summary)
        self._module = module
        self._loaded: Any = None

    def _real(self) -> Any:
        if self._loaded is None:
            from spinback.cli._common import user_errors  # imports the library

            sub = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
            command = importlib.import_module(self._module).main
            sub.command(self.name, cls=SpinbackCommand)(user_errors(command))
            self._loaded = typer.main.get_command(sub)
        return self._loaded

    def make_context(self, *args: Any, **kwargs: Any) -> Any:
        return self._real().make_context(*args, **kwargs)

    def invoke(self, ctx: Any) -> Any:
        return self._real().invoke(ctx)

    def get_params(self, ctx: Any) -> list[Any]:
        return self._real().get_params(ctx)

    def shell_complete(self, ctx: Any, incomplete: str) -> list[Any]:
        return self._real().shell_complete(ctx, incomplete)


class _LazyGroup(SpinbackGroup):
    """The commands of :data:`COMMANDS`, each imported on first use."""

    def list_commands(self, ctx: Any) -> list[str]:
        return [*super().list_commands(ctx), *(n for n in COMMANDS if n not in self.commands)]

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        if cmd_name not in self.commands and cmd_name in COMMANDS:
            module, summary = COMMANDS[cmd_name]
            self.commands[cmd_name] = _LazyCommand(cmd_name, module, summary)
        return super().get_command(ctx, cmd_name)


app = typer.Typer(
    name="spinback",
    help="Return spinning table-tennis balls to a chosen landing point.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
    cls=_LazyGroup,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"spinback {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Return spinning table-tennis balls to a chosen landing point (spinback --help)."""
    from spinback.cli._common import console  # the library, only when a command runs

    # Messages go to stdout unless a command writes its JSON there (--json -).
    console.stderr = False


#: ``spinback predict``'s default ``--points`` (read here before the command is parsed).
PREDICT_POINTS = 20
#: ``spinback predict`` fits of at most this many points run the flight kernels interpreted.
INTERPRETED_POINTS = 40


def interpret_small_fit(argv: list[str]) -> bool:
    """Have numba run the kernels as plain Python in a ``spinback predict`` of few points.

    One ball's fit of the default 20 points flies about 9,000 ball-steps: about 0.1 s as
    Python, against numba's own start-up of about 0.7 s (its import, then its CPU target's
    set-up at the first call of a cached kernel). With the JIT off numba is not imported at all
    (:mod:`spinback._util.jit`), so the command takes about 0.7 s instead of 1.3
    (docs/performance.md). It is the same source, run by the interpreter
    (``NUMBA_DISABLE_JIT``), so the same numbers (tests/cli/test_predict_startup.py). From
    about 45 points the compiled kernels pay for their start-up; above
    :data:`INTERPRETED_POINTS` they are used. Only for the console entry point, before
    numba is imported, and never over a ``NUMBA_DISABLE_JIT`` the user has set.

    Args:
        argv: the command line after the program name.

    Returns:
        Whether the kernels will run interpreted.
    """
    if not argv or argv[0] != "predict" or "numba" in sys.modules:
        return False
    if "NUMBA_DISABLE_JIT" in os.environ:
        return False
    points = PREDICT_POINTS
    for i, arg in enumerate(argv):
        value = arg.partition("=")[2] if arg.startswith("--points=") else None
        if arg == "--points" and i + 1 < len(argv):
            value = argv[i + 1]
        if value is not None:
            try:
                points = int(value)
            except ValueError:
                return False  # typer refuses it with its own message
    if points > INTERPRETED_POINTS:
        return False
    os.environ["NUMBA_DISABLE_JIT"] = "1"
    return True


def main() -> None:  # pragma: no cover - console entry point
    interpret_small_fit(sys.argv[1:])
    app(prog_name="spinback")
