"""The study's intervals and paired tests."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.experiments.realworld_stats import paired_comparison, seed_summary, wilson_interval


def test_wilson_interval_covers_the_rate_and_narrows_with_n() -> None:
    lo, hi = wilson_interval(80, 100)
    # The textbook values of 80 of 100: 0.711 to 0.867.
    assert (lo, hi) == pytest.approx((0.7112, 0.8666), abs=1e-4)
    lo2, hi2 = wilson_interval(800, 1000)
    assert hi2 - lo2 < (hi - lo) / 3
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_wilson_interval_covers_the_truth_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(2000):
        k = int(rng.binomial(200, 0.85))
        lo, hi = wilson_interval(k, 200)
        hits += lo <= 0.85 <= hi
    assert 0.93 < hits / 2000 < 0.97


def test_paired_comparison_counts_the_discordant_strokes() -> None:
    a = np.array([1, 1, 1, 1, 0, 0, 1, 1, 1, 1] * 10, dtype=bool)
    b = np.array([1, 0, 0, 0, 0, 0, 1, 1, 1, 1] * 10, dtype=bool)
    c = paired_comparison(a, b)
    assert (c["a_only"], c["b_only"]) == (30, 0)
    assert c["difference"] == pytest.approx(0.3) and c["p_value"] < 1e-6 and c["a_better"]
    lo, hi = c["difference_ci"]
    assert lo < 0.3 < hi
    back = paired_comparison(b, a)
    assert back["p_value"] == c["p_value"] and not back["a_better"]
    same = paired_comparison(a, a)
    assert same["p_value"] == 1.0 and same["difference_ci"] == [0.0, 0.0]


def test_paired_comparison_of_a_small_lead_is_not_significant() -> None:
    a = np.zeros(500, dtype=bool)
    b = np.zeros(500, dtype=bool)
    a[:24], b[24:38] = True, True  # 24 strokes only a, 14 only b
    c = paired_comparison(a, b)
    assert c["difference"] > 0 and c["p_value"] > 0.05 and not c["a_better"]
    with pytest.raises(ValueError, match="same strokes"):
        paired_comparison(a, b[:10])


def test_seed_summary() -> None:
    s = seed_summary([0.80, 0.84, 0.82])
    assert s["mean"] == pytest.approx(0.82) and s["ci"][0] < 0.80 and s["ci"][1] > 0.84
    assert seed_summary([0.5])["ci"] is None
    with pytest.raises(ValueError):
        seed_summary([])
