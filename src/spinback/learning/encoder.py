"""The trajectory encoder: an LSTM over the observed positions, pre-trained to predict the ball
at the hitting plane (§III-B of the paper).

The LSTM (3 → 50) reads the K = 20 observed positions; its final hidden state h (50-d) is the
agent's state. A dense head maps h to the hitting-plane state: x, z (y is the plane), velocity
and time since the serve. Pre-training is supervised regression on balls of the group being
trained (same noise) against their true :class:`~spinback.control.types.HitState`; its spin is
never used (the paper learns spin only from rewards).

Input normalisation lives in one place, :func:`normalise_positions`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn

from spinback.control.types import HitState
from spinback.learning.nets import mlp
from spinback.learning.prior import FEATURE_NAMES, INPUT_CHANNELS, PhysicsPrior

__all__ = [
    "POSITION_REFERENCE",
    "POSITION_SCALE",
    "VELOCITY_SCALE",
    "EncoderErrors",
    "PhysicsEncoder",
    "TrajectoryEncoder",
    "encoder_errors",
    "fill_dropped",
    "hit_errors",
    "hit_targets",
    "normalise_positions",
    "pretrain_encoder",
    "residual_targets",
]

FloatArray = NDArray[np.float64]

#: m, a fixed point near the serving end (world frame): positions are taken relative to it.
POSITION_REFERENCE = np.array([0.0, -1.0, 0.25])
#: m, divides the first position so that each coordinate is O(1) over the launch region.
POSITION_SCALE = np.array([0.5, 0.5, 0.25])
#: m/s, divides the frame-to-frame velocities so that each is O(1) over the serves.
VELOCITY_SCALE = np.array([2.0, 6.0, 2.0])

#: Columns of the head's output: hitting-plane x, z (m), v (m/s), t (s).
_TARGETS = ("x", "z", "vx", "vy", "vz", "t")


def fill_dropped(positions: ArrayLike) -> FloatArray:
    """Replace dropped frames (NaN rows) by linear interpolation in time between valid frames.

    Frames before the first or after the last valid one are extrapolated along the line through
    the two nearest valid frames.

    Args:
        positions: (N, K, 3) m; a row with any NaN counts as dropped.

    Returns:
        (N, K, 3) m, finite.

    Raises:
        ValueError: bad shape, an infinite value, or a ball with fewer than two valid frames.
    """
    pos = np.array(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise ValueError(f"positions must be (N, K, 3), got shape {pos.shape}")
    if np.isinf(pos).any():
        raise ValueError("positions must not contain inf")
    # numpy's stubs type any(axis=...) as a scalar or an array; of (N, K, 3) it is (N, K).
    valid = cast(NDArray[np.bool_], ~np.isnan(pos).any(axis=2))
    if valid.all():
        return pos
    n, k, _ = pos.shape
    n_valid = valid.sum(axis=1)
    if (n_valid < 2).any():
        i = int(np.flatnonzero(n_valid < 2)[0])
        raise ValueError(f"ball {i} has {int(n_valid[i])} valid frame(s); at least 2 are needed")
    idx = np.broadcast_to(np.arange(k), (n, k))
    prev = np.maximum.accumulate(np.where(valid, idx, -1), axis=1)
    nxt = np.minimum.accumulate(np.where(valid, idx, k)[:, ::-1], axis=1)[:, ::-1]
    # Sorted valid frame indices per ball (invalid ones pushed to the end) give the two first
    # and two last valid frames for the extrapolated ends.
    order = np.sort(np.where(valid, idx, k), axis=1)
    first, second = order[:, 0], order[:, 1]
    last = k - 1 - np.argmax(valid[:, ::-1], axis=1)
    before_last = prev[np.arange(n), np.maximum(last - 1, 0)]
    lo = np.where(prev < 0, first[:, None], np.where(nxt >= k, before_last[:, None], prev))
    hi = np.where(prev < 0, second[:, None], np.where(nxt >= k, last[:, None], nxt))
    rows = np.arange(n)[:, None]
    p_lo, p_hi = pos[rows, lo], pos[rows, hi]
    span = np.where(hi > lo, hi - lo, 1)
    frac = ((idx - lo) / span)[..., None]
    filled = p_lo + frac * (p_hi - p_lo)
    return np.where(valid[..., None], pos, filled)


def normalise_positions(positions: ArrayLike, obs_dt: float) -> NDArray[np.float32]:
    """The LSTM's input: the one place where observations are scaled (a fixed affine map).

    Dropped frames are first filled (:func:`fill_dropped`). Step 0 carries the first position,
    (p₀ − :data:`POSITION_REFERENCE`) / :data:`POSITION_SCALE`; step k ≥ 1 carries the
    frame-to-frame velocity (p_k − p_{k−1}) / (obs_dt · :data:`VELOCITY_SCALE`). Both are O(1).
    The map is linear in the positions (so it loses nothing), but it hands the LSTM the
    velocities directly, which it otherwise has to learn to difference (several times the
    hitting-plane error after the same pre-training).

    Args:
        positions: (N, K, 3) m, observed positions (NaN rows = dropped frames).
        obs_dt: s, time between frames.

    Returns:
        (N, K, 3) float32.
    """
    if not (np.isfinite(obs_dt) and obs_dt > 0):
        raise ValueError(f"obs_dt must be positive, got {obs_dt!r}")
    pos = fill_dropped(positions)
    out = np.empty_like(pos)
    out[:, :1] = (pos[:, :1] - POSITION_REFERENCE) / POSITION_SCALE
    out[:, 1:] = np.diff(pos, axis=1) / (obs_dt * VELOCITY_SCALE)
    return out.astype(np.float32)


def hit_targets(hit: HitState) -> FloatArray:
    """The regression targets of a batch of true hitting-plane states, (N, 6): x, z, v, t."""
    return np.column_stack([hit.p[:, 0], hit.p[:, 2], hit.v, hit.t])


class TrajectoryEncoder(nn.Module):
    """LSTM over normalised observations → 50-d state, and a head → hitting-plane state.

    The head's outputs are standardised: ``target_mean`` and ``target_std`` (buffers, set from
    the pre-training data by :func:`pretrain_encoder`) map them to SI units. ``outputs`` is
    the head's width: 6 for the hitting-plane state (:func:`hit_targets`), another width for
    another target (the first bounce of :mod:`spinback.learning.bounce`).
    """

    target_mean: torch.Tensor
    target_std: torch.Tensor

    def __init__(
        self,
        hidden: int = 50,
        head_hidden: tuple[int, ...] = (64, 64),
        outputs: int = len(_TARGETS),
        inputs: int = 3,
    ) -> None:
        super().__init__()
        if outputs < 1 or inputs < 1:
            raise ValueError(f"outputs and inputs must be positive, got {outputs!r}, {inputs!r}")
        self.lstm = nn.LSTM(input_size=inputs, hidden_size=hidden, batch_first=True)
        self.head = mlp([hidden, *head_hidden, outputs], activation=nn.Tanh)
        self.register_buffer("target_mean", torch.zeros(outputs))
        self.register_buffer("target_std", torch.ones(outputs))

    @property
    def state_size(self) -> int:
        """Size of the agent's state (the LSTM's hidden size)."""
        return int(self.lstm.hidden_size)

    def state(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Final LSTM hidden state, (N, hidden), of normalised inputs x (N, K, inputs).

        ``lengths`` (N,) int: read only each sequence's first frames (a padded batch of
        windows of different lengths); None reads all K.
        """
        if lengths is None or bool((lengths == x.shape[1]).all()):
            _, (h, _) = self.lstm(x)
        else:
            packed = nn.utils.rnn.pack_padded_sequence(
                x, lengths.cpu(), batch_first=True, enforce_sorted=False
            )
            _, (h, _) = self.lstm(packed)  # h comes back in the batch's own order
        return h[-1]

    def forward(
        self, x: torch.Tensor, lengths: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(state (N, hidden), standardised prediction (N, outputs)) of inputs (N, K, inputs)."""
        h = self.state(x, lengths)
        return h, self.head(h)

    def to_si(self, prediction: torch.Tensor) -> torch.Tensor:
        """Standardised head output → the targets' units (hitting plane: x, z m, v m/s, t s)."""
        return prediction * self.target_std + self.target_mean

    @torch.no_grad()
    def predict(self, x: NDArray[np.float32]) -> FloatArray:
        """The head's prediction in the targets' units, (N, outputs), of normalised inputs."""
        return self.to_si(self(torch.from_numpy(x))[1]).double().numpy()

    @torch.no_grad()
    def encode(self, x: NDArray[np.float32], y_hit: float) -> tuple[torch.Tensor, HitState]:
        """The agent's state and the predicted hitting-plane state of normalised inputs.

        Args:
            x: (N, K, 3) from :func:`normalise_positions`.
            y_hit: m, the hitting plane (the predicted position's y).

        Returns:
            (state (N, hidden) float32 tensor, HitState with p (N, 3), v, t; w is zero).
        """
        h, pred = self(torch.from_numpy(x))
        si = self.to_si(pred).double().numpy()
        n = si.shape[0]
        p = np.column_stack([si[:, 0], np.full(n, float(y_hit)), si[:, 1]])
        return h, HitState(t=si[:, 5].copy(), p=p, v=si[:, 2:5].copy(), w=np.zeros((n, 3)))


class PhysicsEncoder(TrajectoryEncoder):
    """The physics-informed encoder: an LSTM over the fit's residuals, a head → the fit's error.

    It reads :attr:`PhysicsPrior.inputs <spinback.learning.prior.PhysicsPrior>` (per frame:
    the fit's residual in noise units, validity, time) and predicts the error of the fit's
    hit-plane state (x, z, v, t; standardised by ``target_mean`` / ``target_std``). The
    agent's state is the LSTM's state followed by the fit's standardised features
    (:data:`~spinback.learning.prior.FEATURE_NAMES`), so the actor sees what the fit found
    and how sure it is.

    ``frames``: the LSTM reads each ball's last this many frames (the paper's window: all 20;
    a streaming window's earlier frames are summarised by the fit).

    Buffers (set by the pre-training): ``feature_mean`` / ``feature_std`` standardise the
    features; ``residual_gate`` (6,) is 1 where the head's correction lowered the held-out
    error of that component and 0 where the fit's own value is kept.
    """

    feature_mean: torch.Tensor
    feature_std: torch.Tensor
    residual_gate: torch.Tensor

    def __init__(
        self, hidden: int = 50, head_hidden: tuple[int, ...] = (64, 64), frames: int = 20
    ) -> None:
        super().__init__(hidden, head_hidden, outputs=len(_TARGETS), inputs=INPUT_CHANNELS)
        if frames < 1:
            raise ValueError(f"frames must be positive, got {frames!r}")
        self.frames = int(frames)
        n_features = len(FEATURE_NAMES)
        self.register_buffer("feature_mean", torch.zeros(n_features))
        self.register_buffer("feature_std", torch.ones(n_features))
        self.register_buffer("residual_gate", torch.ones(len(_TARGETS)))

    @property
    def state_size(self) -> int:
        """Size of the agent's state: the LSTM's hidden size plus the fit's features."""
        return int(self.lstm.hidden_size) + len(FEATURE_NAMES)

    def set_feature_scale(self, features: FloatArray) -> None:
        """Standardise the features by their mean and std over ``features`` (N, F)."""
        std = features.std(axis=0)
        self.feature_mean.copy_(torch.from_numpy(features.mean(axis=0)).float())
        self.feature_std.copy_(torch.from_numpy(np.where(std > 0, std, 1.0)).float())

    def agent_state(self, h: torch.Tensor, features: FloatArray) -> torch.Tensor:
        """The agent's state (N, state_size): the LSTM state h and the standardised features,
        clipped to ±5 standard deviations (a failed fit's features are far out)."""
        f = (torch.from_numpy(features).float() - self.feature_mean) / self.feature_std
        return torch.cat([h, f.clamp(-5.0, 5.0)], dim=1)

    @torch.no_grad()
    def predicted_error(self, prior: PhysicsPrior) -> tuple[torch.Tensor, FloatArray]:
        """(LSTM state (N, hidden), the head's predicted error of the fit's hit state (N, 6)
        in SI units, before the gate)."""
        h = self.state(torch.from_numpy(prior.inputs), torch.from_numpy(prior.lengths))
        return h, self.to_si(self.head(h)).double().numpy()

    @torch.no_grad()
    def encode_prior(self, prior: PhysicsPrior, y_hit: float) -> tuple[torch.Tensor, HitState]:
        """The agent's states and the corrected hit-plane estimate of N fitted balls.

        Args:
            prior: the balls' physics prior.
            y_hit: m, the hitting plane.

        Returns:
            (state (N, state_size) float32, HitState: the fit's state plus the gated
            correction where the fit is usable, its spin the fit's).
        """
        h, correction = self.predicted_error(prior)
        correction = correction * self.residual_gate.double().numpy()
        correction[~prior.usable] = 0.0
        est = hit_targets(prior.hit) + correction
        n = est.shape[0]
        p = np.column_stack([est[:, 0], np.full(n, float(y_hit)), est[:, 1]])
        hit = HitState(t=est[:, 5].copy(), p=p, v=est[:, 2:5].copy(), w=prior.hit.w.copy())
        return self.agent_state(h, prior.features), hit


def residual_targets(prior: PhysicsPrior, truth: HitState) -> FloatArray:
    """The physics encoder's targets: true minus fitted hit-plane state, (N, 6) SI units."""
    return hit_targets(truth) - hit_targets(prior.hit)


@dataclass(frozen=True)
class EncoderErrors:
    """Held-out hitting-plane prediction errors of the encoder.

    Attributes:
        position_mean, position_p95: m, ‖(Δx, Δz)‖ of the hit point.
        velocity_mean, velocity_p95: m/s, ‖Δv‖.
        time_mean: s, mean |Δt|.
        n: number of held-out balls.
    """

    position_mean: float
    position_p95: float
    velocity_mean: float
    velocity_p95: float
    time_mean: float
    n: int

    def to_dict(self) -> dict[str, float | int]:
        """JSON-ready."""
        return dict(self.__dict__)


def encoder_errors(
    encoder: TrajectoryEncoder, x: NDArray[np.float32], hit: HitState
) -> EncoderErrors:
    """The encoder's errors on normalised inputs ``x`` against the true states ``hit``."""
    _, est = encoder.encode(x, float(hit.p[0, 1]) if len(hit) else 0.0)
    return hit_errors(est, hit)


def hit_errors(est: HitState, hit: HitState) -> EncoderErrors:
    """The errors of hitting-plane estimates ``est`` against the true states ``hit``."""
    dp = np.hypot(est.p[:, 0] - hit.p[:, 0], est.p[:, 2] - hit.p[:, 2])
    dv = np.linalg.norm(est.v - hit.v, axis=1)
    return EncoderErrors(
        position_mean=float(dp.mean()),
        position_p95=float(np.percentile(dp, 95)),
        velocity_mean=float(dv.mean()),
        velocity_p95=float(np.percentile(dv, 95)),
        time_mean=float(np.abs(est.t - hit.t).mean()),
        n=len(hit),
    )


def pretrain_encoder(
    encoder: TrajectoryEncoder,
    x: NDArray[np.float32],
    targets: FloatArray,
    *,
    steps: int,
    head_steps: int,
    batch: int,
    lr: float,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
    resume: dict[str, Any] | None = None,
    save: Callable[[dict[str, Any]], None] | None = None,
    save_every_s: float = 5.0,
    lengths: NDArray[np.int64] | None = None,
) -> list[float]:
    """Supervised pre-training: MSE of the standardised hitting-plane state.

    Two phases, both Adam with a one-cycle learning-rate schedule peaking at ``lr``:
    ``steps`` joint steps of LSTM and head, then ``head_steps`` of the head alone on the frozen
    LSTM's states, which are computed once (an LSTM step costs ~10× a head step).

    **Resuming.** With ``save``, the whole state of the pre-training (weights, optimiser and
    schedule, the generator, the losses, the step) is handed to ``save`` between steps, at
    most every ``save_every_s`` seconds and at the end of the first phase; passing the last
    such state back as ``resume`` (with the same data and settings) continues from it and
    ends with the same weights, bit for bit, as an uninterrupted call.

    Args:
        encoder: the module, trained in place (its target buffers are set here).
        x: (N, K, 3) normalised inputs.
        targets: (N, outputs) in SI units, e.g. (N, 6) from :func:`hit_targets`.
        lengths: (N,) int, frames of each sequence to read (None: all).
        steps: joint steps.
        head_steps: head-only steps.
        batch: minibatch size.
        lr: peak learning rate.
        rng: draws the minibatches (its state is restored from ``resume``).
        progress: called with (step done, total steps).
        resume: a state handed to ``save`` by an earlier, interrupted call.
        save: receives the resumable state (tensors, numbers and strings only).
        save_every_s: s, the least wall time between two calls of ``save``.

    Returns:
        The training loss after each step.

    Raises:
        ValueError: ``resume`` is not a state of this pre-training.
    """
    mean = targets.mean(axis=0)
    std = targets.std(axis=0)
    std = np.where(std > 0, std, 1.0)
    encoder.target_mean.copy_(torch.from_numpy(mean).float())
    encoder.target_std.copy_(torch.from_numpy(std).float())
    xt = torch.from_numpy(np.ascontiguousarray(x))
    yt = torch.from_numpy((targets - mean) / std).float()
    lt = None if lengths is None else torch.from_numpy(np.asarray(lengths, dtype=np.int64))

    def lengths_of(i: torch.Tensor) -> torch.Tensor | None:
        return None if lt is None else lt[i]

    n = xt.shape[0]
    total = steps + head_steps
    losses: list[float] = []
    start_phase, start_step = 0, 0
    if resume is not None:
        start_phase, start_step = _restore(encoder, resume, rng, losses, (steps, head_steps))
    last_save = time.monotonic()

    def run(
        phase: int,
        params: list[nn.Parameter],
        n_steps: int,
        loss_of: Callable[[torch.Tensor], torch.Tensor],
    ) -> None:
        nonlocal last_save
        if n_steps == 0 or phase < start_phase:
            return
        opt = torch.optim.Adam(params, lr=lr, fused=True)
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=n_steps)
        first = 0
        if resume is not None and phase == start_phase and start_step > 0:
            opt.load_state_dict(resume["optimizer"])
            sched.load_state_dict(json.loads(resume["schedule"]))
            first = start_step

        def snapshot(done: int) -> dict[str, Any]:
            return {
                "format": _PRETRAIN_FORMAT,
                "phase": phase,
                "step": done,
                "steps": [steps, head_steps],
                "encoder": encoder.state_dict(),
                "optimizer": opt.state_dict(),
                "schedule": json.dumps(sched.state_dict()),
                "rng": json.dumps(rng.bit_generator.state),
                "losses": torch.tensor(losses, dtype=torch.float64),
            }

        for done in range(first, n_steps):
            idx = torch.from_numpy(rng.integers(0, n, batch))
            loss = loss_of(idx)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            losses.append(float(loss.detach()))
            if progress is not None:
                progress(len(losses), total)
            if save is not None and (
                done + 1 == n_steps or time.monotonic() - last_save >= save_every_s
            ):
                save(snapshot(done + 1))
                last_save = time.monotonic()

    encoder.train()
    run(
        0,
        list(encoder.parameters()),
        steps,
        lambda i: ((encoder(xt[i], lengths_of(i))[1] - yt[i]) ** 2).mean(),
    )
    if head_steps:
        with torch.no_grad():
            chunks = [torch.arange(k, min(k + 8192, n)) for k in range(0, n, 8192)]
            h = torch.cat([encoder.state(xt[c], lengths_of(c)) for c in chunks])
        run(
            1,
            list(encoder.head.parameters()),
            head_steps,
            lambda i: ((encoder.head(h[i]) - yt[i]) ** 2).mean(),
        )
    encoder.eval()
    return losses


_PRETRAIN_FORMAT = "pretrain-1"


def _restore(
    encoder: TrajectoryEncoder,
    state: dict[str, Any],
    rng: np.random.Generator,
    losses: list[float],
    steps: tuple[int, int],
) -> tuple[int, int]:
    """Load a saved pre-training state; (phase, step done in it)."""
    try:
        if state.get("format") != _PRETRAIN_FORMAT or list(state["steps"]) != list(steps):
            raise ValueError("another pre-training's state")
        phase, step = int(state["phase"]), int(state["step"])
        if phase not in (0, 1) or not 0 <= step <= steps[phase]:
            raise ValueError(f"step {step} of phase {phase} is out of range")
        encoder.load_state_dict(state["encoder"])
        rng.bit_generator.state = json.loads(state["rng"])
        losses.extend(float(v) for v in state["losses"].tolist())
    except (KeyError, TypeError, RuntimeError, AttributeError) as exc:
        raise ValueError(f"not a resumable pre-training state ({exc})") from exc
    if step == steps[phase]:  # a phase that had just ended: start the next one afresh
        return phase + 1, 0
    return phase, step
