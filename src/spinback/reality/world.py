"""The stand-in real world: one config of everything unlike the virtual environment, and the
world that plays strokes in it and logs them.

:class:`RealityConfig` is written as one JSON file (:mod:`spinback.reality.world_file`); the
shipped default world of ``spinback realworld`` differs from the planner's model in form
(spin-ratio lift, e_n(v_z), a speed-dependent rubber, camera extrinsics, DeepMind serves).
``RealityConfig()`` itself is the coefficients-only world below: the planner's equations with
other numbers.

Physics (:data:`REALITY_BALL`), published or calibrated values instead of the paper's Table 1:

=============  ==============  =========  =====================================================
coefficient    reality         Table 1    source / reason
=============  ==============  =========  =====================================================
C_d            0.47            0.5        drag of a 40 mm ball (DeepMind's system-identified
                                          MuJoCo ball; the classic sphere value)
C_m            1.29981         1.0        chosen so that k_m = C_m ρ A r / (2m) = 0.0078,
                                          i.e. C_m = 2 m k_m / (ρ A r) with Table 1's m, ρ, A, r
                                          (published k_M 0.0076-0.0081 from two labs)
spin_decay     0.6 1/s         0          slow loss of spin in flight (ω ∝ e^(−λt))
e_n            0.90            0.93       table restitution (measured 0.88-0.93)
mu             0.20            0.25       ball-table friction (0.1-0.3)
k_v            0.56            0.615      racket tangential coefficient, −9 %
e_r            0.80            0.73       racket normal restitution, +9.6 %
k_w            2300 m⁻²        2570       racket spin coefficient, −10.5 %
=============  ==============  =========  =====================================================

m, g, ρ, A and r are Table 1's (a standard 2.7 g, 40 mm ball at sea level).

One stroke of :meth:`RealWorld.play`:

1. the serving robot serves (:mod:`spinback.reality.serving`), flown with the reality physics;
2. the camera observes the first frames and a target is set
   (:func:`spinback.env.tasks_from_serves`, with the camera's rate, noise, drops and latency;
   positions in the camera's frame, :meth:`~spinback.reality.robot.CameraConfig.to_camera`);
3. the policy decides from the observations and targets; the true hitting-plane state is in its
   request only when the caller grants it (``reveal_truth=True``, for an oracle);
4. the robot executes the command with its errors and meets the ball δt late
   (:mod:`spinback.reality.robot`);
5. the racket rebound (the rubber's e_r(u_n) as an equivalent racket velocity,
   :mod:`spinback.reality.racket`), the return flight and the outcome with the reality
   physics, scored by the environment's reward (:func:`spinback.env.play` on the struck state);
6. the camera measures the landing point and the net-crossing height, and the stroke is logged
   (:class:`~spinback.reality.strokes.StrokeLog`).

Every draw comes from the one generator given, in the order of these steps, and no draw depends
on the policy's answer: equally seeded generators give every policy the same balls, targets,
observations and robot errors.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from spinback._util.checks import check_integer
from spinback.control.types import HitState, Policy, RacketCommand, StrokeDecision, StrokeRequest
from spinback.data import Trajectory
from spinback.env.episode import (
    EpisodeResult,
    ReturnTaskConfig,
    TargetMode,
    TaskBatch,
    TaskConfig,
    play,
    tasks_from_serves,
)
from spinback.env.groups import Group
from spinback.env.observe import observe
from spinback.physics import BallParams
from spinback.reality.racket import RacketConfig, effective_velocity
from spinback.reality.robot import (
    CameraConfig,
    Execution,
    RobotConfig,
    execute,
    measure_outcome,
    shift_along_flight,
)
from spinback.reality.serving import ServingConfig, serve_balls
from spinback.reality.strokes import StrokeLog

__all__ = [
    "REALITY_BALL",
    "RealBalls",
    "RealResult",
    "RealWorld",
    "RealityConfig",
    "magnus_coefficient",
]

FloatArray = NDArray[np.float64]


def magnus_coefficient(k_m: float, params: BallParams | None = None) -> float:
    """The C_m that gives the Magnus gain ``k_m`` = C_m ρ A r / (2m) for the ball of ``params``."""
    p = params or BallParams()
    return 2.0 * p.m * k_m / (p.rho * p.A * p.r)


#: The stand-in world's ball, table and racket (module docstring).
REALITY_BALL = BallParams(
    C_d=0.47,
    C_m=magnus_coefficient(0.0078),
    spin_decay=0.6,
    e_n=0.90,
    mu=0.20,
    k_v=0.56,
    e_r=0.80,
    k_w=2300.0,
)


@dataclass(frozen=True, kw_only=True)
class RealityConfig(ReturnTaskConfig):
    """Everything about the stand-in world, in one place (never read by learner or policies).

    Keyword-only.

    Attributes:
        ball: the world's physics (ball flight, table and racket rebound).
        serving: the serving robot (spin presets or the DeepMind replay, launch boxes,
            validity rules and the hitting plane ``serving.launch.y_hit``).
        camera: the stereo camera (rate, frames, noise, drops, latency, outcome measurement).
        robot: the racket's execution errors.
        racket: the rubber's speed-dependent restitution (:mod:`spinback.reality.racket`;
            the default keeps the constant e_r of ``ball``).
        target_mode: ``"random"`` (default here): each stroke draws x_d, y_d and H_set
            uniformly from the ranges (docs/physics.md §4); ``"fixed"``: every stroke aims at
            ``target`` and ``net_height``.

    The other targets, the reward and the return flights: those of
    :class:`~spinback.env.episode.ReturnTaskConfig`.
    """

    ball: BallParams = REALITY_BALL
    serving: ServingConfig = field(default_factory=ServingConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    racket: RacketConfig = field(default_factory=RacketConfig)
    target_mode: TargetMode = "random"

    def __post_init__(self) -> None:
        for name, kind in (
            ("ball", BallParams),
            ("serving", ServingConfig),
            ("camera", CameraConfig),
            ("robot", RobotConfig),
            ("racket", RacketConfig),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(
                    f"RealityConfig.{name} must be a {kind.__name__}, got {getattr(self, name)!r}"
                )
        super().__post_init__()
        # The camera and the serve box must also make a valid episode (e.g. an integer count
        # of frames): the TaskConfig checks them.
        self.task_config()

    def task_config(self) -> TaskConfig:
        """The environment's episode setting of this world (serves, camera, targets, reward)."""
        cam = self.camera
        group = Group(name="reality-camera", spin_range=0.0, noise_mm=cam.noise_mm)
        return TaskConfig(
            group=group,
            serve=self.serving.launch,
            obs_interval=cam.interval,
            n_points=cam.n_points,
            drop_prob=cam.drop_prob,
            latency=cam.latency,
            **self.return_task_fields(),
        )


@dataclass(frozen=True)
class RealBalls:
    """N served balls as the world knows them: the truth, the camera's frames, the targets.

    Attributes:
        tasks: the environment's batch (serves with the true hitting-plane state, observed
            positions, targets and net heights).
        spin_type: (N,) the serve's kind (preset name or ``"deepmind"``).
    """

    tasks: TaskBatch
    spin_type: NDArray[np.str_]

    def __len__(self) -> int:
        return len(self.tasks)


@dataclass(frozen=True)
class RealResult:
    """What happened to N strokes in the stand-in world (the truth behind a stroke log).

    Attributes:
        balls: the served balls (truth and observations).
        command: the commands as the policy gave them.
        execution: what the robot did (executed velocity and normal, timing error).
        struck: the ball state the racket actually met (the hitting-plane state shifted by
            the timing error).
        episode: the true outcome, errors and reward of each return (environment record).
        spin_estimate: (N, 3) rad/s, the spin the policy used, or None.
        measured_landing: (N, 2) m, the landing point as the camera measured it (0 where the
            return did not land).
        measured_net_height: (N,) m, the net-crossing height as measured (0 where not crossed).
    """

    balls: RealBalls
    command: RacketCommand
    execution: Execution
    struck: HitState
    episode: EpisodeResult
    spin_estimate: FloatArray | None
    measured_landing: FloatArray
    measured_net_height: FloatArray

    def __len__(self) -> int:
        return len(self.episode)

    @property
    def eta(self) -> float:
        """The fraction of returns that cleared the net and landed in the opponent's half."""
        return float(np.mean(self.episode.outcome.success)) if len(self) else 0.0


class RealWorld:
    """The stand-in real world (module docstring); stateless apart from a cached replay pool.

    Args:
        config: the world's settings (defaults: :class:`RealityConfig`).
        lead: s, None for the paper's window (the camera's first ``n_points`` frames); a
            number for a streaming window: the camera's every frame until ``lead`` seconds
            before the ball reaches the hitting plane, when the robot commits to its stroke
            (:func:`spinback.env.observe.observe_stream`; the world knows each ball's true
            time to the plane, the policy sees only the frames and their stamps). A setting
            of the lab (when it stops watching), not of the world file.
    """

    def __init__(self, config: RealityConfig | None = None, *, lead: float | None = None) -> None:
        self._config = config or RealityConfig()
        if not isinstance(self._config, RealityConfig):
            raise ValueError(f"config must be a RealityConfig, got {self._config!r}")
        task = self._config.task_config()
        # TaskConfig checks the lead (None or seconds ≥ 0).
        self._task = task if lead is None else dataclasses.replace(task, lead=lead)

    @property
    def config(self) -> RealityConfig:
        """The world's settings."""
        return self._config

    @property
    def lead(self) -> float | None:
        """s, the streaming window's lead before the hitting plane (None: the paper's window)."""
        return self._task.lead

    def with_lead(self, lead: float | None) -> RealWorld:
        """The same world watched with another window (``lead`` as in the constructor); this
        world itself when its window is that one already."""
        if lead == self.lead:
            return self
        return RealWorld(self._config, lead=lead)

    def serve(self, n: int, rng: np.random.Generator) -> RealBalls:
        """Serve N balls, set their targets and take the camera's frames (steps 1-2)."""
        cfg = self._config
        serves, spin_type = serve_balls(n, cfg.serving, rng, cfg.ball)
        tasks = tasks_from_serves(serves, self._task, rng, cfg.ball)
        if not cfg.camera.calibrated:
            tasks = dataclasses.replace(tasks, positions=cfg.camera.to_camera(tasks.positions))
        return RealBalls(tasks=tasks, spin_type=spin_type)

    def record_serves(self, n: int, rng: np.random.Generator) -> list[Trajectory]:
        """A calibration session: the camera watches N serves from the launch to the hitting
        plane, and no stroke is played (the racket stays clear).

        What a lab records to calibrate its physics (:func:`spinback.calibrate.calibrate`):
        every frame of each flight, with the camera's noise, and without the dropped frames.
        Frame k is stamped k / rate (the latency is unknown to the lab; each flight's fitted
        start state absorbs it). Nothing of the truth is returned.

        Random numbers, in order: the serves (:func:`~spinback.reality.serving.serve_balls`),
        then the frames' noise and drops (:func:`~spinback.env.observe.observe`).

        Args:
            n: number of serves, ≥ 1.
            rng: the generator.

        Returns:
            N trajectories in the world frame (times s, positions m), labelled with the serve's
            kind (preset name or ``"deepmind"``), source ``"realworld:serve/<i>"``.
        """
        n = check_integer(n, "n")
        cfg = self._config
        cam = cfg.camera
        serves, spin_type = serve_balls(int(n), cfg.serving, rng, cfg.ball)
        # Frames up to the latest hitting-plane crossing; each flight keeps those before its own.
        n_frames = math.floor((float(serves.hit.t.max()) - cam.latency) / cam.interval) + 1
        positions = observe(
            serves,
            rng,
            params=cfg.ball,
            n_points=max(n_frames, 2),
            interval=cam.interval,
            noise_mm=cam.noise_mm,
            drop_prob=cam.drop_prob,
            latency=cam.latency,
        )
        positions = cam.to_camera(positions)
        stamps = np.arange(positions.shape[1]) * cam.interval
        out = []
        for i in range(int(n)):
            seen = (stamps + cam.latency <= serves.hit.t[i]) & np.all(
                np.isfinite(positions[i]), axis=1
            )
            out.append(
                Trajectory(
                    t=stamps[seen],
                    positions=positions[i, seen],
                    source=f"realworld:serve/{i}",
                    label=str(spin_type[i]),
                )
            )
        return out

    def request(self, balls: RealBalls, *, reveal_truth: bool = False) -> StrokeRequest:
        """The policy's input: frames (stamped k/rate; in a streaming window NaN-padded, with
        their stamps and the lead), targets, hitting plane.

        Args:
            balls: the served balls.
            reveal_truth: include the true hitting-plane state (only for an oracle).
        """
        request = balls.tasks.request()
        return request if reveal_truth else dataclasses.replace(request, truth=None)

    def execute(
        self,
        balls: RealBalls,
        command: RacketCommand,
        rng: np.random.Generator,
        *,
        spin_estimate: FloatArray | None = None,
        first_id: int = 0,
    ) -> tuple[StrokeLog, RealResult]:
        """Strike the balls with ``command`` as the robot would, score and log (steps 4-6).

        Args:
            balls: N served balls.
            command: N racket commands (from a policy or made by hand).
            rng: the generator (execution errors, then outcome measurement).
            spin_estimate: (N, 3) rad/s, the spin the command was computed for (logged).
            first_id: the stroke id of the first ball; the others follow.

        Returns:
            (log, result): the stroke log a lab would write, and the truth behind it.
        """
        n = len(balls)
        if len(command) != n:
            raise ValueError(f"command has {len(command)} strokes for {n} balls")
        cfg = self._config
        tasks = balls.tasks
        executed, execution = execute(command, cfg.robot, rng)
        struck = shift_along_flight(tasks.hit, execution.timing_error, cfg.ball)
        struck_tasks = dataclasses.replace(
            tasks, serves=dataclasses.replace(tasks.serves, hit=struck)
        )
        usable = executed.well_formed() & np.asarray(executed.feasible, dtype=bool)
        if usable.any():
            # The rubber's speed-dependent e_r as the equivalent racket velocity (racket.py).
            velocity = np.array(executed.velocity, dtype=np.float64)
            velocity[usable] = effective_velocity(
                struck.v[usable],
                velocity[usable],
                np.asarray(executed.normal, dtype=np.float64)[usable],
                cfg.ball,
                cfg.racket,
            )
            executed = dataclasses.replace(executed, velocity=velocity)
        episode = play(struck_tasks, executed, cfg.ball)
        landing, net_z = measure_outcome(episode.outcome, cfg.camera, rng)
        result = RealResult(
            balls=balls,
            command=command,
            execution=execution,
            struck=struck,
            episode=episode,
            spin_estimate=None if spin_estimate is None else np.array(spin_estimate, dtype=float),
            measured_landing=landing,
            measured_net_height=net_z,
        )
        return self._log(result, first_id), result

    def play(
        self,
        policy: Policy,
        n: int,
        rng: np.random.Generator,
        *,
        reveal_truth: bool = False,
        first_id: int = 0,
    ) -> tuple[StrokeLog, RealResult]:
        """Serve N balls, let ``policy`` decide, strike, score and log them (one batched call).

        Args:
            policy: any batched policy (:class:`spinback.control.types.Policy`).
            n: number of strokes.
            rng: the generator of every draw (module docstring).
            reveal_truth: give the policy the true hitting-plane state (an oracle needs it).
            first_id: stroke id of the first stroke.

        Returns:
            (log, result).
        """
        balls = self.serve(n, rng)
        decision: StrokeDecision = policy.decide(self.request(balls, reveal_truth=reveal_truth))
        return self.execute(
            balls, decision.command, rng, spin_estimate=decision.spin_estimate, first_id=first_id
        )

    def _log(self, result: RealResult, first_id: int) -> StrokeLog:
        tasks = result.balls.tasks
        n, k = tasks.positions.shape[:2]
        command = result.command
        feasible = np.asarray(command.feasible, dtype=bool)
        velocity = np.asarray(command.velocity, dtype=np.float64)
        normal = np.asarray(command.normal, dtype=np.float64)
        given = command.well_formed()
        outcome = result.episode.outcome
        spin = result.spin_estimate
        has_spin = np.zeros(n, dtype=bool) if spin is None else np.all(np.isfinite(spin), axis=1)
        if tasks.times is None:
            times = np.broadcast_to(np.arange(k) * tasks.config.obs_interval, (n, k))
        else:
            times = tasks.times
        return StrokeLog(
            stroke=first_id + np.arange(n, dtype=np.int64),
            times=times,
            positions=tasks.positions,
            y_hit=np.full(n, tasks.serves.y_hit),
            target=tasks.target,
            net_height=tasks.net_height,
            feasible=feasible,
            racket_velocity=np.where(given[:, None], velocity, 0.0),
            racket_normal=np.where(given[:, None], normal, 0.0),
            outcome=outcome.failure,
            landed=outcome.landed,
            landing=result.measured_landing,
            net_crossed=outcome.net_crossed,
            net_z=result.measured_net_height,
            has_spin=has_spin,
            spin=np.zeros((n, 3)) if spin is None else np.where(has_spin[:, None], spin, 0.0),
            serve=result.balls.spin_type,
        )
