"""Gymnasium front ends of the one-stroke task: ``spinback/ReturnBall-v0`` and its vector env.

Each episode is one step: :meth:`ReturnBallEnv.reset` draws a ball (serve, observation,
target), :meth:`ReturnBallEnv.step` strikes it and returns the reward of Eq. (24) with
``terminated=True`` and ``truncated=False``. The learner itself does not go through Gymnasium:
it calls :func:`spinback.env.episode.sample_tasks` and :func:`spinback.env.episode.play` on
whole batches. docs/env.md has the tables of the spaces and the info keys.

**Observation** (float32, flat; :mod:`spinback.env.spaces`): the paper's 20 observed positions
(60 floats), or with ``lead`` a fixed-size streaming window of (x, y, z, seen) frames, every
frame until ``lead`` s before the ball reaches the hitting plane; then, with random targets,
(x_d, y_d, H_set).

**Action** (float32 in [−1, 1]ᵈ), mapped to a racket command by :func:`action_to_command`. No
mode reads the true ball state unless its name says so:

* ``action="spin"`` (3-d, default): the paper's *relative spin*. ŵ = ``spin_scale``·a rad/s
  is handed with the **estimated** hit position and velocity at the hitting plane, the target
  and H_set to the inverse stroke solver :func:`spinback.control.planner.plan_stroke`
  (``planner``, ``solver``). The estimate is the trajectory fit of the observed frames that the
  ``fit`` policy plans from (:func:`spinback.control.estimate.estimate_hit_state`, with the
  group's :meth:`~spinback.control.estimate.FitConfig.for_group`; in a streaming window with
  the outlier rejection of ``stream-fit``), as the DRL deploy plans from its encoder's
  estimate. A ball whose fit fails is not struck (``NO_HIT``). The spin that matters is the one
  at the hitting plane, after the bounce, where the table has added up to ~115 rad/s (topspin
  about x) to the serve's [−W, W]³: the default ``spin_scale`` = W + 150 rad/s covers it.
* ``action="spin-oracle"`` (3-d): the same with the **true** hit position and velocity (the
  oracle's state; a = ω_hit/spin_scale is then the oracle's action).
* ``action="racket"`` (5-d): a direct command. V_R = ``max_racket_speed``·a[0:3] m/s
  (10 m/s, Table 2), α = a[3]·π/2, β = a[4]·π/2, normal n = R_y(β)R_x(α)e_z (covers the
  half-sphere n_z ≥ 0). A command faster than ``max_racket_speed`` in norm is infeasible
  (``TOO_FAST``), hence a ``NO_HIT``.

**Info.** ``reset`` gives the target, H_set and the true hit state (for oracles and metrics;
no action mode but ``spin-oracle`` uses it). ``step`` gives the typed outcome: ``is_success``
(Gymnasium's and Stable-Baselines3's key; ``success`` is the same), ``failure``, the landing
and net-pass errors (NaN on a failed return, so that averages over episodes cannot mistake a
failure for a perfect return), and more (docs/env.md).

**Render** (``render_mode``): ``"rgb_array"`` returns a (480, 640, 3) uint8 picture of the
episode (:mod:`spinback.env.render`), ``"human"`` shows it in a matplotlib window after every
``reset`` and ``step``.

**Seeds.** All draws come from ``self.np_random``. :class:`ReturnBallVectorEnv` holds one
generator per sub-env; ``reset(seed=s)`` seeds sub-env i with s + i (as
:class:`gymnasium.vector.SyncVectorEnv` does), and each sub-env's balls come from its own
generator alone, so the vector env gives exactly the episodes of N scalar envs seeded s + i,
in each of the three autoreset modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal, get_args

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from spinback._util.checks import check_integer
from spinback.control.estimate import STREAM_OUTLIER_SIGMA, FitConfig, estimate_hit_state
from spinback.control.planner import plan_stroke
from spinback.control.policies import flag_unusable
from spinback.control.types import (
    PLANNERS,
    SOLVERS,
    CommandIssue,
    HitState,
    PlannerName,
    RacketCommand,
    SolverName,
)
from spinback.env.episode import EpisodeResult, TaskBatch, TaskConfig, play, sample_tasks
from spinback.env.groups import Group, parse_group
from spinback.env.render import HumanWindow, episode_scene, render_rgb
from spinback.env.spaces import observation_space, observations, window_frames
from spinback.physics import BallParams, normal_from_alpha_beta

__all__ = [
    "ACTION_MODES",
    "STREAM_OUTLIER_SIGMA",
    "ActionMode",
    "EnvConfig",
    "ReturnBallEnv",
    "ReturnBallVectorEnv",
    "action_to_command",
    "planning_state",
]

#: How an action becomes a racket command (module docstring, *Action*).
ActionMode = Literal["spin", "spin-oracle", "racket"]
#: Every action mode.
ACTION_MODES: tuple[ActionMode, ...] = get_args(ActionMode)

_SPIN_MARGIN = 150.0  # rad/s: the bounce adds up to ~115 rad/s to the serve's spin (about x).
_RENDER_MODES = ["human", "rgb_array"]
_RENDER_FPS = 2  # one-step episodes: two pictures each (reset, step), half a second apiece


@dataclass(frozen=True)
class EnvConfig:
    """Everything an env needs beyond the ball parameters.

    Attributes:
        task: the episode setting (group, serves, observation window, targets, reward).
        action: ``"spin"`` (3-d relative spin → inverse solver, from the fitted hit state),
            ``"spin-oracle"`` (the same from the true hit state) or ``"racket"`` (5-d command).
        planner: the solver's return planner in the spin modes, ``"aerodynamic"`` or
            ``"parabolic"``.
        solver: the inverse racket solver in the spin modes (``"minnorm"`` or ``"quadratic"``).
        spin_scale: rad/s per action unit in the spin modes; None: W + 150 rad/s (the group's
            spin range plus the most the bounce adds; see the module docstring).
        max_racket_speed: m/s, the robot's racket speed limit (Table 2): the action scale of V_R
            in racket mode, and the solver's ``max_speed`` in the spin modes (faster:
            ``TOO_FAST``).
        fit: the trajectory fit of ``"spin"`` mode; None: the group's noise and spin range
            (:meth:`FitConfig.for_group`, W at least 1 rad/s), with
            :data:`STREAM_OUTLIER_SIGMA` in a streaming window, as the ``fit`` and
            ``stream-fit`` policies are set up.
    """

    task: TaskConfig
    action: ActionMode = "spin"
    planner: PlannerName = "aerodynamic"
    solver: SolverName = "minnorm"
    spin_scale: float | None = None
    max_racket_speed: float = 10.0
    fit: FitConfig | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.task, TaskConfig):
            raise ValueError(f"EnvConfig.task must be a TaskConfig, got {self.task!r}")
        if self.action not in ACTION_MODES:
            raise ValueError(f"action must be one of {ACTION_MODES}, got {self.action!r}")
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.task.drop_prob > 0 and self.task.lead is None:
            raise ValueError(
                f"drop_prob={self.task.drop_prob!r}: the paper's window has no mask channel and "
                "Gymnasium observations must be finite; set lead (a streaming window marks "
                "each frame seen or not) or use the batched task API"
            )
        window_frames(self.task)  # a lead that leaves no frame fails here
        if not (math.isfinite(self.max_racket_speed) and self.max_racket_speed > 0):
            raise ValueError(f"max_racket_speed must be positive, got {self.max_racket_speed!r}")
        if self.spin_scale is not None and not (
            math.isfinite(self.spin_scale) and self.spin_scale > 0
        ):
            raise ValueError(f"spin_scale must be positive, got {self.spin_scale!r}")
        group = parse_group(self.task.group)
        if self.spin_scale is None:
            object.__setattr__(self, "spin_scale", group.spin_range + _SPIN_MARGIN)
        if self.fit is None:
            fit = FitConfig.for_window(
                group.spin_range, group.noise_mm, streaming=self.task.lead is not None
            )
            object.__setattr__(self, "fit", fit)
        elif not isinstance(self.fit, FitConfig):
            raise ValueError(f"EnvConfig.fit must be a FitConfig or None, got {self.fit!r}")

    @property
    def action_dim(self) -> int:
        """3 in the spin modes, 5 in racket mode."""
        return 5 if self.action == "racket" else 3


def _setup(
    task: TaskConfig | None,
    group: Group | str | None,
    random_target: bool | None,
    lead: float | None,
    params: BallParams | None,
    render_mode: str | None,
    **options: Any,
) -> tuple[EnvConfig, BallParams, spaces.Box[np.float32], spaces.Box[np.float32]]:
    """One (sub-)env's config, ball parameters, observation space and action space.

    Args:
        task: the episode setting (default :class:`~spinback.env.episode.TaskConfig`).
        group: overrides ``task.group``.
        random_target: overrides ``task.target_mode``.
        lead: s, overrides ``task.lead`` (a streaming window) when not None.
        params: ball parameters (Table 1 by default).
        render_mode: None, ``"rgb_array"`` or ``"human"``.
        **options: the other fields of :class:`EnvConfig`.

    Raises:
        ValueError: an unknown ``render_mode``, or a bad setting.
    """
    if render_mode is not None and render_mode not in _RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {_RENDER_MODES}, got {render_mode!r}")
    task = task or TaskConfig()
    if group is not None:
        task = replace(task, group=parse_group(group))
    if random_target is not None:
        task = replace(task, target_mode="random" if random_target else "fixed")
    if lead is not None:
        task = replace(task, lead=lead)
    config = EnvConfig(task=task, **options)
    action_space = spaces.Box(-1.0, 1.0, shape=(config.action_dim,), dtype=np.float32)
    return config, params or BallParams(), observation_space(task), action_space


def planning_state(
    tasks: TaskBatch, config: EnvConfig, params: BallParams
) -> tuple[HitState, NDArray[np.bool_]]:
    """The hitting-plane state the spin modes plan from, and where it is usable.

    ``"spin"``: the trajectory fit of the observed frames, flown to the hitting plane
    (``config.fit``); usable where the fit converged and its flight reaches the plane.
    ``"spin-oracle"``: the true state, usable everywhere.

    Args:
        tasks: N episodes.
        config: the env's setting (a spin mode).
        params: ball parameters (the fit's model).

    Returns:
        (state, usable (N,) bool).
    """
    if config.action == "spin-oracle":
        return tasks.hit, np.ones(len(tasks), dtype=bool)
    hit, fit = estimate_hit_state(
        tasks.positions,
        tasks.config.obs_interval,
        tasks.serves.y_hit,
        params,
        config.fit,
        times=tasks.times,
    )
    return hit, fit.ok


def action_to_command(
    action: ArrayLike, tasks: TaskBatch, config: EnvConfig, params: BallParams
) -> RacketCommand:
    """THE map from N actions in [−1, 1]ᵈ to N racket commands (module docstring, *Action*).

    Actions are clipped to [−1, 1] first.

    Args:
        action: (N, 3) in the spin modes or (N, 5) in racket mode.
        tasks: the N episodes (the spin modes read their observations, or in ``spin-oracle``
            their true hit states, and their targets and H_set).
        config: the action mode and its scales.
        params: ball parameters (the inverse solver's and the fit's model).

    Returns:
        The :class:`~spinback.control.types.RacketCommand` of each ball. In racket mode,
        ``planned_v`` and ``residual_spin`` are 0 (nothing was solved for). In spin mode, a
        ball whose fit is unusable gets an infeasible command (``PLAN_INFEASIBLE``).

    Raises:
        ValueError: wrong shape or a non-finite action.
    """
    n = len(tasks)
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (n, config.action_dim):
        raise ValueError(f"action must have shape ({n}, {config.action_dim}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("action has a non-finite value")
    a = np.clip(a, -1.0, 1.0)
    if config.action != "racket":
        hit, usable = planning_state(tasks, config, params)
        assert config.spin_scale is not None  # set in EnvConfig.__post_init__
        command = plan_stroke(
            hit.p,
            hit.v,
            config.spin_scale * a,
            tasks.target,
            tasks.net_height,
            params,
            planner=config.planner,
            solver=config.solver,
            max_speed=config.max_racket_speed,
        )
        return flag_unusable(command, usable)
    velocity = config.max_racket_speed * a[:, 0:3]
    alpha = 0.5 * math.pi * a[:, 3]
    beta = 0.5 * math.pi * a[:, 4]
    feasible = np.linalg.norm(velocity, axis=1) <= config.max_racket_speed
    issue = np.where(feasible, CommandIssue.OK, CommandIssue.TOO_FAST).astype(np.int8)
    return RacketCommand(
        velocity=velocity,
        normal=normal_from_alpha_beta(alpha, beta),
        alpha=alpha,
        beta=beta,
        feasible=feasible,
        issue=issue,
        planned_v=np.zeros((n, 3)),
        residual_spin=np.zeros((n, 3)),
    )


# --------------------------------------------------------------------------------------------
# Infos: one batched builder for both envs, so that the vector env's infos are exactly those
# SyncVectorEnv assembles from the scalar env's.
# --------------------------------------------------------------------------------------------

#: Step-info keys that only a successful return has (Gymnasium's convention for a value that
#: does not exist is to leave the key out; in the batched arrays those rows are NaN).
_SUCCESS_ONLY = ("landing_error", "net_height_error")


def _reset_arrays(tasks: TaskBatch) -> dict[str, NDArray[Any]]:
    """(N, ...) arrays of the reset info: the targets and the true hit state."""
    hit = tasks.hit
    return {
        "target": tasks.target.copy(),
        "net_height_target": tasks.net_height.astype(np.float64),
        "hit_t": hit.t.astype(np.float64),
        "hit_p": hit.p.copy(),
        "hit_v": hit.v.copy(),
        "hit_w": hit.w.copy(),
    }


def _step_arrays(result: EpisodeResult) -> dict[str, NDArray[Any]]:
    """(N, ...) arrays of the step info: the typed outcome (errors NaN where it failed)."""
    out = result.outcome
    ok = out.success
    return {
        "is_success": ok.copy(),
        "success": ok.copy(),
        "failure": out.failure.astype(np.int64),
        "landed": out.landed.copy(),
        "landing": out.landing.copy(),
        "net_crossed": out.net_crossed.copy(),
        "net_height": out.net_height.astype(np.float64),
        "landing_error": np.where(ok[:, None], result.landing_error, np.nan),
        "net_height_error": np.where(ok, result.net_height_error, np.nan),
        "hit_ok": result.hit_ok.copy(),
    }


def _present(arrays: dict[str, NDArray[Any]], key: str) -> NDArray[np.bool_]:
    """(N,) which rows have ``key``: all of them, except for the success-only keys."""
    n = len(next(iter(arrays.values())))
    if key in _SUCCESS_ONLY and "is_success" in arrays:
        return arrays["is_success"]
    return np.ones(n, dtype=bool)


def _row(arrays: dict[str, NDArray[Any]], i: int) -> dict[str, Any]:
    """Row i of batched info arrays as a scalar env's info (Python scalars, array copies)."""
    return {
        k: v[i].item() if v.ndim == 1 else v[i].copy()
        for k, v in arrays.items()
        if _present(arrays, k)[i]
    }


def _scatter(arrays: dict[str, NDArray[Any]], rows: NDArray[np.intp], n: int) -> dict[str, Any]:
    """Batched info arrays of the sub-envs ``rows`` laid out as Gymnasium's vector infos.

    Each key holds an (n, ...) array and ``_key`` the (n,) mask of the sub-envs that have an
    entry (as :meth:`VectorEnv._add_info` builds them from the scalar infos). Where a sub-env
    has none the value is 0, as there, except for the success-only keys: NaN, so that an
    average that forgets the mask cannot mistake a failed return for a perfect one. A key no
    sub-env has is left out.
    """
    infos: dict[str, Any] = {}
    for key, value in arrays.items():
        present = _present(arrays, key)
        if not present.any():
            continue
        fill = np.nan if key in _SUCCESS_ONLY else 0
        full = np.full((n, *value.shape[1:]), fill, dtype=value.dtype)
        full[rows] = value
        mask = np.zeros(n, dtype=bool)
        mask[rows] = present
        infos[key] = full
        infos[f"_{key}"] = mask
    return infos


def _concat(
    parts: list[tuple[NDArray[np.intp], dict[str, NDArray[Any]]]],
) -> tuple[NDArray[np.intp], dict[str, NDArray[Any]]]:
    """Join (rows, arrays) pieces into one (the rows in the pieces' order)."""
    if len(parts) == 1:
        return parts[0]
    rows = np.concatenate([r for r, _ in parts])
    keys = parts[0][1].keys()
    return rows, {k: np.concatenate([a[k] for _, a in parts]) for k in keys}


class ReturnBallEnv(gymnasium.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Return one spinning ball to a target: a one-step Gymnasium env (module docstring).

    Args:
        task: the episode setting (default :class:`~spinback.env.episode.TaskConfig`).
        group: overrides ``task.group`` (a name like ``"300-2-2-5"`` or a Group).
        random_target: overrides ``task.target_mode`` (True: random targets, observed).
        lead: s, overrides ``task.lead``: a streaming window of every frame until ``lead`` s
            before the ball reaches the hitting plane (None: the task's, by default the
            paper's 20 frames).
        action: ``"spin"``, ``"spin-oracle"`` or ``"racket"``.
        planner: the spin modes' return planner.
        solver: the spin modes' inverse racket solver.
        spin_scale: rad/s per action unit in the spin modes (default: W + 150 rad/s).
        max_racket_speed: m/s.
        fit: spin mode's trajectory fit (default: the group's).
        params: ball parameters (Table 1 by default).
        render_mode: None, ``"rgb_array"`` or ``"human"``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (Gymnasium's convention)
        "render_modes": _RENDER_MODES,
        "render_fps": _RENDER_FPS,
    }

    def __init__(
        self,
        task: TaskConfig | None = None,
        *,
        group: Group | str | None = None,
        random_target: bool | None = None,
        lead: float | None = None,
        action: ActionMode = "spin",
        planner: PlannerName = "aerodynamic",
        solver: SolverName = "minnorm",
        spin_scale: float | None = None,
        max_racket_speed: float = 10.0,
        fit: FitConfig | None = None,
        params: BallParams | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.config, self.params, self.observation_space, self.action_space = _setup(
            task,
            group,
            random_target,
            lead,
            params,
            render_mode,
            action=action,
            planner=planner,
            solver=solver,
            spin_scale=spin_scale,
            max_racket_speed=max_racket_speed,
            fit=fit,
        )
        self.render_mode = render_mode
        self._tasks: TaskBatch | None = None
        self._obs: NDArray[np.float32] | None = None
        # The last episode drawn, and its stroke once struck (what render() shows).
        self._shown: tuple[TaskBatch, RacketCommand | None, EpisodeResult | None] | None = None
        self._window = HumanWindow(_RENDER_FPS) if render_mode == "human" else None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Draw a new ball from ``self.np_random``; returns (observation, info).

        ``info`` holds the target, H_set and the true hit state (``hit_t``, ``hit_p``,
        ``hit_v``, ``hit_w``) for oracles. ``options`` is accepted and unused.
        """
        super().reset(seed=seed)
        self._tasks = sample_tasks(1, self.config.task, [self.np_random], self.params)
        self._obs = observations(self._tasks, self.config.task)[0]
        self._shown = (self._tasks, None, None)
        if self._window is not None:
            self._window.show(self._scene())
        return self._obs.copy(), _row(_reset_arrays(self._tasks), 0)

    def step(
        self, action: ArrayLike
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Strike the ball; the episode ends (terminated=True, truncated=False).

        Returns the episode's observation again, the reward of Eq. (24), and the outcome in
        ``info`` (docs/env.md: ``is_success``, ``success``, ``failure`` (a
        :class:`~spinback.physics.Failure` code), ``landed``, ``landing``, ``net_crossed``,
        ``net_height``, ``landing_error`` and ``net_height_error`` (NaN on a failed return),
        ``hit_ok``).

        Raises:
            RuntimeError: no episode is running (call :meth:`reset`).
            ValueError: the action has the wrong shape or is not finite.
        """
        if self._tasks is None or self._obs is None:
            raise RuntimeError("no episode is running: call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(1, -1)
        command = action_to_command(a, self._tasks, self.config, self.params)
        result = play(self._tasks, command, self.params)
        obs = self._obs.copy()
        self._shown = (self._tasks, command, result)
        self._tasks = None
        self._obs = None
        if self._window is not None:
            self._window.show(self._scene())
        return obs, float(result.reward[0]), True, False, _row(_step_arrays(result), 0)

    def _scene(self) -> Any:
        if self._shown is None:
            return None
        tasks, command, result = self._shown
        return episode_scene(tasks, 0, self.params, command, result)

    def render(self) -> NDArray[np.uint8] | None:
        """``"rgb_array"``: the picture of the episode, (480, 640, 3) uint8 (the table alone
        before the first reset); ``"human"``: None (the window is drawn by reset and step);
        no render mode: None."""
        if self.render_mode == "rgb_array":
            return render_rgb(self._scene())
        if self.render_mode == "human" and self._window is not None:
            self._window.show(self._scene())
        return None

    def close(self) -> None:
        """Close the window of ``render_mode="human"``."""
        if self._window is not None:
            self._window.close()
        super().close()


class ReturnBallVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray]):
    """N copies of :class:`ReturnBallEnv` computed as one batch, in any autoreset mode.

    Every step ends every episode. ``autoreset_mode``:

    * ``SAME_STEP`` (default): each :meth:`step` scores the N balls and at once draws the
      next N; the observations returned are the new episodes', the finished ones are in
      ``info["final_obs"]`` and ``info["final_info"]``, the new episodes' reset info is in
      ``info`` itself.
    * ``NEXT_STEP``: a step scores the balls and returns their observation, reward and
      outcome; the next step resets those sub-envs (their actions are ignored, reward 0,
      ``terminated`` False, reset info), as Gymnasium's vector wrappers such as
      ``NormalizeObservation`` expect.
    * ``DISABLED``: a step scores the balls; the caller resets them
      (``reset(options={"reset_mask": mask})`` resets the masked sub-envs only), and a step
      with an ended sub-env raises.

    Infos are laid out as :class:`gymnasium.vector.SyncVectorEnv` lays them out. Sub-env i
    draws from its own generator (seed s + i for ``reset(seed=s)``), so the results equal those
    of N scalar envs under ``SyncVectorEnv`` with the same autoreset mode.
    ``render_mode="rgb_array"``: :meth:`render` gives one picture per sub-env.

    Args:
        num_envs: N.
        autoreset_mode: an :class:`~gymnasium.vector.AutoresetMode` (or its value).
        **kwargs: the keyword arguments of :class:`ReturnBallEnv`.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (Gymnasium's convention)
        "render_modes": ["rgb_array"],
        "render_fps": _RENDER_FPS,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        task: TaskConfig | None = None,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        group: Group | str | None = None,
        random_target: bool | None = None,
        lead: float | None = None,
        action: ActionMode = "spin",
        planner: PlannerName = "aerodynamic",
        solver: SolverName = "minnorm",
        spin_scale: float | None = None,
        max_racket_speed: float = 10.0,
        fit: FitConfig | None = None,
        params: BallParams | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.num_envs = check_integer(num_envs, "num_envs")
        if render_mode == "human":
            raise ValueError("the vector env renders 'rgb_array' pictures only, not 'human'")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.config, self.params, self.single_observation_space, self.single_action_space = _setup(
            task,
            group,
            random_target,
            lead,
            params,
            render_mode,
            action=action,
            planner=planner,
            solver=solver,
            spin_scale=spin_scale,
            max_racket_speed=max_racket_speed,
            fit=fit,
        )
        self.render_mode = render_mode
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        n = self.num_envs
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._obs = np.zeros((n, *self.single_observation_space.shape), dtype=np.float32)
        # Sub-env i's running episode is ball _local[i] of _batches[_batch[i]] (-1: none).
        self._batches: list[TaskBatch] = []
        self._batch = np.full(n, -1, dtype=np.intp)
        self._local = np.zeros(n, dtype=np.intp)
        self._running = np.zeros(n, dtype=bool)
        self._pending_reset = np.zeros(n, dtype=bool)  # NEXT_STEP: ended, reset on next step
        self._started = np.zeros(n, dtype=bool)  # reset at least once
        # What render() shows of sub-env i: (tasks, row, command, result, stroke row).
        self._shown: list[tuple[TaskBatch, int, Any, Any, int] | None] = [None] * n

    # ---------------------------------------------------------------------------------------
    # Drawing and striking the balls of some sub-envs
    # ---------------------------------------------------------------------------------------

    def _generator(self, i: int) -> np.random.Generator:
        g = self._rngs[i]
        if g is None:
            g, _ = seeding.np_random(None)
            self._rngs[i] = g
        return g

    def _draw(self, rows: NDArray[np.intp]) -> dict[str, NDArray[Any]]:
        """New episodes for the sub-envs ``rows``; returns their reset-info arrays."""
        tasks = sample_tasks(
            rows.size, self.config.task, [self._generator(int(i)) for i in rows], self.params
        )
        self._batches.append(tasks)
        self._batch[rows] = len(self._batches) - 1
        self._local[rows] = np.arange(rows.size)
        self._running[rows] = True
        self._started[rows] = True
        self._pending_reset[rows] = False
        self._obs[rows] = observations(tasks, self.config.task)
        if self.render_mode is not None:
            for k, i in enumerate(rows):
                self._shown[int(i)] = (tasks, k, None, None, k)
        self._forget_batches()
        return _reset_arrays(tasks)

    def _forget_batches(self) -> None:
        """Drop the task batches no sub-env runs an episode of any more."""
        used = np.unique(self._batch[self._batch >= 0])
        if used.size == len(self._batches):
            return
        remap = np.full(len(self._batches), -1, dtype=np.intp)
        remap[used] = np.arange(used.size)
        self._batches = [self._batches[int(b)] for b in used]
        self._batch = np.where(self._batch >= 0, remap[np.maximum(self._batch, 0)], -1)

    def _strike(
        self, rows: NDArray[np.intp], actions: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.float64], dict[str, NDArray[Any]]]:
        """Score the running episodes of the sub-envs ``rows`` with their actions.

        Returns (rows in the order scored, their rewards, their step-info arrays); the balls
        of one draw are struck in one batched call.
        """
        parts: list[tuple[NDArray[np.intp], dict[str, NDArray[Any]]]] = []
        rewards = []
        for b in np.unique(self._batch[rows]):
            sub_rows = rows[self._batch[rows] == b]
            tasks = self._batches[int(b)]
            local = self._local[sub_rows]
            if local.size != len(tasks) or np.any(local != np.arange(len(tasks))):
                tasks = tasks.select(local)
            command = action_to_command(actions[sub_rows], tasks, self.config, self.params)
            result = play(tasks, command, self.params)
            parts.append((sub_rows, _step_arrays(result)))
            rewards.append(result.reward)
            if self.render_mode is not None:
                for k, i in enumerate(sub_rows):
                    self._shown[int(i)] = (tasks, k, command, result, k)
        self._running[rows] = False
        self._batch[rows] = -1
        self._forget_batches()
        order, arrays = _concat(parts)
        return order, np.concatenate(rewards), arrays

    # ---------------------------------------------------------------------------------------
    # The Gymnasium API
    # ---------------------------------------------------------------------------------------

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Draw new balls; ``seed`` s seeds sub-env i with s + i (a list: one per sub-env).

        ``options={"reset_mask": mask}`` ((N,) bool array) resets only the masked sub-envs
        (their seeds are taken from ``seed`` as above); other options are ignored. Returns
        every sub-env's current observation, and the reset info of those reset.
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed list has {len(seeds)} entries for {n} envs")
        mask = np.ones(n, dtype=bool)
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be an ({n},) bool array with a True value, "
                    f"got {options['reset_mask']!r}"
                )
        rows = np.flatnonzero(mask)
        for i in rows:
            s = seeds[int(i)]
            if s is not None or self._rngs[int(i)] is None:
                self._rngs[int(i)], _ = seeding.np_random(s)
        infos = _scatter(self._draw(rows), rows, n)
        return self._obs.copy(), infos

    def step(
        self, actions: ArrayLike
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict
    ]:
        """Strike the running balls (the autoreset mode says what else happens)."""
        n = self.num_envs
        a = np.asarray(actions, dtype=np.float64).reshape(n, -1)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = self._pending_reset.copy()
        else:
            resetting = np.zeros(n, dtype=bool)
        idle = ~self._running & ~resetting
        if idle.any():
            hint = "call reset() before step()"
            if self.autoreset_mode == AutoresetMode.DISABLED and self._started[idle].all():
                hint = "their episodes ended: reset them (options={'reset_mask': mask})"
            raise RuntimeError(f"sub-envs {np.flatnonzero(idle).tolist()} run no episode: {hint}")
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        final_obs = self._obs.copy()
        struck = np.flatnonzero(~resetting)
        infos: dict[str, Any] = {}
        if struck.size:
            order, reward, step_arrays = self._strike(struck, a)
            rewards[order] = reward
            terminated[order] = True
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                infos["final_info"] = _scatter(step_arrays, order, n)
                infos["_final_info"] = terminated.copy()
                infos["final_obs"] = _object_rows(final_obs, order, n)
                infos["_final_obs"] = terminated.copy()
                infos.update(_scatter(self._draw(order), order, n))
            else:
                infos.update(_scatter(step_arrays, order, n))
        rows = np.flatnonzero(resetting)
        if rows.size:
            infos.update(_scatter(self._draw(rows), rows, n))
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._pending_reset = terminated.copy()
        return self._obs.copy(), rewards, terminated, np.zeros(n, dtype=bool), infos

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """``"rgb_array"``: one (480, 640, 3) uint8 picture per sub-env of what it holds (its
        last episode drawn or struck, as :class:`SyncVectorEnv` renders its sub-envs); None
        without a render mode."""
        if self.render_mode != "rgb_array":
            return None
        frames = []
        for shown in self._shown:
            scene = None
            if shown is not None:
                tasks, i, command, result, j = shown
                scene = episode_scene(tasks, i, self.params, command, result, j)
            frames.append(render_rgb(scene))
        return tuple(frames)


def _autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """An AutoresetMode from itself, its value (``"NextStep"``) or its name (``"next_step"``)."""
    if isinstance(mode, AutoresetMode):
        return mode
    if isinstance(mode, str):
        for m in AutoresetMode:
            if mode in (m.value, m.name, m.name.lower()):
                return m
    names = ", ".join(m.name.lower() for m in AutoresetMode)
    raise ValueError(f"autoreset_mode must be an AutoresetMode or one of {names}; got {mode!r}")


def _object_rows(obs: NDArray[np.float32], rows: NDArray[np.intp], n: int) -> NDArray[Any]:
    """An (n,) object array holding copies of ``obs[i]`` at ``rows`` (None elsewhere)."""
    out = np.full(n, None, dtype=object)
    for i in rows:
        out[int(i)] = obs[int(i)].copy()
    return out
