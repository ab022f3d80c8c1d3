"""The study's statistics: confidence intervals over seeds and paired tests between policies.

* :func:`mean_ci`: the mean of a quantity over training seeds and its 95 % Student-t interval.
* :func:`mcnemar_exact`: two policies' successes on the same test balls, the exact McNemar test
  (a two-sided binomial test on the discordant balls).
* :func:`wilcoxon_distance`: their landing distances on the same balls, the Wilcoxon
  signed-rank test; a failed return counts as a miss at :data:`MISS_DISTANCE_M`.
* :func:`compare`: both tests for one pair of policies, JSON-ready, with the verdict at
  :data:`ALPHA`.

Every test is paired: the two policies stroke exactly the same balls (the test balls depend only
on the seed and the group), so a difference is judged ball by ball.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from spinback.experiments.metrics import EpisodeErrors

__all__ = [
    "ALPHA",
    "MISS_DISTANCE_M",
    "compare",
    "landing_distance",
    "mcnemar_exact",
    "mean_ci",
    "wilcoxon_distance",
]

#: Level of every test: a difference is called one when its two-sided p-value is below it
#: (each test on its own; the report's comparisons are not corrected for their number).
ALPHA = 0.05

#: m, the landing distance of a failed return in the signed-rank test. Any distance beyond
#: every landing on the table (its half is 1.37 m × 1.525 m) gives the same ranks: a failure
#: is farther than every success, and two failures tie (a zero difference, dropped).
MISS_DISTANCE_M = 10.0


def mean_ci(values: ArrayLike, level: float = 0.95) -> tuple[float, float | None]:
    """The mean of ``values`` and the half-width of its Student-t confidence interval.

    Half-width = t_{(1+level)/2, n−1} · s / √n, with s the sample standard deviation (ddof 1).

    Args:
        values: (n,) one value per seed.
        level: the interval's coverage.

    Returns:
        (mean, half-width); the half-width is None for a single value (no spread to go by).

    Raises:
        ValueError: no values, a non-finite one, or a level outside (0, 1).
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"mean_ci needs finite values, got {x.tolist()}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    mean = float(x.mean())
    if x.size == 1:
        return mean, None
    sem = float(x.std(ddof=1)) / math.sqrt(x.size)
    return mean, float(stats.t.ppf(0.5 + level / 2.0, x.size - 1)) * sem


def landing_distance(errors: EpisodeErrors) -> NDArray[np.float64]:
    """(N,) m, each ball's landing distance from its target; :data:`MISS_DISTANCE_M` where the
    return failed."""
    distance = np.linalg.norm(errors.landing_error, axis=1)
    return np.where(errors.success, distance, MISS_DISTANCE_M)


def mcnemar_exact(a: ArrayLike, b: ArrayLike) -> dict[str, Any]:
    """The exact McNemar test of two policies' successes on the same balls.

    Only the discordant balls count: ``a_only`` (a succeeds, b fails) and ``b_only``. Under
    "no difference" each discordant ball is a fair coin, so p is the two-sided binomial test
    of ``a_only`` out of ``a_only + b_only`` at 1/2 (p = 1 without a discordant ball).

    Args:
        a: (N,) bool, policy a's successes.
        b: (N,) bool, policy b's successes on the same balls.

    Returns:
        ``{"a_only": int, "b_only": int, "p": float}``.

    Raises:
        ValueError: shapes differ.
    """
    sa, sb = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if sa.shape != sb.shape:
        raise ValueError(f"paired successes must have one shape, got {sa.shape} and {sb.shape}")
    a_only, b_only = int(np.sum(sa & ~sb)), int(np.sum(~sa & sb))
    n = a_only + b_only
    p = 1.0 if n == 0 else float(stats.binomtest(a_only, n, 0.5).pvalue)
    return {"a_only": a_only, "b_only": b_only, "p": p}


def wilcoxon_distance(a: ArrayLike, b: ArrayLike) -> dict[str, Any]:
    """The Wilcoxon signed-rank test of two policies' landing distances on the same balls.

    Differences d = a − b; zeros (e.g. both failed) are dropped, the rest ranked by |d|
    (ties share their mean rank). ``rank_sum_a_farther`` is the rank sum of the balls where a
    lands farther, ``rank_sum_b_farther`` where b does; the larger tells which policy lands
    farther. p is scipy's two-sided test (``zero_method="wilcox"``; exact for small samples,
    the normal approximation beyond), 1 when every difference is zero.

    Args:
        a: (N,) m, policy a's landing distances (failures at :data:`MISS_DISTANCE_M`).
        b: (N,) m, policy b's on the same balls.

    Returns:
        ``{"balls": int (non-zero differences), "rank_sum_a_farther": float,
        "rank_sum_b_farther": float, "median_difference_m": float or None,
        "both_returned": int, "median_difference_both_returned_m": float or None,
        "p": float}``; ``median_difference_m`` is over all N differences (None when N = 0),
        ``median_difference_both_returned_m`` over the balls both returned (a distance below
        :data:`MISS_DISTANCE_M`; None when there is none), free of the miss distance.

    Raises:
        ValueError: shapes differ.
    """
    da, db = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if da.shape != db.shape:
        raise ValueError(f"paired distances must have one shape, got {da.shape} and {db.shape}")
    d = (da - db).ravel()
    both = (da < MISS_DISTANCE_M) & (db < MISS_DISTANCE_M)
    nonzero = d[d != 0.0]
    ranks = stats.rankdata(np.abs(nonzero))
    w_a, w_b = float(ranks[nonzero > 0].sum()), float(ranks[nonzero < 0].sum())
    p = 1.0 if nonzero.size == 0 else float(stats.wilcoxon(nonzero, zero_method="wilcox").pvalue)
    return {
        "balls": int(nonzero.size),
        "rank_sum_a_farther": w_a,
        "rank_sum_b_farther": w_b,
        "median_difference_m": float(np.median(d)) if d.size else None,
        "both_returned": int(both.sum()),
        "median_difference_both_returned_m": float(np.median(d[both.ravel()]))
        if both.any()
        else None,
        "p": p,
    }


def compare(
    a: Sequence[EpisodeErrors], b: Sequence[EpisodeErrors], *, names: tuple[str, str]
) -> dict[str, Any]:
    """Both paired tests of policy a against policy b, the balls of every seed pooled.

    Several seeds are pooled ball by ball: seed k's policy a and policy b stroke seed k's test
    balls, and every ball is one pair. The tests then ask whether the trained policies differ
    on these balls; the spread between training seeds is what the intervals of
    :func:`mean_ci` show.

    Args:
        a: per seed, policy a's errors.
        b: per seed, policy b's errors on the same balls (same order).
        names: (a's name, b's name).

    Returns:
        JSON-ready: ``a``, ``b``, ``balls``, ``success`` (:func:`mcnemar_exact` with
        ``differ``), ``landing`` (:func:`wilcoxon_distance` with ``differ``) and ``alpha``.

    Raises:
        ValueError: the seeds' counts or the balls per seed differ.
    """
    if len(a) != len(b) or not a:
        raise ValueError(f"compare needs one evaluation per seed for both, got {len(a)}, {len(b)}")
    success_a = np.concatenate([e.success for e in a])
    success_b = np.concatenate([e.success for e in b])
    success = mcnemar_exact(success_a, success_b)
    landing = wilcoxon_distance(
        np.concatenate([landing_distance(e) for e in a]),
        np.concatenate([landing_distance(e) for e in b]),
    )
    success["differ"] = success["p"] < ALPHA
    landing["differ"] = landing["p"] < ALPHA
    return {
        "a": names[0],
        "b": names[1],
        "balls": int(success_a.size),
        "alpha": ALPHA,
        "success": success,
        "landing": landing,
    }
