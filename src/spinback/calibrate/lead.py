"""A recorded ball predicted ``lead`` seconds ahead by the stroke controller, frame by frame.

For each recording the controller (:class:`~spinback.control.controller.StrokeController`)
gets every sample at its own time stamp. Its hitting plane is put through the recording's
**evaluation frame**: the last frame of free flight after the first table bounce when there is
one (before any second contact), else the last frame. The controller decides by its own
estimate of when the ball gets there, ``lead`` seconds before; the score is the distance
between the position its decision predicts for the evaluation frame's time and the position
recorded there. The decision is made from the frames up to the decision frame only: nothing
later reaches the controller before it decides.

Recordings are fitted over the ITTF table without its net (``table="net-free"``: the labs'
nets are not where the model would put them, but their tables end where it does, to the
5-20 cm the lab frames place them, and a ball past the end line falls on instead of bouncing
on a table that is not there), with position noise σ = ``noise`` per axis, a zero-mean spin
prior of σ_ω = ``spin_range``/√3 and the outlier rule of stream-fit. The robot's limits play
no part (a prediction is scored, not a stroke).

This is what ``spinback replay`` scores over a set of recordings
(:mod:`spinback.experiments.replay`) and what ``spinback calibrate --task lead`` chooses a
model by (:func:`spinback.calibrate.select_model`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spinback.control.controller import StrokeController
from spinback.control.estimate import RECORDED_SPIN_RANGE, FitConfig
from spinback.data import Trajectory, find_bounces
from spinback.physics import BallParams

__all__ = [
    "RECORDED_NOISE",
    "RECORDED_WINDOW",
    "Latency",
    "ReplayRecord",
    "evaluation_frame",
    "recorded_fit_config",
    "recording_name",
    "replay_one",
]

#: s, the controller's sliding window for recordings: chosen on the calibration halves of the
#: shipped MPI data at 150 ms lead (0.08-0.5 s tried; every frame since the first gives 21 and
#: 25 mm median there, 0.15 s 6 and 15 mm): a constant-coefficient model holds over short
#: spans of a real flight better than over its whole second.
RECORDED_WINDOW = 0.15
#: m, σ of one recorded position sample of the controller's fit for recordings (its spin prior:
#: :data:`~spinback.control.estimate.RECORDED_SPIN_RANGE`).
RECORDED_NOISE = 0.002


def recording_name(trajectory: Trajectory) -> str:
    """The recording's name: its file's stem, with the record inside the file when the file
    holds several (``mn5008_topspin:originals/3``, ``20190715-171611``)."""
    source = trajectory.source.split("#", 1)[0]
    path, _, member = source.partition(":")
    if member.endswith(".json"):
        return Path(member).stem
    return f"{Path(path).stem}:{member}" if member else Path(path).stem


def evaluation_frame(trajectory: Trajectory, r: float = 0.02) -> int:
    """Index of the recording's evaluation frame (module docstring).

    The first table bounce and any second contact are :func:`~spinback.data.find_bounces`'s
    (a minimum of z near the table, the ball descending before and rising after).
    """
    n = len(trajectory)
    bounces = find_bounces(trajectory.t, trajectory.positions, contact_z=r)
    if not bounces:
        return n - 1
    after = np.flatnonzero(trajectory.t > bounces[0].t)
    if after.size == 0:
        return n - 1
    last = int(after[-1])
    if len(bounces) > 1:
        before_second = np.flatnonzero(trajectory.t < bounces[1].t)
        last = min(last, int(before_second[-1]))
    return last


@dataclass(frozen=True)
class ReplayRecord:
    """One recording through the controller at one lead.

    Attributes:
        name: :func:`recording_name`.
        dataset: the folder of its file.
        label: the recording's class, or None.
        eval_t_s: s, time of the evaluation frame (recording clock).
        decided_t_s: s, time of the frame the controller decided on, or None.
        lead_s: s, eval_t − decided_t (the lead it actually had), or None.
        error_m: m, distance from the predicted to the recorded position at the evaluation
            frame, or None without a decision.
        reason: why there is no decision, or None.
        frames: frames in the fit at the decision (0 without one).
        dropped: detections dropped, by reason.
        error_xyz_m: m, predicted minus recorded position at the evaluation frame (world
            frame, x / y / z), or None without a decision.
    """

    name: str
    dataset: str
    label: str | None
    eval_t_s: float
    decided_t_s: float | None
    lead_s: float | None
    error_m: float | None
    reason: str | None
    frames: int
    dropped: dict[str, int]
    error_xyz_m: tuple[float, float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (the keys of the ``--json`` schema first)."""
        return asdict(self)


@dataclass
class Latency:
    """Wall times of ``update`` calls, s: those that returned a decision and the others."""

    update: list[float] = field(default_factory=list)
    decision: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float | int | None]:
        """Median, p99 and max in µs of both, and their counts."""
        out: dict[str, float | int | None] = {}
        for name, values in (("update", self.update), ("decision", self.decision)):
            x = np.asarray(values) * 1e6
            out[f"{name}_n"] = int(x.size)
            for stat, fn in (("median", np.median), ("p99", _p99), ("max", np.max)):
                out[f"{name}_{stat}_us"] = float(fn(x)) if x.size else None
        return out


def _p99(x: np.ndarray) -> float:
    return float(np.percentile(x, 99))


def recorded_fit_config(
    noise: float = RECORDED_NOISE, spin_range: float = RECORDED_SPIN_RANGE
) -> FitConfig:
    """The controller's trajectory-fit settings for recorded balls (module docstring).

    Args:
        noise: m, σ of one position sample per axis.
        spin_range: rad/s, W of the zero-mean spin prior (σ_ω = W/√3).
    """
    return FitConfig(
        noise_halfwidth=(noise * math.sqrt(3.0),) * 3,  # σ = halfwidth/√3 = noise
        noise_floor=1e-6,
        spin_range=spin_range,
        max_spin=3000.0,
        outlier_sigma=5.0,
    )


def replay_one(
    trajectory: Trajectory,
    params: BallParams,
    *,
    lead: float,
    noise: float = RECORDED_NOISE,
    spin_range: float = RECORDED_SPIN_RANGE,
    window: float | None = RECORDED_WINDOW,
    dataset: str = "",
    latency: Latency | None = None,
) -> ReplayRecord:
    """One recording through a fresh controller at one lead (module docstring).

    Args:
        trajectory: world frame.
        params: the ball parameters of the model (calibrated for the lab).
        lead: s, the decision lead.
        noise: m, σ of one position sample.
        spin_range: rad/s, W of the spin prior (σ_ω = W/√3).
        window: s, the controller's sliding window (None: every frame).
        dataset: a name for the report.
        latency: where to add the wall times of the updates.

    Returns:
        The record.
    """
    k_eval = evaluation_frame(trajectory, params.r)
    t, p = trajectory.t, trajectory.positions
    t_eval, p_eval = float(t[k_eval]), p[k_eval]
    steps = np.diff(t[: k_eval + 1])
    ctl = StrokeController(
        params,
        lead=lead,
        y_hit=float(p_eval[1]),
        table="net-free",
        camera_interval=float(np.median(steps)) if steps.size else 0.01,
        fit=recorded_fit_config(noise, spin_range),
        max_speed=1e6,  # the prediction is scored, not the stroke
        window=window,
    )
    decision = None
    for k in range(k_eval + 1):
        start = time.perf_counter()
        decision = ctl.update(t[k], p[k])
        took = time.perf_counter() - start
        if latency is not None:
            (latency.decision if decision is not None else latency.update).append(took)
        if decision is not None or ctl.status in ("committed", "declined"):
            break
    name = recording_name(trajectory)
    decided_t = None if decision is None else decision.t
    if (
        decision is None
        and ctl.status == "declined"
        and ctl.reason is not None
        and ctl.reason.startswith("cannot be")
    ):
        # The fit was made, only the stroke was not: its prediction is scored all the same.
        decided_t = float(ctl.frames()[0][-1])
    if decided_t is None:
        reason = ctl.reason or (
            "no decision before the evaluation frame"
            if ctl.status == "tracking"
            else f"no decision ({ctl.status})"
        )
        return ReplayRecord(
            name, dataset, trajectory.label, t_eval, None, None, None, reason, 0, ctl.dropped
        )
    predicted = ctl.predict(t_eval)
    error = predicted - p_eval
    return ReplayRecord(
        name=name,
        dataset=dataset,
        label=trajectory.label,
        eval_t_s=t_eval,
        decided_t_s=decided_t,
        lead_s=t_eval - decided_t,
        error_m=float(np.linalg.norm(error)),
        reason=None,
        frames=ctl.frames_used if decision is None else decision.frames,
        dropped=ctl.dropped,
        error_xyz_m=(float(error[0]), float(error[1]), float(error[2])),
    )
