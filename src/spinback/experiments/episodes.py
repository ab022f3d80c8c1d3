"""A policy's test episodes, kept whole to be looked at: serves, strokes, returns, scenes.

:func:`stroke_test_balls` strokes the same seeded test balls as
:func:`~spinback.experiments.evaluate.evaluate_policy` (same generator, same batches, so the
same balls and the same outcomes), and keeps every batch's tasks, strokes and results, so that
any episode can be drawn afterwards (:func:`~spinback.env.render.episode_scene`).
:func:`select_episodes` picks episodes by index or by outcome, e.g. the ten worst.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from spinback.control.types import Policy, RacketCommand
from spinback.env.episode import EpisodeResult, TaskBatch, TaskConfig
from spinback.env.groups import Group, parse_group
from spinback.env.render import EpisodeScene, episode_scene
from spinback.experiments.evaluate import stroked_batches, task_for_test_balls
from spinback.experiments.metrics import EpisodeErrors
from spinback.physics import BallParams, Failure

__all__ = ["OUTCOMES", "StrokedEpisodes", "select_episodes", "stroke_test_balls"]

#: What ``select_episodes(outcome=...)`` takes: success, failed, or one failure's name.
OUTCOMES = ("success", "failed", *(f.name.lower() for f in Failure if f is not Failure.NONE))


@dataclass(frozen=True)
class _Batch:
    start: int
    tasks: TaskBatch
    command: RacketCommand
    result: EpisodeResult


@dataclass(frozen=True)
class StrokedEpisodes:
    """Every test episode of one policy on one group.

    Attributes:
        policy: the policy's name.
        group: the group's name.
        seed: the evaluation seed.
        params: the ball parameters the episodes were flown with.
        errors: the per-episode errors (as :func:`evaluate_policy` reports them).
    """

    policy: str
    group: str
    seed: int
    params: BallParams
    errors: EpisodeErrors
    _batches: tuple[_Batch, ...]

    def __len__(self) -> int:
        return int(self.errors.reward.shape[0])

    def scene(self, i: int) -> EpisodeScene:
        """The scene of episode ``i`` (0 ≤ i < len): serve, frames, stroke, return, target."""
        if not 0 <= i < len(self):
            raise ValueError(f"episode {i} is not among the {len(self)} test episodes")
        batch = next(b for b in reversed(self._batches) if b.start <= i)
        return episode_scene(batch.tasks, i - batch.start, self.params, batch.command, batch.result)

    def outcome(self, i: int) -> str:
        """``success`` or the failure's name (``net``, ``long``, ...) of episode ``i``."""
        if self.errors.success[i]:
            return "success"
        return Failure(int(self.errors.failure[i])).name.lower()


def stroke_test_balls(
    policy: Policy,
    group: Group | str,
    *,
    episodes: int = 1000,
    seed: int = 0,
    params: BallParams | None = None,
    task: TaskConfig | None = None,
    batch: int = 1000,
    lead: float | None = None,
) -> StrokedEpisodes:
    """Stroke the seeded test balls of ``group`` with ``policy``, keeping every episode.

    The arguments are :func:`~spinback.experiments.evaluate.evaluate_policy`'s: the same
    arguments give the same balls and the same outcomes.

    Args:
        policy: any batched policy.
        group: the group (spin range and noise).
        episodes: number of test balls.
        seed: evaluation seed.
        params: the simulated world's ball parameters (Table 1 by default).
        task: the episode setting (the group is replaced by ``group``).
        batch: balls per batched call.
        lead: s, a streaming window that ends ``lead`` before the hitting plane (None: the
            task's).
    """
    group = parse_group(group)
    params = params or BallParams()
    strokes = list(
        stroked_batches(
            policy,
            group,
            episodes=episodes,
            seed=seed,
            params=params,
            task=task_for_test_balls(group, task, lead),
            batch=batch,
        )
    )
    batches = [_Batch(b.start, b.tasks, b.decision.command, b.result) for b in strokes]
    parts = [b.errors for b in strokes]
    return StrokedEpisodes(
        policy=policy.name,
        group=group.name,
        seed=seed,
        params=params,
        errors=EpisodeErrors.concatenate(parts),
        _batches=tuple(batches),
    )


def select_episodes(
    errors: EpisodeErrors,
    *,
    index: Sequence[int] = (),
    worst: int | None = None,
    outcome: str | None = None,
    limit: int | None = None,
) -> NDArray[np.int64]:
    """Indices of the episodes to look at.

    Args:
        errors: the episodes' errors.
        index: these episodes, in this order (the other options then filter nothing).
        worst: the ``worst`` episodes of lowest reward, worst first (after ``outcome``).
        outcome: only episodes of this outcome (:data:`OUTCOMES`).
        limit: at most this many, the first in episode order (or worst first).

    Returns:
        (K,) episode indices.

    Raises:
        ValueError: an index out of range, an unknown outcome, non-positive counts.
    """
    n = int(errors.reward.shape[0])
    if index:
        bad = [i for i in index if not 0 <= i < n]
        if bad:
            raise ValueError(f"episode {bad[0]} is not among the {n} test episodes")
        if worst is not None or outcome is not None:
            raise ValueError("choose episodes by index or by outcome/worst, not both")
        return np.asarray(index, dtype=np.int64)[:limit]
    for name, value in (("worst", worst), ("limit", limit)):
        if value is not None and value < 1:
            raise ValueError(f"{name} must be at least 1, got {value!r}")
    keep = np.ones(n, dtype=bool)
    if outcome is not None:
        if outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {', '.join(OUTCOMES)}, got {outcome!r}")
        if outcome == "success":
            keep = errors.success.copy()
        elif outcome == "failed":
            keep = ~errors.success
        else:
            keep = errors.failure == int(Failure[outcome.upper()])
    chosen = np.flatnonzero(keep)
    if worst is not None:
        # Lowest reward first; ties in episode order (a stable sort).
        chosen = chosen[np.argsort(errors.reward[chosen], kind="stable")][:worst]
    return chosen[:limit].astype(np.int64)
