"""Input checks shared by the physics functions."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["as_vectors"]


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
