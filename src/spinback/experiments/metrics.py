"""The metrics of the paper's §IV, computed in one place from the typed outcome record.

:func:`summarize` turns one evaluation (N episodes of one policy on one group) into the results
object of docs/architecture.md; :class:`EpisodeErrors` keeps the per-episode arrays that the
histograms of the report (the paper's Figs. 5, 6, 8, 9) are drawn from.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spinback._util.io import atomic_write_bytes
from spinback.physics import Failure

__all__ = [
    "FAILURE_NAMES",
    "RESULTS_SCHEMA_VERSION",
    "WITHIN_RADII",
    "EpisodeErrors",
    "summarize",
]

FloatArray = NDArray[np.float64]

#: The version of the results object's layout (docs/results.md); raised when a key changes
#: meaning or goes away, not when one is added.
RESULTS_SCHEMA_VERSION = 1

#: Failure reasons as they appear in the results JSON.
FAILURE_NAMES = ("net", "long", "wide", "short", "no_hit")


@dataclass(frozen=True)
class EpisodeErrors:
    """Per-episode errors of one evaluation (N episodes).

    Attributes:
        success: (N,) bool, the return cleared the net and landed inside the opponent's half.
        failure: (N,) int8, the :class:`~spinback.physics.Failure` of each return.
        landing_error: (N, 2) m, actual minus desired landing point (meaningful where success).
        net_height_error: (N,) m, actual minus desired net-pass height (where success).
        reward: (N,) the reward of each episode.
        spin_error: (N, 3) rad/s, estimated minus true spin at the hitting plane, or None for a
            policy that estimates no spin.
    """

    success: NDArray[np.bool_]
    failure: NDArray[np.int8]
    landing_error: FloatArray
    net_height_error: FloatArray
    reward: FloatArray
    spin_error: FloatArray | None

    @classmethod
    def concatenate(cls, parts: list[EpisodeErrors]) -> EpisodeErrors:
        """Join the errors of consecutive batches of one evaluation."""
        spin = None
        spins = [p.spin_error for p in parts if p.spin_error is not None]
        if parts and len(spins) == len(parts):
            spin = np.concatenate(spins)
        return cls(
            success=np.concatenate([p.success for p in parts]),
            failure=np.concatenate([p.failure for p in parts]),
            landing_error=np.concatenate([p.landing_error for p in parts]),
            net_height_error=np.concatenate([p.net_height_error for p in parts]),
            reward=np.concatenate([p.reward for p in parts]),
            spin_error=spin,
        )

    def save(self, path: Path) -> None:
        """Write the arrays to an ``.npz`` file, atomically (read back with :meth:`load`)."""
        buf = io.BytesIO()
        # numpy stubs: savez(**kwds) takes a str-keyed dict as if it could name allow_pickle.
        np.savez(buf, **self.to_arrays())  # type: ignore[arg-type]
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: Path) -> EpisodeErrors:
        """Read errors written by :meth:`save` (plain arrays only, no pickle)."""
        with np.load(path, allow_pickle=False) as z:
            return cls(
                success=z["success"],
                failure=z["failure"],
                landing_error=z["landing_error"],
                net_height_error=z["net_height_error"],
                reward=z["reward"],
                spin_error=z["spin_error"] if "spin_error" in z.files else None,
            )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays by name (for ``numpy.savez``); spin_error omitted when None."""
        out = {
            "success": self.success,
            "failure": self.failure,
            "landing_error": self.landing_error,
            "net_height_error": self.net_height_error,
            "reward": self.reward,
        }
        if self.spin_error is not None:
            out["spin_error"] = self.spin_error
        return out


def _floats(x: np.ndarray) -> list[float] | float:
    return [float(v) for v in np.atleast_1d(x)] if np.ndim(x) else float(x)


#: m, the radii of ``landing_within_m``.
WITHIN_RADII = (0.1, 0.2, 0.3)


def summarize(
    errors: EpisodeErrors,
    *,
    policy: str,
    group: str,
    seed: int,
    lead: float | None = None,
    camera_interval: float = 0.008,
) -> dict[str, Any]:
    """The results object of docs/architecture.md for one policy on one group.

    Landing and net-height errors are over the successful returns (actual minus desired);
    ``landing_error_median_m`` is the median distance over them. Over all test balls, a failed
    return counting as a miss (infinitely far): ``landing_error_median_all_m`` (null when over
    half failed) and ``landing_within_m``, the fraction within 0.1, 0.2 and 0.3 m of the
    target. The spin-error std is over every episode where the policy gave a spin estimate.
    With no success the error statistics are null.

    Args:
        errors: the per-episode errors.
        policy: policy name.
        group: group name.
        seed: the evaluation seed.
        lead: s, the streaming window's decision lead (None: the paper's 20 frames).
        camera_interval: s, the camera's frame interval.

    Returns:
        A JSON-ready dict.
    """
    ok = errors.success
    n = int(ok.shape[0])
    landing = errors.landing_error[ok]
    height = errors.net_height_error[ok]
    has = bool(ok.any())
    failures = {
        name: int(np.sum(errors.failure == Failure[name.upper()])) for name in FAILURE_NAMES
    }
    distance = np.where(ok, np.linalg.norm(errors.landing_error, axis=1), np.inf)
    median_all = float(np.median(distance)) if n else None
    within = {f"{r:g}": float(np.mean(distance <= r)) if n else 0.0 for r in WITHIN_RADII}
    spin_std = None
    if errors.spin_error is not None and n > 1:
        spin_std = _floats(np.std(errors.spin_error, axis=0, ddof=1))
    return {
        "schema_version": RESULTS_SCHEMA_VERSION,
        "policy": policy,
        "group": group,
        "episodes": n,
        "seed": int(seed),
        "eta": float(ok.mean()) if n else 0.0,
        "landing_error_mean_m": _floats(landing.mean(axis=0)) if has else None,
        "landing_error_std_m": _floats(landing.std(axis=0, ddof=1)) if ok.sum() > 1 else None,
        "landing_error_median_m": float(np.median(np.linalg.norm(landing, axis=1)))
        if has
        else None,
        "landing_error_median_all_m": median_all
        if median_all is not None and math.isfinite(median_all)
        else None,
        "landing_within_m": within,
        "net_height_error_mean_m": float(height.mean()) if has else None,
        "net_height_error_std_m": float(height.std(ddof=1)) if ok.sum() > 1 else None,
        "spin_error_std_rad_s": spin_std,
        "mean_reward": float(errors.reward.mean()) if n else 0.0,
        "lead_s": None if lead is None else float(lead),
        "camera_interval_s": float(camera_interval),
        "failures": failures,
    }
