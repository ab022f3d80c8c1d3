"""Random draws for batches of balls from one generator or from one generator per ball.

Every drawing function of ``spinback.env`` takes ``rng``: either one
:class:`numpy.random.Generator` for the whole batch (the learner's fast path), or a sequence of
N generators, one per ball, in which case ball i's numbers come from ``rng[i]`` alone and in a
fixed order, so that its serve, target and noise do not depend on the other balls of the batch.
The vector env uses the second form to give the same episodes as N scalar envs. Both forms draw
standard uniforms with ``Generator.random``, which fills arrays in order, so for N = 1 they give
the same numbers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

RngLike = np.random.Generator | Sequence[np.random.Generator]


def check_rng(rng: RngLike, n: int) -> None:
    """Raise ValueError unless ``rng`` is a Generator or a sequence of ``n`` Generators."""
    if isinstance(rng, np.random.Generator):
        return
    if isinstance(rng, Sequence) and not isinstance(rng, str | bytes):
        if len(rng) != n:
            raise ValueError(f"rng: expected {n} generators (one per ball), got {len(rng)}")
        for i, g in enumerate(rng):
            if not isinstance(g, np.random.Generator):
                raise ValueError(f"rng[{i}] is not a numpy Generator: {g!r}")
        return
    raise ValueError(f"rng must be a numpy Generator or a sequence of them, got {rng!r}")


def uniform01(rng: RngLike, rows: NDArray[np.intp], shape: tuple[int, ...]) -> NDArray:
    """Standard uniforms in [0, 1) of shape (len(rows), *shape), one block per ball ``rows[i]``.

    With one generator the rows draw in turn from it; with one generator per ball, row i
    draws ``shape`` numbers from ``rng[rows[i]]``.
    """
    if isinstance(rng, np.random.Generator):
        return rng.random((rows.size, *shape))
    out = np.empty((rows.size, *shape))
    for k, i in enumerate(rows):
        out[k] = rng[int(i)].random(shape)
    return out
