"""spinback.control."""

from spinback.control.estimate import (
    FitConfig as FitConfig,
    FitResult as FitResult,
    estimate_hit_state as estimate_hit_state,
    fit_initial_state as fit_initial_state,
)
from spinback.control.planner import (
    Plan as Plan,
    ShotResult as ShotResult,
    plan_aerodynamic as plan_aerodynamic,
    plan_parabolic as plan_parabolic,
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
