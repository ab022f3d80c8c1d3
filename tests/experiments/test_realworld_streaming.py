"""A tiny real-world study with a streaming window: the lab's lead reaches the pre-training,
the world's camera, the fit's settings and the stroke log, and fine-tuning reads the log back."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from spinback.control.estimate import STREAM_OUTLIER_SIGMA
from spinback.experiments.realworld import POLICIES, LabCamera, RealWorldStudyConfig, run_realworld
from spinback.learning.finetune import transitions_from_log
from spinback.learning.policy import DrlPolicy
from spinback.reality import read_strokes
from tests.experiments.test_realworld import TINY

LEAD = 0.15
STREAM = dataclasses.replace(
    TINY,
    strokes=20,
    stroke_batch=10,
    test_strokes=30,
    validation_strokes=20,
    calibration_serves=0,
    lab=LabCamera(lead=LEAD),
)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("realworld-stream") / "study"
    return out, run_realworld(out, STREAM)


def test_the_lead_reaches_every_stage(study) -> None:
    out, payload = study
    run = payload["run"]
    assert run["lab"]["lead"] == LEAD and run["train_config"]["lead"] == LEAD
    assert [r["policy"] for r in payload["results"]] == list(POLICIES)
    assert json.loads((out / "study.json").read_text())["study"]["lab"]["lead"] == LEAD
    drl = DrlPolicy.load(out / "pretrain")
    assert drl.lead == LEAD and drl.fit.outlier_sigma == STREAM_OUTLIER_SIGMA
    curve = payload["learning_curve"]
    assert [c["strokes"] for c in curve] == [0, 10, 20]
    chosen = next(c for c in curve if c["chosen"])
    assert DrlPolicy.load(out / chosen["run_dir"]).lead == LEAD
    assert "every frame until 150 ms before the ball" in (out / "report.md").read_text()


def test_the_logged_windows_are_streams_and_fine_tuning_reads_them(study) -> None:
    out, payload = study
    log = read_strokes(out / "finetune" / "strokes.csv")
    assert log.streaming and len(log) == 20
    assert log.obs_dt == pytest.approx(STREAM.lab.interval)
    counts = np.sum(np.isfinite(log.times), axis=1)
    # Every window ends before the decision: with the hitting plane reached well under 1 s
    # after the serve, a 0.15 s lead leaves fewer frames than the whole flight.
    assert counts.min() >= 2 and len(set(counts.tolist())) > 1
    policy = DrlPolicy.load(out / "pretrain", params=_params(payload))
    # The commands were the pre-trained policy's deploy function of the logged spins (the
    # first round's strokes); the check rebuilds them from the logged streaming frames.
    first = log.select(np.arange(10))
    transitions = transitions_from_log(first, policy)
    assert len(transitions.rewards) == 10
    assert np.all(np.isfinite(transitions.states.numpy()))


def test_a_paper_window_checkpoint_is_refused_by_a_streaming_lab(study, tmp_path) -> None:
    out, _ = study
    paper = dataclasses.replace(STREAM, lab=LabCamera())
    with pytest.raises(ValueError, match="lead"):
        run_realworld(tmp_path / "paper", paper, checkpoint=out / "pretrain")


def test_bad_lead_is_refused() -> None:
    for lead in (-0.1, float("nan"), True):
        with pytest.raises(ValueError, match="lead"):
            RealWorldStudyConfig(lab=LabCamera(lead=lead))


def _params(payload):
    from spinback.physics import BallParams

    return BallParams.from_dict(payload["run"]["params"])
