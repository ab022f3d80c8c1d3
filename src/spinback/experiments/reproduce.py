"""The paper's §IV simulation study, regenerated: train per seed and group, evaluate, report.

For each seed and group: train the DRL policy (as ``spinback train``), then stroke the same
seeded test balls with ``drl``, ``traditional`` (constant spin, the paper's baseline), ``fit``
and ``oracle``: spinback's set-up, where every policy but ``traditional`` plans with the
aerodynamic model. With ``paper_setup``, the same balls again in the paper's set-up: every
policy deploys through the paper's racket-motion module (the parabolic plan), and a second DRL
policy is trained in it (:func:`paper_setup_train_config`): spinback's learner, which takes
the first one's pre-trained encoder, or with ``paper_setup_encoder="paper"`` the paper's own.

The run folder holds one folder per seed (``seed-<k>/``), each with, per group, the training
runs and their evaluations (``groups/<group>/``, the paper's set-up under
``groups/<group>/paper/``) and the streaming section (``groups/<group>/stream/``, its
results in ``stream.json``); the lead curve is the first seed's. At
the top: ``results.json`` (the results objects of docs/results.md, the mean ± 95 % interval
over the seeds, the paired tests, how the run was made), ``report.md`` and ``figures/*.png``.

The parts of a study (each seed and group's trainings and evaluations, the streaming section
of each group, the lead curve) are independent: with ``jobs`` > 1 they run in that many spawned
worker processes, each seeded as in one process, so the numbers do not depend on ``jobs``
(tested); the report is then assembled from their folders as a resumed run would be.

Re-running on the same folder skips the seeds and groups already evaluated and resumes an
interrupted training from its last checkpoint. The study's settings are stored in
``study.json``; re-running with other settings on the same folder is refused rather than mixing
two studies.
"""

from __future__ import annotations

import csv
import inspect
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field
from functools import partial
from multiprocessing import get_context
from pathlib import Path
from queue import Empty
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from spinback._util.checks import check_integers
from spinback._util.io import atomic_write_text, check_output_folder, remove_stale_temporaries
from spinback._util.lock import folder_lock
from spinback.control.planner import plan_stroke
from spinback.env.groups import PAPER_GROUPS, parse_group
from spinback.experiments.evaluate import evaluate_policy, make_policy
from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.report import STREAM_LIMIT_MEDIAN_M, markdown_report
from spinback.experiments.run_info import (
    check_study_settings,
    machine_description,
    software_versions,
)
from spinback.experiments.stats import compare, mean_ci
from spinback.learning.config import ENCODERS
from spinback.physics import BallParams

if TYPE_CHECKING:
    from spinback.learning.config import TrainConfig
    from spinback.learning.train import EpisodeStore

__all__ = [
    "COMPARISONS",
    "PAPER_SETUP_PHYSICS",
    "PAPER_SETUP_PLANNER",
    "POLICIES",
    "SETUPS",
    "StudyConfig",
    "default_jobs",
    "paper_setup_train_config",
    "run_study",
    "seed_summary",
]

#: Policies evaluated per group, in report order.
POLICIES = ("drl", "traditional", "fit", "oracle")
#: Policies of the streaming section (every frame until the decision), in report order.
STREAM_POLICIES = ("drl", "stream-fit", "oracle")
#: The two set-ups: spinback's (each policy's own planner) and the paper's.
SETUPS = ("spinback", "paper")
#: The planner every policy deploys with in the paper's set-up (its racket-motion module).
PAPER_SETUP_PLANNER = "parabolic"
#: The pairs of policies the paired tests compare, per set-up and group.
COMPARISONS = (("drl", "fit"), ("drl", "traditional"))
#: The pair the paired tests compare in the streaming section, per group.
STREAM_COMPARISON = ("drl", "stream-fit")

#: progress(event, label, done, total): event is "train" (episodes done of total), "evaluate"
#: (policies done of total), "done" (the label's part is finished), "skip" (it was done
#: earlier) or "stream"; label names the group (with the seed when there are several, and
#: "paper set-up" for that part).
Progress = Callable[[str, str, int, int], None]

#: The files whose presence marks a part as done: a set-up's evaluation (in its part folder),
#: a group's streaming section (in the group folder), the lead curve (in the seed folder).
_EVALUATION, _STREAM, _LEAD_CURVE = "evaluation.json", "stream.json", "lead_curve.json"


#: What spinback's learner (``encoder="physics"``) changes to deploy through the paper's
#: module, beside the planner: no prior at the fit's spin (β = 0) and a correction that reaches
#: at least 100 rad/s per axis. Through a drag-free plan the spin that lands a ball is not the
#: true one, so the fit's spin and its posterior width are no longer where the answer lies.
#: Chosen on the tuning seed 100 (docs/learning.md, "Through a drag-free planner").
PAPER_SETUP_PHYSICS: dict[str, float] = {"actor_prior_weight": 0.0, "residual_floor": 100.0}


def paper_setup_train_config(
    base: TrainConfig, overrides: Mapping[str, Any] | None = None
) -> TrainConfig:
    """The training configuration of the paper's set-up, made from a set-up-free one.

    The one place that says what the paper's set-up changes in training: the deploy function's
    planner, the paper's drag-free parabola (so the actor's "relative spin" is whatever spin
    makes that plan land, as in the paper), and for spinback's learner
    :data:`PAPER_SETUP_PHYSICS`. Everything else (encoder, seed, episodes, the network, the
    solver) is ``base``'s.

    Args:
        base: one group and seed's training configuration
            (:meth:`StudyConfig.train_config`).
        overrides: the study's ``train_overrides``: a field of :data:`PAPER_SETUP_PHYSICS`
            they set keeps their value.

    Returns:
        ``base`` with ``planner="parabolic"`` (and, for ``encoder="physics"``, the settings
        of :data:`PAPER_SETUP_PHYSICS` that ``overrides`` leaves alone).
    """
    from spinback.learning.config import TrainConfig  # torch is imported only here

    settings: dict[str, Any] = {**base.to_dict(), "planner": PAPER_SETUP_PLANNER}
    if base.encoder == "physics":
        settings |= {k: v for k, v in PAPER_SETUP_PHYSICS.items() if k not in (overrides or {})}
    return TrainConfig.from_dict(settings)


@dataclass(frozen=True)
class StudyConfig:
    """Settings of one study.

    Attributes:
        groups: group names ``W-nx-ny-nz`` (the paper's six by default).
        episodes: training episodes per group (the paper: 50,000).
        test_episodes: test balls per group and policy (the paper: 1,000).
        seed: the run seed (training and test balls derive from it) when ``seeds`` is empty.
        seeds: the seeds of a study over several training seeds: each seed is a study of its
            own (training and test balls), then aggregated. Empty: ``(seed,)``; otherwise
            ``seed`` is ``seeds[0]``.
        paper_setup: also evaluate every policy in the paper's set-up (the parabolic plan)
            and train its DRL policy (:func:`paper_setup_train_config`).
        paper_setup_encoder: the encoder of the paper's set-up's DRL policy: ``"physics"``
            (spinback's learner, as in spinback's set-up) or ``"paper"`` (the paper's own
            learner, ``TrainConfig.paper()``: the faithful reproduction, about three times
            the training time).
        with_sb3: also train Stable-Baselines3's TD3 on the racket action with the same
            budget of episodes and score it as ``sb3-td3`` on the same test balls (spinback's
            set-up; :mod:`spinback.experiments.sb3_baseline`, the ``[baselines]`` extra).
        train_overrides: fields of :class:`spinback.learning.config.TrainConfig` to change
            from its defaults (e.g. a smaller encoder pre-training), the same for every group;
            ``group``, ``episodes`` and ``seed`` come from the study.
        stream_lead: s, the streaming section's decision lead: every policy of
            :data:`STREAM_POLICIES` strokes the same test balls seen until ``stream_lead``
            before they reach the hitting plane; None leaves the section out.
        stream_episodes: training episodes of the streaming section's learner (None: half
            of ``episodes``, 25,000 at the paper's 50,000; its encoder pre-training is then
            that of a run of this length, see :meth:`train_config`). Its reward is flat from
            the first 5,000 episodes on, and on the tuning seed 25,000 episodes land where
            50,000 do (docs/learning.md, "The streaming learner's budget").
        lead_curve: s, the leads of the lead curve (empty: none).
        lead_curve_group: the group of the lead curve.
        lead_curve_episodes: test balls per lead of the curve (None: 300, or
            ``test_episodes`` when fewer).
    """

    groups: tuple[str, ...] = PAPER_GROUPS
    episodes: int = 50_000
    test_episodes: int = 1_000
    seed: int = 0
    train_overrides: Mapping[str, Any] = field(default_factory=dict)
    stream_lead: float | None = 0.15
    stream_episodes: int | None = None
    lead_curve: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4)
    lead_curve_group: str = "100-2-2-5"
    lead_curve_episodes: int | None = None
    seeds: tuple[int, ...] = ()
    paper_setup: bool = True
    paper_setup_encoder: str = "physics"
    with_sb3: bool = False

    def __post_init__(self) -> None:
        if not self.groups:
            raise ValueError("StudyConfig.groups must name at least one group")
        object.__setattr__(self, "groups", tuple(parse_group(g).name for g in self.groups))
        check_integers(self, ("episodes", "test_episodes"))
        if self.stream_episodes is None:
            object.__setattr__(self, "stream_episodes", max(1, self.episodes // 2))
        check_integers(self, ("stream_episodes",))
        check_integers(self, ("seed",), minimum=0)
        seeds = tuple(self.seeds)
        for s in seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"StudyConfig.seeds must be non-negative integers, got {s!r}")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"StudyConfig.seeds must differ from each other, got {seeds}")
        if seeds and self.seed not in (0, seeds[0]):
            raise ValueError(
                f"StudyConfig: seed {self.seed} and seeds {seeds} disagree (seed is seeds[0])"
            )
        object.__setattr__(self, "seeds", seeds)
        if seeds:
            object.__setattr__(self, "seed", seeds[0])
        if not isinstance(self.paper_setup, bool):
            raise ValueError(
                f"StudyConfig.paper_setup must be true or false, got {self.paper_setup!r}"
            )
        if self.paper_setup_encoder not in ENCODERS:
            raise ValueError(
                "StudyConfig.paper_setup_encoder must be "
                f"{' or '.join(map(repr, ENCODERS))}, got {self.paper_setup_encoder!r}"
            )
        fixed = sorted({"group", "episodes", "seed"} & set(self.train_overrides))
        if fixed:
            raise ValueError(
                f"StudyConfig.train_overrides may not set {', '.join(fixed)}: the study sets them"
            )
        object.__setattr__(self, "train_overrides", dict(self.train_overrides))
        self.train_config(self.groups[0])  # validates the overrides (names the bad field)
        leads = (*self.lead_curve, *(() if self.stream_lead is None else (self.stream_lead,)))
        for lead in leads:
            if isinstance(lead, bool) or not isinstance(lead, int | float) or not 0 <= lead < 2:
                raise ValueError(f"StudyConfig: a lead must be seconds in [0, 2), got {lead!r}")
        object.__setattr__(self, "lead_curve", tuple(sorted(float(x) for x in self.lead_curve)))
        object.__setattr__(self, "lead_curve_group", parse_group(self.lead_curve_group).name)
        if self.lead_curve_episodes is None:
            object.__setattr__(self, "lead_curve_episodes", min(300, self.test_episodes))
        check_integers(self, ("lead_curve_episodes",))

    def training_episodes(self, lead: float | None = None) -> int:
        """Training episodes of a learner: ``episodes``, or with a streaming ``lead`` the
        streaming section's ``stream_episodes`` (set by ``__post_init__`` when None)."""
        if lead is None or self.stream_episodes is None:
            return self.episodes
        return self.stream_episodes

    @property
    def run_seeds(self) -> tuple[int, ...]:
        """The study's seeds, in order: ``seeds``, or ``(seed,)``."""
        return self.seeds or (self.seed,)

    def train_config(
        self,
        group: str,
        seed: int | None = None,
        *,
        encoder: str = "physics",
        lead: float | None = None,
    ) -> TrainConfig:
        """The training configuration of one group for ``seed`` (None: the first seed).

        ``encoder="physics"`` is spinback's learner (its defaults, ``TrainConfig()``),
        ``"paper"`` the paper's variant with its own sizes (``TrainConfig.paper()``); ``lead``
        a streaming window (the streaming section's learner, ``stream_episodes`` episodes;
        the others train ``episodes``). A run shorter than the paper's 50,000 episodes
        pre-trains its encoder and warms up its agent in proportion (fraction episodes /
        50,000, with floors), unless ``train_overrides`` sets them.
        """
        from spinback.learning.config import PAPER_SETTINGS, TrainConfig  # torch: only here

        preset = dict(PAPER_SETTINGS) if encoder == "paper" else {"encoder": encoder}
        default = TrainConfig.from_dict(preset)
        episodes = self.training_episodes(lead)
        scale = min(1.0, episodes / default.episodes)
        scaled = {
            "encoder_samples": max(2_000, round(default.encoder_samples * scale)),
            "encoder_holdout": max(200, round(default.encoder_holdout * scale)),
            "encoder_steps": max(200, round(default.encoder_steps * scale)),
            "encoder_head_steps": max(200, round(default.encoder_head_steps * scale)),
            "warmup_episodes": max(1, round(default.warmup_episodes * scale)),
        }
        return TrainConfig.from_dict(
            {
                **preset,
                **(scaled if scale < 1.0 else {}),
                **self.train_overrides,
                "group": group,
                "episodes": episodes,
                "seed": self.seed if seed is None else seed,
                **({} if lead is None else {"lead": lead}),
            }
        )


def _paper_train_config(config: StudyConfig, group: str, seed: int | None = None) -> TrainConfig:
    """The paper's set-up's DRL training configuration of one group and seed."""
    base = config.train_config(group, seed, encoder=config.paper_setup_encoder)
    return paper_setup_train_config(base, config.train_overrides)


def _shares_episodes(base: TrainConfig, paper: TrainConfig) -> bool:
    """Whether the paper's set-up's learner pre-trains the same encoder and draws the same
    episodes as spinback's set-up's (so it may take them): spinback's learner does, the
    paper's own does not."""
    from spinback.learning.train import encoder_differences  # torch is imported only here

    return not encoder_differences(base, paper)


def _training_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(episodes, moving reward) from a training run's CSV log, if there is one."""
    path = run_dir / "log.csv"  # written by spinback.learning.train
    if not path.exists():
        return None
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return None
    episodes = np.array([float(r["episodes"]) for r in rows])
    reward = np.array([float(r["moving_reward"]) for r in rows])
    return episodes, reward


@dataclass(frozen=True)
class _Part:
    """One seed × group × set-up, evaluated: the results objects (in :data:`POLICIES` order),
    the per-episode errors by policy, the training wall time (s) and each policy's planner."""

    results: list[dict[str, Any]]
    errors: dict[str, EpisodeErrors]
    training_time: float
    planners: dict[str, str]


def _label(group: str, seed: int, config: StudyConfig, setup: str = "spinback") -> str:
    """The progress label of one part: the group, with the seed when there are several."""
    label = group if len(config.run_seeds) == 1 else f"seed {seed} {group}"
    return label if setup == "spinback" else f"{label} paper set-up"


def _study_part(
    part_dir: Path,
    group: str,
    seed: int,
    train_config: TrainConfig,
    config: StudyConfig,
    params: BallParams,
    progress: Progress | None,
    label: str,
    *,
    planner: str | None = None,
    reuse: Mapping[str, tuple[dict[str, Any], EpisodeErrors]] | None = None,
    encoder_from: Path | None = None,
    episodes: EpisodeStore | None = None,
) -> _Part:
    """Train and evaluate one group of one seed in one set-up (or load it when it is done).

    Args:
        part_dir: the part's folder (the training run goes to ``train/``).
        group: the group.
        seed: the seed of the test balls.
        train_config: the DRL policy's training configuration.
        config: the study's settings.
        params: the simulated world.
        progress: progress callback.
        label: the progress label.
        planner: the planner of every non-DRL policy (None: each policy's own); the DRL
            policy plans with its training configuration's.
        reuse: results and errors of policies whose evaluation is the same as in another
            set-up (not evaluated again).
        encoder_from: a training run whose pre-trained encoder the DRL policy takes
            (``train``'s ``encoder_from``), or None to pre-train its own.
        episodes: the store of training episodes the group's trainings share (``train``'s
            ``episodes``).
    """
    from spinback.learning.train import train  # torch is imported only here

    done = part_dir / _EVALUATION
    if done.exists():
        stored = json.loads(done.read_text())
        if progress:
            progress("skip", label, 1, 1)
        errors = {p: EpisodeErrors.load(part_dir / f"errors_{p}.npz") for p in POLICIES}
        return _Part(
            stored["results"], errors, float(stored["training_time_s"]), stored["planners"]
        )
    run_dir = part_dir / "train"
    t0 = time.perf_counter()

    def on_train(phase: str, done_steps: int, total: int, _info: dict[str, float]) -> None:
        if progress and phase == "agent":
            progress("train", label, done_steps, total)

    train(
        train_config,
        run_dir,
        params=params,
        progress=on_train,
        encoder_from=encoder_from,
        episodes=episodes,
    )
    training_time = time.perf_counter() - t0
    results, errors, planners = [], {}, {}
    for i, name in enumerate(POLICIES):
        if progress:
            progress("evaluate", label, i, len(POLICIES))
        is_drl = name == "drl"
        policy = make_policy(
            name,
            group,
            params,
            planner=None if is_drl else planner,  # type: ignore[arg-type]
            checkpoint=run_dir if is_drl else None,
        )
        planners[name] = str(policy.planner)  # type: ignore[attr-defined]
        if reuse and name in reuse:
            result, error = reuse[name]
        else:
            evaluation = evaluate_policy(
                policy, group, episodes=config.test_episodes, seed=seed, params=params
            )
            result, error = evaluation.results, evaluation.errors
        results.append(result)
        errors[name] = error
        error.save(part_dir / f"errors_{name}.npz")
    payload = {"results": results, "training_time_s": training_time, "planners": planners}
    atomic_write_text(done, json.dumps(payload, indent=2) + "\n")
    return _Part(results, errors, training_time, planners)


def _study_group(
    seed_dir: Path,
    group: str,
    seed: int,
    config: StudyConfig,
    params: BallParams,
    progress: Progress | None,
) -> dict[str, _Part]:
    """Both set-ups of one group and seed: set-up name → its part.

    The paper's set-up's learner, when it is spinback's, trains on the very episodes of
    spinback's set-up's learner: it takes that run's pre-trained encoder and reads its
    episodes' balls and encodings from memory instead of drawing and encoding them again
    (the same numbers, tested).
    """
    from spinback.learning.train import EpisodeStore  # torch is imported only here

    group_dir = seed_dir / "groups" / group
    base = config.train_config(group, seed)
    paper_config = _paper_train_config(config, group, seed) if config.paper_setup else None
    shared = paper_config is not None and _shares_episodes(base, paper_config)
    store = EpisodeStore() if shared else None
    parts = {
        "spinback": _study_part(
            group_dir,
            group,
            seed,
            base,
            config,
            params,
            progress,
            _label(group, seed, config),
            episodes=store,
        )
    }
    if config.with_sb3:
        parts["spinback"] = _with_sb3(
            parts["spinback"], group_dir / "sb3", group, seed, config, params
        )
    if paper_config is not None:
        ours = parts["spinback"]
        # The traditional policy already deploys through the paper's module: same balls,
        # same plan, so its evaluation is the same one.
        reuse = {
            p: (ours.results[i], ours.errors[p])
            for i, p in enumerate(POLICIES)
            if ours.planners[p] == PAPER_SETUP_PLANNER and p != "drl"
        }
        parts["paper"] = _study_part(
            group_dir / "paper",
            group,
            seed,
            paper_config,
            config,
            params,
            progress,
            _label(group, seed, config, "paper"),
            planner=PAPER_SETUP_PLANNER,
            reuse=reuse,
            encoder_from=group_dir / "train" if shared else None,
            episodes=store,
        )
    return parts


def _with_sb3(
    part: _Part, folder: Path, group: str, seed: int, config: StudyConfig, params: BallParams
) -> _Part:
    """``part`` with the TD3 baseline of its group and seed trained (or loaded) and added."""
    from spinback.experiments.sb3_baseline import POLICY_NAME, Sb3Config, sb3_group

    baseline = Sb3Config(
        groups=(group,),
        episodes=config.episodes,
        test_episodes=config.test_episodes,
        seed=seed,
        train_overrides=config.train_overrides,
    )
    result, errors, training_time = sb3_group(folder, group, baseline, params)
    return _Part(
        [*part.results, result],
        {**part.errors, POLICY_NAME: errors},
        part.training_time + training_time,
        part.planners,  # TD3 commands the racket itself: no planner
    )


def _study_stream(
    seed_dir: Path, group: str, seed: int, config: StudyConfig, params: BallParams
) -> tuple[list[dict[str, Any]], dict[str, EpisodeErrors], float]:
    """The streaming section of one group and seed (or its stored results): every policy of
    :data:`STREAM_POLICIES` on the seed's test balls, seen until ``config.stream_lead``; and
    the seconds it took (training and evaluation; 0 for a section stored without them)."""
    group_dir = seed_dir / "groups" / group
    done = group_dir / _STREAM
    if done.exists():
        errors = {
            p: EpisodeErrors.load(group_dir / f"errors_stream_{p}.npz") for p in STREAM_POLICIES
        }
        stored = json.loads(done.read_text())
        return stored["results"], errors, float(stored.get("time_s", 0.0))
    t0 = time.perf_counter()
    group_dir.mkdir(parents=True, exist_ok=True)
    from spinback.learning.train import train  # torch is imported only here

    # The streaming learner: the physics encoder on the same window as stream-fit.
    run_dir = group_dir / "stream" / "train"
    train(config.train_config(group, seed, lead=config.stream_lead), run_dir, params=params)
    results, errors = [], {}
    for name in STREAM_POLICIES:
        evaluation = evaluate_policy(
            make_policy(name, group, params, checkpoint=run_dir if name == "drl" else None),
            group,
            episodes=config.test_episodes,
            seed=seed,
            params=params,
            lead=config.stream_lead,
        )
        results.append(evaluation.results)
        errors[name] = evaluation.errors
        evaluation.errors.save(group_dir / f"errors_stream_{name}.npz")
    took = time.perf_counter() - t0
    atomic_write_text(done, json.dumps({"results": results, "time_s": took}, indent=2) + "\n")
    return results, errors, took


def _lead_curve(seed_dir: Path, config: StudyConfig, params: BallParams) -> list[dict[str, Any]]:
    """``stream-fit`` on ``config.lead_curve_group`` at every lead of ``config.lead_curve``
    (or the stored curve), on the first seed's test balls."""
    done = seed_dir / _LEAD_CURVE
    if done.exists():
        return json.loads(done.read_text())["results"]
    policy = make_policy("stream-fit", config.lead_curve_group, params)
    curve = [
        evaluate_policy(
            policy,
            config.lead_curve_group,
            episodes=int(config.lead_curve_episodes or 0),
            seed=config.seed,
            params=params,
            lead=lead,
        ).results
        for lead in config.lead_curve
    ]
    atomic_write_text(done, json.dumps({"results": curve}, indent=2) + "\n")
    return curve


def _ci_fields(values: Sequence[float | None], key: str, unit: str = "") -> dict[str, Any]:
    """``{key}_mean{unit}`` and ``{key}_ci95{unit}`` (the half-width) of per-seed values; both
    null when a seed has no value (e.g. no median: over half its returns failed)."""
    if any(v is None for v in values):
        mean, half = None, None
    else:
        mean, half = mean_ci([float(v) for v in values if v is not None])
    return {f"{key}_mean{unit}": mean, f"{key}_ci95{unit}": half}


def seed_summary(results: Sequence[Mapping[str, Any]], setup: str) -> list[dict[str, Any]]:
    """Mean and 95 % Student-t half-width over the seeds, per group and policy.

    Args:
        results: results objects of one set-up, one per seed × group × policy.
        setup: the set-up's name (copied into every row).

    Returns:
        One JSON-ready row per group × policy (first-seen order): ``setup``, ``group``,
        ``policy``, ``seeds``, ``eta_mean``, ``eta_ci95``, ``landing_error_median_all_mean_m``,
        ``landing_error_median_all_ci95_m``, ``landing_within_0.2_m_mean``,
        ``landing_within_0.2_m_ci95`` (half-widths; null for one seed).
    """
    rows: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in results:
        rows.setdefault((r["group"], r["policy"]), []).append(r)
    out = []
    for (group, policy), rs in rows.items():
        out.append(
            {
                "setup": setup,
                "group": group,
                "policy": policy,
                "seeds": [int(r["seed"]) for r in rs],
                **_ci_fields([r["eta"] for r in rs], "eta"),
                **_ci_fields(
                    [r["landing_error_median_all_m"] for r in rs], "landing_error_median_all", "_m"
                ),
                **_ci_fields([r["landing_within_m"]["0.2"] for r in rs], "landing_within_0.2_m"),
            }
        )
    return out


def _paired_tests(
    parts: Mapping[int, Mapping[str, Mapping[str, _Part]]], config: StudyConfig
) -> list[dict[str, Any]]:
    """Every pair of :data:`COMPARISONS`, per set-up and group, the seeds' balls pooled."""
    out = []
    for setup in SETUPS if config.paper_setup else SETUPS[:1]:
        for group in config.groups:
            for a, b in COMPARISONS:
                by_seed = [parts[s][group][setup].errors for s in config.run_seeds]
                test = compare([e[a] for e in by_seed], [e[b] for e in by_seed], names=(a, b))
                out.append(
                    {"setup": setup, "group": group, "seeds": list(config.run_seeds), **test}
                )
    return out


def _stream_paired_tests(
    errors: Mapping[int, Mapping[str, Mapping[str, EpisodeErrors]]], config: StudyConfig
) -> list[dict[str, Any]]:
    """:data:`STREAM_COMPARISON` per group of the streaming section, the seeds' balls pooled
    (set-up ``"streaming"``; none without the section)."""
    if not errors:
        return []
    a, b = STREAM_COMPARISON
    out = []
    for group in config.groups:
        by_seed = [errors[s][group] for s in config.run_seeds]
        test = compare([e[a] for e in by_seed], [e[b] for e in by_seed], names=(a, b))
        out.append({"setup": "streaming", "group": group, "seeds": list(config.run_seeds), **test})
    return out


def _setups(
    parts: Mapping[int, Mapping[str, Mapping[str, _Part]]], config: StudyConfig
) -> dict[str, Any]:
    """What each set-up deploys with, read off the first seed's policies and configs."""
    first = parts[config.seed][config.groups[0]]
    default_solver = inspect.signature(plan_stroke).parameters["solver"].default
    base = config.train_config(config.groups[0])
    paper = _paper_train_config(config, config.groups[0])
    out: dict[str, Any] = {}
    for setup, train_config in (("spinback", base), ("paper", paper)):
        if setup not in first:
            continue
        solvers = {p: default_solver for p in POLICIES}
        solvers["drl"] = train_config.solver
        out[setup] = {
            "planners": dict(first[setup].planners),
            "solvers": solvers,
            "drl_train_planner": train_config.planner,
            "drl_encoder": train_config.encoder,
        }
        if train_config.encoder == "physics":
            out[setup]["drl_actor_prior_weight"] = train_config.actor_prior_weight
            out[setup]["drl_residual_floor"] = train_config.residual_floor
    return out


#: One independent part of a study: what it is, its seed and its group.
_JobKind = Literal["group", "stream", "lead-curve"]


def default_jobs() -> int:
    """One worker per core this process may use, at most 8."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(8, cores))


def _jobs(out: Path, config: StudyConfig) -> list[tuple[_JobKind, int, str]]:
    """The parts of the study still to run: per seed and group its set-ups and its streaming
    section, and the lead curve."""
    todo: list[tuple[_JobKind, int, str]] = []
    for seed in config.run_seeds:
        for group in config.groups:
            group_dir = out / f"seed-{seed}" / "groups" / group
            done = (group_dir / _EVALUATION).exists() and (
                not config.paper_setup or (group_dir / "paper" / _EVALUATION).exists()
            )
            if config.with_sb3 or not done:
                todo.append(("group", seed, group))
    first_dir = out / f"seed-{config.seed}"
    if config.stream_lead is not None:
        todo += [
            ("stream", seed, g)
            for seed in config.run_seeds
            for g in config.groups
            if not (out / f"seed-{seed}" / "groups" / g / _STREAM).exists()
        ]
    if config.lead_curve and not (first_dir / _LEAD_CURVE).exists():
        todo.append(("lead-curve", config.seed, config.lead_curve_group))
    return todo


#: CPU seconds per training episode of a study's parts, from a 2-worker ``make reproduce``
#: (docs/performance.md): spinback's set-up's learner (its evaluation included), the paper's
#: set-up's learner on those episodes, the streaming learner (its fits through the bounce).
_SECONDS_PER_EPISODE = {"group": 1.2e-3, "paper": 0.4e-3, "stream": 1.7e-3}


def _longest_first(
    todo: Sequence[tuple[_JobKind, int, str]], config: StudyConfig
) -> list[tuple[_JobKind, int, str]]:
    """``todo`` in the order the workers take it: the parts expected to take longest first,
    so that the last ones to finish are short and the workers end together (the longest
    processing time rule). A part's expected time is its episodes times its kind's
    :data:`_SECONDS_PER_EPISODE`, the lead curve last; within equal times the larger spin
    range, then the larger noise, first (their fits take more iterations)."""
    per_group = _SECONDS_PER_EPISODE["group"] + (
        _SECONDS_PER_EPISODE["paper"] if config.paper_setup else 0.0
    )
    seconds = {
        "group": config.training_episodes() * per_group,
        "stream": config.training_episodes(config.stream_lead) * _SECONDS_PER_EPISODE["stream"],
        "lead-curve": 0.0,
    }

    def expected(job: tuple[_JobKind, int, str]) -> tuple[float, float, float, int]:
        kind, seed, name = job
        group = parse_group(name)
        return -seconds[kind], -group.spin_range, -float(sum(group.noise_mm)), seed

    return sorted(todo, key=expected)


def _run_job(
    kind: _JobKind,
    out: Path,
    seed: int,
    group: str,
    config: StudyConfig,
    params: BallParams,
    events: Any,
) -> None:
    """Run one part in a worker, its progress events put on the ``events`` queue (or None)."""
    progress = None if events is None else partial(_put_event, events)
    seed_dir = out / f"seed-{seed}"
    label = _label(group, seed, config)
    if kind == "group":
        _study_group(seed_dir, group, seed, config, params, progress)
        if progress:
            progress("done", label, 1, 1)
    elif kind == "stream":
        _study_stream(seed_dir, group, seed, config, params)
        if progress:
            progress("stream", label, 1, 1)
    else:
        _lead_curve(seed_dir, config, params)


def _init_worker() -> None:
    """One core per worker for the compiled flights: the workers share the machine's cores."""
    import numba

    numba.set_num_threads(1)


def _put_event(events: Any, event: str, label: str, done: int, total: int) -> None:
    events.put((event, label, done, total))


def _run_jobs(
    out: Path, config: StudyConfig, params: BallParams, progress: Progress | None, jobs: int
) -> set[tuple[_JobKind, int, str]]:
    """Run the study's parts still to do in ``jobs`` spawned workers (module docstring) and
    return them; none, doing nothing, when ``jobs`` is 1 or there is at most one part."""
    todo = _jobs(out, config)
    if jobs <= 1 or len(todo) <= 1:
        return set()
    # Spawned, not forked: a fork of a process that has started numba's or torch's threads
    # can deadlock.
    context = get_context("spawn")
    with ExitStack() as stack:
        events = stack.enter_context(context.Manager()).Queue() if progress else None
        with ProcessPoolExecutor(
            max_workers=min(jobs, len(todo)), mp_context=context, initializer=_init_worker
        ) as pool:
            pending = {
                pool.submit(_run_job, kind, out, seed, group, config, params, events)
                for kind, seed, group in _longest_first(todo, config)
            }
            try:
                while pending:
                    finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    _relay(events, progress)
                    for future in finished:
                        future.result()  # a worker's error stops the study here
            except BaseException:
                # What has not started is dropped; what has keeps its checkpoints for a rerun.
                pool.shutdown(wait=True, cancel_futures=True)
                raise
            _relay(events, progress)
    return set(todo)


def _relay(events: Any, progress: Progress | None) -> None:
    """Hand the workers' queued progress events to ``progress``."""
    if events is None or progress is None:
        return
    while True:
        try:
            progress(*events.get_nowait())
        except Empty:
            return


def run_study(
    out: Path,
    config: StudyConfig,
    *,
    params: BallParams | None = None,
    command: str = "spinback reproduce",
    progress: Progress | None = None,
    jobs: int = 1,
) -> list[dict[str, Any]]:
    """Run (or resume) the study into ``out``; write results.json, report.md and figures.

    Args:
        out: the run folder.
        config: the study's settings.
        params: ball parameters of the simulated world (Table 1 by default).
        command: the command line to record in the report.
        progress: called as training and evaluation advance.
        jobs: worker processes for the study's parts (1: all in this process; the numbers
            are the same either way). :func:`default_jobs` is one per usable core. The
            workers are spawned: a script that asks for more than one runs the study under
            ``if __name__ == "__main__":``.

    Returns:
        The results objects of spinback's set-up, one per seed × group × policy.

    Raises:
        ValueError: the folder cannot be written, holds a study of other settings, or is in
            use by another process (its lock names the pid).
    """
    out = Path(out)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive number of worker processes, got {jobs!r}")
    check_output_folder(out, "the study folder")
    with folder_lock(out):
        remove_stale_temporaries(out)
        return _run_study(out, config, params=params, command=command, progress=progress, jobs=jobs)


def _run_study(
    out: Path,
    config: StudyConfig,
    *,
    params: BallParams | None,
    command: str,
    progress: Progress | None,
    jobs: int,
) -> list[dict[str, Any]]:
    from spinback.experiments import figures  # the plotting library is imported only here

    params = params or BallParams()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    check_study_settings(out, {"study": asdict(config), "params": params.to_dict()})
    t0 = time.perf_counter()
    # The parts run in workers report there; what follows only loads them.
    in_workers = _run_jobs(out, config, params, progress, jobs)
    parts: dict[int, dict[str, dict[str, _Part]]] = {}
    for seed in config.run_seeds:
        parts[seed] = {}
        for group in config.groups:
            told = None if ("group", seed, group) in in_workers else progress
            parts[seed][group] = _study_group(
                out / f"seed-{seed}", group, seed, config, params, told
            )
            if told:
                told("done", _label(group, seed, config), 1, 1)
    setups = [s for s in SETUPS if s in parts[config.seed][config.groups[0]]]
    results = {
        setup: [
            r
            for seed in config.run_seeds
            for g in config.groups
            for r in parts[seed][g][setup].results
        ]
        for setup in setups
    }
    training_time = {
        setup: {
            g: sum(parts[s][g][setup].training_time for s in config.run_seeds)
            for g in config.groups
        }
        for setup in setups
    }
    first_dir = out / f"seed-{config.seed}"
    figures_dir = out / "figures"
    figures_dir.mkdir(exist_ok=True)
    curves = {}
    for group in config.groups:
        curve = _training_curve(first_dir / "groups" / group / "train")
        if curve is not None:
            curves[group] = curve
    drawn = []
    to_draw: list[partial[None]] = []  # drawn together at the end (_draw_figures)
    if curves:
        to_draw.append(
            partial(figures.figure_training, curves, figures_dir / "training_reward.png")
        )
        drawn.append("figures/training_reward.png")
    streaming: list[dict[str, Any]] = []
    stream_errors: dict[int, dict[str, dict[str, EpisodeErrors]]] = {}
    lead_curve: list[dict[str, Any]] = []
    stream_time = 0.0  # the sections' own times, wherever they ran
    if config.stream_lead is not None:
        for seed in config.run_seeds:
            stream_errors[seed] = {}
            for group in config.groups:
                rows, stream_errors[seed][group], took = _study_stream(
                    out / f"seed-{seed}", group, seed, config, params
                )
                streaming += rows
                stream_time += took
                if progress and ("stream", seed, group) not in in_workers:
                    progress("stream", _label(group, seed, config), 1, 1)
    if config.lead_curve:
        lead_curve = _lead_curve(first_dir, config, params)
        to_draw.append(
            partial(
                figures.figure_lead_curve,
                lead_curve,
                figures_dir / "lead_curve.png",
                group=config.lead_curve_group,
                limit_m=STREAM_LIMIT_MEDIAN_M.get(config.lead_curve_group),
            )
        )
        drawn.append("figures/lead_curve.png")
    first_errors = {g: parts[config.seed][g]["spinback"].errors for g in config.groups}
    spin_policies = ("drl", "fit", "traditional")
    to_draw[:0] = [  # the pages of histograms first: they take longest
        partial(
            figures.figure_errors,
            first_errors,
            figures_dir / "landing_and_net_errors.png",
            POLICIES,
        ),
        partial(
            figures.figure_spin_errors, first_errors, figures_dir / "spin_errors.png", spin_policies
        ),
    ]
    drawn += ["figures/landing_and_net_errors.png", "figures/spin_errors.png"]
    _draw_figures(to_draw, jobs)
    summary = [row for setup in setups for row in seed_summary(results[setup], setup)]
    summary += seed_summary(streaming, "streaming")
    paired = _paired_tests(parts, config) + _stream_paired_tests(stream_errors, config)
    run = {
        "command": command,
        "seed": config.seed,
        "seeds": list(config.run_seeds),
        "episodes": config.episodes,
        "test_episodes": config.test_episodes,
        "groups": list(config.groups),
        "wall_time_s": time.perf_counter() - t0,
        "training_time_s": training_time["spinback"],
        "paper_setup_training_time_s": training_time.get("paper"),
        "streaming_time_s": stream_time,
        "stream_lead_s": config.stream_lead,
        "stream_episodes": config.stream_episodes if config.stream_lead is not None else None,
        "setups": _setups(parts, config),
        "machine": machine_description(),
        "versions": software_versions(),
        "params": params.to_dict(),
    }
    payload = {
        "run": run,
        "results": results["spinback"],
        "paper_setup": results.get("paper", []),
        "seed_summary": summary,
        "paired_tests": paired,
        "streaming": streaming,
        "lead_curve": lead_curve,
    }
    atomic_write_text(out / "results.json", json.dumps(payload, indent=2) + "\n")
    report = markdown_report(
        [r for r in results["spinback"] if r["seed"] == config.seed],
        figures=drawn,
        run=run,
        streaming=[r for r in streaming if r["seed"] == config.seed],
        lead_curve=lead_curve,
        paper_setup=[r for r in results.get("paper", []) if r["seed"] == config.seed],
        seed_summary=summary,
        paired_tests=paired,
    )
    atomic_write_text(out / "report.md", report)
    return results["spinback"]


def _draw_figures(calls: Sequence[partial[None]], jobs: int) -> None:
    """Draw the figures, each call in turn, in up to ``jobs`` spawned processes (each figure
    writes its own files; a 300-dpi page of 18 histograms takes several seconds, which the
    study would otherwise spend on one core), or here with one job."""
    if jobs <= 1 or len(calls) <= 1:
        for call in calls:
            call()
        return
    context = get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(calls)), mp_context=context) as pool:
        for future in [pool.submit(call) for call in calls]:
            future.result()


def groups_from_names(names: Sequence[str] | None) -> tuple[str, ...]:
    """The groups to study: the given names, or the paper's six."""
    return tuple(names) if names else PAPER_GROUPS
