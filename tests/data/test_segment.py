"""Bounce detection, segmenting, dropouts, frame counting, frames: against independent truth."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.data import (
    FrameTransform,
    Trajectory,
    deepmind_frame,
    dropout_mask,
    find_bounces,
    frame_steps,
    jump_index,
    mpi_ballgun_frame,
    mpi_launcher_frame,
    split_at_bounces,
)
from spinback.physics import BallParams
from tests.calibrate.reference_flight import synthetic_recordings


def test_bounce_contact_matches_the_ode_event() -> None:
    rng = np.random.default_rng(3)
    recs = synthetic_recordings(BallParams(), rng, 6, noise=0.0005)
    for traj, t_b, p_b, _ in recs:
        (b,) = find_bounces(traj.t, traj.positions, contact_z=0.02)
        # Between-sample contact from quadratic fits: within 1 ms, and 1 ms of travel (5 mm).
        assert abs(b.t - t_b) < 1e-3
        np.testing.assert_allclose(b.position, p_b, atol=5e-3)
        assert abs(b.position[2] - p_b[2]) < 1.5e-3
        assert b.v_in[2] < 0 < b.v_out[2]
        pre, post = split_at_bounces(traj)
        assert np.all(pre.t < t_b + 1e-3) and np.all(post.t > t_b - 1e-3)
        assert len(pre) + len(post) == len(traj)
        assert pre.source.endswith("#segment 0") and post.source.endswith("#segment 1")


def test_no_bounce_without_a_v_shaped_minimum() -> None:
    t = np.linspace(0, 0.3, 60)
    p = np.stack([0 * t, 4 * t, 0.3 - 4.9 * t**2 + 0.5 * t], axis=1)  # falls, never rises
    assert find_bounces(t, p, contact_z=0.02) == []


def test_dropout_mask_and_jump_index() -> None:
    p = np.array([[0, 0, 0], [1, 1, 1], [1, 1, 1], [1.1, 1, 1], [1.2, 1, 1.0]], dtype=float)
    v = np.ones((5, 3))
    v[4] = 0.0
    np.testing.assert_array_equal(dropout_mask(p, v), [True, False, True, False, True])
    t = np.arange(6) * 0.01
    q = np.stack([np.arange(6) * 0.04, 0 * t, 0 * t], axis=1)
    assert jump_index(t, q) is None
    q[4:, 0] += 0.5
    assert jump_index(t, q) == 4


def test_frame_steps_recover_skipped_frames() -> None:
    rng = np.random.default_rng(0)
    tau = 1.0 / 180.0
    true_steps = rng.choice([1, 2, 2, 2, 3], size=80)
    t = np.concatenate([[0.0], np.cumsum(true_steps)]) * tau
    v = np.array([0.2, 4.5, 1.0]) - np.array([0, 0.5, 9.8]) * t[:, None]
    p = np.cumsum(np.vstack([[0, 0, 0.3], v[:-1] * np.diff(t)[:, None]]), axis=0)
    p += rng.normal(0, 0.001, p.shape)
    noisy_v = v * rng.normal(1.0, 0.08, v.shape)  # tracker velocities, 8 % noise
    np.testing.assert_array_equal(frame_steps(p, noisy_v, tau), true_steps)


def test_frame_transforms() -> None:
    with pytest.raises(ValueError, match="proper"):
        FrameTransform(name="mirror", rotation=np.diag([1.0, 1.0, -1.0]))
    f = deepmind_frame()
    np.testing.assert_allclose(f.positions([1.0, 2.0, 3.0]), [-1.0, -2.0, 3.0])
    np.testing.assert_allclose(f.vectors([[1.0, 2.0, 3.0]]), [[-1.0, -2.0, 3.0]])


def _lab_recordings(to_lab: FrameTransform) -> list[Trajectory]:
    """World-frame synthetic recordings mapped into a lab frame by the inverse transform."""
    recs = synthetic_recordings(BallParams(), np.random.default_rng(5), 5, noise=0.0005)
    rot, off = to_lab.rotation, to_lab.offset
    return [tr.replace(positions=tr.positions @ rot.T + off) for tr, *_ in recs]


def test_launcher_and_ballgun_frames_recover_the_table_plane() -> None:
    # A launcher lab: x along the flight, origin at the launcher (world (0, -1.37)), table top
    # at lab z = 0.739. Inverse of the documented transform.
    launcher_lab = FrameTransform(
        name="lab",
        rotation=np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        offset=np.array([1.37, 0.0, 0.739]),
    )
    lab = _lab_recordings(launcher_lab)
    frame = mpi_launcher_frame(lab, "synthetic")
    np.testing.assert_allclose(frame.offset, [0.0, -1.37, -0.739], atol=1.5e-3)
    world = frame.positions(lab[0].positions)
    assert world[-1, 1] > world[0, 1]
    gun_lab = FrameTransform(
        name="lab", rotation=np.diag([-1.0, -1.0, 1.0]), offset=np.array([0.8, 1.7, -0.455])
    )
    frame = mpi_ballgun_frame(_lab_recordings(gun_lab), "synthetic")
    np.testing.assert_allclose(frame.offset, [0.8, 1.7, 0.455], atol=1.5e-3)
