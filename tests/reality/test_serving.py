"""The serving robot: preset spin statistics and types, valid serves, the DeepMind replay."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from spinback.data import fixture_path, read_deepmind_states
from spinback.env.serve import replay_serves
from spinback.reality import (
    BACKSPIN,
    DEEPMIND_RALLIES,
    REALITY_BALL,
    SIDESPIN,
    TOPSPIN,
    ServingConfig,
    SpinPreset,
    deepmind_pool,
    draw_spins,
    serve_balls,
    tilt,
)
from tests.env.test_serve import assert_valid_serves

LAUNCH = ServingConfig().launch


def test_draw_spins_statistics() -> None:
    """Mean |ω| is the preset's mean (log-normal, clip at w_max), axis scatter as stated."""
    n = 40_000
    rng = np.random.default_rng(0)
    w = draw_spins(n, TOPSPIN, rng)
    mag = np.linalg.norm(w, axis=1)
    # Log-normal mean 80, σ_ln 0.5: std of |ω| = 80·√(e^0.25 − 1) ≈ 42.6; the mean of 40,000
    # draws is within 4 standard errors (0.85 rad/s); the clip at 300 moves it by < 0.1.
    sd = TOPSPIN.mean * math.sqrt(math.exp(TOPSPIN.spread**2) - 1.0)
    assert abs(mag.mean() - TOPSPIN.mean) < 4 * sd / math.sqrt(n) + 0.1
    assert mag.max() <= TOPSPIN.w_max + 1e-9 and mag.max() > 250.0
    assert abs(np.log(mag).std() - TOPSPIN.spread) < 0.01
    # RMS angle between each spin axis and the preset axis.
    cos = np.clip(-w[:, 0] / mag, -1.0, 1.0)
    rms = math.degrees(math.sqrt(np.mean(np.arccos(cos) ** 2)))
    assert rms == pytest.approx(TOPSPIN.axis_scatter_deg, rel=0.03)


def test_tilt_is_rayleigh_and_unit() -> None:
    rng = np.random.default_rng(1)
    n = np.tile(np.array([[0.0, -0.6, 0.8]]), (30_000, 1))
    out = tilt(n, math.radians(2.0), rng)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)
    angle = np.arccos(np.clip(np.sum(out * n, axis=1), -1, 1))
    assert math.degrees(math.sqrt(np.mean(angle**2))) == pytest.approx(2.0, rel=0.02)
    # Rayleigh: mean angle = RMS·√(π/4).
    assert math.degrees(angle.mean()) == pytest.approx(2.0 * math.sqrt(math.pi / 4), rel=0.02)
    # Uniform direction: the mean tilt vector is ~0 relative to its size.
    assert np.linalg.norm((out - n).mean(axis=0)) < 0.05 * math.radians(2.0)
    np.testing.assert_array_equal(tilt(n[:5], 0.0, rng), n[:5])


@pytest.mark.parametrize(
    ("mode", "check"),
    [
        ("topspin", lambda w: -w[:, 0] > np.hypot(w[:, 1], w[:, 2])),
        ("backspin", lambda w: w[:, 0] > np.hypot(w[:, 1], w[:, 2])),
        ("sidespin", lambda w: np.abs(w[:, 2]) > np.hypot(w[:, 0], w[:, 1])),
    ],
)
def test_preset_serves_valid_with_their_spin(mode, check) -> None:
    """Every served ball is valid, has the preset's spin type, and mean |ω| ≈ 80 rad/s."""
    n = 300
    serves, kind = serve_balls(n, ServingConfig(mode=mode), np.random.default_rng(2), REALITY_BALL)
    assert len(serves) == n and np.all(kind == mode)
    assert_valid_serves(serves, REALITY_BALL, LAUNCH)
    w = serves.w0
    # Axis scatter is 15° RMS (Rayleigh): even 4σ (42°) keeps the dominant axis.
    assert np.all(check(w))
    mag = np.linalg.norm(w, axis=1)
    sd = 80.0 * math.sqrt(math.exp(0.25) - 1.0)
    assert abs(mag.mean() - 80.0) < 4 * sd / math.sqrt(n)
    assert mag.max() <= 300.0


def test_sidespin_both_ways_and_mixed_mix() -> None:
    serves, kind = serve_balls(
        300, ServingConfig(mode="mixed"), np.random.default_rng(4), REALITY_BALL
    )
    assert_valid_serves(serves, REALITY_BALL, LAUNCH)
    names, counts = np.unique(kind, return_counts=True)
    assert set(names) == {"topspin", "backspin", "sidespin"}
    # Equal weights: each count is Binomial(300, 1/3), sd 8.2.
    assert np.all(np.abs(counts - 100) < 4 * 8.2)
    side = serves.w0[kind == "sidespin"]
    up = np.mean(side[:, 2] > 0)
    assert 0.3 < up < 0.7
    np.testing.assert_array_less(serves.w0[kind == "topspin", 0], 0.0)
    np.testing.assert_array_less(-serves.w0[kind == "backspin", 0], 0.0)


def test_serves_are_seeded() -> None:
    cfg = ServingConfig(mode="mixed")
    a, ka = serve_balls(20, cfg, np.random.default_rng(5), REALITY_BALL)
    b, kb = serve_balls(20, cfg, np.random.default_rng(5), REALITY_BALL)
    np.testing.assert_array_equal(a.v0, b.v0)
    np.testing.assert_array_equal(a.w0, b.w0)
    np.testing.assert_array_equal(ka, kb)


def test_deepmind_replay_mirrors_real_states() -> None:
    """Replayed serves are DeepMind's records turned 180° about z, and all valid."""
    pool = deepmind_pool(ServingConfig(mode="deepmind"), REALITY_BALL)
    raw = json.loads(DEEPMIND_RALLIES.read_text())
    assert pool.n_drawn == len(raw) == 1000
    assert 0.3 < len(pool) / len(raw) < 1.0
    for i in pool.index[:20]:
        rec = raw[int(i)]
        j = int(np.flatnonzero(pool.index == i)[0])
        np.testing.assert_allclose(pool.p0[j], [-rec["pos_x"], -rec["pos_y"], rec["pos_z"]])
        np.testing.assert_allclose(pool.v0[j], [-rec["vel_x"], -rec["vel_y"], rec["vel_z"]])
        np.testing.assert_allclose(pool.w0[j], [-rec["w_vel_x"], -rec["w_vel_y"], rec["w_vel_z"]])
    assert np.all(pool.v0[:, 1] > 0)
    serves, kind = serve_balls(
        50, ServingConfig(mode="deepmind"), np.random.default_rng(6), REALITY_BALL
    )
    assert np.all(kind == "deepmind")
    assert len(np.unique(serves.index)) == 50  # without replacement while the pool lasts
    assert_valid_serves(serves, REALITY_BALL, LAUNCH)
    # Real spin: mostly topspin (ω_x < 0 for a ball toward +y).
    assert np.mean(pool.w0[:, 0] < 0) > 0.6


def test_deepmind_serves_file_has_no_one_bounce_serve() -> None:
    """Why the rally states are replayed: real serves bounce first on the server's own half."""
    states = read_deepmind_states(fixture_path("deepmind_competitive_tt", "serves.json"))
    kept = replay_serves(
        (states.positions, states.velocities, states.spins), REALITY_BALL, on_invalid="drop"
    )
    assert len(kept) == 0


def test_bad_configs() -> None:
    with pytest.raises(ValueError, match="mode"):
        ServingConfig(mode="loop")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="mix"):
        ServingConfig(mix=(1.0, 1.0))
    with pytest.raises(ValueError, match="axis"):
        SpinPreset("x", (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="flip_prob"):
        SpinPreset("x", (1.0, 0.0, 0.0), flip_prob=1.5)
    with pytest.raises(ValueError, match="names no preset"):
        ServingConfig(mode="topspin", presets=(BACKSPIN, SIDESPIN), mix=(1.0, 1.0))
    with pytest.raises(ValueError, match="n must"):
        serve_balls(-1, ServingConfig(), np.random.default_rng(0), REALITY_BALL)
