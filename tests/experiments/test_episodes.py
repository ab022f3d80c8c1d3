"""The kept test episodes: the same balls and outcomes as ``evaluate``, their scenes, choosing
episodes by index, outcome and reward."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.env.render import episode_scene
from spinback.experiments.episodes import OUTCOMES, select_episodes, stroke_test_balls
from spinback.experiments.evaluate import evaluate_policy, make_policy
from spinback.experiments.metrics import EpisodeErrors
from spinback.physics import BallParams, Failure

PARAMS = BallParams()


@pytest.fixture(scope="module")
def played():
    policy = make_policy("traditional", "300-2-2-5", PARAMS)
    return policy, stroke_test_balls(policy, "300-2-2-5", episodes=45, seed=3, batch=20)


def test_the_same_balls_and_outcomes_as_evaluate(played) -> None:
    policy, kept = played
    evaluation = evaluate_policy(policy, "300-2-2-5", episodes=45, seed=3, batch=20)
    for name in ("success", "failure", "landing_error", "net_height_error", "reward"):
        np.testing.assert_array_equal(getattr(kept.errors, name), getattr(evaluation.errors, name))
    assert len(kept) == 45 and kept.policy == "traditional" and kept.group == "300-2-2-5"
    # The traditional policy misses some of these strongly spinning balls: both outcomes occur.
    assert kept.errors.success.any() and not kept.errors.success.all()


def test_scenes_are_the_episodes_own(played) -> None:
    _, kept = played
    for i in (0, 19, 20, 44):  # either side of a batch boundary
        scene = kept.scene(i)
        batch = kept._batches[i // 20]
        own = episode_scene(batch.tasks, i % 20, PARAMS, batch.command, batch.result)
        np.testing.assert_array_equal(scene.incoming, own.incoming)
        np.testing.assert_array_equal(scene.target, own.target)
        assert scene.caption == own.caption
        assert ("success" in scene.caption) == (kept.outcome(i) == "success")
    with pytest.raises(ValueError, match="episode 45 is not among the 45"):
        kept.scene(45)


def _errors(reward, failure) -> EpisodeErrors:
    failure = np.asarray(failure, dtype=np.int8)
    n = failure.size
    return EpisodeErrors(
        success=failure == 0,
        failure=failure,
        landing_error=np.zeros((n, 2)),
        net_height_error=np.zeros(n),
        reward=np.asarray(reward, dtype=np.float64),
        spin_error=None,
    )


def test_select_by_reward_outcome_and_index() -> None:
    net, long = int(Failure.NET), int(Failure.LONG)
    errors = _errors([0.5, -1.0, 0.2, -1.0, 0.9, -0.3], [0, net, 0, long, 0, net])
    assert select_episodes(errors, worst=3).tolist() == [1, 3, 5]  # ties in episode order
    assert select_episodes(errors, outcome="failed").tolist() == [1, 3, 5]
    assert select_episodes(errors, outcome="net", worst=1).tolist() == [1]
    assert select_episodes(errors, outcome="success", worst=2).tolist() == [2, 0]
    assert select_episodes(errors, outcome="wide").tolist() == []
    assert select_episodes(errors, limit=2).tolist() == [0, 1]
    assert select_episodes(errors, index=[4, 0]).tolist() == [4, 0]
    assert set(OUTCOMES) == {"success", "failed", "net", "long", "wide", "short", "no_hit"}
    with pytest.raises(ValueError, match="episode 6 is not among the 6"):
        select_episodes(errors, index=[6])
    with pytest.raises(ValueError, match="not both"):
        select_episodes(errors, index=[1], worst=2)
    with pytest.raises(ValueError, match="outcome must be one of"):
        select_episodes(errors, outcome="bad")
