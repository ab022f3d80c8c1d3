"""Evaluate a policy on seeded test balls of one group: the library call behind ``evaluate``.

The test balls depend only on the seed and the group, never on the policy, so that every policy
of a comparison strokes exactly the same balls.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from spinback._util.checks import check_integer
from spinback._util.seeds import SeedStream, seed_sequence
from spinback.control.estimate import STREAM_OUTLIER_SIGMA, FitConfig
from spinback.control.policies import FitPolicy, OraclePolicy, TraditionalPolicy
from spinback.control.types import PlannerName, Policy, StrokeDecision
from spinback.env.episode import EpisodeResult, TaskBatch, TaskConfig, play, sample_tasks
from spinback.env.groups import Group, parse_group
from spinback.experiments.metrics import EpisodeErrors, summarize
from spinback.physics import BallParams

__all__ = [
    "DEFAULT_LEAD",
    "POLICIES",
    "STREAM_OUTLIER_SIGMA",
    "Evaluation",
    "StrokedBatch",
    "evaluate_policy",
    "evaluation_rng",
    "make_policy",
    "run_params",
    "stroked_batches",
    "task_for_test_balls",
]

#: Policy names the command line accepts.
POLICIES = ("oracle", "traditional", "fit", "stream-fit", "drl")


#: s, the decision lead of a streaming window when ``stream-fit`` is asked for without one.
DEFAULT_LEAD = 0.15


@dataclass(frozen=True)
class Evaluation:
    """One policy on one group: the results object and the per-episode errors."""

    results: dict[str, Any]
    errors: EpisodeErrors


def evaluation_rng(seed: int) -> np.random.Generator:
    """The generator of the test balls for ``seed`` (independent of every training stream).

    Raises:
        ValueError: ``seed`` is not a non-negative integer.
    """
    check_integer(seed, "seed", minimum=0)
    return np.random.default_rng(seed_sequence(seed, SeedStream.TEST))


def run_params(checkpoint: str | Path) -> BallParams:
    """The ball parameters a trained run was trained and plans with: its ``params.json``.

    Evaluating a run in another world than its own is a choice (pass the params explicitly);
    this is the default.

    Raises:
        ValueError: the folder holds no params.json (not a run folder), or a malformed one.
    """
    path = Path(checkpoint) / "params.json"
    if not path.is_file():
        raise ValueError(f"{checkpoint} is not a training run folder (no params.json)")
    try:
        return BallParams.load(path)
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc})") from exc


def make_policy(
    name: str,
    group: Group | str,
    params: BallParams,
    *,
    planner: PlannerName | None = None,
    checkpoint: str | Path | None = None,
) -> Policy:
    """The named policy, set up for ``group`` (its noise and spin range inform the fit).

    Args:
        name: one of :data:`POLICIES`.
        group: the group being evaluated.
        params: the ball parameters the policy plans with.
        planner: override the policy's default planner.
        checkpoint: the run folder of a trained ``drl`` policy.

    Raises:
        ValueError: an unknown name, or ``drl`` without a checkpoint.
    """
    group = parse_group(group)
    fit = FitConfig.for_window(group.spin_range, group.noise_mm, streaming=False)
    if name == "oracle":
        return OraclePolicy(params, planner=planner or "aerodynamic")
    if name == "fit":
        return FitPolicy(params, fit, planner=planner or "aerodynamic")
    if name == "stream-fit":
        # A robot's window: outliers (tracking jumps) dropped before the final fit.
        stream = FitConfig.for_window(group.spin_range, group.noise_mm, streaming=True)
        return FitPolicy(params, stream, planner=planner or "aerodynamic", name="stream-fit")
    if name == "traditional":
        return TraditionalPolicy(params, fit, planner=planner or "parabolic")
    if name == "drl":
        if checkpoint is None:
            raise ValueError("policy 'drl' needs a checkpoint (the run folder of spinback train)")
        from spinback.learning.policy import DrlPolicy  # torch is imported only here

        policy = DrlPolicy.load(Path(checkpoint), params=params)
        return policy if planner is None else replace(policy, planner=planner)
    raise ValueError(f"unknown policy {name!r}; choose one of {', '.join(POLICIES)}")


@dataclass(frozen=True)
class StrokedBatch:
    """One batch of test balls, stroked and scored.

    Attributes:
        start: index of the batch's first ball among the test balls.
        tasks: the balls.
        decision: the policy's decision.
        result: the simulated returns.
        errors: their per-episode errors.
    """

    start: int
    tasks: TaskBatch
    decision: StrokeDecision
    result: EpisodeResult
    errors: EpisodeErrors


def task_for_test_balls(
    group: Group,
    task: TaskConfig | None,
    lead: float | None,
    camera_interval: float | None = None,
) -> TaskConfig:
    """The episode setting of the test balls: ``task`` (the env's default) for ``group``,
    with the streaming lead and camera interval when given."""
    task = replace(task or TaskConfig(), group=group)
    if lead is not None:
        task = replace(task, lead=lead)
    if camera_interval is not None:
        task = replace(task, obs_interval=camera_interval)
    return task


def stroked_batches(
    policy: Policy,
    group: Group,
    *,
    episodes: int,
    seed: int,
    params: BallParams,
    task: TaskConfig,
    batch: int = 1000,
) -> Iterator[StrokedBatch]:
    """The seeded test balls of ``seed``, batch by batch, stroked by ``policy`` and scored:
    the one loop behind :func:`evaluate_policy` and
    :func:`~spinback.experiments.episodes.stroke_test_balls` (same balls, same outcomes).

    Raises:
        ValueError: ``episodes`` below 1.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes!r}")
    rng = evaluation_rng(seed)
    for start in range(0, episodes, batch):
        tasks = sample_tasks(min(batch, episodes - start), task, rng, params)
        decision = policy.decide(tasks.request())
        result = play(tasks, decision.command, params)
        spin_error = None
        if decision.spin_estimate is not None:
            spin_error = decision.spin_estimate - tasks.hit.w
        errors = EpisodeErrors(
            success=result.outcome.success,
            failure=result.outcome.failure,
            landing_error=result.landing_error,
            net_height_error=result.net_height_error,
            reward=result.reward,
            spin_error=spin_error,
        )
        yield StrokedBatch(start, tasks, decision, result, errors)


def evaluate_policy(
    policy: Policy,
    group: Group | str,
    *,
    episodes: int = 1000,
    seed: int = 0,
    params: BallParams | None = None,
    task: TaskConfig | None = None,
    batch: int = 1000,
    lead: float | None = None,
    camera_interval: float | None = None,
) -> Evaluation:
    """Stroke ``episodes`` seeded test balls of ``group`` with ``policy`` and score them.

    Args:
        policy: any batched policy.
        group: the group (spin range and noise).
        episodes: number of test balls.
        seed: evaluation seed (same seed, same balls, for every policy).
        params: the simulated world's ball parameters.
        task: the episode setting (the group is replaced by ``group``).
        batch: balls per batched call (bounds memory).
        lead: s, a streaming window that ends ``lead`` before the ball reaches the hitting
            plane (None: the task's, by default the paper's 20 frames).
        camera_interval: s, the camera's frame interval (None: the task's, 8 ms).

    Returns:
        An :class:`Evaluation`.
    """
    group = parse_group(group)
    params = params or BallParams()
    task = task_for_test_balls(group, task, lead, camera_interval)
    parts = [
        b.errors
        for b in stroked_batches(
            policy, group, episodes=episodes, seed=seed, params=params, task=task, batch=batch
        )
    ]
    errors = EpisodeErrors.concatenate(parts)
    results = summarize(
        errors,
        policy=policy.name,
        group=group.name,
        seed=seed,
        lead=task.lead,
        camera_interval=task.obs_interval,
    )
    return Evaluation(results=results, errors=errors)
