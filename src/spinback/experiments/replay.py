"""Recorded balls through the stroke controller, frame by frame, as a robot would see them: every
recording of a set at one lead (with the controller's latencies), and the error against lead.

One recording's replay, its evaluation frame and its score are
:mod:`spinback.calibrate.lead`'s (re-exported here).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from spinback.calibrate.lead import (
    RECORDED_NOISE,
    RECORDED_WINDOW,
    Latency,
    ReplayRecord,
    evaluation_frame,
    recorded_fit_config,
    recording_name,
    replay_one,
)
from spinback.control.estimate import RECORDED_SPIN_RANGE
from spinback.data import Trajectory
from spinback.physics import BallParams

__all__ = [
    "LEADS",
    "RECORDED_NOISE",
    "RECORDED_SPIN_RANGE",
    "RECORDED_WINDOW",
    "Latency",
    "ReplayRecord",
    "ReplayReport",
    "evaluation_frame",
    "recorded_fit_config",
    "recording_name",
    "replay",
    "replay_one",
]

#: s, the leads of the lead curve.
LEADS = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)


@dataclass(frozen=True)
class ReplayReport:
    """What :func:`replay` measured.

    Attributes:
        lead_s: s, the lead of ``recordings``.
        recordings: one record per recording at ``lead_s``.
        curve: lead → data set → (median, p95 error in m or None, scored recordings), over
            :data:`LEADS` (and ``lead_s``).
        latency: the controller's update and decision wall times at ``lead_s``.
        settings: the controller's settings that the replay chose.
    """

    lead_s: float
    recordings: tuple[ReplayRecord, ...]
    curve: dict[float, dict[str, tuple[float | None, float | None, int]]]
    latency: Latency
    settings: dict[str, Any]

    def summary(self, dataset: str | None = None) -> dict[str, Any]:
        """Median and p95 error (m) at ``lead_s`` over all recordings or one data set."""
        rows = [r for r in self.recordings if dataset is None or r.dataset == dataset]
        errors = np.array([r.error_m for r in rows if r.error_m is not None])
        return {
            "median_error_m": float(np.median(errors)) if errors.size else None,
            "p95_error_m": float(np.percentile(errors, 95)) if errors.size else None,
            "recordings": len(rows),
            "decided": int(errors.size),
        }

    def to_dict(self) -> dict[str, Any]:
        """The ``spinback replay --json`` object."""
        datasets = sorted({r.dataset for r in self.recordings})
        return {
            "lead_s": self.lead_s,
            "recordings": [r.to_dict() for r in self.recordings],
            "summary": {**self.summary(), "by_dataset": {d: self.summary(d) for d in datasets}},
            "lead_curve": [
                {
                    "lead_s": lead,
                    "by_dataset": {
                        d: {"median_error_m": m, "p95_error_m": p, "n": n}
                        for d, (m, p, n) in per.items()
                    },
                }
                for lead, per in sorted(self.curve.items())
            ],
            "latency": self.latency.summary(),
            "settings": self.settings,
        }


def replay(
    datasets: Mapping[str, Sequence[Trajectory]],
    params: BallParams,
    *,
    lead: float = 0.15,
    leads: Sequence[float] = LEADS,
    noise: float = RECORDED_NOISE,
    spin_range: float = RECORDED_SPIN_RANGE,
    window: float | None = RECORDED_WINDOW,
) -> ReplayReport:
    """Replay every recording at ``lead`` (with latencies) and at each of ``leads``.

    Args:
        datasets: name → recordings (world frame), e.g. from
            :func:`spinback.calibrate.load_datasets`.
        params: the ball parameters (calibrated on other recordings than these).
        lead: s, the lead of the per-recording records.
        leads: s, the leads of the curve.
        noise: m, σ of one position sample.
        spin_range: rad/s, W of the spin prior.
        window: s, the controller's sliding window (None: every frame).

    Returns:
        The report.
    """
    if not (math.isfinite(lead) and lead >= 0):
        raise ValueError(f"lead must be seconds >= 0, got {lead!r}")
    latency = Latency()
    records: list[ReplayRecord] = []
    curve: dict[float, dict[str, tuple[float | None, float | None, int]]] = {}
    for value in sorted({float(lead), *(float(x) for x in leads)}):
        for name, trajectories in datasets.items():
            scored = []
            for tr in trajectories:
                rec = replay_one(
                    tr,
                    params,
                    lead=value,
                    noise=noise,
                    spin_range=spin_range,
                    window=window,
                    dataset=name,
                    latency=latency if value == lead else None,
                )
                if value == lead:
                    records.append(rec)
                scored.append(rec.error_m)
            errors = np.array([e for e in scored if e is not None])
            curve.setdefault(value, {})[name] = (
                float(np.median(errors)) if errors.size else None,
                float(np.percentile(errors, 95)) if errors.size else None,
                int(errors.size),
            )
    settings = {
        "noise_m": noise,
        "spin_range_rad_s": spin_range,
        "window_s": window,
        "table": "net-free",
    }
    return ReplayReport(float(lead), tuple(records), curve, latency, settings)
