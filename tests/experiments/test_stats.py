"""The study's statistics against hand computations and scipy, on data whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.reproduce import seed_summary
from spinback.experiments.stats import (
    MISS_DISTANCE_M,
    compare,
    landing_distance,
    mcnemar_exact,
    mean_ci,
    wilcoxon_distance,
)


def test_mean_ci_is_the_student_t_interval_by_hand() -> None:
    # 0.80, 0.86, 0.83: mean 0.83, s = 0.03, t(0.975, 2) = 4.302653 (a t-table's value).
    mean, half = mean_ci([0.80, 0.86, 0.83])
    assert mean == pytest.approx(0.83)
    assert half == pytest.approx(4.302653 * 0.03 / math.sqrt(3), rel=1e-6)
    # Two seeds: t(0.975, 1) = 12.7062; s = |a − b| / √2.
    mean, half = mean_ci([1.0, 2.0])
    assert mean == 1.5 and half == pytest.approx(12.7062 * (1 / math.sqrt(2)) / math.sqrt(2), 1e-5)
    # A 90 % interval is narrower; no spread, no width; one value, no interval.
    assert mean_ci([1.0, 2.0], level=0.9)[1] < half
    assert mean_ci([0.5, 0.5, 0.5]) == (0.5, 0.0)
    assert mean_ci([0.7]) == (0.7, None)


@pytest.mark.parametrize("bad", [[], [1.0, math.nan], [math.inf]])
def test_mean_ci_refuses_what_has_no_interval(bad) -> None:
    with pytest.raises(ValueError):
        mean_ci(bad)


def test_mcnemar_counts_only_the_discordant_balls() -> None:
    # 10 balls only b returned, none only a: p = 2 · 0.5¹⁰, whatever the concordant balls.
    a = np.array([True] * 50 + [False] * 10 + [False] * 7)
    b = np.array([True] * 50 + [True] * 10 + [False] * 7)
    test = mcnemar_exact(a, b)
    assert test["a_only"] == 0 and test["b_only"] == 10
    assert test["p"] == pytest.approx(2 * 0.5**10)
    # Swapping the policies swaps the counts, not p; 6 vs 4 matches scipy's binomial test.
    assert mcnemar_exact(b, a) == {"a_only": 10, "b_only": 0, "p": test["p"]}
    a = np.array([True] * 6 + [False] * 4 + [True] * 20)
    b = np.array([False] * 6 + [True] * 4 + [True] * 20)
    assert mcnemar_exact(a, b)["p"] == pytest.approx(stats.binomtest(6, 10, 0.5).pvalue)
    assert mcnemar_exact(a, a) == {"a_only": 0, "b_only": 0, "p": 1.0}


def test_wilcoxon_matches_scipy_and_tells_the_direction() -> None:
    rng = np.random.default_rng(4)
    b = rng.uniform(0.0, 0.3, 40)
    a = b + rng.normal(0.05, 0.02, 40)  # a lands about 5 cm farther on every ball
    test = wilcoxon_distance(a, b)
    assert test["p"] == pytest.approx(stats.wilcoxon(a, b).pvalue)
    assert test["p"] < 1e-6 and test["rank_sum_a_farther"] > test["rank_sum_b_farther"]
    assert test["median_difference_m"] == pytest.approx(np.median(a - b))
    flipped = wilcoxon_distance(b, a)
    assert flipped["p"] == pytest.approx(test["p"])
    assert flipped["rank_sum_a_farther"] == test["rank_sum_b_farther"]
    # Symmetric noise and no shift: no difference to find.
    noise = wilcoxon_distance(b + rng.normal(0, 0.02, 40), b)
    assert noise["p"] > 0.05
    assert wilcoxon_distance(b, b)["p"] == 1.0


def _errors(success, distance) -> EpisodeErrors:
    success = np.asarray(success, dtype=bool)
    n = success.size
    landing = np.column_stack([np.asarray(distance, dtype=float), np.zeros(n)])
    return EpisodeErrors(
        success=success,
        failure=np.zeros(n, dtype=np.int8),
        landing_error=landing,
        net_height_error=np.zeros(n),
        reward=np.zeros(n),
        spin_error=None,
    )


def test_a_failure_is_a_miss_at_the_fixed_distance() -> None:
    e = _errors([True, False, True], [0.1, 0.02, 0.3])
    assert landing_distance(e) == pytest.approx([0.1, MISS_DISTANCE_M, 0.3])


def test_compare_pools_the_seeds_ball_by_ball() -> None:
    # Seed 0: a fails 8 balls that b returns; seed 1: the same. Pooled: 16 discordant balls.
    a0 = _errors([False] * 8 + [True] * 12, [0.0] * 8 + [0.05] * 12)
    b0 = _errors([True] * 20, [0.05] * 20)
    test = compare([a0, a0], [b0, b0], names=("drl", "fit"))
    assert test["balls"] == 40 and test["a"] == "drl" and test["b"] == "fit"
    assert test["success"]["b_only"] == 16 and test["success"]["differ"]
    assert test["success"]["p"] == pytest.approx(2 * 0.5**16)
    # The 16 failed returns are the only non-zero landing differences, all a farther.
    assert test["landing"]["balls"] == 16 and test["landing"]["differ"]
    assert test["landing"]["both_returned"] == 24
    assert test["landing"]["median_difference_both_returned_m"] == 0.0
    same = compare([b0], [b0], names=("drl", "fit"))
    assert not same["success"]["differ"] and not same["landing"]["differ"]
    with pytest.raises(ValueError):
        compare([a0], [b0, b0], names=("drl", "fit"))


def test_seed_summary_is_mean_ci_of_each_policy() -> None:
    def row(seed: int, policy: str, eta: float, median: float | None) -> dict:
        return {
            "group": "100-1-1-3",
            "policy": policy,
            "seed": seed,
            "eta": eta,
            "landing_error_median_all_m": median,
            "landing_within_m": {"0.2": eta / 2},
        }

    rows = [row(0, "drl", 0.8, 0.10), row(0, "fit", 0.9, 0.05), row(1, "drl", 0.7, None)]
    rows.append(row(1, "fit", 0.95, 0.07))
    summary = {r["policy"]: r for r in seed_summary(rows, "paper")}
    mean, half = mean_ci([0.9, 0.95])
    fit = summary["fit"]
    assert fit["setup"] == "paper" and fit["seeds"] == [0, 1]
    assert fit["eta_mean"] == pytest.approx(mean) and fit["eta_ci95"] == pytest.approx(half)
    assert fit["landing_error_median_all_mean_m"] == pytest.approx(0.06)
    assert fit["landing_within_0.2_m_mean"] == pytest.approx(mean / 2)
    # A seed without a median (over half failed) leaves the mean undefined, not biased.
    assert summary["drl"]["landing_error_median_all_mean_m"] is None
    assert summary["drl"]["eta_mean"] == pytest.approx(0.75)
