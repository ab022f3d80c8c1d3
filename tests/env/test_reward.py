"""Reward Eqs. (24)-(28): the reference vectors, continuity, bounds and config checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spinback.env.reward import (
    RewardConfig,
    distance_loss,
    height_loss,
    outcome_reward,
    return_errors,
    reward,
)
from spinback.physics import Failure, ReturnOutcome

CFG = RewardConfig()


def test_constants_match_vectors(vectors: dict) -> None:
    for name, value in vectors["reward"]["constants"].items():
        assert getattr(CFG, name) == value, name


def test_reward_vectors(vectors: dict) -> None:
    cases = vectors["reward"]["cases"]
    dP = np.array([c["dP"] for c in cases])
    dH = np.array([c["dH"] for c in cases])
    ok = np.array([c["success"] for c in cases])
    got = reward(dP, dH, ok)
    np.testing.assert_allclose(got, [c["reward"] for c in cases], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("loss", "thresholds"),
    [
        (lambda e: distance_loss(np.stack([e, np.zeros_like(e)], axis=-1)), (CFG.c1, CFG.c2)),
        (height_loss, (CFG.f1, CFG.f2)),
    ],
)
def test_continuity_27_28(loss, thresholds) -> None:
    """Both losses are continuous at their thresholds (Eqs. 27-28) and, with these constants,
    have matching slopes at the first one; they are non-decreasing and capped at 1."""
    eps = 1e-9
    for t in thresholds:
        left, right = loss(np.array([t - eps, t + eps]))
        assert abs(left - right) < 1e-7
    t1 = thresholds[0]
    s_left = (loss(np.array([t1 - eps]))[0] - loss(np.array([t1 - 2 * eps]))[0]) / eps
    s_right = (loss(np.array([t1 + 2 * eps]))[0] - loss(np.array([t1 + eps]))[0]) / eps
    assert s_left == pytest.approx(s_right, rel=1e-4)
    e = np.linspace(0.0, 1.5, 3001)
    values = loss(e)
    assert np.all(np.diff(values) >= -1e-15)
    assert values[0] == 0.0 and values.max() == 1.0


def test_height_loss_is_symmetric_and_distance_is_isotropic() -> None:
    h = np.array([0.03, 0.1, 0.3])
    np.testing.assert_array_equal(height_loss(h), height_loss(-h))
    r, a = 0.2, np.linspace(0, 2 * np.pi, 7)
    d = distance_loss(np.stack([r * np.cos(a), r * np.sin(a)], axis=-1))
    np.testing.assert_allclose(d, d[0], rtol=1e-12)


def test_reward_bounds_and_failure() -> None:
    rng = np.random.default_rng(0)
    dP = rng.normal(0, 0.5, (1000, 2))
    dH = rng.normal(0, 0.3, 1000)
    ok = rng.random(1000) < 0.7
    r = reward(dP, dH, ok)
    assert np.all(r[~ok] == -1.0)
    assert np.all((r >= -1.0) & (r <= 1.0))
    np.testing.assert_allclose(r[ok], np.maximum(1 - distance_loss(dP) - height_loss(dH), -1)[ok])


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="discontinuous at c1"):
        RewardConfig(a0=11.0)
    with pytest.raises(ValueError, match="discontinuous at f2"):
        RewardConfig(e2=-0.8)
    with pytest.raises(ValueError, match="0 < c1 < c2 < 1"):
        RewardConfig(c2=1.5)
    with pytest.raises(ValueError, match="d2 > d1 > 0"):
        RewardConfig(d2=3.0)
    with pytest.raises(ValueError, match="finite"):
        RewardConfig(a1=float("nan"))
    with pytest.raises(ValueError, match="dP"):
        distance_loss(np.array([np.nan, 0.0]))
    # The config is frozen and carries its fields into the functions.
    with pytest.raises(dataclasses.FrozenInstanceError):
        CFG.a0 = 1.0  # type: ignore[misc]


def test_outcome_reward_reads_the_outcome() -> None:
    out = ReturnOutcome(
        success=np.array([True, False]),
        failure=np.array([Failure.NONE, Failure.NET], dtype=np.int8),
        landed=np.array([True, False]),
        landing=np.array([[0.05, -0.8], [0.0, 0.0]]),
        net_crossed=np.array([True, True]),
        net_height=np.array([0.32, 0.1]),
    )
    target = np.array([[0.0, -0.8], [0.0, -0.8]])
    dP, dH = return_errors(out, target, np.array([0.30, 0.30]))
    np.testing.assert_allclose(dP, [[0.05, 0.0], [0.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(dH, [0.02, 0.0], atol=1e-15)
    np.testing.assert_allclose(outcome_reward(out, target, [0.3, 0.3]), [0.959, -1.0], atol=1e-12)
