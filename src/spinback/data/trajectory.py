"""One format for recorded balls: :class:`Trajectory` (a time series), :class:`BallStates` (a
batch of single states), and :class:`FrameTransform` (how a lab frame was mapped to the world).

Every array is in spinback's world frame (docs/physics.md §0: origin at the table-surface centre,
z up with the surface at z = 0, robot end line at y = +1.37 m, incoming balls toward +y, every
position a ball centre) once a reader has returned it; the transform that put it there travels
with the data as ``frame``. SI units: s, m, m/s, rad/s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WORLD", "BallStates", "DataError", "FrameTransform", "Trajectory"]

FloatArray = NDArray[np.float64]


class DataError(ValueError):
    """A recorded-data file is malformed; the message names the file and the row or record."""


def _frozen(x: ArrayLike, shape_tail: tuple[int, ...], name: str, n: int | None) -> FloatArray:
    arr = np.array(x, dtype=np.float64, copy=True)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(T" + "".join(f", {s}" for s in shape_tail) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} rows, expected {n}")
    bad = np.flatnonzero(~np.all(np.isfinite(arr.reshape(arr.shape[0], -1)), axis=1))
    if bad.size:
        raise ValueError(f"{name} has a non-finite value in row {int(bad[0])}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class FrameTransform:
    """A rigid map from a lab frame into the world frame: p_world = R p_lab + offset.

    Velocities and spins map with R alone.

    Attributes:
        name: the lab frame ("world" when the data were recorded in the world frame).
        rotation: (3, 3), a proper rotation (det = +1).
        offset: (3,) m.
        uncertainty: (3,) m, 1-σ uncertainty of the offset along world x, y, z (how well the
            data and the stated geometry pin the table down; 0 where the frame is stated).
        notes: how the transform was derived, for reports.
    """

    name: str
    rotation: FloatArray = field(default_factory=lambda: np.eye(3))
    offset: FloatArray = field(default_factory=lambda: np.zeros(3))
    uncertainty: FloatArray = field(default_factory=lambda: np.zeros(3))
    notes: str = ""

    def __post_init__(self) -> None:
        rot = np.array(self.rotation, dtype=np.float64)
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9):
            raise ValueError(f"FrameTransform.rotation must be a 3x3 rotation, got {rot!r}")
        if np.linalg.det(rot) < 0:
            raise ValueError("FrameTransform.rotation must be proper (det = +1)")
        off = np.array(self.offset, dtype=np.float64).reshape(3)
        unc = np.array(self.uncertainty, dtype=np.float64).reshape(3)
        for name, arr in (("offset", off), ("uncertainty", unc)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"FrameTransform.{name} must be finite, got {arr!r}")
            arr.setflags(write=False)
        rot.setflags(write=False)
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "offset", off)
        object.__setattr__(self, "uncertainty", unc)

    def positions(self, p: ArrayLike) -> FloatArray:
        """Map lab positions (..., 3) m into the world frame."""
        return np.asarray(p, dtype=np.float64) @ self.rotation.T + self.offset

    def vectors(self, v: ArrayLike) -> FloatArray:
        """Map lab velocities or spins (..., 3) into the world frame (rotation only)."""
        return np.asarray(v, dtype=np.float64) @ self.rotation.T

    def to_dict(self) -> dict[str, object]:
        """JSON-ready description."""
        return {
            "name": self.name,
            "rotation": self.rotation.tolist(),
            "offset_m": self.offset.tolist(),
            "uncertainty_m": self.uncertainty.tolist(),
            "notes": self.notes,
        }


WORLD = FrameTransform(name="world", notes="recorded in the world frame of docs/physics.md §0")


@dataclass(frozen=True)
class Trajectory:
    """One recorded ball flight (or a segment of one), world frame.

    Attributes:
        t: (T,) s, strictly increasing sample times (relative to the recording's start).
        positions: (T, 3) m, ball centres.
        velocities: (T, 3) m/s as delivered by the tracker (an estimate), or None.
        spin: (3,) rad/s if the recording states one, else None (spin is rarely measured).
        source: where the data came from, e.g. ``"mn5008_topspin.hdf5:originals/3"``.
        frame: the transform that mapped the recording into the world frame.
        label: a class of the recording (e.g. the launcher's spin setting), or None.
        nominal_dt: s, set when the recording has no timestamps and ``t`` was built as
            ``index · nominal_dt`` from the stated sample period (calibration may rescale it).
    """

    t: FloatArray
    positions: FloatArray
    velocities: FloatArray | None = None
    spin: FloatArray | None = None
    source: str = ""
    frame: FrameTransform = WORLD
    label: str | None = None
    nominal_dt: float | None = None

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64, copy=True)
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f"Trajectory.t must be a non-empty (T,) array, got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError(f"Trajectory.t has a non-finite value in row {_first_bad(t)}")
        steps = np.diff(t)
        if np.any(steps <= 0):
            row = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise ValueError(f"Trajectory.t is not strictly increasing at row {row}")
        t.setflags(write=False)
        object.__setattr__(self, "t", t)
        n = t.size
        object.__setattr__(self, "positions", _frozen(self.positions, (3,), "positions", n))
        if self.velocities is not None:
            object.__setattr__(self, "velocities", _frozen(self.velocities, (3,), "velocities", n))
        if self.spin is not None:
            spin = np.array(self.spin, dtype=np.float64).reshape(3)
            if not np.all(np.isfinite(spin)):
                raise ValueError(f"Trajectory.spin must be finite, got {spin!r}")
            spin.setflags(write=False)
            object.__setattr__(self, "spin", spin)
        if self.nominal_dt is not None and not self.nominal_dt > 0:
            raise ValueError(f"Trajectory.nominal_dt must be positive, got {self.nominal_dt!r}")

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """t[-1] − t[0], s."""
        return float(self.t[-1] - self.t[0])

    def rows(self, index: ArrayLike | slice) -> Trajectory:
        """The trajectory restricted to some rows (a slice, boolean mask or integer index)."""
        if isinstance(index, slice):
            idx = np.arange(len(self))[index]
        else:
            idx = np.asarray(index)
            idx = np.flatnonzero(idx) if idx.dtype == bool else idx
        return dataclasses.replace(
            self,
            t=self.t[idx],
            positions=self.positions[idx],
            velocities=None if self.velocities is None else self.velocities[idx],
        )

    def first(self, n: int) -> Trajectory:
        """The first ``n`` samples (all of them if there are fewer)."""
        if n < 1:
            raise ValueError(f"n must be at least 1, got {n!r}")
        return self.rows(slice(0, n))

    def replace(self, **changes: Any) -> Trajectory:
        """A copy with some fields changed (validated like the original)."""
        return dataclasses.replace(self, **changes)


def _first_bad(a: FloatArray) -> int:
    flat = a.reshape(a.shape[0], -1)
    return int(np.flatnonzero(~np.all(np.isfinite(flat), axis=1))[0])


@dataclass(frozen=True)
class BallStates:
    """A batch of single ball states (not time series), world frame.

    Attributes:
        positions: (N, 3) m.
        velocities: (N, 3) m/s.
        spins: (N, 3) rad/s.
        ids: (N,) int64, record ids of the source.
        source: where the data came from.
        frame: the transform that mapped the recording into the world frame.
    """

    positions: FloatArray
    velocities: FloatArray
    spins: FloatArray
    ids: NDArray[np.int64]
    source: str = ""
    frame: FrameTransform = WORLD

    def __post_init__(self) -> None:
        p = _frozen(self.positions, (3,), "positions", None)
        n = p.shape[0]
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "velocities", _frozen(self.velocities, (3,), "velocities", n))
        object.__setattr__(self, "spins", _frozen(self.spins, (3,), "spins", n))
        ids = np.array(self.ids, dtype=np.int64).reshape(-1)
        if ids.size != n:
            raise ValueError(f"ids has {ids.size} entries, expected {n}")
        ids.setflags(write=False)
        object.__setattr__(self, "ids", ids)

    def __len__(self) -> int:
        return int(self.positions.shape[0])
