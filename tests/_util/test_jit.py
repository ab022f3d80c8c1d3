"""The kernels' numba shim: numba only when its JIT is on, the same functions either way."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from spinback._util.jit import jit_disabled


@pytest.mark.parametrize(
    ("value", "disabled"),
    [(None, False), ("0", False), ("1", True), ("2", True), (" 1 ", True), ("yes", False)],
)
def test_the_jit_is_off_as_numba_reads_its_variable(value: str | None, disabled: bool) -> None:
    environ = {} if value is None else {"NUMBA_DISABLE_JIT": value}
    assert jit_disabled(environ) is disabled


STAND_IN = """
import sys
from spinback._util.jit import njit, prange

@njit
def bare(x):
    return x + 1

@njit(cache=True, parallel=True)
def with_options(n):
    return sum(i for i in prange(n))

print(type(bare).__name__, bare(1), type(with_options).__name__, with_options(4),
      "numba" in sys.modules)
"""


def test_with_the_jit_off_the_kernels_are_plain_functions_and_numba_is_not_imported() -> None:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run(
        [sys.executable, "-c", STAND_IN], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["function", "2", "function", "6", "False"]
