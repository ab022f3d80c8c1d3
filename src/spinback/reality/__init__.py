"""A stand-in "real world" for the real-robot study, and the stroke log a lab would keep.

spinback has no robot. :class:`RealWorld` plays its part: physics unlike the virtual
environment's Table 1 (published coefficients), a serving robot with spin presets or a replay of
real DeepMind ball states, a racket that executes commands with errors, a 200 Hz camera with
noise, dropped frames and latency. Its settings live in one :class:`RealityConfig`, which the
learner and the policies never read. Each session at the table is written down as a stroke log
(:mod:`spinback.reality.strokes`), the input of fine-training.

Imports physics, control, env and data; never learning.
"""

from spinback.reality.robot import (
    CameraConfig,
    Execution,
    RobotConfig,
    execute,
    measure_outcome,
    shift_along_flight,
)
from spinback.reality.serving import (
    BACKSPIN,
    DEEPMIND_RALLIES,
    SERVE_MODES,
    SIDESPIN,
    TOPSPIN,
    ServingConfig,
    SpinPreset,
    deepmind_pool,
    draw_spins,
    serve_balls,
    tilt,
)
from spinback.reality.strokes import (
    OUTCOME_NAMES,
    StrokeLog,
    read_strokes,
    reward_from_log,
    stroke_columns,
    write_strokes,
)
from spinback.reality.world import (
    REALITY_BALL,
    RealBalls,
    RealityConfig,
    RealResult,
    RealWorld,
    magnus_coefficient,
)

__all__ = [
    "BACKSPIN",
    "DEEPMIND_RALLIES",
    "OUTCOME_NAMES",
    "REALITY_BALL",
    "SERVE_MODES",
    "SIDESPIN",
    "TOPSPIN",
    "CameraConfig",
    "Execution",
    "RealBalls",
    "RealResult",
    "RealWorld",
    "RealityConfig",
    "RobotConfig",
    "ServingConfig",
    "SpinPreset",
    "StrokeLog",
    "deepmind_pool",
    "draw_spins",
    "execute",
    "magnus_coefficient",
    "measure_outcome",
    "read_strokes",
    "reward_from_log",
    "serve_balls",
    "shift_along_flight",
    "stroke_columns",
    "tilt",
    "write_strokes",
]
