"""Intervals and paired tests of the real-world study: what a success rate on N strokes says.

* :func:`wilson_interval`: the 95 % Wilson score interval of a success rate (k of n);
* :func:`paired_comparison`: two policies on the **same** strokes: the difference of their
  success rates with a 95 % interval, and McNemar's exact test on the strokes where they
  disagree (the strokes both win or both lose say nothing about which is better);
* :func:`seed_summary`: mean and 95 % t-interval of one number over seeds.

Pure functions of plain arrays and numbers (no study object), JSON-ready results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Z95", "paired_comparison", "seed_summary", "wilson_interval"]

#: The two-sided 95 % normal quantile.
Z95 = 1.959963984540054

#: Two-sided 97.5 % quantiles of Student's t for 1..10 degrees of freedom (95 % intervals).
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a success rate k/n (default 95 %); (0, 1) when n is 0."""
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # At k = 0 (k = n) the bound is exactly 0 (1); the formula gives it only up to rounding.
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _binomial_two_sided(k: int, n: int) -> float:
    """Exact two-sided p of k successes in n fair coin flips (McNemar's exact test)."""
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(k, n - k) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def paired_comparison(a: ArrayLike, b: ArrayLike, alpha: float = 0.05) -> dict[str, Any]:
    """Policy ``a`` against policy ``b`` on the same N strokes (success per stroke).

    Args:
        a: (N,) bool, stroke i returned successfully by policy a.
        b: (N,) bool, the same strokes by policy b.
        alpha: the test's level.

    Returns:
        ``n``; ``eta_a``, ``eta_b``; ``difference`` (η_a − η_b) with its 95 % interval
        ``difference_ci`` (the paired normal interval); ``a_only`` and ``b_only``, the strokes
        only a (only b) returned; ``p_value`` of McNemar's exact test; ``a_better``: the
        difference is positive and p < ``alpha``.

    Raises:
        ValueError: the arrays differ in shape or are not one-dimensional.
    """
    x, y = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"a and b must be (N,) over the same strokes, got {x.shape}, {y.shape}")
    n = int(x.size)
    a_only, b_only = int(np.sum(x & ~y)), int(np.sum(~x & y))
    diff = (a_only - b_only) / n if n else 0.0
    # Var of the mean paired difference: ((a_only + b_only)/n − diff²)/n.
    var = max((a_only + b_only) / n - diff * diff, 0.0) / n if n else 0.0
    half = Z95 * math.sqrt(var)
    p = _binomial_two_sided(min(a_only, b_only), a_only + b_only)
    return {
        "n": n,
        "eta_a": float(x.mean()) if n else None,
        "eta_b": float(y.mean()) if n else None,
        "difference": diff,
        "difference_ci": [diff - half, diff + half],
        "a_only": a_only,
        "b_only": b_only,
        "p_value": p,
        "a_better": diff > 0 and p < alpha,
    }


def seed_summary(values: Sequence[float]) -> dict[str, Any]:
    """Mean, sample std and 95 % t-interval of a number over seeds (interval None for one)."""
    v = np.asarray(list(values), dtype=np.float64)
    n = int(v.size)
    if n == 0:
        raise ValueError("seed_summary needs at least one value")
    mean = float(v.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": None, "ci": None}
    std = float(v.std(ddof=1))
    t = _T95[n - 2] if n - 2 < len(_T95) else Z95
    half = t * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci": [mean - half, mean + half]}
