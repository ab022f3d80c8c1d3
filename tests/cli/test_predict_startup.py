"""``spinback predict`` of a few points runs the flight kernels interpreted (numba's start-up
costs more than the fit), and gives the compiled kernels' numbers to the last digit."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from spinback.calibrate import load_datasets
from spinback.cli import main as cli_main
from spinback.data import Trajectory, trajectory_csv

RUN = """
import sys
from spinback.cli.main import main
sys.argv = ["spinback", *sys.argv[1:]]
try:
    main()
finally:
    import spinback.physics._kernel as k
    how = "interpreted" if type(k.fly_serial).__name__ == "function" else "compiled"
    print(how, "with numba" if "numba" in sys.modules else "without numba")
"""


def _recording(tmp_path):  # type: ignore[no-untyped-def]
    tr = next(iter(load_datasets().values()))[0]
    path = tmp_path / "ball.csv"
    path.write_text(trajectory_csv(Trajectory(t=tr.t, positions=tr.positions)))
    return path


def _predict(recording, name: str, extra: dict[str, str], *args: str) -> tuple[bytes, str]:  # type: ignore[no-untyped-def]
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"} | extra
    out = recording.with_name(f"{name}.json")
    res = subprocess.run(
        [sys.executable, "-c", RUN, "predict", "--trajectory", str(recording),
         "--json", str(out), *args],
        capture_output=True, text=True, env=env, check=False, timeout=600,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return out.read_bytes(), res.stdout.strip().splitlines()[-1]


def test_few_points_run_interpreted_with_the_compiled_numbers(tmp_path) -> None:
    recording = _recording(tmp_path)
    fast, how = _predict(recording, "default", {})
    assert how == "interpreted without numba"  # its import alone is a third of the command
    compiled, how = _predict(recording, "compiled", {"NUMBA_DISABLE_JIT": "0"})
    assert how == "compiled with numba"  # the user's setting wins
    assert fast == compiled
    _, how = _predict(recording, "many", {}, "--points", str(cli_main.INTERPRETED_POINTS + 1))
    assert how == "compiled with numba"


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["predict", "--trajectory", "b.csv", "--json", "o.json"], True),
        (["predict", "--points", "40", "--trajectory", "b.csv"], True),
        (["predict", "--points=41", "--trajectory", "b.csv"], False),
        (["predict", "--points", "many"], False),  # typer's own message follows
        (["calibrate", "--data", "d"], False),
        ([], False),
    ],
)
def test_which_command_lines_interpret(monkeypatch, argv, expected) -> None:
    monkeypatch.setattr(os, "environ", {})
    monkeypatch.delitem(sys.modules, "numba", raising=False)
    assert cli_main.interpret_small_fit(argv) is expected
    assert (os.environ.get("NUMBA_DISABLE_JIT") == "1") is expected


def test_never_once_numba_is_imported_or_set_by_the_user(monkeypatch) -> None:
    import numba  # noqa: F401

    monkeypatch.setattr(os, "environ", {})
    assert not cli_main.interpret_small_fit(["predict"])
    monkeypatch.delitem(sys.modules, "numba")
    monkeypatch.setattr(os, "environ", {"NUMBA_DISABLE_JIT": "0"})
    assert not cli_main.interpret_small_fit(["predict"])
    assert os.environ == {"NUMBA_DISABLE_JIT": "0"}
