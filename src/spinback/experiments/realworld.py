"""The paper's §V real-robot study, in the stand-in real world: pre-train, fine-tune, compare.

The world is one JSON file (:mod:`spinback.reality.world_file`; by default the shipped
model-error world, whose model differs from the planner's in form). The policies see only the
camera's frames, the stroke log and the calibration; the camera settings the lab uses come from
:class:`LabCamera`, never from the world.

0. **Calibrate** (:func:`calibrate_world`): the camera watches ``calibration_serves`` serves
   of the serving robot to the hitting plane, no stroke played, and
   :func:`spinback.calibrate.calibrate` fits the flight and table coefficients (C_d, C_m, spin
   decay, e_n, μ) of the planner's model to those frames, as a lab would before its first
   stroke; the racket keeps Table 1 (a serve does not touch it). Skipped when ``params`` are
   given or ``calibration_serves`` is 0 (Table 1).
1. **Pre-train** the DRL policy in simulation (:func:`spinback.learning.train.train`) with the
   study's parameters, serves of the study's group and the lab's camera. Skipped when a
   pre-trained run is given.
2. **Fine-tune online** (:func:`spinback.experiments.online.finetune_online`): ``strokes``
   strokes in rounds of ``stroke_batch``, with exploration noise, logged
   (``finetune/strokes.csv``): the first ``racket_strokes`` calibrate the racket
   (:func:`spinback.reality.calibrate_racket`), the rest fine-tune the actor; every round's
   policy is scored on the **validation** strokes.
3. **Choose** the final policy on the validation η alone (:func:`best_fine_tuned_round`),
   before any test stroke is played.
4. **Test** once on the same seeded test strokes (a third stream; same balls, targets, frames
   and robot errors for every policy): ``traditional`` (constant spin, parabolic plan),
   ``drl-sim`` (pre-trained only), ``drl-finetuned`` (the final policy), ``drl-parabolic`` (its
   actor with the study's physics and the parabolic plan: the paper's comparison with
   ``traditional``), ``fit``, ``fit-racket`` (fit with the stroke log's racket calibration) and
   ``oracle``; and every round of the learning curve. Paired comparisons on these strokes
   (:mod:`spinback.experiments.realworld_stats`) decide whether fine-tuning helps.

The folder::

    study.json            the settings (a re-run with others is refused)
    calibration.json      the calibration of stage 0 (``spinback calibrate``'s format; its
                          ``params`` are the study's, readable by ``--params``)
    pretrain/             the simulation run (resumable, as spinback train)
    finetune/             strokes.csv, learning_curve.csv (validation η), rounds/NN
    errors_<policy>.npz   per-stroke errors of every policy on the test strokes
    results.json          {"run": ..., "results": [results objects with eta_ci and
                          within_0_2_m], "learning_curve": [rounds with validation_eta, eta
                          (test), chosen], "diagnostics": ...}
    report.md, figures/   the table beside the paper's numbers, Fig. 12-style histograms,
                          the learning curve

The report is written by :mod:`spinback.experiments.realworld_report` and the figures by
:mod:`spinback.experiments.figures`; the names they export that this module always offered
(``realworld_report``, ``fine_tuning_target``, ``figure_deviations``, ...) are importable from
here too, the figures' on first use so that importing the study loads no plotting library.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinback._util.checks import check_integers, from_fields
from spinback._util.io import atomic_write_text, check_output_folder, remove_stale_temporaries
from spinback._util.lock import folder_lock
from spinback._util.seeds import SeedStream, seed_sequence
from spinback.calibrate import Calibration, CalibrationConfig, calibrate
from spinback.control.estimate import FitConfig
from spinback.control.policies import FitPolicy, OraclePolicy, TraditionalPolicy
from spinback.control.types import Policy
from spinback.env.groups import parse_group
from spinback.experiments.metrics import EpisodeErrors, summarize
from spinback.experiments.realworld_report import (
    PAPER_REAL,
    POLICIES,
    TARGET_ETA,
    TARGET_STROKES,
    best_fine_tuned_round,
    fine_tuning_target,
    realworld_report,
)
from spinback.experiments.realworld_stats import paired_comparison, wilson_interval
from spinback.experiments.run_info import (
    check_study_settings,
    machine_description,
    software_versions,
)
from spinback.physics import BallParams
from spinback.reality.racket_calibration import RacketFitConfig
from spinback.reality.robot import CameraConfig
from spinback.reality.world import RealityConfig, RealResult, RealWorld
from spinback.reality.world_file import DEFAULT_WORLD, default_world, world_to_dict

__all__ = [
    "CALIBRATED",
    "PAPER_REAL",
    "POLICIES",
    "TARGET_ETA",
    "TARGET_STROKES",
    "TUNED_ON",
    "LabCamera",
    "RealWorldStudyConfig",
    "best_fine_tuned_round",
    "calibrate_world",
    "diagnose",
    "errors_of",
    "fine_tuning_target",
    "realworld_report",
    "run_realworld",
    "within_fraction",
    "world_test_rng",
    "world_validation_rng",
]

#: Where the fine-tuning defaults were chosen: not the reported world and seeds.
TUNED_ON = (
    "FinetuneConfig's defaults, set while developing the fine-tuning in the coefficients-only "
    "world (RealityConfig's defaults)"
)
#: Where ``racket_strokes``' default was chosen (benchmarks/tune_racket.py).
RACKET_TUNED_ON = {"seed": 100, "world": "model_error_world.json", "script": "tune_racket.py"}

#: Group name written into the results objects of the stand-in world.
WORLD_GROUP = "realworld"

#: Coefficients the calibration of stage 0 fits (the rest of BallParams stays Table 1's).
CALIBRATED = ("k_d", "k_m", "e_n", "mu", "spin_decay")

#: Figures of the study, served from :mod:`spinback.experiments.figures` (:func:`__getattr__`).
_FIGURES = frozenset(("figure_deviations", "figure_errors", "figure_learning_curve"))

#: progress(event, done, total): "pretrain" (episodes), "evaluate" (policies), "finetune"
#: (real strokes).
Progress = Callable[[str, int, int], None]


def __getattr__(name: str) -> Any:
    """The study's figure functions, imported from :mod:`spinback.experiments.figures` on
    first use (the plotting library loads only when a figure is drawn)."""
    if name in _FIGURES:
        from spinback.experiments import figures

        return getattr(figures, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class LabCamera:
    """What the lab knows of its camera: the settings it chose and the maker's data sheet.

    The pre-training's observation window, the calibration's frame weights and the trajectory
    fit's noise come from here, never from the world: the world's camera (its true noise,
    drops, latency and extrinsics) is what the lab does not see.

    Attributes:
        rate_hz: frame rate, Hz.
        n_points: frames the policy is given per serve.
        noise_mm: (x, y, z) mm, the stated half-widths of the position noise.
        drop_prob: the stated share of lost frames.
        latency: s, the stated delay of the first frame.
        lead: s, None for the paper's window (the first ``n_points`` frames of each serve); a
            number for a streaming window: the camera watches the ball until ``lead`` seconds
            before it reaches the hitting plane, when the robot commits to its stroke (the
            pre-training's ``TrainConfig.lead``, the world's window, and the ``stream-fit``
            settings of the trajectory fit of ``fit`` and ``traditional``).
    """

    rate_hz: float = 200.0
    n_points: int = 20
    noise_mm: tuple[float, float, float] = (2.0, 2.0, 2.0)
    drop_prob: float = 0.05
    latency: float = 0.010
    lead: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise_mm", tuple(self.noise_mm))
        if self.lead is not None and (
            isinstance(self.lead, bool)
            or not isinstance(self.lead, int | float)
            or not (math.isfinite(self.lead) and self.lead >= 0)
        ):
            raise ValueError(f"LabCamera.lead must be None or seconds >= 0, got {self.lead!r}")
        # The world's camera checks the same ranges (an integer frame count, drops below 1).
        CameraConfig(
            rate_hz=self.rate_hz,
            n_points=self.n_points,
            noise_mm=self.noise_mm,
            drop_prob=self.drop_prob,
            latency=self.latency,
        )

    @property
    def interval(self) -> float:
        """s, time between frames."""
        return 1.0 / self.rate_hz

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; ``lead`` only when streaming (the paper's window writes what it always
        wrote)."""
        out = dataclasses.asdict(self)
        if self.lead is None:
            del out["lead"]
        return out


@dataclass(frozen=True)
class RealWorldStudyConfig:
    """Settings of one real-world study.

    Attributes:
        strokes: the real-stroke budget of fine-training (the paper tested its DRL policy on
            292 strokes, §V-B; it does not say how many it fine-tuned on).
        stroke_batch: strokes per round of the online loop (a point of the learning curve).
        test_strokes: seeded test strokes per policy (never used for fine-training or to
            choose anything).
        validation_strokes: seeded validation strokes (a third set): the round of the final
            policy is chosen on these alone.
        seed: the run seed (pre-training, fine-tuning strokes and test strokes derive from it).
        group: the simulation group of the pre-training, ``W-nx-ny-nz`` (serve spin range and
            camera noise; the default matches the world's camera, ±2 mm per axis, and covers
            most of its serves' spin, mean |ω| 80 rad/s).
        episodes: pre-training episodes in simulation.
        calibration_serves: serves watched by the camera to calibrate the physics before
            pre-training (0: plan with Table 1; ignored when the study is given ``params``).
        racket_strokes: the first fine-tuning strokes, whose log calibrates the racket
            coefficients of the deploy function's model
            (:func:`spinback.reality.calibrate_racket`); the actor is then fine-tuned on the
            strokes after them (:func:`spinback.experiments.online.finetune_online`). 0: no
            racket calibration, the actor is fine-tuned on every stroke; ``strokes`` or more:
            every round calibrates the racket, and the actor keeps its pre-training.
        racket_fit: :class:`~spinback.reality.RacketFitConfig` fields of that calibration.
        train_overrides: further :class:`~spinback.learning.config.TrainConfig` fields of the
            pre-training (``group``, ``episodes``, ``seed`` and ``target_mode`` come from the
            study).
        finetune: :class:`~spinback.learning.finetune.FinetuneConfig` fields.
        lab: what the lab knows of its camera (:class:`LabCamera`).
        tuned_on: where the fine-tuning settings were chosen (written into the report; a
            world or seed other than the reported one).
    """

    strokes: int = 292
    stroke_batch: int = 50
    test_strokes: int = 500
    validation_strokes: int = 200
    seed: int = 0
    group: str = "100-2-2-2"
    episodes: int = 50_000
    calibration_serves: int = 100
    racket_strokes: int = 100
    racket_fit: Mapping[str, Any] = field(default_factory=dict)
    train_overrides: Mapping[str, Any] = field(default_factory=dict)
    finetune: Mapping[str, Any] = field(default_factory=dict)
    lab: LabCamera = field(default_factory=LabCamera)
    tuned_on: str = TUNED_ON

    def __post_init__(self) -> None:
        check_integers(
            self, ("strokes", "stroke_batch", "test_strokes", "validation_strokes", "episodes")
        )
        if isinstance(self.lab, Mapping):
            object.__setattr__(self, "lab", from_fields(LabCamera, dict(self.lab)))
        if not isinstance(self.lab, LabCamera):
            raise ValueError(f"RealWorldStudyConfig.lab must be a LabCamera, got {self.lab!r}")
        check_integers(self, ("seed", "calibration_serves", "racket_strokes"), minimum=0)
        object.__setattr__(self, "group", parse_group(self.group).name)
        fixed = sorted({"group", "episodes", "seed", "target_mode"} & set(self.train_overrides))
        if fixed:
            raise ValueError(
                f"RealWorldStudyConfig.train_overrides may not set {', '.join(fixed)}: the "
                "study sets them"
            )
        object.__setattr__(self, "train_overrides", dict(self.train_overrides))
        object.__setattr__(self, "finetune", dict(self.finetune))
        object.__setattr__(self, "racket_fit", dict(self.racket_fit))
        self.racket_fit_config()
        self.train_config()  # validates the overrides (names the bad field)
        self.finetune_config()

    def train_config(self):
        """The pre-training's :class:`~spinback.learning.config.TrainConfig`: random targets
        and the lab's camera (interval, frames, drops, latency, and the streaming window's
        lead when the lab streams)."""
        from spinback.learning.config import TrainConfig  # torch is imported only here

        lab = self.lab
        camera = {
            "obs_interval": lab.interval,
            "n_points": lab.n_points,
            "drop_prob": lab.drop_prob,
            "latency": lab.latency,
        }
        if lab.lead is not None:
            camera["lead"] = lab.lead
        return TrainConfig.from_dict(
            {
                **self.train_overrides,
                "group": self.group,
                "episodes": self.episodes,
                "seed": self.seed,
                "target_mode": "random",
                **camera,
            }
        )

    def finetune_config(self):
        """The :class:`~spinback.learning.finetune.FinetuneConfig` of the online loop."""
        from spinback.learning.finetune import FinetuneConfig

        return FinetuneConfig.from_dict(dict(self.finetune))

    def racket_fit_config(self) -> RacketFitConfig:
        """The :class:`~spinback.reality.RacketFitConfig` of the racket stage."""
        return from_fields(RacketFitConfig, dict(self.racket_fit))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready; the racket stage's fields only when there is one (a study without one
        writes what it always wrote)."""
        out = json.loads(json.dumps(dataclasses.asdict(self) | {"lab": self.lab.to_dict()}))
        if not self.racket_strokes:
            del out["racket_strokes"], out["racket_fit"]
        return out


def world_validation_rng(seed: int) -> np.random.Generator:
    """The generator of the study's validation strokes: a stream of its own, so that the
    validation balls are neither the test balls nor the fine-tuning strokes."""
    return np.random.default_rng(seed_sequence(seed, SeedStream.REAL_TEST).spawn(1)[0])


def world_test_rng(seed: int) -> np.random.Generator:
    """The generator of the study's test strokes: a fresh one per policy gives every policy the
    same balls, targets, frames and robot errors (the world's draws never depend on the
    policy)."""
    return np.random.default_rng(seed_sequence(seed, SeedStream.REAL_TEST))


def calibrate_world(
    world: RealWorld,
    serves: int,
    seed: int,
    base: BallParams | None = None,
    *,
    lab: LabCamera | None = None,
) -> Calibration:
    """Stage 0 of the study: calibrate the physics from the camera's frames of served balls.

    The camera records ``serves`` serves to the hitting plane (:meth:`RealWorld.record_serves`,
    a stream of its own), and :func:`spinback.calibrate.calibrate` fits :data:`CALIBRATED` with
    one spin per serve as a nuisance parameter, weighting each frame by the camera's stated
    noise as the lab states it (``lab.noise_mm``; the σ of a uniform ±n mm error, n/√3). Only
    frames reach the fit, never the truth.

    Args:
        world: the stand-in world.
        serves: number of serves, ≥ 1.
        seed: the study's seed.
        base: the starting values and the coefficients not fitted (Table 1 by default).
        lab: what the lab knows of its camera (default :class:`LabCamera`).

    Returns:
        The calibration (fitted values with uncertainties, residuals, per-serve spins).
    """
    rng = np.random.default_rng(seed_sequence(seed, SeedStream.REAL_CALIBRATION))
    flights = world.record_serves(serves, rng)
    sigma = float(np.mean((lab or LabCamera()).noise_mm)) / 1000.0 / math.sqrt(3.0)
    config = CalibrationConfig(fit=CALIBRATED, noise=max(sigma, 1e-4), fit_time_scale=False)
    return calibrate(flights, base or BallParams(), config)


def _calibration_summary(
    calibration: Calibration, serves: int, world: RealWorld, base: BallParams
) -> dict[str, Any]:
    """JSON-ready: fitted ± 1σ beside the world's truth and Table 1, per coefficient."""
    names = ("C_d", "k_d", "C_m", "k_m", "spin_decay", "e_n", "mu")
    truth, table1 = world.config.ball, base
    return {
        "serves": serves,
        "recordings_used": calibration.n_trajectories,
        "samples": calibration.n_points,
        "outliers": calibration.n_outliers,
        "residual_rms_m": calibration.residual_rms.tolist(),
        "converged": calibration.success,
        "coefficients": {
            n: {
                "fitted": calibration.estimates[n][0],
                "sigma": calibration.estimates[n][1],
                "world": float(getattr(truth, n)),
                "table1": float(getattr(table1, n)),
            }
            for n in names
            if n in calibration.estimates
        },
    }


def errors_of(result: RealResult) -> EpisodeErrors:
    """The per-stroke errors of strokes in the world (true outcome; spin error against the true
    hitting-plane spin, where the policy gave a spin)."""
    episode = result.episode
    spin = result.spin_estimate
    return EpisodeErrors(
        success=episode.outcome.success,
        failure=episode.outcome.failure,
        landing_error=episode.landing_error,
        net_height_error=episode.net_height_error,
        reward=episode.reward,
        spin_error=None if spin is None else spin - result.balls.tasks.hit.w,
    )


# ----------------------------------------------------------------------------------------------
# Pre-training with the world's camera
# ----------------------------------------------------------------------------------------------


def _pretrain(
    out: Path, config: RealWorldStudyConfig, params: BallParams, progress
) -> tuple[Path, float]:
    from spinback.learning.train import train

    def on_train(phase: str, done: int, total: int, _info: dict[str, float]) -> None:
        if progress and phase == "agent":
            progress("pretrain", done, total)

    t0 = time.perf_counter()
    run_dir = out / "pretrain"
    train(config.train_config(), run_dir, params=params, progress=on_train)
    return run_dir, time.perf_counter() - t0


# ----------------------------------------------------------------------------------------------
# What limits the DRL policy
# ----------------------------------------------------------------------------------------------


def diagnose(policy, world: RealWorld, strokes: int, seed: int) -> dict[str, float]:
    """Where a DRL policy loses returns, on the study's test strokes.

    Its deploy function is fed, in turn, the policy's own estimate (η as deployed, the same as
    the table's), the true hitting-plane position and velocity with the actor's spin, the
    encoder's position and velocity with the true spin, and the whole true state; everything
    else (balls, targets, robot errors, the policy's planning model) stays the same.

    Args:
        policy: a :class:`~spinback.learning.policy.DrlPolicy`.
        world: the stand-in world.
        strokes: test strokes.
        seed: the study's seed (:func:`world_test_rng`).

    Returns:
        ``eta_as_deployed``, ``eta_true_position_velocity``, ``eta_true_spin``,
        ``eta_true_state``, and the encoder's mean hitting-plane errors
        ``position_error_mean_m`` (‖(Δx, Δz)‖) and ``velocity_error_mean_m_s`` (‖Δv‖).
    """
    from spinback.control.types import HitState
    from spinback.learning.policy import deploy  # torch is imported only here

    rng = world_test_rng(seed)
    balls = world.serve(strokes, rng)
    truth = world.request(balls, reveal_truth=True).truth
    request = world.request(balls)
    _, est = policy.estimate(request)
    feeds = {
        "eta_as_deployed": (est.p, est.v, est.w),
        "eta_true_position_velocity": (truth.p, truth.v, est.w),
        "eta_true_spin": (est.p, est.v, truth.w),
        "eta_true_state": (truth.p, truth.v, truth.w),
    }
    out: dict[str, float] = {}
    for name, (p, v, w) in feeds.items():
        command = deploy(
            HitState(t=est.t, p=p, v=v, w=w),
            w,
            request.target,
            request.net_height,
            policy.params,
            planner=policy.planner,
            solver=policy.solver,
        )
        # The same execution draws as the test strokes: a copy of the generator after serving.
        _, result = world.execute(balls, command, copy.deepcopy(rng), spin_estimate=w)
        out[name] = result.eta
    dp = np.hypot(est.p[:, 0] - truth.p[:, 0], est.p[:, 2] - truth.p[:, 2])
    out["position_error_mean_m"] = float(dp.mean())
    out["velocity_error_mean_m_s"] = float(np.linalg.norm(est.v - truth.v, axis=1).mean())
    return out


# ----------------------------------------------------------------------------------------------
# The study
# ----------------------------------------------------------------------------------------------


def _relative(path: Path, out: Path) -> str:
    """``path`` relative to the study folder when it lies inside it."""
    return str(path.relative_to(out)) if path.is_relative_to(out) else str(path)


def within(errors: EpisodeErrors, radius: float = 0.2) -> np.ndarray:
    """(N,) bool: the return landed in, within ``radius`` m of its target."""
    dist = np.linalg.norm(np.nan_to_num(errors.landing_error), axis=1)
    return errors.success & (dist <= radius)


def within_fraction(errors: EpisodeErrors, radius: float = 0.2) -> float:
    """The share of all strokes whose return landed in, within ``radius`` m of its target."""
    near = within(errors, radius)
    return float(np.mean(near)) if len(near) else 0.0


def _mean_abs_x(errors: EpisodeErrors) -> float | None:
    ok = errors.success
    return float(np.mean(np.abs(errors.landing_error[ok, 0]))) if ok.any() else None


def run_realworld(
    out: str | Path,
    config: RealWorldStudyConfig | None = None,
    *,
    checkpoint: str | Path | None = None,
    params: BallParams | None = None,
    world: RealWorld | None = None,
    world_file: str | Path | None = None,
    command: str = "spinback realworld",
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Run the study into ``out``; write results.json, report.md and figures (module docstring).

    Args:
        out: the study folder (created; an interrupted pre-training resumes).
        config: the study's settings.
        checkpoint: a pre-trained run to start from instead of pre-training (its frame
            interval, count and lead must be the lab camera's).
        params: the ball parameters the simulation and the non-oracle policies use; by default
            the calibration of stage 0 (Table 1 if ``config.calibration_serves`` is 0).
        world: the stand-in world (default: the shipped model-error world,
            :data:`~spinback.reality.world_file.DEFAULT_WORLD`); watched with the lab's
            window (``config.lab.lead``).
        world_file: the file ``world`` was read from (recorded in the report).
        command: the command line recorded in the report.
        progress: called as the study advances.

    Returns:
        The contents of results.json.

    Raises:
        ValueError: bad settings, a folder of another study, an unusable checkpoint, or a
            folder in use by another process (its lock names the pid).
    """
    out = Path(out)
    check_output_folder(out, "the study folder")
    with folder_lock(out):
        remove_stale_temporaries(out)
        return _run_realworld(
            out,
            config,
            checkpoint=checkpoint,
            params=params,
            world=world,
            world_file=world_file,
            command=command,
            progress=progress,
        )


def _run_realworld(
    out: Path,
    config: RealWorldStudyConfig | None,
    *,
    checkpoint: str | Path | None,
    params: BallParams | None,
    world: RealWorld | None,
    world_file: str | Path | None,
    command: str,
    progress: Progress | None,
) -> dict[str, Any]:
    from spinback.experiments import figures  # the plotting library is imported only here
    from spinback.experiments.online import finetune_online  # torch is imported only here
    from spinback.learning.policy import DrlPolicy

    config = config or RealWorldStudyConfig()
    if world is None:
        world, world_file = RealWorld(default_world()), DEFAULT_WORLD
    lab = config.lab
    # The lab decides when its camera stops watching: every stroke of the study (fine-tuning,
    # validation, test, diagnosis) sees the same kind of window as the pre-training.
    world = world.with_lead(lab.lead)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    given = params
    world_dict = world_to_dict(world.config)
    check_study_settings(
        out,
        {
            "study": config.to_dict(),
            "params": None if given is None else given.to_dict(),
            "checkpoint": None if checkpoint is None else str(checkpoint),
            "world": world_dict,
        },
    )
    t0 = time.perf_counter()
    calibration = None
    if given is not None:
        params, physics = given, "given"
    elif config.calibration_serves > 0:
        if progress:
            progress("calibrate", 0, 1)
        fitted = calibrate_world(world, config.calibration_serves, config.seed, lab=lab)
        atomic_write_text(out / "calibration.json", json.dumps(fitted.to_dict(), indent=2) + "\n")
        calibration = _calibration_summary(fitted, config.calibration_serves, world, BallParams())
        params, physics = fitted.params, "calibrated"
        if progress:
            progress("calibrate", 1, 1)
    else:
        params, physics = BallParams(), "table1"
    if checkpoint is None:
        run_dir, pretrain_time = _pretrain(out, config, params, progress)
    else:
        run_dir, pretrain_time = Path(checkpoint), None

    drl_sim = DrlPolicy.load(run_dir, params=params)
    same_lead = (drl_sim.lead is None) == (lab.lead is None) and (
        lab.lead is None or math.isclose(drl_sim.lead, lab.lead, abs_tol=1e-9)
    )
    if drl_sim.n_points != lab.n_points or not math.isclose(drl_sim.obs_dt, lab.interval):
        raise ValueError(
            f"the pre-trained run {run_dir} observes {drl_sim.n_points} frames "
            f"{drl_sim.obs_dt!r} s apart; the lab's camera gives {lab.n_points} frames "
            f"{lab.interval!r} s apart (pre-train with the lab's camera: omit --checkpoint)"
        )
    if not same_lead:
        raise ValueError(
            f"the pre-trained run {run_dir} was trained on windows with lead "
            f"{drl_sim.lead!r} s (None: the paper's first frames); the lab's camera streams "
            f"with lead {lab.lead!r} s (pre-train with the lab's camera: omit --checkpoint)"
        )

    def play(policy: Policy, rng: np.random.Generator, n: int, truth: bool = False):
        return errors_of(world.play(policy, n, rng, reveal_truth=truth)[1])

    # A streaming window gets the stream-fit settings (make_policy("stream-fit")): outliers
    # dropped before the final fit; the paper's window the fit's (for_group, W ≥ 1 rad/s).
    fit = FitConfig.for_window(
        parse_group(config.group).spin_range, lab.noise_mm, streaming=lab.lead is not None
    )

    # 1. Fine-tune; every round is scored on the validation strokes only.
    validation: dict[int, EpisodeErrors] = {}

    def validation_eta(policy: DrlPolicy) -> float:
        e = play(policy, world_validation_rng(config.seed), config.validation_strokes)
        validation[len(validation)] = e
        return float(np.mean(e.success))

    online = finetune_online(
        run_dir,
        world,
        config.strokes,
        out / "finetune",
        stroke_batch=config.stroke_batch,
        config=config.finetune_config(),
        seed=config.seed,
        params=params,
        evaluate=validation_eta,
        progress=(lambda done, total: progress("finetune", done, total)) if progress else None,
        racket_strokes=config.racket_strokes,
        racket_fit=config.racket_fit_config(),
        fit=fit,
    )
    rounds = [
        r.to_dict() | {"validation_eta": r.eta, "round": i} for i, r in enumerate(online.rounds)
    ]
    # 2. Choose the final policy on the validation strokes: the choice is fixed before any
    # test stroke is played.
    chosen = best_fine_tuned_round(rounds)

    def round_policy(r: Mapping[str, Any]) -> DrlPolicy:
        return DrlPolicy.load(Path(r["run_dir"]), params=online.rounds[r["round"]].params)

    drl_final = round_policy(chosen)

    # 3. Test: every policy, and every round of the curve, once on the same test strokes.
    policies: dict[str, Policy] = {
        "traditional": TraditionalPolicy(params, fit),
        "drl-sim": drl_sim,
        "drl-finetuned": drl_final,
        # The paper's comparison is like for like: the final actor and traditional through
        # the same racket-motion module with the same physics (the racket calibration is the
        # aerodynamic plan's: what it absorbs, the parabolic plan errs differently).
        "drl-parabolic": dataclasses.replace(drl_final, params=params, planner="parabolic"),
        "fit": FitPolicy(params, fit),
        "oracle": OraclePolicy(world.config.ball),
    }
    if online.racket is not None:
        # The fit with the racket the strokes calibrated: what the calibration alone gives.
        policies["fit-racket"] = FitPolicy(online.racket.params, fit)
    errors: dict[str, EpisodeErrors] = {}
    for i, name in enumerate([p for p in POLICIES if p in policies]):
        if progress:
            progress("evaluate", i, len(POLICIES))
        errors[name] = play(
            policies[name], world_test_rng(config.seed), config.test_strokes, name == "oracle"
        )
    curve = []
    for r in rounds:
        folder = Path(r["run_dir"])
        if r["round"] == chosen["round"]:
            e = errors["drl-finetuned"]
        elif r["round"] == 0:
            e = errors["drl-sim"]
        else:
            e = play(round_policy(r), world_test_rng(config.seed), config.test_strokes)
        curve.append(
            {
                "strokes": r["strokes"],
                "batch_success": r["batch_success"],
                "batch_reward": r["batch_reward"],
                "validation_eta": r["validation_eta"],
                "eta": float(np.mean(e.success)),
                "within_0_2_m": within_fraction(e),
                "chosen": r["round"] == chosen["round"],
                "run_dir": _relative(folder, out),
                "stage": r["stage"],
            }
        )
    diagnostics = {
        name: diagnose(policy, world, config.test_strokes, config.seed)
        for name, policy in (("drl-sim", drl_sim), ("drl-finetuned", drl_final))
    }
    if progress:
        progress("evaluate", len(POLICIES), len(POLICIES))
    for name, e in errors.items():
        e.save(out / f"errors_{name}.npz")
    results = [
        summarize(
            e,
            policy=name,
            group=WORLD_GROUP,
            seed=config.seed,
            camera_interval=lab.interval,
        )
        | {
            "eta_ci": list(wilson_interval(int(e.success.sum()), len(e.success))),
            "within_0_2_m": within_fraction(e),
        }
        for name, e in errors.items()
    ]
    comparisons = {
        f"{a} vs {b}": paired_comparison(errors[a].success, errors[b].success)
        for a, b in (
            ("drl-finetuned", "drl-sim"),
            ("drl-finetuned", "fit"),
            ("drl-finetuned", "fit-racket"),
            ("drl-parabolic", "traditional"),
        )
        if a in errors and b in errors
    }
    comparisons["within 0.2 m: drl-finetuned vs drl-sim"] = paired_comparison(
        within(errors["drl-finetuned"]), within(errors["drl-sim"])
    )
    figures_dir = out / "figures"
    figures_dir.mkdir(exist_ok=True)
    figures.figure_deviations(errors, figures_dir / "deviations.png")
    figures.figure_errors({WORLD_GROUP: errors}, figures_dir / "errors_overlaid.png", list(errors))
    baselines = {
        p: float(np.mean(errors[p].success))
        for p in ("traditional", "drl-sim", "fit", "fit-racket", "oracle")
        if p in errors
    }
    figures.figure_learning_curve(curve, baselines, figures_dir / "learning_curve.png")
    drawn = [
        "figures/deviations.png",
        "figures/learning_curve.png",
        "figures/errors_overlaid.png",
    ]
    run = {
        "command": command,
        "seed": config.seed,
        "strokes": config.strokes,
        "stroke_batch": config.stroke_batch,
        "test_strokes": config.test_strokes,
        "validation_strokes": config.validation_strokes,
        "group": config.group,
        "episodes": config.episodes if checkpoint is None else None,
        "checkpoint": None if checkpoint is None else str(checkpoint),
        "train_config": config.train_config().to_dict() if checkpoint is None else None,
        "finetune_config": config.finetune_config().to_dict(),
        "tuned_on": config.tuned_on,
        "tuned_on_this_world": config.tuned_on == TUNED_ON and world.config == RealityConfig(),
        "lab": lab.to_dict(),
        "camera": dataclasses.asdict(world.config.camera),
        "world": world_dict,
        "world_file": None if world_file is None else str(world_file),
        "params": params.to_dict(),
        "physics": physics,
        "calibration": calibration,
        "world_ball": world.config.ball.to_dict(),
        "chosen_round": {
            "strokes": chosen["strokes"],
            "validation_eta": chosen["validation_eta"],
            "stage": chosen["stage"],
        },
        "racket_strokes": config.racket_strokes,
        "racket_tuned_on": RACKET_TUNED_ON if config.racket_strokes else None,
        "racket_calibration": None if online.racket is None else online.racket.to_dict(),
        "comparisons": comparisons,
        "target": fine_tuning_target(results, comparisons, chosen["strokes"]),
        "paper": PAPER_REAL,
        "wall_time_s": time.perf_counter() - t0,
        "pretrain_time_s": pretrain_time,
        "machine": machine_description(),
        "versions": software_versions(),
    }
    # allow_nan=False: a NaN anywhere is a bug to surface, not a value to write.
    text = json.dumps(
        {"run": run, "results": results, "learning_curve": curve, "diagnostics": diagnostics},
        indent=2,
        allow_nan=False,
    )
    atomic_write_text(out / "results.json", text + "\n")
    payload = json.loads(text)
    report = realworld_report(
        payload["results"],
        curve=payload["learning_curve"],
        diagnostics=diagnostics,
        mean_abs_x={p: _mean_abs_x(e) for p, e in errors.items()},
        figures=drawn,
        run=payload["run"],
    )
    atomic_write_text(out / "report.md", report)
    return payload
