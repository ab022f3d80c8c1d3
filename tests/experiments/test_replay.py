"""Recorded balls through the controller: the evaluation frame, the score, the command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.data import Trajectory, find_bounces, fixture_path, read_mpi_hdf5, trajectory_csv
from spinback.experiments.replay import evaluation_frame, recording_name, replay, replay_one
from spinback.physics import BallParams, fly

PARAMS = BallParams()


@pytest.fixture(scope="module")
def shipped() -> list[Trajectory]:
    """A few launcher shots of the shipped MPI recordings (with their table bounce)."""
    trajs = read_mpi_hdf5(fixture_path("mpi_ball_prediction", "mn5008_topspin.hdf5"))
    return trajs[4:8]


def _simulated(n_frames: int, dt: float = 0.005) -> Trajectory:
    """A noise-free serve that bounces on the table twice (the record runs past the second)."""
    res = fly([0.0, -1.3, 0.3], [0.1, 3.2, 1.0], [0.0, 0.0, 0.0], PARAMS, dt=dt, n_record=n_frames)
    return Trajectory(t=np.arange(n_frames) * dt, positions=res.positions[0], source="sim.csv")


def test_evaluation_frame_is_the_end_of_the_flight_after_the_first_bounce() -> None:
    tr = _simulated(260)
    bounces = find_bounces(tr.t, tr.positions, contact_z=PARAMS.r)
    assert len(bounces) >= 2  # two bounces in the record
    k = evaluation_frame(tr)
    assert bounces[0].t < tr.t[k] < bounces[1].t < tr.t[k + 1]
    # Cut before the second bounce: the last frame; cut before the first: the last too.
    first_after = int(np.flatnonzero(tr.t > bounces[0].t)[0])
    assert evaluation_frame(tr.first(first_after + 20)) == first_after + 19
    assert evaluation_frame(tr.first(bounces[0].index - 2)) == bounces[0].index - 3


def test_a_simulated_recording_is_predicted_to_the_model_error() -> None:
    tr = _simulated(200)
    rec = replay_one(tr, PARAMS, lead=0.15, window=None)
    assert rec.reason is None and rec.error_m is not None
    assert rec.error_m < 1e-3
    assert rec.error_xyz_m is not None
    assert math.hypot(*rec.error_xyz_m) == pytest.approx(rec.error_m, rel=1e-12)
    assert rec.lead_s == pytest.approx(0.15, abs=0.006)


def test_replay_on_shipped_recordings(shipped) -> None:
    report = replay({"mpi_ball_prediction": shipped}, PARAMS, lead=0.15, leads=(0.1, 0.2))
    data = json.loads(json.dumps(report.to_dict()))
    assert data["lead_s"] == 0.15
    assert len(data["recordings"]) == len(shipped)
    for row in data["recordings"]:
        assert {"name", "decided_t_s", "error_m", "reason"} <= set(row)
        assert row["reason"] is None
        assert 0.0 < row["error_m"] < 0.1
        assert row["eval_t_s"] - row["decided_t_s"] == pytest.approx(0.15, abs=0.012)
    assert data["recordings"][0]["name"] == "mn5008_topspin:originals/4"
    assert {"median_error_m", "p95_error_m"} <= set(data["summary"])
    assert [c["lead_s"] for c in data["lead_curve"]] == [0.1, 0.15, 0.2]
    assert data["latency"]["decision_n"] == len(shipped)
    assert data["latency"]["update_median_us"] > 0


def test_the_decision_never_reads_the_frames_after_it(shipped) -> None:
    """Frames after the decision (the evaluation frame's included) do not change the score's
    prediction: only the recorded truth it is compared with."""
    tr = shipped[0]
    rec = replay_one(tr, PARAMS, lead=0.15)
    k_eval = evaluation_frame(tr)
    later = (tr.t > rec.decided_t_s) & (np.arange(len(tr)) != k_eval)
    garbage = tr.positions.copy()
    garbage[later] += np.array([0.3, -0.2, 0.5])
    again = replay_one(tr.replace(positions=garbage), PARAMS, lead=0.15)
    assert again.decided_t_s == rec.decided_t_s
    assert again.error_m == pytest.approx(rec.error_m, abs=1e-12)


def test_recording_names() -> None:
    assert recording_name(Trajectory(t=[0.0], positions=[[0, 0, 0]], source="a/b.csv")) == "b"
    assert (
        recording_name(Trajectory(t=[0.0], positions=[[0, 0, 0]], source="x/f.hdf5:originals/3"))
        == "f:originals/3"
    )
    assert (
        recording_name(Trajectory(t=[0.0], positions=[[0, 0, 0]], source="s.zip:g/2019-1.json"))
        == "2019-1"
    )


def test_spinback_replay_reads_a_csv_and_writes_the_json(tmp_path, shipped) -> None:
    folder = tmp_path / "lab"
    folder.mkdir()
    (folder / "shot.csv").write_text(trajectory_csv(shipped[1]))
    out = tmp_path / "replay.json"
    figure = tmp_path / "replay.png"
    result = CliRunner().invoke(
        app,
        [
            "replay",
            "--data",
            str(folder),
            "--json",
            str(out),
            "--leads",
            "0.15",
            "--figure",
            str(figure),
        ],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["recordings"][0]["name"] == "shot"
    assert data["recordings"][0]["error_m"] < 0.1
    assert data["summary"]["median_error_m"] == data["recordings"][0]["error_m"]
    assert figure.stat().st_size > 1000
    bad = CliRunner().invoke(app, ["replay", "--data", str(folder), "--half", "middle"])
    assert bad.exit_code != 0
