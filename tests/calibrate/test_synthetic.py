"""Lab-matched simulated flights and the uniform frame grid, against the DOP853 reference."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.calibrate import frame_interval, synthetic_flights, uniform_frames
from spinback.data import Trajectory
from spinback.physics import BallParams
from tests.calibrate.reference_flight import flight_positions, lab_states

PARAMS = BallParams()


def test_flights_and_bounces_agree_with_the_reference_ode() -> None:
    rng = np.random.default_rng(0)
    flights = synthetic_flights(
        lab_states(rng), PARAMS, 12, rng, points=20, frame_interval=0.005, noise=0.0
    )
    assert len(flights) == 12 and flights.positions.shape == (12, 20, 3)
    times = np.arange(20) * 0.005
    for seen, state, bounce in zip(flights.positions, flights.states, flights.bounce, strict=True):
        # The reference flies to its bounce only if asked for a time beyond it.
        x, t_b, p_b = flight_positions(
            state[:3], state[3:6], state[6:], PARAMS, np.append(times, 2.0)
        )
        np.testing.assert_allclose(seen, x[:-1], atol=2e-5)  # 1 ms grid, linear interpolation
        assert bounce[0] == pytest.approx(t_b, abs=1e-6)
        np.testing.assert_allclose(bounce[1:], p_b[:2], atol=1e-5)


def test_drawn_states_follow_the_lab_and_noise_has_its_scale() -> None:
    rng = np.random.default_rng(1)
    states = lab_states(rng)
    quiet = synthetic_flights(
        states, PARAMS, 4000, np.random.default_rng(2), points=5, frame_interval=0.01, noise=0.0
    )
    noisy = synthetic_flights(
        states,
        PARAMS,
        4000,
        np.random.default_rng(2),
        points=5,
        frame_interval=0.01,
        noise=[0.001, 0.002, 0.004],
    )
    # A Gaussian KDE keeps the mean and widens the spread by √(1 + h²), h = n^(-1/13) (Scott).
    h = len(states) ** (-1 / 13)
    se = np.sqrt(1 + h**2) * states.std(axis=0) / np.sqrt(len(quiet))
    assert np.all(np.abs(quiet.states.mean(axis=0) - states.mean(axis=0)) < 5 * se)
    ratio = quiet.states.std(axis=0) / states.std(axis=0, ddof=1)
    np.testing.assert_allclose(ratio, np.sqrt(1 + h**2), rtol=0.1)
    # Same draws, so the difference is the noise alone.
    np.testing.assert_array_equal(noisy.states, quiet.states)
    diff = (noisy.positions - quiet.positions).reshape(-1, 3)
    np.testing.assert_allclose(diff.std(axis=0), [0.001, 0.002, 0.004], rtol=0.05)


def test_same_seed_same_flights() -> None:
    states = lab_states(np.random.default_rng(3))
    a, b = (
        synthetic_flights(
            states, PARAMS, 50, np.random.default_rng(7), points=8, frame_interval=0.01, noise=0.002
        )
        for _ in range(2)
    )
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.bounce, b.bounce)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"states": np.zeros((5, 9))}, "more than 9 states"),
        ({"states": np.zeros((20, 6))}, r"\(S, 9\)"),
        ({"noise": -1.0}, "noise"),
        ({"frame_interval": 0.0}, "frame_interval"),
        ({"points": 1}, "points"),
    ],
)
def test_bad_input_is_named(kwargs, message) -> None:
    args = {
        "states": lab_states(np.random.default_rng(4)),
        "noise": 0.001,
        "frame_interval": 0.01,
        "points": 10,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        synthetic_flights(
            args["states"],
            PARAMS,
            10,
            np.random.default_rng(0),
            points=args["points"],
            frame_interval=args["frame_interval"],
            noise=args["noise"],
        )


def test_uniform_frames_interpolate_irregular_samples_and_leave_the_rest_dropped() -> None:
    rng = np.random.default_rng(5)
    state = lab_states(rng, 1)[0]
    stamps = np.concatenate([[0.0], np.cumsum(rng.uniform(0.0045, 0.0065, 39))])
    x, *_ = flight_positions(state[:3], state[3:6], state[6:], PARAMS, stamps)
    tr = Trajectory(t=stamps, positions=x, source="irregular")
    assert 0.0045 < frame_interval([tr]) < 0.0065
    frames = uniform_frames(tr, 20, 0.006)
    grid = np.arange(20) * 0.006
    inside = grid <= stamps[19]
    assert np.isnan(frames[~inside]).all() and np.isfinite(frames[inside]).all()
    assert inside.sum() >= 15
    # Linear interpolation between samples ≤ 6.5 ms apart: |a|·dt²/8 ≤ 0.06 mm off the flight.
    truth, *_ = flight_positions(state[:3], state[3:6], state[6:], PARAMS, grid[inside])
    np.testing.assert_allclose(frames[inside], truth, atol=6e-5)
    short = Trajectory(t=np.array([0.0]), positions=np.zeros((1, 3)), source="one.csv")
    with pytest.raises(ValueError, match=r"one\.csv"):
        uniform_frames(short, 20, 0.005)
    with pytest.raises(ValueError, match="at least two samples"):
        frame_interval([short])
