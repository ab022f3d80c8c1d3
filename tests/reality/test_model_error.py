"""The model error of the stand-in world: the rubber's restitution, the camera's extrinsics and
serves from two sources."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spinback.physics import BallParams, racket_rebound
from spinback.reality import CameraConfig, RealityConfig, RealWorld, ServingConfig, serve_balls
from spinback.reality.racket import RacketConfig, effective_velocity, restitution


def test_the_equivalent_racket_velocity_gives_the_speed_dependent_rebound() -> None:
    rng = np.random.default_rng(0)
    n = 50
    v = rng.normal(0, 1, (n, 3)) + np.array([0.0, 6.0, 0.0])
    w = rng.normal(0, 80, (n, 3))
    vr = rng.normal(0, 0.5, (n, 3)) + np.array([0.0, -3.0, 0.5])
    normal = rng.normal(0, 0.2, (n, 3)) + np.array([0.0, -1.0, 0.2])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    params = BallParams(e_r=0.88)
    racket = RacketConfig(e_r_slope=0.02)
    v_eff, w_eff = racket_rebound(
        v, w, effective_velocity(v, vr, normal, params, racket), normal, params
    )
    e = restitution(np.einsum("ij,ij->i", normal, v - vr), params, racket)
    assert np.all(e < 0.88) and np.ptp(e) > 0.01  # faster impacts, livelier loss
    for i in range(n):
        one = dataclasses.replace(params, e_r=float(e[i]))
        v1, w1 = racket_rebound(v[i], w[i], vr[i], normal[i], one)
        assert np.allclose(v_eff[i], v1, atol=1e-12) and np.allclose(w_eff[i], w1, atol=1e-9)


def test_a_constant_rubber_leaves_the_racket_alone() -> None:
    vr = np.ones((3, 3))
    assert effective_velocity(np.zeros((3, 3)), vr, np.eye(3), BallParams(), RacketConfig()) is vr


def test_camera_extrinsics_turn_and_shift_the_reported_positions() -> None:
    cam = CameraConfig(rotation_deg=(0.0, 0.0, 10.0), offset_mm=(10.0, 0.0, 0.0))
    p = np.array([[1.0, 0.0, 0.5], [np.nan, np.nan, np.nan]])
    seen = cam.to_camera(p)
    turn = np.radians(10.0)
    assert seen[0] == pytest.approx([np.cos(turn) + 0.01, np.sin(turn), 0.5])
    assert np.isnan(seen[1]).all()
    assert CameraConfig().to_camera(p) is p


def test_a_miscalibrated_camera_moves_every_frame_and_nothing_else() -> None:
    base = RealityConfig()
    off = dataclasses.replace(
        base, camera=dataclasses.replace(base.camera, rotation_deg=(0.2, 0.0, 0.3))
    )
    a = RealWorld(base).serve(20, np.random.default_rng(3))
    b = RealWorld(off).serve(20, np.random.default_rng(3))
    assert np.array_equal(a.tasks.hit.p, b.tasks.hit.p)  # the same balls
    seen = np.isfinite(a.tasks.positions)
    diff = np.abs(a.tasks.positions[seen] - b.tasks.positions[seen])
    assert 0.0 < diff.max() < 0.02


def test_serves_from_presets_and_deepmind_states() -> None:
    config = ServingConfig(deepmind_share=0.4)
    serves, kind = serve_balls(200, config, np.random.default_rng(1), BallParams())
    share = np.mean(kind == "deepmind")
    assert len(serves) == 200 and 0.25 < share < 0.55
    assert set(kind) - {"deepmind"} <= {"topspin", "backspin", "sidespin"}
    assert np.all(np.isfinite(serves.hit.p)) and np.all(serves.hit.p[:, 1] == pytest.approx(1.57))
    # Share 0 keeps the presets' draws.
    plain, _ = serve_balls(30, ServingConfig(), np.random.default_rng(2), BallParams())
    zero, _ = serve_balls(
        30, ServingConfig(deepmind_share=0.0), np.random.default_rng(2), BallParams()
    )
    assert np.array_equal(plain.hit.v, zero.hit.v)
