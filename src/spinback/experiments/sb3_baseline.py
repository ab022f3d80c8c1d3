"""A Stable-Baselines3 TD3 baseline: the racket action learned end to end, scored as ``sb3-td3``.

Per group, TD3 (``stable_baselines3.TD3``, ``MlpPolicy``) learns the 5-d racket command of
``action="racket"`` (:func:`spinback.env.gym.action_to_command`) from the paper's 20 observed
positions, through the batched VecEnv :class:`spinback.env.sb3.ReturnBallVecEnv`: no encoder,
no inverse solver, no physics in the policy. It gets the DRL learner's budget, read from the
study's :meth:`~spinback.experiments.reproduce.StudyConfig.train_config` of the group:

======================  =============================================================
DRL learner             TD3 here
======================  =============================================================
``episodes``            ``total_timesteps`` (an episode is one step)
``episodes_per_batch``  ``n_envs`` (one VecEnv step strikes that many balls)
``updates_per_batch``   ``gradient_steps`` after each VecEnv step (``train_freq`` 1)
``warmup_episodes``     ``learning_starts`` (uniform random actions until then)
``batch_size``, ``buffer_size``, ``policy_delay``, ``lr``, ``exploration_noise``
======================  =============================================================

The networks are Stable-Baselines3's defaults (400-300 MLPs), so that the baseline is TD3 as
a reader would run it. The trained model is then an ordinary batched policy
(:class:`Sb3Policy`) and strokes the study's seeded test balls through
:func:`~spinback.experiments.evaluate.evaluate_policy`, the same balls as every other policy
of the same seed, so that its η and landing error stand beside theirs.

A run folder holds, per group, ``groups/<group>/model.zip`` (the TD3 model),
``evaluation.json`` (its results object and training time) and ``errors_sb3-td3.npz``; at the
top ``results.json`` and ``report.md``. Re-running skips the groups already evaluated and
evaluates a trained model without training it again; other settings on the same folder are
refused (``study.json``).

Needs Stable-Baselines3 (``pip install 'spinback[baselines]'``), which loads torch; it is
imported when a model is trained or loaded, so that importing this module stays light.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spinback._util.checks import check_integers
from spinback._util.io import atomic_write_text, check_output_folder, remove_stale_temporaries
from spinback._util.lock import folder_lock
from spinback._util.seeds import SeedStream, seed_sequence
from spinback.control.types import HitState, StrokeDecision, StrokeRequest
from spinback.env.episode import TaskConfig
from spinback.env.groups import parse_group
from spinback.env.gym import ActionMode, EnvConfig, action_to_command
from spinback.env.spaces import observations
from spinback.experiments.evaluate import Evaluation, evaluate_policy
from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.reproduce import StudyConfig
from spinback.experiments.run_info import (
    check_study_settings,
    machine_description,
    software_versions,
)
from spinback.physics import BallParams

__all__ = [
    "POLICY_NAME",
    "Sb3Config",
    "Sb3Policy",
    "run_sb3_baseline",
    "sb3_group",
    "td3_settings",
]

#: The baseline's name in results objects and reports.
POLICY_NAME = "sb3-td3"
#: The action mode it learns: the 5-d racket command.
ACTION: ActionMode = "racket"

#: progress(event, group, done, total): "train" (episodes done of total), "done" (the group is
#: evaluated) or "skip" (it was evaluated earlier).
Progress = Callable[[str, str, int, int], None]


@dataclass(frozen=True)
class Sb3Config:
    """Settings of one baseline run.

    Attributes:
        groups: group names ``W-nx-ny-nz``.
        episodes: training episodes per group (the study's; the paper: 50,000).
        test_episodes: test balls per group (the study's seeded balls of ``seed``).
        seed: the run seed (the study's: the same test balls as its policies).
        train_overrides: TrainConfig fields the study changes (a quick look's smaller
            batches): the budget is read from the study's training configuration.
        torch_threads: threads torch may use while training.
    """

    groups: tuple[str, ...] = ("100-0-0-0",)
    episodes: int = 50_000
    test_episodes: int = 1_000
    seed: int = 0
    train_overrides: Mapping[str, Any] = field(default_factory=dict)
    torch_threads: int = 1

    def __post_init__(self) -> None:
        if not self.groups:
            raise ValueError("Sb3Config.groups must name at least one group")
        object.__setattr__(self, "groups", tuple(parse_group(g).name for g in self.groups))
        check_integers(self, ("episodes", "test_episodes", "torch_threads"))
        check_integers(self, ("seed",), minimum=0)
        object.__setattr__(self, "train_overrides", dict(self.train_overrides))
        self.study().train_config(self.groups[0])  # validates the overrides

    def study(self) -> StudyConfig:
        """The study whose budget and test balls the baseline shares."""
        return StudyConfig(
            groups=self.groups,
            episodes=self.episodes,
            test_episodes=self.test_episodes,
            seed=self.seed,
            train_overrides=self.train_overrides,
            stream_lead=None,
            lead_curve=(),
        )


def td3_settings(config: Sb3Config, group: str) -> dict[str, Any]:
    """TD3's budget for ``group``: the DRL learner's, mapped as in the module docstring.

    Returns:
        ``n_envs``, ``total_timesteps`` and the keyword arguments of ``TD3`` (JSON-ready).
    """
    train = config.study().train_config(group)
    n_envs = min(train.episodes_per_batch, train.episodes)
    return {
        "n_envs": n_envs,
        # SB3 steps all n_envs together: a budget that is no multiple of n_envs rounds up.
        "total_timesteps": n_envs * math.ceil(train.episodes / n_envs),
        "learning_starts": train.warmup_episodes,
        "train_freq": 1,
        "gradient_steps": train.updates_per_batch,
        "batch_size": train.batch_size,
        "buffer_size": train.buffer_size,
        "policy_delay": train.policy_delay,
        "learning_rate": train.lr,
        "exploration_noise": train.exploration_noise,
        "seed": _train_seed(config.seed),
    }


def _sb3() -> tuple[Any, Any, Any, Any]:
    """TD3, BaseCallback, NormalActionNoise and the VecEnv adapter, imported on first use
    (Stable-Baselines3 loads torch and matplotlib: importing this module stays light).

    Raises:
        ImportError: Stable-Baselines3 is not installed.
    """
    try:
        from stable_baselines3 import TD3
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the SB3 baseline needs Stable-Baselines3: pip install 'spinback[baselines]'"
        ) from exc
    from spinback.env.sb3 import ReturnBallVecEnv

    return TD3, BaseCallback, NormalActionNoise, ReturnBallVecEnv


def _train_seed(seed: int) -> int:
    """SB3's integer seed, from the run seed's training stream (never the test balls')."""
    return int(seed_sequence(seed, SeedStream.TRAIN).generate_state(1)[0] >> 1)


@dataclass(frozen=True)
class _Observed:
    """What :func:`~spinback.env.spaces.observations` and racket mode read of a task batch."""

    positions: NDArray[np.float64]
    target: NDArray[np.float64]
    net_height: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.positions.shape[0])


@dataclass(frozen=True)
class Sb3Policy:
    """A trained Stable-Baselines3 model as a batched stroke policy.

    :meth:`decide` builds the Gymnasium observation of each request exactly as the env does
    (the paper's window, with the targets when they are random), takes the model's
    deterministic action and maps it through :func:`~spinback.env.gym.action_to_command`.

    Attributes:
        model: the trained model (anything with ``predict(obs, deterministic=True)``).
        env: the env's setting it was trained with (``action="racket"``).
        params: ball parameters (the action map's).
        name: the policy's name in results.
    """

    model: Any
    env: EnvConfig
    params: BallParams
    name: str = POLICY_NAME

    @classmethod
    def load(
        cls,
        path: Path,
        group: str,
        params: BallParams | None = None,
        *,
        task: TaskConfig | None = None,
    ) -> Sb3Policy:
        """The TD3 model saved at ``path`` (``model.zip``), for ``group``'s test task."""
        task = replace(task or TaskConfig(), group=parse_group(group))
        return cls(
            _sb3()[0].load(path, device="cpu"),
            EnvConfig(task=task, action=ACTION),
            params or BallParams(),
        )

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        """One racket command per ball; the model estimates no state (NaN) and no spin."""
        if request.lead is not None or request.times is not None:
            raise ValueError("the SB3 baseline was trained on the paper's window, not a stream")
        seen = _Observed(request.positions, request.target, request.net_height)
        obs = observations(seen, self.env.task)  # type: ignore[arg-type]
        action, _ = self.model.predict(obs, deterministic=True)
        command = action_to_command(action, seen, self.env, self.params)  # type: ignore[arg-type]
        n = len(seen)
        unknown = np.full((n, 3), np.nan)
        estimate = HitState(t=np.full(n, np.nan), p=unknown, v=unknown.copy(), w=unknown.copy())
        return StrokeDecision(command=command, hit_estimate=estimate, spin_estimate=None)


def _train_td3(
    path: Path,
    group: str,
    config: Sb3Config,
    params: BallParams,
    report: Callable[[int, int], None] | None,
) -> dict[str, Any]:
    """Train TD3 on ``group`` and save it to ``path``. Returns its settings and wall time."""
    TD3, BaseCallback, NormalActionNoise, ReturnBallVecEnv = _sb3()
    from spinback.learning.nets import torch_threads  # torch, loaded by SB3 anyway

    class Report(BaseCallback):  # type: ignore[misc,valid-type]
        """Reports episodes done after every VecEnv step."""

        def _on_step(self) -> bool:
            if report is not None:
                report(int(self.num_timesteps), settings["total_timesteps"])
            return True

    settings = td3_settings(config, group)
    env = ReturnBallVecEnv(settings["n_envs"], group=group, action=ACTION, params=params)
    dim = env.action_space.shape[0]
    sigma = settings["exploration_noise"] * np.ones(dim)
    t0 = time.perf_counter()
    with torch_threads(config.torch_threads):
        model = TD3(
            "MlpPolicy",
            env,
            learning_rate=settings["learning_rate"],
            buffer_size=settings["buffer_size"],
            learning_starts=settings["learning_starts"],
            batch_size=settings["batch_size"],
            train_freq=settings["train_freq"],
            gradient_steps=settings["gradient_steps"],
            policy_delay=settings["policy_delay"],
            action_noise=NormalActionNoise(np.zeros(dim), sigma),
            seed=settings["seed"],
            device="cpu",
            verbose=0,
        )
        model.learn(settings["total_timesteps"], callback=Report())
        model.save(path)
    env.close()
    return {
        **settings,
        "episodes_trained": int(model.num_timesteps),
        "training_time_s": time.perf_counter() - t0,
    }


def sb3_group(
    folder: Path,
    group: str,
    config: Sb3Config,
    params: BallParams | None = None,
    progress: Progress | None = None,
) -> tuple[dict[str, Any], EpisodeErrors, float]:
    """Train (or load) TD3 for one group in ``folder`` and score it on the study's test balls.

    Args:
        folder: the group's folder (``model.zip``, ``evaluation.json``, the errors).
        group: the group.
        config: the baseline's settings.
        params: ball parameters of the simulated world (Table 1 by default).
        progress: called as training advances.

    Returns:
        (the ``sb3-td3`` results object, its per-episode errors, training wall time s).
    """
    group = parse_group(group).name
    params = params or BallParams()
    folder = Path(folder)
    done = folder / "evaluation.json"
    errors_path = folder / f"errors_{POLICY_NAME}.npz"
    if done.exists():
        stored = json.loads(done.read_text())
        if progress:
            progress("skip", group, 1, 1)
        return stored["results"], EpisodeErrors.load(errors_path), float(stored["training_time_s"])
    folder.mkdir(parents=True, exist_ok=True)
    model_path = folder / "model.zip"
    training: dict[str, Any] = {"training_time_s": 0.0}
    if not model_path.exists():  # SB3 writes the zip at the end of training only

        def report(done_steps: int, total: int) -> None:
            if progress:
                progress("train", group, done_steps, total)

        training = _train_td3(model_path, group, config, params, report)
    policy = Sb3Policy.load(model_path, group, params)
    evaluation: Evaluation = evaluate_policy(
        policy, group, episodes=config.test_episodes, seed=config.seed, params=params
    )
    evaluation.errors.save(errors_path)
    payload = {
        "results": evaluation.results,
        "training": training,
        "training_time_s": training["training_time_s"],
    }
    atomic_write_text(done, json.dumps(payload, indent=2) + "\n")
    if progress:
        progress("done", group, 1, 1)
    return evaluation.results, evaluation.errors, float(training["training_time_s"])


def _markdown(results: Sequence[dict[str, Any]], run: dict[str, Any]) -> str:
    """The baseline's report: one row per group."""
    lines = [
        f"# Stable-Baselines3 TD3 baseline ({POLICY_NAME})",
        "",
        f"`{run['command']}`: TD3 on the racket action, {run['episodes']} training episodes "
        f"per group, scored on the study's {run['test_episodes']} test balls of seed "
        f"{run['seed']}. {run['machine']}.",
        "",
        "| group | η | median landing error (successes) | within 0.1 / 0.2 / 0.3 m | "
        "mean reward | training s |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        median = r["landing_error_median_m"]
        within = " / ".join(f"{100 * v:.1f} %" for v in r["landing_within_m"].values())
        lines.append(
            f"| {r['group']} | {100 * r['eta']:.1f} % | "
            f"{'—' if median is None else f'{1e3 * median:.0f} mm'} | {within} | "
            f"{r['mean_reward']:.3f} | {run['training_time_s'][r['group']]:.1f} |"
        )
    return "\n".join(lines) + "\n"


def run_sb3_baseline(
    out: Path,
    config: Sb3Config,
    *,
    params: BallParams | None = None,
    command: str = "spinback sb3",
    progress: Progress | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) the baseline into ``out``: per group train and score, then
    ``results.json`` and ``report.md``.

    Returns:
        The ``sb3-td3`` results objects, one per group.

    Raises:
        ValueError: the folder cannot be written, holds a run of other settings, or is in use.
    """
    out = Path(out)
    check_output_folder(out, "the baseline folder")
    params = params or BallParams()
    with folder_lock(out):
        remove_stale_temporaries(out)
        check_study_settings(out, {"sb3": asdict(config), "params": params.to_dict()})
        t0 = time.perf_counter()
        results, training_time, settings = [], {}, {}
        for group in config.groups:
            row, _, t_train = sb3_group(out / "groups" / group, group, config, params, progress)
            results.append(row)
            training_time[group] = t_train
            settings[group] = td3_settings(config, group)
        run = {
            "command": command,
            "policy": POLICY_NAME,
            "action": ACTION,
            "seed": config.seed,
            "episodes": config.episodes,
            "test_episodes": config.test_episodes,
            "groups": list(config.groups),
            "td3": settings,
            "wall_time_s": time.perf_counter() - t0,
            "training_time_s": training_time,
            "machine": machine_description(),
            "versions": {**software_versions(), "stable-baselines3": _sb3_version()},
            "params": params.to_dict(),
        }
        atomic_write_text(
            out / "results.json", json.dumps({"run": run, "results": results}, indent=2) + "\n"
        )
        atomic_write_text(out / "report.md", _markdown(results, run))
    return results


def _sb3_version() -> str:
    from importlib import metadata

    return metadata.version("stable-baselines3")
