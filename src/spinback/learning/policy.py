"""The trained learner as a stroke policy: encoder → actor → deploy function → racket command.

:func:`deploy` is the paper's deploy function: the encoder's predicted hitting-plane state
(position, velocity) and the actor's relative spin go through the stroke planner and the
inverse racket solver (:func:`spinback.control.planner.plan_stroke`) to the 5-d racket action
(velocity V_R and the face orientation α, β / normal n). :class:`DrlPolicy` implements the
:class:`~spinback.control.types.Policy` protocol and loads from a run folder of
:func:`spinback.learning.train.train`.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from spinback._util import manifest
from spinback._util.io import atomic_write_bytes
from spinback.control.controller import HeldFitEstimator, OwnFit
from spinback.control.estimate import FitConfig
from spinback.control.planner import plan_stroke
from spinback.control.policies import flag_unusable
from spinback.control.types import (
    HitState,
    PlannerName,
    RacketCommand,
    SolverName,
    StrokeDecision,
    StrokeRequest,
)
from spinback.env.groups import parse_group
from spinback.learning._inference import PolicyNet, paper_hit, physics_hit, physics_hit_held
from spinback.learning.agent import Actor
from spinback.learning.config import EncoderKind, TrainConfig
from spinback.learning.encoder import PhysicsEncoder, TrajectoryEncoder, normalise_positions
from spinback.learning.nets import empty, torch_threads
from spinback.learning.prior import PhysicsPrior, physics_prior, prior_of_fit, spin_of_action
from spinback.physics import BallParams

FloatArray = NDArray[np.float64]

__all__ = [
    "ENCODER_FILE",
    "POLICY_FILE",
    "DrlPolicy",
    "Encoded",
    "SpinMap",
    "deploy",
    "encode_observations",
    "fit_config",
    "load_state",
    "make_encoder",
]

#: Files of a run folder that a policy needs (beside config.json and params.json).
ENCODER_FILE = "encoder.pt"
POLICY_FILE = "policy.pt"


def save_state(path: Path, obj: dict[str, Any]) -> None:
    """Write tensors, numbers and strings with ``torch.save``, atomically (see load_state)."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_state(path: Path) -> dict[str, Any]:
    """A checkpoint-like file written with ``torch.save``: tensors, numbers, strings only."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # a truncated or foreign file
        raise ValueError(f"{path} is not a readable spinback torch file: {exc}") from exc


def deploy(
    hit: HitState,
    spin: ArrayLike,
    target: ArrayLike,
    net_height: ArrayLike,
    params: BallParams,
    *,
    planner: PlannerName = "aerodynamic",
    solver: SolverName = "minnorm",
) -> RacketCommand:
    """The deploy function: a racket command per ball from an estimated state and a spin.

    Args:
        hit: the estimated hitting-plane state (its ``p`` and ``v`` are used).
        spin: (N, 3) rad/s, the actor's relative spin, used as the incoming spin w₀.
        target: (N, 2) m, landing points.
        net_height: (N,) m, net-pass heights.
        params: ball parameters of the planner's model.
        planner: ``"aerodynamic"`` (drag + Magnus; the spin is then a spin estimate) or
            ``"parabolic"`` (the paper's; the relative spin also absorbs the drag).
        solver: ``"minnorm"`` or ``"quadratic"``.

    Returns:
        The racket commands (infeasible ones flagged).
    """
    return plan_stroke(
        hit.p,
        hit.v,
        spin,
        target,
        net_height,
        params,
        planner=planner,
        solver=solver,
    )


def make_encoder(config: TrainConfig) -> TrajectoryEncoder:
    """A fresh (untrained) encoder of the run's kind and sizes."""
    if config.encoder == "physics":
        return PhysicsEncoder(config.lstm_hidden, config.head_hidden, frames=config.n_points)
    return TrajectoryEncoder(config.lstm_hidden, config.head_hidden)


def fit_config(config: TrainConfig) -> FitConfig:
    """The trajectory fit of the physics encoder: the ``fit`` policy's settings for the run's
    group and window (the group's noise and spin range; outliers dropped when streaming)."""
    group = parse_group(config.group)
    return FitConfig.for_window(group.spin_range, group.noise_mm, streaming=config.lead is not None)


#: rad/s, how far a spin may lie from a no-room prior's and still be that prior's (action 0).
_SPIN_MATCH = 1e-3


@dataclass(frozen=True)
class SpinMap:
    """How the actor's a ∈ [−1, 1]³ becomes the spin the deploy function plans with.

    Attributes:
        encoder: ``"paper"``: ω = a · ``spin_bound``; ``"physics"``: ω = ω̂_fit +
            (``residual_sigmas`` · σ̂_ω + ``residual_floor``) ⊙ a.
        spin_bound: rad/s (paper).
        residual_sigmas: posterior standard deviations per unit action (physics).
        residual_floor: rad/s (physics).
    """

    encoder: EncoderKind
    spin_bound: float
    residual_sigmas: float = 3.0
    residual_floor: float = 0.0

    @classmethod
    def of(cls, config: TrainConfig) -> SpinMap:
        """The run's spin map."""
        return cls(config.encoder, config.spin_bound, config.residual_sigmas, config.residual_floor)


@dataclass(frozen=True)
class Encoded:
    """N balls as the agent sees them.

    Attributes:
        states: (N, state_size) float32, the agent's states.
        hit: the estimated hit-plane state (``w``: the fit's spin for the physics encoder,
            zero for the paper's).
        usable: (N,) bool, the estimate can be stroked (always True for the paper's encoder,
            which has no notion of a failed estimate).
        prior: the physics prior (None for the paper's encoder).
    """

    states: torch.Tensor
    hit: HitState
    usable: NDArray[np.bool_]
    prior: PhysicsPrior | None = None

    def spin(self, action: ArrayLike, spin_map: SpinMap) -> NDArray[np.float64]:
        """(N, 3) rad/s, the spin of the actor's actions (N, 3) under ``spin_map``."""
        if self.prior is None:
            return np.asarray(action, dtype=np.float64) * spin_map.spin_bound
        return spin_of_action(self.prior, action, spin_map.residual_sigmas, spin_map.residual_floor)

    def action(self, spin: ArrayLike, spin_map: SpinMap) -> NDArray[np.float64]:
        """(N, 3), the actor's actions that give ``spin`` (N, 3) rad/s: :meth:`spin`'s inverse
        (outside [−1, 1] for a spin the actor cannot give)."""
        spin = np.asarray(spin, dtype=np.float64)
        if self.prior is None:
            return spin / spin_map.spin_bound
        half = spin_map.residual_sigmas * self.prior.spin_std + spin_map.residual_floor
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (spin - self.prior.hit.w) / half
        # Where the actor has no room (a ball whose fit is unusable: σ̂_ω = 0, no floor) every
        # action gives the prior's spin; a spin that equals it up to the fit's own convergence
        # (a refit of the same frames in another batch moves it by ~1e-6 rad/s) is action 0.
        same = np.abs(spin - self.prior.hit.w) <= _SPIN_MATCH
        return np.where(half > 0, a, np.where(same, 0.0, np.inf))


def encode_observations(
    encoder: TrajectoryEncoder,
    positions: ArrayLike,
    obs_dt: float,
    y_hit: float,
    *,
    params: BallParams,
    fit: FitConfig | None,
    times: ArrayLike | None = None,
) -> Encoded:
    """The agent's view of N balls' frames: what training and :class:`DrlPolicy` both use.

    Args:
        encoder: a :class:`TrajectoryEncoder` (the paper's: positions → LSTM) or a
            :class:`PhysicsEncoder` (fit → residuals → LSTM).
        positions: (N, K, 3) m, the observed frames (NaN rows: dropped or unseen).
        obs_dt: s, the frame interval.
        y_hit: m, the hitting plane.
        params: the ball parameters the fit models (physics encoder).
        fit: the fit's settings (physics encoder; ignored by the paper's).
        times: (N, K) s, the frames' stamps of a streaming window (physics encoder).

    Returns:
        The :class:`Encoded` balls.
    """
    if isinstance(encoder, PhysicsEncoder):
        if fit is None:
            raise ValueError("the physics encoder needs the fit's settings (fit=...)")
        prior = physics_prior(
            positions, obs_dt, y_hit, params, fit, times=times, frames=encoder.frames
        )
        states, hit = encoder.encode_prior(prior, y_hit)
        return Encoded(states, hit, prior.usable.copy(), prior)
    if times is not None:
        raise ValueError("the paper's encoder reads the first n_points frames, not a stream")
    states, hit = encoder.encode(normalise_positions(positions, obs_dt), y_hit)
    return Encoded(states, hit, np.ones(len(hit), dtype=bool))


@dataclass(frozen=True, eq=False)
class DrlPolicy:
    """The trained encoder and actor, stroking through :func:`deploy`.

    Attributes:
        encoder: the pre-trained encoder (eval mode): a :class:`TrajectoryEncoder` (the
            paper's) or a :class:`PhysicsEncoder`.
        actor: the trained actor (eval mode).
        spin_bound: rad/s, the paper encoder's actor spin is its tanh output times this.
        y_hit: m, the hitting plane the encoder was trained for.
        obs_dt: s, the observation interval it was trained for.
        n_points: observed positions per ball it was trained for (the paper's window).
        params: the ball parameters the deploy function (and the physics encoder's fit)
            plans with.
        planner: the deploy function's planner.
        solver: the inverse racket solver.
        spin_map: how the actor's output becomes a spin (None: the paper's, ±spin_bound).
        fit: the physics encoder's trajectory-fit settings (None for the paper's encoder).
        lead: s, the streaming window's lead it was trained for (None: the paper's window).
    """

    encoder: TrajectoryEncoder
    actor: Actor
    spin_bound: float
    y_hit: float
    obs_dt: float
    n_points: int
    params: BallParams = field(default_factory=BallParams)
    planner: PlannerName = "aerodynamic"
    solver: SolverName = "minnorm"
    name: str = "drl"
    spin_map: SpinMap | None = None
    fit: FitConfig | None = None
    lead: float | None = None
    # The compiled single-ball path's export of the networks: [tensors, their versions,
    # PolicyNet].
    _exported: list[Any] = field(default_factory=list, init=False, repr=False, compare=False)

    def _check(self, request: StrokeRequest) -> None:
        if self.lead is None:
            k = request.positions.shape[1] if request.positions.ndim == 3 else -1
            if k != self.n_points:
                raise ValueError(
                    f"the policy was trained on {self.n_points} positions per ball, got {k}"
                )
        elif request.lead is None or not math.isclose(request.lead, self.lead, abs_tol=1e-9):
            raise ValueError(
                f"the policy was trained on streaming windows ending {self.lead} s before the "
                f"hit, got a window with lead {request.lead}"
            )
        if not math.isclose(request.obs_dt, self.obs_dt, rel_tol=1e-9):
            raise ValueError(
                f"the policy was trained at obs_dt = {self.obs_dt} s, got {request.obs_dt}"
            )
        if not math.isclose(request.y_hit, self.y_hit, rel_tol=1e-9):
            raise ValueError(
                f"the policy was trained for y_hit = {self.y_hit} m, got {request.y_hit}"
            )

    @property
    def action_spin(self) -> SpinMap:
        """How this policy's actions become spins."""
        return self.spin_map or SpinMap("paper", self.spin_bound)

    def encoded(self, request: StrokeRequest) -> tuple[Encoded, NDArray[np.float64]]:
        """The balls as the agent sees them, and the actor's actions (N, 3) in [−1, 1]."""
        self._check(request)
        # One thread: small batches gain nothing from two, and lose much on shared cores.
        with torch_threads(1), torch.no_grad():
            enc = encode_observations(
                self.encoder,
                request.positions,
                request.obs_dt,
                self.y_hit,
                params=self.params,
                fit=self.fit,
                times=request.times if self.lead is not None else None,
            )
            action = self.actor(enc.states).double().numpy()
        return enc, action

    def estimate(self, request: StrokeRequest) -> tuple[torch.Tensor, HitState]:
        """The agent's states (N, state_size) and the hitting-plane estimate with the actor's
        spin."""
        enc, action = self.encoded(request)
        spin = enc.spin(action, self.action_spin)
        return enc.states, HitState(t=enc.hit.t, p=enc.hit.p, v=enc.hit.v, w=spin)

    def hit_estimate(self, request: StrokeRequest) -> HitState:
        """The hitting-plane estimate with the actor's spin: what :meth:`decide` deploys (a
        real-time caller plans it with its own compiled planner).

        One ball of the paper's encoder goes through the compiled networks
        (:func:`spinback.learning._inference.paper_hit`: float64, no torch; the torch
        networks in float64 to 1e-9); any other request through :meth:`estimate`.
        """
        if (
            len(request) == 1
            and request.times is None
            and not isinstance(self.encoder, PhysicsEncoder)
        ):
            self._check(request)
            net = self._net()
            out = np.empty(10)
            pos = np.ascontiguousarray(request.positions[0], dtype=np.float64)
            if paper_hit(pos, float(request.obs_dt), net.w, net.lay, net.scratch, out):
                return HitState(t=out[0:1], p=out[None, 1:4], v=out[None, 4:7], w=out[None, 7:10])
        return self.estimate(request)[1]

    def hit_estimate_from_fit(self, request: StrokeRequest, fit: OwnFit) -> HitState:
        """:meth:`hit_estimate` of one ball whose frames are already fitted (a real-time
        controller's own compiled fit of the same frames, with this policy's ``fit``
        settings): the physics encoder reads that fit instead of fitting again. The paper's
        encoder has no fit to take and encodes the frames as :meth:`hit_estimate` does.
        """
        if not isinstance(self.encoder, PhysicsEncoder) or self.fit is None:
            return self.hit_estimate(request)
        self._check(request)
        if self.lead is not None and request.times is not None and len(fit.usable) == 1:
            return self._compiled_hit_from_fit(request, fit)
        return self._torch_hit_from_fit(request, fit)

    def _compiled_hit_from_fit(self, request: StrokeRequest, fit: OwnFit) -> HitState:
        """:meth:`hit_estimate_from_fit` of one streaming ball, compiled
        (:mod:`spinback.learning._inference`: the networks in float64, no torch)."""
        net = self._net()
        out = np.empty(10)
        hit = fit.hit
        physics_hit(
            np.ascontiguousarray(request.positions[0], dtype=np.float64),
            np.ascontiguousarray(request.times[0], dtype=np.float64),  # type: ignore[index]
            np.ascontiguousarray(fit.model[0], dtype=np.float64),
            np.concatenate((hit.t[:1], hit.p[0], hit.v[0], hit.w[0])),
            np.ascontiguousarray(fit.hit_std[0, 7:10], dtype=np.float64),
            bool(fit.usable[0]),
            net.w,
            net.lay,
            net.scratch,
            net.rows,
            out,
        )
        return HitState(t=out[0:1], p=out[None, 1:4], v=out[None, 4:7], w=out[None, 7:10])

    def held_fit_estimator(self, request: StrokeRequest) -> HeldFitEstimator | None:
        """The allocation-free form of :meth:`hit_estimate_from_fit` for a real-time
        controller whose requests look like ``request`` (one ball; its frames are not read):
        a function of the controller's own buffers (see
        :class:`~spinback.control.controller.HeldFitPolicy`), or None where this policy has
        none (the paper's encoder, a fixed window) or would refuse such a request."""
        if not isinstance(self.encoder, PhysicsEncoder) or self.fit is None or self.lead is None:
            return None
        try:
            self._check(request)
        except ValueError:
            return None
        self.warm_up()

        def estimate(
            frames: FloatArray,
            held: NDArray[Any],
            n: int,
            model: FloatArray,
            fit_hit: FloatArray,
            hit_cov: FloatArray,
            cov_ok: bool,
            usable: bool,
            out: FloatArray,
        ) -> None:
            net = self._net()
            physics_hit_held(
                frames, held, n, model, fit_hit, hit_cov, cov_ok, usable, net.w, net.lay,
                net.scratch, net.rows, out,
            )  # fmt: skip

        return estimate

    def warm_up(self) -> None:
        """Export the networks and load the compiled one-ball path now (from numba's cache,
        a tenth of a second in a fresh process), so that a real-time controller's first
        decision does not wait for it."""
        net = self._net()
        out = np.zeros(10)
        if isinstance(self.encoder, PhysicsEncoder):
            physics_hit_held(
                np.zeros((1, 4)), np.zeros(1, dtype=bool), 0, np.zeros((1, 3)), np.zeros(10),
                np.zeros((10, 10)), False, False, net.w, net.lay, net.scratch, net.rows, out,
            )  # fmt: skip
        else:
            paper_hit(np.zeros((self.n_points, 3)), self.obs_dt, net.w, net.lay, net.scratch, out)

    def _net(self) -> PolicyNet:
        """The networks exported for :mod:`spinback.learning._inference`; again after any
        in-place change of their weights or buffers (training, ``load_state_dict``), which
        bumps a tensor's version counter."""
        held = self._exported
        if held and tuple(t._version for t in held[0]) == held[1]:
            return held[2]
        tensors = (*self.encoder.parameters(), *self.encoder.buffers(), *self.actor.parameters())
        spin_map = self.action_spin
        if isinstance(self.encoder, PhysicsEncoder):
            assert self.fit is not None
            net = PolicyNet.physics(
                self.encoder,
                self.actor,
                y_hit=self.y_hit,
                sigmas=spin_map.residual_sigmas,
                floor=spin_map.residual_floor,
                sigma=self.fit.position_sigma,
            )
        else:
            net = PolicyNet.paper(
                self.encoder,
                self.actor,
                frames=self.n_points,
                y_hit=self.y_hit,
                spin_bound=spin_map.spin_bound,
            )
        held[:] = [tensors, tuple(t._version for t in tensors), net]
        return net

    def _torch_hit_from_fit(self, request: StrokeRequest, fit: OwnFit) -> HitState:
        """:meth:`hit_estimate_from_fit` in torch (float32), any number of balls."""
        assert isinstance(self.encoder, PhysicsEncoder) and self.fit is not None
        spin_std = fit.hit_std[:, 7:10]
        prior = prior_of_fit(
            request.positions,
            request.obs_dt,
            self.params,
            self.fit,
            fit.hit,
            fit.start,
            spin_std,
            fit.usable,
            times=request.times if self.lead is not None else None,
            frames=self.encoder.frames,
            model=fit.model,
        )
        with torch_threads(1), torch.inference_mode():
            states, hit = self.encoder.encode_prior(prior, self.y_hit)
            action = self.actor(states).double().numpy()
        spin = spin_of_action(
            prior, action, self.action_spin.residual_sigmas, self.action_spin.residual_floor
        )
        return HitState(t=hit.t, p=hit.p, v=hit.v, w=spin)

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        """Encode the observations, ask the actor for the spin, deploy (N balls at once).

        A ball whose physics fit failed (physics encoder) gets an infeasible command, as the
        ``fit`` policy's does.
        """
        return self.deploy_actions(request, *self.encoded(request))

    def deploy_actions(
        self, request: StrokeRequest, enc: Encoded, action: ArrayLike
    ) -> StrokeDecision:
        """The strokes of given actions (N, 3) for encoded balls (:meth:`encoded`): what
        :meth:`decide` does with the actor's own, and an exploring caller with noisy ones."""
        spin = enc.spin(action, self.action_spin)
        hit = HitState(t=enc.hit.t, p=enc.hit.p, v=enc.hit.v, w=spin)
        command = deploy(
            hit,
            spin,
            request.target,
            request.net_height,
            self.params,
            planner=self.planner,
            solver=self.solver,
        )
        command = flag_unusable(command, enc.usable)
        return StrokeDecision(command=command, hit_estimate=hit, spin_estimate=spin.copy())

    @classmethod
    def load(cls, run_dir: str | Path, params: BallParams | None = None) -> DrlPolicy:
        """The policy of a finished run of ``spinback train``.

        Args:
            run_dir: the run folder (config.json, params.json, encoder.pt, policy.pt).
            params: the ball parameters to plan with (default: the run's own params.json).

        Raises:
            ValueError: the folder is not a finished run.
        """
        run_dir = Path(run_dir)
        config_path = run_dir / "config.json"
        policy_path = run_dir / POLICY_FILE
        if not config_path.is_file():
            raise ValueError(f"{run_dir} is not a training run folder (no config.json)")
        if not policy_path.is_file():
            raise ValueError(
                f"{run_dir} holds no finished policy ({POLICY_FILE}); re-run the same "
                "`spinback train` command to resume and finish it"
            )
        manifest.check(run_dir)  # refuses a half-written or mixed folder
        config = TrainConfig.load(config_path)
        if params is None:
            params = _run_params(run_dir)
        saved = load_state(policy_path)
        meta = _policy_meta(policy_path, saved)
        encoder = empty(lambda: make_encoder(config))
        actor = empty(lambda: Actor(encoder.state_size, config.actor_hidden))
        for name, module in (("encoder", encoder), ("actor", actor)):
            try:
                module.load_state_dict(saved[name])
            except (KeyError, TypeError, RuntimeError, AttributeError) as exc:
                raise ValueError(
                    f"{policy_path}: its {name} does not fit the run's config.json "
                    f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
                ) from exc
        return cls(
            encoder=encoder.eval(),
            actor=actor.eval(),
            spin_bound=config.spin_bound,
            y_hit=meta["y_hit"],
            obs_dt=meta["obs_dt"],
            n_points=int(meta["n_points"]),
            params=params,
            planner=config.planner,
            solver=config.solver,
            spin_map=SpinMap.of(config),
            fit=fit_config(config) if config.encoder == "physics" else None,
            lead=config.lead,
        )


def _run_params(run_dir: Path) -> BallParams:
    """The run's own ``params.json``."""
    try:
        return BallParams.load(run_dir / "params.json")
    except OSError as exc:
        raise ValueError(f"{run_dir}: cannot read the run's params.json ({exc})") from exc


def _policy_meta(path: Path, saved: Any) -> dict[str, float]:
    """The checked ``meta`` of a policy file: hitting plane, frame interval, frame count."""
    if not isinstance(saved, dict) or not isinstance(saved.get("meta"), str):
        raise ValueError(f"{path}: no meta string (not a spinback policy file)")
    try:
        meta = json.loads(saved["meta"])
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: its meta is not valid JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its meta must be a JSON object, got {type(meta).__name__}")
    out: dict[str, float] = {}
    for key in ("y_hit", "obs_dt", "n_points"):
        value = meta.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{path}: meta {key} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{path}: meta {key} must be finite, got {value!r}")
        out[key] = float(value)
    if out["obs_dt"] <= 0 or out["n_points"] < 1 or out["n_points"] != int(out["n_points"]):
        raise ValueError(f"{path}: meta obs_dt must be positive and n_points a positive integer")
    return out
