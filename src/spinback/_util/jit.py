"""numba's ``njit`` and ``prange`` for the flight kernels, without importing numba when its JIT
is off.

With ``NUMBA_DISABLE_JIT`` set (to a non-zero integer, as numba reads it), numba's decorators
return the Python functions unchanged and ``prange`` is ``range``. Importing numba only for
that costs 0.3-0.4 s of a process's start-up, a third of a ``spinback predict`` of a few
points, which runs its kernels interpreted for that reason
(:data:`spinback.cli.main.INTERPRETED_POINTS`). So this module imports numba only when the JIT
is on, and then also chooses numba's threading layer (below) before any kernel runs.

numba's default OpenMP threading layer resets the process-wide OpenMP thread count, which drags
torch (same process, ``learning/``) back to all cores where it spin-waits on these shared
machines (an LSTM step went from 24 ms to 1.8 s). The workqueue layer leaves OpenMP alone; a
user's ``NUMBA_THREADING_LAYER`` still wins.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["JIT_DISABLED", "jit_disabled", "njit", "prange"]


def jit_disabled(environ: Mapping[str, str] = os.environ) -> bool:
    """Whether numba would run its kernels interpreted: ``NUMBA_DISABLE_JIT`` is a non-zero
    integer (numba ignores a value that is not an integer, with a warning)."""
    value = environ.get("NUMBA_DISABLE_JIT", "0")
    try:
        return int(value) != 0
    except ValueError:
        return False


#: True when numba's JIT is off in this process (read once, at import, as numba does).
JIT_DISABLED = jit_disabled()

njit: Callable[..., Any]
prange: Callable[..., Any]

if JIT_DISABLED:

    def njit(*args: Any, **options: Any) -> Any:
        """numba.njit's stand-in: the function itself, used bare or with options."""
        if len(args) == 1 and callable(args[0]) and not options:
            return args[0]
        return lambda function: function

    prange = range
else:
    import numba

    if "NUMBA_THREADING_LAYER" not in os.environ:
        # numba.config fills in its options at import time, out of its type information's sight.
        numba.config.THREADING_LAYER = "workqueue"  # type: ignore[attr-defined]
    njit = numba.njit
    prange = numba.prange
