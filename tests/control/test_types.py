"""The shared control records: which racket commands can be executed as given."""

from __future__ import annotations

import numpy as np

from spinback.control.types import CommandIssue, RacketCommand


def _command(velocity: np.ndarray, normal: np.ndarray) -> RacketCommand:
    n = len(velocity)
    return RacketCommand(
        velocity=velocity,
        normal=normal,
        alpha=np.zeros(n),
        beta=np.zeros(n),
        feasible=np.ones(n, dtype=bool),
        issue=np.full(n, CommandIssue.OK, dtype=np.int8),
        planned_v=np.zeros((n, 3)),
        residual_spin=np.zeros((n, 3)),
    )


def test_well_formed_rows() -> None:
    velocity = np.array([[1.0, -2.0, 0.5], [np.nan, 0, 0], [0, 0, 0], [1e300, 1e300, 0]])
    normal = np.array([[0.0, -1.0, 0.0], [0, 0, 1.0], [0, 0, 1.0 + 1e-3], [0, 0, 1.0]])
    np.testing.assert_array_equal(
        _command(velocity, normal).well_formed(), [True, False, False, True]
    )
    infinite = _command(np.array([[np.inf, 0, 0]]), np.array([[0, 0, 1.0]]))
    assert not infinite.well_formed()[0]
    unnormalised = _command(np.zeros((1, 3)), np.array([[np.nan, 0, 1.0]]))
    assert not unnormalised.well_formed()[0]
