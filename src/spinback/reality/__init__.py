"""A stand-in "real world" for the real-robot study, and the stroke log a lab would keep.

spinback has no robot. :class:`RealWorld` plays its part: physics unlike the virtual
environment's Table 1 (another aerodynamic model, e_n(v_z), a rubber whose restitution falls
with the impact speed: :mod:`spinback.reality.racket`), a serving robot with spin presets and
replays of real DeepMind ball states, a racket that executes commands with errors, a 200 Hz
camera with noise, dropped frames, latency and extrinsics off by a small rotation and offset.
Its settings live in one :class:`RealityConfig`, written as one JSON file
(:mod:`spinback.reality.world_file`), which the learner and the policies never read. Each
session at the table is written down as a stroke log
(:mod:`spinback.reality.strokes`), the input of fine-training.

Imports physics, control, env and data; never learning.
"""

from spinback.reality.racket import RacketConfig, effective_velocity, restitution
from spinback.reality.racket_calibration import (
    RacketCalibration,
    RacketFitConfig,
    TooFewStrokesError,
    calibrate_racket,
    predict_returns,
)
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
from spinback.reality.world_file import (
    DEFAULT_WORLD,
    default_world,
    load_world,
    save_world,
    world_from_dict,
    world_to_dict,
)

__all__ = [
    "BACKSPIN",
    "DEEPMIND_RALLIES",
    "DEFAULT_WORLD",
    "OUTCOME_NAMES",
    "REALITY_BALL",
    "SERVE_MODES",
    "SIDESPIN",
    "TOPSPIN",
    "CameraConfig",
    "Execution",
    "RacketCalibration",
    "RacketConfig",
    "RacketFitConfig",
    "RealBalls",
    "RealResult",
    "RealWorld",
    "RealityConfig",
    "RobotConfig",
    "ServingConfig",
    "SpinPreset",
    "StrokeLog",
    "TooFewStrokesError",
    "calibrate_racket",
    "deepmind_pool",
    "default_world",
    "draw_spins",
    "effective_velocity",
    "execute",
    "load_world",
    "magnus_coefficient",
    "measure_outcome",
    "predict_returns",
    "read_strokes",
    "restitution",
    "reward_from_log",
    "save_world",
    "serve_balls",
    "shift_along_flight",
    "stroke_columns",
    "tilt",
    "world_from_dict",
    "world_to_dict",
    "write_strokes",
]
