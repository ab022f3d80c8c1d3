"""Data passed between the estimation, planning, solving and policy stages (all batched), and
the names of the planners and racket solvers a caller chooses from.

Shapes use N for the number of balls and K for the number of observed positions. SI units.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Literal, Protocol, get_args, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PLANNERS",
    "SOLVERS",
    "CommandIssue",
    "HitState",
    "Plan",
    "PlannerName",
    "Policy",
    "RacketCommand",
    "SolverName",
    "StrokeDecision",
    "StrokeRequest",
]

FloatArray = NDArray[np.float64]

#: A return planner of :func:`~spinback.control.planner.plan_stroke`: ``"aerodynamic"``
#: (shooting under drag and Magnus) or ``"parabolic"`` (the paper's drag-free parabola).
PlannerName = Literal["aerodynamic", "parabolic"]
#: An inverse racket solver of :func:`~spinback.control.inverse.solve_racket`: ``"minnorm"``
#: (the closest reachable spin) or ``"quadratic"`` (the paper's Eqs. 20-23).
SolverName = Literal["minnorm", "quadratic"]
#: Every planner name, the default first (what a setting is validated against).
PLANNERS: tuple[PlannerName, ...] = get_args(PlannerName)
#: Every solver name, the default first.
SOLVERS: tuple[SolverName, ...] = get_args(SolverName)


@dataclass(frozen=True)
class HitState:
    """The ball where it crosses the hitting plane y = y_hit (truth or estimate).

    Attributes:
        t: (N,) s since the serve.
        p: (N, 3) m, ball centre.
        v: (N, 3) m/s, velocity just before the stroke.
        w: (N, 3) rad/s, spin just before the stroke.
    """

    t: FloatArray
    p: FloatArray
    v: FloatArray
    w: FloatArray

    def __len__(self) -> int:
        return int(self.p.shape[0])

    def select(self, index: NDArray) -> HitState:
        """The states of a subset of balls."""
        return HitState(self.t[index], self.p[index], self.v[index], self.w[index])


class CommandIssue(IntEnum):
    """Why a racket command is not feasible (``OK`` when it is)."""

    OK = 0
    PLAN_INFEASIBLE = 1  #: no outgoing velocity reaches the target (e.g. parabola with d ≥ 0)
    PLAN_NOT_CONVERGED = 2  #: the aerodynamic shooting did not converge
    TOO_FAST = 3  #: racket speed beyond the robot (Table 2: 10 m/s)
    FACES_AWAY = 4  #: the normal does not face the incoming ball (n·(v₀ − V_R) ≥ 0)
    DEGENERATE = 5  #: Δv = 0 or another degenerate request


@dataclass(frozen=True)
class Plan:
    """A planned outgoing ball velocity per ball.

    Attributes:
        v: (N, 3) m/s, the outgoing velocity v₁ just after the stroke (0 where infeasible).
        feasible: (N,) bool, the plan meets its request (parabola exists; shooting converged).
        t_flight: (N,) s, planned time from the hit to the landing (0 where infeasible).
        issue: (N,) int8, :class:`CommandIssue`: ``OK``, ``PLAN_INFEASIBLE`` or
            ``PLAN_NOT_CONVERGED``.
        iterations: (N,) int, Newton iterations spent (0 for closed-form plans).
    """

    v: FloatArray
    feasible: NDArray[np.bool_]
    t_flight: FloatArray
    issue: NDArray[np.int8]
    iterations: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.v.shape[0])


@dataclass(frozen=True)
class RacketCommand:
    """A stroke: racket velocity and orientation at impact, with its feasibility.

    Attributes:
        velocity: (N, 3) m/s, racket velocity V_R at impact.
        normal: (N, 3) unit normal n of the hitting face (send this to a robot, not α, β).
        alpha: (N,) rad, α of R_R = R_y(β) R_x(α) (docs/physics.md Eq. 9).
        beta: (N,) rad, β of R_R.
        feasible: (N,) bool, the command is within the robot's limits and faces the ball.
        issue: (N,) int8, a :class:`CommandIssue` per ball.
        planned_v: (N, 3) m/s, the outgoing ball velocity the command was solved for.
        residual_spin: (N, 3) rad/s, the outgoing spin the command leaves (per the model and
            the spin the solver was given).
    """

    velocity: FloatArray
    normal: FloatArray
    alpha: FloatArray
    beta: FloatArray
    feasible: NDArray[np.bool_]
    issue: NDArray[np.int8]
    planned_v: FloatArray
    residual_spin: FloatArray

    def __len__(self) -> int:
        return int(self.velocity.shape[0])

    def well_formed(self) -> NDArray[np.bool_]:
        """(N,) bool: the velocity is finite and the normal a finite unit vector (to 1e-6).

        The contents of an infeasible command may be anything (NaN included); these are the
        rows that can be executed as given.
        """
        velocity = np.asarray(self.velocity, dtype=np.float64)
        normal = np.asarray(self.normal, dtype=np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            return (
                np.all(np.isfinite(velocity), axis=1)
                & np.all(np.isfinite(normal), axis=1)
                & (np.abs(np.linalg.norm(normal, axis=1) - 1.0) <= 1e-6)
            )


@dataclass(frozen=True)
class StrokeRequest:
    """What a policy is given to decide one stroke per ball.

    Attributes:
        positions: (N, K, 3) m, observed ball positions (with noise; rows of NaN are dropped
            frames or padding), the first at the serve, spaced ``obs_dt`` apart unless
            ``times`` says otherwise.
        obs_dt: s, interval between observations.
        target: (N, 2) m, desired landing point (x, y) on the opponent's half.
        net_height: (N,) m, desired ball-centre height where the return crosses y = 0.
        y_hit: m, the hitting plane.
        truth: the true ball state at the hitting plane; only oracles may read it.
        times: (N, K) s, the stamp of each frame since the first (NaN where a ball has no
            frame: the padding of a streaming window), or None when frame k is at k·obs_dt.
        lead: s, how long before the ball reaches the hitting plane the window ends (a
            streaming window), or None for the paper's fixed window.
    """

    positions: FloatArray
    obs_dt: float
    target: FloatArray
    net_height: FloatArray
    y_hit: float
    truth: HitState | None = None
    times: FloatArray | None = None
    lead: float | None = None

    def __len__(self) -> int:
        return int(self.positions.shape[0])


@dataclass(frozen=True)
class StrokeDecision:
    """A policy's answer: the command and what it believed about the ball.

    Attributes:
        command: the racket command per ball.
        hit_estimate: the ball state at the hitting plane the command was computed for.
        spin_estimate: (N, 3) rad/s, the spin the policy used, or None if it estimates none
            (``spin_error_std_rad_s`` is then null in the results).
    """

    command: RacketCommand
    hit_estimate: HitState
    spin_estimate: FloatArray | None


@runtime_checkable
class Policy(Protocol):
    """A batched stroke policy: oracle, traditional, fit, drl, ..."""

    # Read-only, so that frozen dataclasses satisfy it.
    @property
    def name(self) -> str:
        """The policy's name in results and reports."""
        ...

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        """Decide one stroke for each of the N balls of ``request``."""
        ...
