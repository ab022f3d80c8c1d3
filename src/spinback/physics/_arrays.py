"""Input checks shared by the physics functions."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["as_vectors", "cross"]


def as_vectors(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as float64 vectors (last axis of length 3), or a ValueError naming ``name``.

    Raises:
        ValueError: the last axis is not 3 long, or a value is NaN or infinite (the error
            names the index of the first bad value).
    """
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have a last axis of length 3, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} has a non-finite value at index {tuple(int(i) for i in bad)}")
    return arr


def cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """a × b over the last axis (length 3), broadcasting the leading axes.

    Written out by components: ``np.cross`` costs ~20 µs per call in axis bookkeeping, which
    dominates the one-ball decision path (the planner solves the racket a dozen times).
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
