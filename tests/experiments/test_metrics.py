"""Metrics read the typed outcome: known inputs give known statistics."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.experiments.metrics import EpisodeErrors, summarize
from spinback.physics import Failure


def _errors(spin: bool = True) -> EpisodeErrors:
    success = np.array([True, True, True, False, False])
    failure = np.array([0, 0, 0, Failure.NET, Failure.NO_HIT], dtype=np.int8)
    landing = np.array([[0.01, -0.02], [0.03, 0.02], [-0.01, 0.0], [9.0, 9.0], [0.0, 0.0]])
    height = np.array([0.01, -0.01, 0.03, 5.0, 0.0])
    reward = np.array([0.9, 0.8, 0.7, -1.0, -1.0])
    spin_error = np.arange(15, dtype=float).reshape(5, 3) if spin else None
    return EpisodeErrors(success, failure, landing, height, reward, spin_error)


def test_summary_statistics_over_successes() -> None:
    r = summarize(_errors(), policy="fit", group="100-1-1-3", seed=3)
    assert r["eta"] == pytest.approx(0.6)
    assert r["episodes"] == 5 and r["seed"] == 3 and r["policy"] == "fit"
    assert r["landing_error_mean_m"] == pytest.approx([0.01, 0.0])
    assert r["landing_error_std_m"] == pytest.approx([0.02, 0.02])
    dist = np.linalg.norm([[0.01, -0.02], [0.03, 0.02], [-0.01, 0.0]], axis=1)
    assert r["landing_error_median_m"] == pytest.approx(np.median(dist))
    assert r["net_height_error_mean_m"] == pytest.approx(0.01)
    assert r["net_height_error_std_m"] == pytest.approx(0.02)
    assert r["spin_error_std_rad_s"] == pytest.approx([np.std([0, 3, 6, 9, 12], ddof=1)] * 3)
    assert r["mean_reward"] == pytest.approx(0.08)
    assert r["failures"] == {"net": 1, "long": 0, "wide": 0, "short": 0, "no_hit": 1}


def test_no_spin_estimate_and_no_success() -> None:
    e = _errors(spin=False)
    assert summarize(e, policy="x", group="g", seed=0)["spin_error_std_rad_s"] is None
    none = EpisodeErrors(
        np.zeros(2, bool),
        np.full(2, Failure.NET, np.int8),
        np.zeros((2, 2)),
        np.zeros(2),
        -np.ones(2),
        None,
    )
    r = summarize(none, policy="x", group="g", seed=0)
    assert r["eta"] == 0.0 and r["landing_error_mean_m"] is None


def test_concatenate_keeps_order() -> None:
    a, b = _errors(), _errors()
    joined = EpisodeErrors.concatenate([a, b])
    assert joined.success.shape == (10,)
    np.testing.assert_array_equal(joined.spin_error[5:], b.spin_error)
