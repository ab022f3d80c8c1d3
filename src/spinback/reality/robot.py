"""The stand-in robot's imperfections: racket execution errors, timing, and its camera.

A command (racket velocity V_R, face normal n) is executed with

* a **velocity error**: V_R' = g·V_R + σ_v‖V_R‖ξ, ξ ~ N(0, I₃): a systematic gain g (the
  robot's speed calibration is off by a few per cent) and a random error of σ_v‖V_R‖ per
  component (so E‖V_R' − gV_R‖² = 3σ_v²‖V_R‖²);
* a **normal error**: n is tilted by a random angle with RMS ``normal_error_deg`` in a random
  direction (:func:`spinback.reality.serving.tilt`);
* a **timing error** δt ~ N(0, σ_t²), clipped at ±``timing_clip``·σ_t: the racket meets the ball
  δt later than planned, so it strikes the state at t_hit + δt, reached by a short free flight
  from the true hitting-plane state (:func:`shift_along_flight`; the racket's position is not
  part of the impact model, so meeting the ball elsewhere along its path is exactly this).

The camera is the environment's observation (:func:`spinback.env.observe`) at 200 Hz with
uniform noise of ±``noise_mm`` per axis, dropped frames and latency; it also measures where
the return lands and how high it crosses the net, with the same kind of noise
(:func:`measure_outcome`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from spinback._util.checks import check_numbers
from spinback.control.types import HitState, RacketCommand
from spinback.physics import BallParams, ReturnOutcome, rk4_step
from spinback.reality.serving import tilt

__all__ = [
    "CameraConfig",
    "Execution",
    "RobotConfig",
    "execute",
    "measure_outcome",
    "shift_along_flight",
]

FloatArray = NDArray[np.float64]


def _check_mm(obj: object, name: str) -> None:
    value = getattr(obj, name)
    if (
        not isinstance(value, tuple)
        or len(value) != 3
        or not all(isinstance(x, int | float) and math.isfinite(x) and x >= 0 for x in value)
    ):
        raise ValueError(
            f"{type(obj).__name__}.{name} must be three finite numbers ≥ 0 (mm), got {value!r}"
        )


@dataclass(frozen=True)
class CameraConfig:
    """The stereo camera of the stand-in world.

    Attributes:
        rate_hz: frame rate, Hz (200: frames 5 ms apart).
        n_points: frames given to the policy per serve (the first at the launch + latency).
        noise_mm: (x, y, z) mm, half-widths of the uniform noise of each observed position
            (the project's group convention: ±n mm per axis).
        drop_prob: probability that a frame is lost (a NaN row in the observation).
        latency: s, how late the first frame really is while the robot stamps frame k at k/rate
            (:func:`spinback.env.observe`).
        outcome_noise_mm: (x, y, z) mm, half-widths of the uniform noise of the measured
            landing point (x, y) and net-crossing height (z) written to the stroke log.
        rotation_deg: (about x, about y, about z) degrees, the error of the camera's extrinsic
            calibration: every position it reports is the true one turned by these angles
            (applied in the order x, y, z) about the table's centre ...
        offset_mm: (x, y, z) mm, ... and then shifted by this offset (:meth:`to_camera`).
            Zero (the default): the camera reports positions in the world frame.
    """

    rate_hz: float = 200.0
    n_points: int = 20
    noise_mm: tuple[float, float, float] = (2.0, 2.0, 2.0)
    drop_prob: float = 0.05
    latency: float = 0.010
    outcome_noise_mm: tuple[float, float, float] = (2.0, 2.0, 2.0)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_numbers(self, ("rate_hz", "drop_prob", "latency"), positive=("rate_hz",))
        if isinstance(self.n_points, bool) or int(self.n_points) != self.n_points:
            raise ValueError(f"CameraConfig.n_points must be an integer, got {self.n_points!r}")
        if self.n_points < 2:
            raise ValueError(f"CameraConfig.n_points must be at least 2, got {self.n_points!r}")
        if self.drop_prob >= 1:
            raise ValueError(f"CameraConfig.drop_prob must lie in [0, 1), got {self.drop_prob!r}")
        _check_mm(self, "noise_mm")
        _check_mm(self, "outcome_noise_mm")
        for name, limit in (("rotation_deg", 10.0), ("offset_mm", 100.0)):
            value = getattr(self, name)
            if (
                not isinstance(value, tuple)
                or len(value) != 3
                or not all(
                    isinstance(x, int | float) and not isinstance(x, bool) and abs(x) <= limit
                    for x in value
                )
            ):
                raise ValueError(
                    f"CameraConfig.{name} must be three numbers of magnitude ≤ {limit:g}, "
                    f"got {value!r}"
                )

    @property
    def interval(self) -> float:
        """s, time between frames."""
        return 1.0 / self.rate_hz

    @property
    def calibrated(self) -> bool:
        """True when the camera reports world-frame positions (no extrinsic error)."""
        return not any(self.rotation_deg) and not any(self.offset_mm)

    def to_camera(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Positions as this camera reports them: R·p + offset (R the rotations about x, then
        y, then z by ``rotation_deg``); NaN rows (dropped frames) stay NaN.

        Args:
            points: (..., 3) m, world frame.

        Returns:
            (..., 3) m, the same positions in the camera's (mis-calibrated) frame; the input
            itself when the camera is calibrated.
        """
        if self.calibrated:
            return points
        ax, ay, az = (math.radians(a) for a in self.rotation_deg)
        cx, sx, cy, sy, cz, sz = (f(a) for a in (ax, ay, az) for f in (math.cos, math.sin))
        rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        rotation = rz @ ry @ rx
        offset = np.asarray(self.offset_mm) * 1e-3
        return np.asarray(points, dtype=np.float64) @ rotation.T + offset


@dataclass(frozen=True)
class RobotConfig:
    """How the stand-in robot executes racket commands (module docstring).

    Attributes:
        velocity_gain: g, systematic factor on the commanded racket velocity.
        velocity_error: σ_v, random error of each velocity component, relative to ‖V_R‖.
        normal_error_deg: degrees, RMS tilt of the executed face normal.
        timing_error: σ_t, s, standard deviation of the impact-time error.
        timing_clip: the timing error is clipped at ± this many σ_t.
    """

    velocity_gain: float = 0.97
    velocity_error: float = 0.02
    normal_error_deg: float = 1.5
    timing_error: float = 0.003
    timing_clip: float = 3.0

    def __post_init__(self) -> None:
        check_numbers(
            self,
            ("velocity_gain", "velocity_error", "normal_error_deg", "timing_error", "timing_clip"),
            positive=("velocity_gain", "timing_clip"),
        )
        if self.normal_error_deg >= 30:
            raise ValueError(
                f"RobotConfig.normal_error_deg must be below 30°, got {self.normal_error_deg!r}"
            )
        if self.timing_error * self.timing_clip > 0.05:
            raise ValueError(
                "RobotConfig: the largest timing error (timing_error·timing_clip = "
                f"{self.timing_error * self.timing_clip!r} s) must stay below 0.05 s"
            )

    @classmethod
    def perfect(cls) -> RobotConfig:
        """A robot that executes every command exactly (gain 1, no errors)."""
        return cls(velocity_gain=1.0, velocity_error=0.0, normal_error_deg=0.0, timing_error=0.0)


@dataclass(frozen=True)
class Execution:
    """What the robot did with N commands.

    Attributes:
        velocity: (N, 3) m/s, executed racket velocity (the command's where not feasible).
        normal: (N, 3) executed unit face normal (the command's where not feasible).
        timing_error: (N,) s, δt: the racket met the ball δt after the planned impact.
    """

    velocity: FloatArray
    normal: FloatArray
    timing_error: FloatArray

    def __len__(self) -> int:
        return int(self.timing_error.shape[0])


def execute(
    command: RacketCommand, config: RobotConfig, rng: np.random.Generator
) -> tuple[RacketCommand, Execution]:
    """Execute N commands with the robot's errors (module docstring).

    Random numbers, in order: 3N normals (velocity), 2N normals (normal tilt), N normals
    (timing), drawn for every stroke whether or not it is feasible, so that every policy
    stroking the same balls with equally seeded generators meets the same errors.

    Args:
        command: the commanded strokes.
        config: the robot's errors.
        rng: the generator.

    Returns:
        (executed command, execution): the command with the executed velocity and normal
        (feasibility and issues unchanged: the robot swings as told), and the errors.
    """
    n = len(command)
    xi = rng.standard_normal((n, 3))
    velocity = np.array(command.velocity, dtype=np.float64)
    normal = np.array(command.normal, dtype=np.float64)
    usable = command.well_formed()
    # Tilt every row (the draws must not depend on feasibility); unusable rows tilt a dummy.
    base = np.where(usable[:, None], normal, np.array([0.0, 0.0, 1.0]))
    tilted = tilt(base, math.radians(config.normal_error_deg), rng)
    dt = np.clip(
        config.timing_error * rng.standard_normal(n),
        -config.timing_clip * config.timing_error,
        config.timing_clip * config.timing_error,
    )
    rows = usable & np.asarray(command.feasible, dtype=bool)
    speed = np.linalg.norm(velocity[rows], axis=1, keepdims=True)
    velocity[rows] = (
        config.velocity_gain * velocity[rows] + config.velocity_error * speed * xi[rows]
    )
    normal[rows] = tilted[rows]
    executed = dataclasses.replace(command, velocity=velocity, normal=normal)
    return executed, Execution(velocity=velocity.copy(), normal=normal.copy(), timing_error=dt)


def shift_along_flight(
    hit: HitState, dt: NDArray[np.float64], params: BallParams, *, max_step: float = 1e-3
) -> HitState:
    """The ball states δt later (or earlier, δt < 0) along their free flights.

    Classical RK4 (:func:`spinback.physics.flight.rk4_step`, spin decaying as e^(−λt)) in
    m equal steps per ball of δt_i/m, m = ⌈max|δt|/max_step⌉; no events (the short shifts
    here stay clear of the table, which ends 0.2 m before the hitting plane). Backward shifts
    integrate the same equations with negative steps.

    Args:
        hit: N ball states.
        dt: (N,) s, the time shift of each.
        params: ball parameters.
        max_step: s, the largest step.

    Returns:
        The states at t + δt.
    """
    shift = np.asarray(dt, dtype=np.float64)
    if shift.shape != (len(hit),) or not np.all(np.isfinite(shift)):
        raise ValueError(f"dt must be ({len(hit)},) finite seconds, got shape {shift.shape}")
    if not (math.isfinite(max_step) and max_step > 0):
        raise ValueError(f"max_step must be positive, got {max_step!r}")
    largest = float(np.max(np.abs(shift))) if shift.size else 0.0
    if largest == 0.0:
        return HitState(t=hit.t.copy(), p=hit.p.copy(), v=hit.v.copy(), w=hit.w.copy())
    m = math.ceil(largest / max_step - 1e-12)
    h = (shift / m)[:, None]
    p, v, w = hit.p.copy(), hit.v.copy(), hit.w.copy()
    for _ in range(m):
        p, v, w = rk4_step(p, v, w, h, params)
    return HitState(t=hit.t + shift, p=p, v=v, w=w)


def measure_outcome(
    outcome: ReturnOutcome, camera: CameraConfig, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """The camera's measurement of where N returns landed and how high they crossed the net.

    Random numbers: 3N uniforms (x, y of the landing, z of the net crossing), drawn for every
    return. The landing point (x, y, 0) and the net crossing (0, 0, z) are reported in the
    camera's frame (:meth:`CameraConfig.to_camera`).

    Args:
        outcome: the true outcomes.
        camera: its ``outcome_noise_mm`` half-widths.
        rng: the generator.

    Returns:
        (landing (N, 2) m, net height (N,) m): the true values plus uniform noise, 0 where the
        return did not land (``outcome.landed``) or did not reach the net plane.
    """
    n = len(outcome)
    noise = (2.0 * rng.random((n, 3)) - 1.0) * (np.asarray(camera.outcome_noise_mm) * 1e-3)
    seen_landing, seen_net = outcome.landing, outcome.net_height
    if not camera.calibrated:
        zeros = np.zeros(n)
        seen_landing = camera.to_camera(np.column_stack([outcome.landing, zeros]))[:, :2]
        seen_net = camera.to_camera(np.column_stack([zeros, zeros, outcome.net_height]))[:, 2]
    landing = np.where(outcome.landed[:, None], seen_landing + noise[:, :2], 0.0)
    net_z = np.where(outcome.net_crossed, seen_net + noise[:, 2], 0.0)
    return landing, net_z
