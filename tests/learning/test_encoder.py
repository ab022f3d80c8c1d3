"""The trajectory encoder: input normalisation, dropped frames, seeded init, pre-training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spinback.env import TaskConfig, sample_tasks
from spinback.learning.encoder import (
    POSITION_REFERENCE,
    POSITION_SCALE,
    VELOCITY_SCALE,
    TrajectoryEncoder,
    encoder_errors,
    fill_dropped,
    hit_targets,
    normalise_positions,
    pretrain_encoder,
)
from spinback.learning.nets import build, count_parameters, torch_threads
from spinback.physics import BallParams

PARAMS = BallParams()
DT = 0.008


def _lines(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """Straight-line motion p0 + v t: linear interpolation/extrapolation restores it exactly."""
    p0 = rng.uniform(-1, 1, (n, 1, 3))
    v = rng.uniform(-5, 5, (n, 1, 3))
    return p0 + v * (np.arange(k) * DT)[None, :, None]


def test_fill_dropped_restores_straight_lines_anywhere() -> None:
    rng = np.random.default_rng(0)
    truth = _lines(rng, 200, 20)
    obs = truth.copy()
    dropped = rng.random((200, 20)) < 0.3
    dropped[:, :2] = dropped[:, :2] & (np.arange(200) % 3 == 0)[:, None]  # some lose both ends
    dropped[np.arange(200) % 5 == 0, -3:] = True
    keep = np.argsort(rng.random((200, 20)), axis=1)[:, :2]  # at least two valid frames
    dropped[np.arange(200)[:, None], keep] = False
    obs[dropped] = np.nan
    filled = fill_dropped(obs)
    assert np.all(np.isfinite(filled))
    np.testing.assert_allclose(filled, truth, atol=1e-9)
    np.testing.assert_array_equal(filled[~dropped], truth[~dropped])  # valid rows untouched


def test_fill_dropped_interpolates_between_neighbours() -> None:
    t = np.arange(6) * 1.0
    pos = np.stack([t, t**2, t**3], axis=1)[None].copy()
    pos[0, 2:4] = np.nan
    filled = fill_dropped(pos)
    # Frames 2 and 3 lie on the chord between frames 1 and 4.
    np.testing.assert_allclose(filled[0, 2], pos[0, 1] + (pos[0, 4] - pos[0, 1]) / 3)
    np.testing.assert_allclose(filled[0, 3], pos[0, 1] + 2 * (pos[0, 4] - pos[0, 1]) / 3)


def test_fill_dropped_needs_two_valid_frames() -> None:
    pos = np.zeros((3, 5, 3))
    pos[1, 1:] = np.nan
    with pytest.raises(ValueError, match="ball 1"):
        fill_dropped(pos)
    with pytest.raises(ValueError, match="shape"):
        fill_dropped(np.zeros((5, 3)))


def test_normalisation_is_a_lossless_affine_map() -> None:
    rng = np.random.default_rng(1)
    pos = _lines(rng, 50, 20) + rng.normal(0, 0.01, (50, 20, 3))
    x = normalise_positions(pos, DT)
    assert x.dtype == np.float32 and x.shape == pos.shape
    back = np.cumsum(
        np.concatenate(
            [
                x[:, :1] * POSITION_SCALE + POSITION_REFERENCE,
                x[:, 1:] * (DT * VELOCITY_SCALE),
            ],
            axis=1,
        ),
        axis=1,
    )
    np.testing.assert_allclose(back, pos, atol=1e-5)


def test_normalised_serves_are_order_one() -> None:
    tasks = sample_tasks(500, TaskConfig(group="100-2-2-5"), np.random.default_rng(2), PARAMS)
    x = normalise_positions(tasks.positions, DT)
    assert np.all(np.isfinite(x))
    assert np.abs(x).max() < 3.0
    assert 0.1 < np.abs(x).mean() < 1.5


def test_seeded_init_is_reproducible_and_leaves_the_global_rng_alone() -> None:
    before = torch.random.get_rng_state()
    a = build(TrajectoryEncoder, torch.Generator().manual_seed(5))
    b = build(TrajectoryEncoder, torch.Generator().manual_seed(5))
    c = build(TrajectoryEncoder, torch.Generator().manual_seed(6))
    assert torch.equal(torch.random.get_rng_state(), before)
    for (name, pa), pb, pc in zip(
        a.state_dict().items(), b.state_dict().values(), c.state_dict().values(), strict=True
    ):
        assert torch.equal(pa, pb), name
        if name.endswith("weight"):
            assert not torch.equal(pa, pc), name
    # The LSTM's shapes: 4 gates × 50 × (3 + 50) weights and two bias vectors of 200.
    assert count_parameters(a.lstm) == 4 * 50 * (3 + 50) + 2 * 200


def test_pretraining_lowers_the_prediction_error() -> None:
    n, n_hold = 3000, 500
    tasks = sample_tasks(
        n + n_hold, TaskConfig(group="100-0-0-0"), np.random.default_rng(3), PARAMS
    )
    x = normalise_positions(tasks.positions, DT)
    y = hit_targets(tasks.hit)
    hold = tasks.hit.select(np.arange(n, n + n_hold))
    encoder = build(TrajectoryEncoder, torch.Generator().manual_seed(0))
    with torch_threads(1):  # the flights above reset torch's thread count
        losses = pretrain_encoder(
            encoder,
            x[:n],
            y[:n],
            steps=300,
            head_steps=300,
            batch=256,
            lr=1e-2,
            rng=np.random.default_rng(4),
        )
    assert len(losses) == 600 and np.all(np.isfinite(losses))
    trained = encoder_errors(encoder, x[n:], hold)
    # Baseline that knows only the training targets' mean (what the untrained head outputs
    # once its output is de-standardised, up to its random init).
    mean = y[:n].mean(axis=0)
    baseline_p = np.hypot(hold.p[:, 0] - mean[0], hold.p[:, 2] - mean[1]).mean()
    baseline_v = np.linalg.norm(hold.v - mean[2:5], axis=1).mean()
    assert trained.position_mean < 0.5 * baseline_p
    assert trained.velocity_mean < 0.5 * baseline_v
    assert trained.position_p95 >= trained.position_mean
    assert np.mean(losses[-50:]) < 0.2 * np.mean(losses[:10])


def test_encode_returns_si_hit_states_on_the_plane() -> None:
    tasks = sample_tasks(10, TaskConfig(), np.random.default_rng(5), PARAMS)
    encoder = build(TrajectoryEncoder, torch.Generator().manual_seed(0))
    state, hit = encoder.encode(normalise_positions(tasks.positions, DT), 1.57)
    assert state.shape == (10, 50)
    assert hit.p.shape == (10, 3) and np.all(hit.p[:, 1] == 1.57)
    assert np.all(np.isfinite(hit.v)) and np.all(hit.w == 0)
