"""Which parts of a study go to the workers: those without their results on disk."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from spinback.experiments.reproduce import (
    StudyConfig,
    _jobs,
    _longest_first,
    default_jobs,
    run_study,
)


def _done(path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("{}")


def test_the_parts_still_to_run_are_those_without_results(tmp_path) -> None:
    config = StudyConfig(groups=("100-0-0-0", "300-1-1-3"), seeds=(0, 1))
    everything = _jobs(tmp_path, config)
    assert everything == [
        ("group", 0, "100-0-0-0"),
        ("group", 0, "300-1-1-3"),
        ("group", 1, "100-0-0-0"),
        ("group", 1, "300-1-1-3"),
        ("stream", 0, "100-0-0-0"),
        ("stream", 0, "300-1-1-3"),
        ("stream", 1, "100-0-0-0"),
        ("stream", 1, "300-1-1-3"),
        ("lead-curve", 0, config.lead_curve_group),
    ]
    group = tmp_path / "seed-1" / "groups" / "100-0-0-0"
    _done(group / "evaluation.json")
    # Spinback's set-up alone is not the whole part: the paper's set-up is still to do.
    assert ("group", 1, "100-0-0-0") in _jobs(tmp_path, config)
    _done(group / "paper" / "evaluation.json")
    _done(group / "stream.json")
    _done(tmp_path / "seed-0" / "lead_curve.json")
    assert _jobs(tmp_path, config) == [
        j
        for j in everything
        if j not in {("group", 1, "100-0-0-0"), ("stream", 1, "100-0-0-0")} and j[0] != "lead-curve"
    ]
    # Without the paper's set-up, spinback's evaluation finishes the part.
    alone = StudyConfig(groups=("100-0-0-0",), seeds=(1,), paper_setup=False, stream_lead=None)
    assert _jobs(tmp_path, alone) == [("lead-curve", 1, alone.lead_curve_group)]


def test_the_workers_take_the_longest_parts_first() -> None:
    """The groups' set-ups (50,000 episodes, two learners), then the streaming sections
    (25,000), the short lead curve last; within a kind the larger spin range and noise first:
    every part once. A streaming learner as long as the groups' goes first."""
    config = StudyConfig(groups=("100-0-0-0", "300-2-2-5", "100-1-1-3"), seeds=(0, 1))
    assert config.stream_episodes == 25_000
    todo = _jobs(Path("/nonexistent"), config)
    order = _longest_first(todo, config)
    assert sorted(order) == sorted(todo)
    assert [j[0] for j in order] == ["group"] * 6 + ["stream"] * 6 + ["lead-curve"]
    assert [j[2] for j in order[:6]] == ["300-2-2-5"] * 2 + ["100-1-1-3"] * 2 + ["100-0-0-0"] * 2
    assert [j[1] for j in order[:2]] == [0, 1]
    long_stream = dataclasses.replace(config, stream_episodes=50_000)
    assert [j[0] for j in _longest_first(todo, long_stream)][:6] == ["stream"] * 6
    no_paper = dataclasses.replace(config, paper_setup=False, stream_episodes=40_000)
    assert [j[0] for j in _longest_first(todo, no_paper)][:6] == ["stream"] * 6


def test_the_streaming_learner_trains_its_own_budget() -> None:
    """Half the study's episodes by default, its pre-training that of a run that long; the
    groups' learners keep the study's episodes and the full pre-training."""
    config = StudyConfig(groups=("300-2-2-5",))
    stream = config.train_config("300-2-2-5", lead=0.15)
    window = config.train_config("300-2-2-5")
    assert (stream.episodes, window.episodes) == (25_000, 50_000)
    assert (stream.encoder_samples, window.encoder_samples) == (5_000, 10_000)
    assert (stream.encoder_steps, window.encoder_steps) == (250, 500)
    assert (stream.warmup_episodes, window.warmup_episodes) == (500, 1_000)
    explicit = StudyConfig(groups=("300-2-2-5",), stream_episodes=50_000)
    assert explicit.train_config("300-2-2-5", lead=0.15) == dataclasses.replace(window, lead=0.15)
    assert StudyConfig(groups=("300-2-2-5",), episodes=3).stream_episodes == 1
    with pytest.raises(ValueError, match="stream_episodes"):
        StudyConfig(groups=("300-2-2-5",), stream_episodes=0)


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_a_bad_number_of_jobs_is_refused(tmp_path, jobs) -> None:
    with pytest.raises(ValueError, match="jobs must be a positive"):
        run_study(tmp_path / "run", StudyConfig(groups=("100-0-0-0",)), jobs=jobs)
    assert not (tmp_path / "run").exists()
    assert 1 <= default_jobs() <= 8
