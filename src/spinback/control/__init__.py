"""spinback.control."""

from spinback.control.inverse import (
    command_for_plan as command_for_plan,
    racket_velocity as racket_velocity,
    solve_racket as solve_racket,
)
from spinback.control.planner import (
    Plan as Plan,
    ShotResult as ShotResult,
    plan_aerodynamic as plan_aerodynamic,
    plan_parabolic as plan_parabolic,
    plan_stroke as plan_stroke,
    shoot as shoot,
)
from spinback.control.types import (
    CommandIssue as CommandIssue,
    HitState as HitState,
    Policy as Policy,
    RacketCommand as RacketCommand,
    StrokeDecision as StrokeDecision,
    StrokeRequest as StrokeRequest,
)
