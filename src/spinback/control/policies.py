"""Non-learning stroke policies behind one batched protocol (`spinback.control.types.Policy`).

Every policy turns a :class:`~spinback.control.types.StrokeRequest` (N balls: observed positions,
targets, net heights) into a :class:`~spinback.control.types.StrokeDecision` with one racket
command per ball, in one batched call:

* :class:`OraclePolicy` reads the true ball state at the hitting plane (position, velocity and
  spin) and plans with the full aerodynamic model: the ceiling every other policy sits under.
* :class:`TraditionalPolicy` is the paper's comparison (§V-B): the racket motion control module
  with the spin set to a constant 80 rad/s, planned with the paper's parabolic (no-drag) model.
* :class:`FitPolicy` fits position, velocity and spin to the observed positions through the
  flight model (Nakashima-style trajectory fit) and plans with the aerodynamic model.

Each can be run with the other planner (``planner="parabolic" | "aerodynamic"``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from spinback.control.estimate import FitConfig, estimate_hit_state
from spinback.control.planner import plan_stroke
from spinback.control.types import (
    CommandIssue,
    HitState,
    PlannerName,
    RacketCommand,
    StrokeDecision,
    StrokeRequest,
)
from spinback.physics import BallParams

__all__ = [
    "TRADITIONAL_SPIN",
    "FitPolicy",
    "OraclePolicy",
    "TraditionalPolicy",
    "flag_unusable",
]

#: The traditional method's constant spin, rad/s: 80 rad/s of pure topspin about the x axis
#: (ω_x < 0 for a ball travelling toward +y). 80 rad/s is the paper's average spin of the
#: served balls (§V-B); the direction is topspin because the table bounce of an incoming ball
#: drives its spin toward topspin (sliding friction at the contact point), so topspin is the
#: most common spin at the hitting plane. The paper does not state a direction.
TRADITIONAL_SPIN = np.array([-80.0, 0.0, 0.0])


def flag_unusable(command: RacketCommand, usable: NDArray[np.bool_]) -> RacketCommand:
    """Mark the strokes whose ball estimate is unusable as infeasible (``PLAN_INFEASIBLE``).

    Args:
        command: N racket commands.
        usable: (N,) bool, False where the estimate behind the command cannot be trusted.

    Returns:
        The same commands, with ``feasible`` False and the issue set where not ``usable``.
    """
    bad = ~np.asarray(usable, dtype=bool) & command.feasible
    if not bad.any():
        return command
    feasible = command.feasible & ~bad
    issue = command.issue.copy()
    issue[bad] = CommandIssue.PLAN_INFEASIBLE
    return dataclasses.replace(command, feasible=feasible, issue=issue)


@dataclass(frozen=True)
class OraclePolicy:
    """The true ball state and spin at the hitting plane, aerodynamic plan: the ceiling.

    Attributes:
        params: the ball parameters the policy plans with (those of the simulated world).
        planner: ``"aerodynamic"`` (default) or ``"parabolic"``.
    """

    params: BallParams = field(default_factory=BallParams)
    planner: PlannerName = "aerodynamic"
    name: str = "oracle"

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        """Plan every stroke from ``request.truth``.

        Raises:
            ValueError: the request carries no truth.
        """
        truth = request.truth
        if truth is None:
            raise ValueError("the oracle needs request.truth (the true state at the hitting plane)")
        command = plan_stroke(
            truth.p,
            truth.v,
            truth.w,
            request.target,
            request.net_height,
            self.params,
            planner=self.planner,
        )
        return StrokeDecision(command=command, hit_estimate=truth, spin_estimate=truth.w.copy())


@dataclass(frozen=True)
class FitPolicy:
    """Physics fit of position, velocity and spin to the observations, aerodynamic plan.

    The fitted state is flown through the bounce to the hitting plane
    (:func:`spinback.control.estimate.estimate_hit_state`); strokes of balls whose fit failed or
    whose predicted flight misses the plane are flagged infeasible (a ``NO_HIT``).

    Attributes:
        params: ball parameters of the model used for the fit and the plan.
        fit: settings of the trajectory fit (set its noise and spin range to the group's, e.g.
            ``FitConfig.for_group(W, noise_mm)``).
        planner: ``"aerodynamic"`` (default) or ``"parabolic"``.
        engine: the fit's engine, ``"numpy"`` (default) or ``"compiled"``
            (:func:`~spinback.control.estimate.estimate_hit_state`).
    """

    params: BallParams = field(default_factory=BallParams)
    fit: FitConfig = field(default_factory=FitConfig)
    planner: PlannerName = "aerodynamic"
    name: str = "fit"
    engine: str = "numpy"

    def estimate(self, request: StrokeRequest) -> tuple[HitState, NDArray[np.bool_]]:
        """The estimated hitting-plane state of every ball and whether it is usable."""
        hit, fit = estimate_hit_state(
            request.positions,
            request.obs_dt,
            request.y_hit,
            self.params,
            self.fit,
            times=request.times,
            engine=self.engine,
        )
        return hit, fit.ok

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        """Fit, predict to the hitting plane, plan and solve the racket for every ball."""
        hit, usable = self.estimate(request)
        command = plan_stroke(
            hit.p,
            hit.v,
            hit.w,
            request.target,
            request.net_height,
            self.params,
            planner=self.planner,
        )
        return StrokeDecision(
            command=flag_unusable(command, usable), hit_estimate=hit, spin_estimate=hit.w.copy()
        )


@dataclass(frozen=True)
class TraditionalPolicy:
    """The paper's comparison: constant spin (:data:`TRADITIONAL_SPIN`), parabolic plan.

    The ball's position and velocity at the hitting plane come from the same trajectory
    prediction as :class:`FitPolicy` (the robot's trajectory predictor); only the spin given to
    the racket solver is replaced by the constant. That isolates what the paper compares: the
    spin the stroke is computed for.

    Attributes:
        params: ball parameters.
        fit: settings of the trajectory prediction.
        planner: ``"parabolic"`` (default, the paper's) or ``"aerodynamic"``.
        spin: (3,) rad/s, the constant spin.
    """

    params: BallParams = field(default_factory=BallParams)
    fit: FitConfig = field(default_factory=FitConfig)
    planner: PlannerName = "parabolic"
    spin: tuple[float, float, float] = tuple(TRADITIONAL_SPIN)
    name: str = "traditional"

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        """Predict the hit state, then plan every stroke for the constant spin."""
        hit, usable = FitPolicy(self.params, self.fit, self.planner).estimate(request)
        spin = np.broadcast_to(np.asarray(self.spin, dtype=np.float64), hit.w.shape).copy()
        command = plan_stroke(
            hit.p,
            hit.v,
            spin,
            request.target,
            request.net_height,
            self.params,
            planner=self.planner,
        )
        estimate = HitState(t=hit.t, p=hit.p, v=hit.v, w=spin)
        return StrokeDecision(
            command=flag_unusable(command, usable), hit_estimate=estimate, spin_estimate=spin
        )
