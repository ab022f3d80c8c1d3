"""The stand-in racket's rubber: a normal restitution that falls with the impact speed.

The planner's racket (Eqs. (7)-(11), :func:`spinback.physics.racket_rebound`) has one normal
restitution e_r. Real rubber is livelier in slow impacts than in fast ones; the stand-in
world's racket has

    e_r(u_n) = clip(e_r − e_r_slope·|u_n|, e_r_floor, 1),

u_n = n·(v − V_R) the normal approach speed of ball and racket, e_r, k_v and k_w those of the
world's :class:`~spinback.physics.BallParams` (the rubber in a slow impact).

The rebound is linear in e_r along n only, and a shift of the racket's velocity along its normal,
V_R + δn, changes neither the tangential slip nor the spin change (both use s − (n·s)n and
s × n, where δn drops out). So the rebound with e_r(u_n) is exactly the planner's rebound with
the constant e_r for the racket velocity V_R + δn, δ = u_n (e_r − e_r(u_n)) / (1 + e_r):
:func:`effective_velocity` returns it, and the episode is flown with the world's own physics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from spinback._util.checks import check_numbers
from spinback.physics import BallParams

__all__ = ["RacketConfig", "effective_velocity", "restitution"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RacketConfig:
    """The stand-in racket's speed-dependent restitution (module docstring).

    Attributes:
        e_r_slope: s/m, the fall of the normal restitution per m/s of normal impact speed
            (0, the default: the constant e_r of the planner's model).
        e_r_floor: the smallest restitution the law gives.
    """

    e_r_slope: float = 0.0
    e_r_floor: float = 0.3

    def __post_init__(self) -> None:
        check_numbers(self, ("e_r_slope", "e_r_floor"))
        if self.e_r_slope > 0.1:
            raise ValueError(
                f"RacketConfig.e_r_slope must be at most 0.1 s/m, got {self.e_r_slope!r}"
            )
        if not 0.0 < self.e_r_floor <= 1.0:
            raise ValueError(f"RacketConfig.e_r_floor must lie in (0, 1], got {self.e_r_floor!r}")


def restitution(u_n: FloatArray, params: BallParams, racket: RacketConfig) -> FloatArray:
    """e_r(u_n) of N impacts (module docstring); ``u_n`` in m/s, either sign."""
    e = params.e_r - racket.e_r_slope * np.abs(np.asarray(u_n, dtype=np.float64))
    return np.clip(e, racket.e_r_floor, 1.0)


def effective_velocity(
    ball_v: FloatArray,
    racket_v: FloatArray,
    normal: FloatArray,
    params: BallParams,
    racket: RacketConfig,
) -> FloatArray:
    """The racket velocities that make the constant-e_r rebound the speed-dependent one.

    Args:
        ball_v: (N, 3) m/s, the ball's velocity at impact.
        racket_v: (N, 3) m/s, the racket's executed velocity.
        normal: (N, 3) unit face normals.
        params: the world's ball and racket (``e_r`` at zero impact speed).
        racket: the rubber's law.

    Returns:
        (N, 3) m/s, V_R + δn (module docstring); ``racket_v`` itself when the slope is 0.
    """
    if racket.e_r_slope == 0.0 and params.e_r >= racket.e_r_floor:
        return racket_v
    u_n = np.einsum("ij,ij->i", normal, ball_v - racket_v)
    delta = u_n * (params.e_r - restitution(u_n, params, racket)) / (1.0 + params.e_r)
    return racket_v + delta[:, None] * normal
