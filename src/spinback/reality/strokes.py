"""The stroke log: what a lab writes down for every stroke at the table, and its reward.

This is the file ``spinback finetune --strokes LOG`` reads. One CSV file (UTF-8, comma
separated, one header line, then **one row per stroke**; wide format, K observed frames per row).
Units SI, world frame of docs/physics.md §0 (robot at y = +1.37, incoming balls travel toward +y).
An empty field means "no value"; ``nan`` reads the same. Columns, in this order:

============================  ==========================================================
``stroke``                    integer id of the stroke, unique within the log
``serve``                     text, the serve's kind (e.g. ``topspin``); may be empty.
                              *Optional column.*
``y_hit``                     m, the hitting plane the robot strikes at
``target_x``, ``target_y``    m, the landing point the stroke aimed at
``net_height_set``            m, the ball-centre height H_set it aimed to cross y = 0 at
``feasible``                  ``1`` if the robot swung, ``0`` if the command was refused
``vr_x``, ``vr_y``, ``vr_z``  m/s, the commanded racket velocity V_R at impact
``n_x``, ``n_y``, ``n_z``     the commanded unit normal of the racket face
``spin_x``, ``spin_y``,       rad/s, the ball spin the policy computed the stroke for;
``spin_z``                    empty if it had none. *Optional columns (all three or none).*
``outcome``                   ``success``, ``net``, ``long``, ``wide``, ``short`` or
                              ``no_hit`` (:class:`spinback.physics.Failure`, lower case;
                              ``success`` is ``Failure.NONE``)
``land_x``, ``land_y``        m, the measured first contact of the return with the table
                              plane; empty if it never came down (net, no hit, still flying)
``net_z``                     m, the measured ball-centre height where the return crossed
                              y = 0; empty if it never reached the net plane
``t_00``, ``x_00``,           the K camera frames of the incoming ball, k = 00 … K−1 (two
``y_00``, ``z_00``, …         digits, three past 99): timestamp in s (as the robot stamps it,
                              spaced evenly) and ball-centre position in m; x, y, z all
                              empty for a dropped frame. A streaming window (every frame
                              until the robot decided) has fewer frames for some strokes:
                              their columns past the last frame are all empty (t too)
============================  ==========================================================

Rules a log must satisfy (the reader checks them and names the file, row and line of the first
breach): every column present (the optional ones may be absent); ``stroke``, ``y_hit``, the
targets and ``feasible`` always given; the timestamps given for the first frame and for every
frame up to the stroke's last one (only trailing frames may be padding, with x, y, z empty
too), strictly increasing; a frame's
x, y, z all given or all empty, likewise ``land_x``/``land_y`` and the spin; a swung stroke
(``feasible = 1``) has a finite racket velocity and a unit normal (±1e-6); a refused one is a
``no_hit``; a ``success`` has its landing point and net height; a ``no_hit`` has neither.
What is measured must be consistent with the outcome and with the world: a ``success`` lands
in the opponent's half (|land_x| ≤ 0.7625 m, −1.37 ≤ land_y ≤ 0 m, with 5 cm for the
camera's error) and crosses y = 0 no lower than the net's top (net_z ≥ 0.1525 m, less the
same 5 cm: a ball may pass beside a post); every position, landing point and net height lies
within 10 m of the table, every timestamp within 1e10 s.

The reward of a logged stroke is Eq. (24) of the measured errors, computed by the environment's
own functions (:func:`reward_from_log`): ΔP = (land_x, land_y) − (target_x, target_y) and
ΔH = net_z − net_height_set for a success, −1 otherwise.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spinback._util.io import atomic_write_text
from spinback.control.types import StrokeRequest
from spinback.env.reward import RewardConfig, outcome_reward
from spinback.physics import Failure, ReturnOutcome, Table

__all__ = [
    "OUTCOME_NAMES",
    "StrokeLog",
    "frame_columns",
    "read_strokes",
    "reward_from_log",
    "stroke_columns",
    "write_strokes",
]

FloatArray = NDArray[np.float64]

#: Logged outcome names by :class:`~spinback.physics.Failure` code.
OUTCOME_NAMES: dict[int, str] = {
    int(f): ("success" if f == Failure.NONE else f.name.lower()) for f in Failure
}
_OUTCOME_CODES = {name: code for code, name in OUTCOME_NAMES.items()}

_HEAD = ("stroke", "serve", "y_hit", "target_x", "target_y", "net_height_set", "feasible")
_ACTION = ("vr_x", "vr_y", "vr_z", "n_x", "n_y", "n_z")
_SPIN = ("spin_x", "spin_y", "spin_z")
_RESULT = ("outcome", "land_x", "land_y", "net_z")
_OPTIONAL = ("serve", *_SPIN)
_UNIT_TOL = 1e-6
#: m, how far outside the opponent's half a logged success may land (the camera's error).
_LANDING_TOL = 0.05
#: m, the largest |coordinate| of a logged position, landing or net height (the world box).
_REACH = 10.0
#: s, the largest |timestamp| (room for Unix time).
_MAX_TIME = 1e10


def frame_columns(k: int) -> tuple[str, str, str, str]:
    """The four column names of frame ``k``: ``t_kk, x_kk, y_kk, z_kk``."""
    tag = f"{k:02d}"
    return (f"t_{tag}", f"x_{tag}", f"y_{tag}", f"z_{tag}")


def stroke_columns(n_points: int) -> tuple[str, ...]:
    """Every column of a log with ``n_points`` frames per stroke, in file order."""
    frames = tuple(c for k in range(n_points) for c in frame_columns(k))
    return (*_HEAD, *_ACTION, *_SPIN, *_RESULT, *frames)


def _array(value: ArrayLike, shape: tuple[int, ...], dtype: type, name: str) -> NDArray:
    a = np.array(value, dtype=dtype)
    if a.shape != shape:
        raise ValueError(f"StrokeLog.{name} must have shape {shape}, got {a.shape}")
    a.setflags(write=False)
    return a


def _shapes(n: int, k: int) -> dict[str, tuple[tuple[int, ...], type]]:
    """Shape and dtype of every :class:`StrokeLog` field for N strokes of K frames."""
    return {
        "stroke": ((n,), np.int64),
        "times": ((n, k), np.float64),
        "positions": ((n, k, 3), np.float64),
        "y_hit": ((n,), np.float64),
        "target": ((n, 2), np.float64),
        "net_height": ((n,), np.float64),
        "feasible": ((n,), np.bool_),
        "racket_velocity": ((n, 3), np.float64),
        "racket_normal": ((n, 3), np.float64),
        "outcome": ((n,), np.int8),
        "landed": ((n,), np.bool_),
        "landing": ((n, 2), np.float64),
        "net_crossed": ((n,), np.bool_),
        "net_z": ((n,), np.float64),
        "has_spin": ((n,), np.bool_),
        "spin": ((n, 3), np.float64),
        "serve": ((n,), np.str_),
    }


@dataclass(frozen=True)
class StrokeLog:
    """N logged strokes with K frames each (the CSV of the module docstring, in memory).

    Arrays are read-only copies. Apart from the dropped frames of ``positions`` (NaN rows, the
    observation convention of :func:`spinback.env.observe`) and the padding of a streaming
    window (trailing frames with NaN ``times`` and positions, where a stroke had fewer frames
    than the log's K) nothing is NaN: absent values are 0 with a flag saying so.

    Attributes:
        stroke: (N,) int64, unique stroke ids.
        times: (N, K) s, frame timestamps (strictly increasing per stroke; NaN in the
            trailing padding of a streaming window).
        positions: (N, K, 3) m, observed ball centres; NaN rows are dropped frames.
        y_hit: (N,) m, hitting plane.
        target: (N, 2) m, desired landing points.
        net_height: (N,) m, desired net-crossing heights H_set.
        feasible: (N,) bool, the robot swung.
        racket_velocity: (N, 3) m/s, commanded V_R (0 where not feasible and not given).
        racket_normal: (N, 3) commanded unit face normals (0 where not feasible and not given).
        outcome: (N,) int8, a :class:`~spinback.physics.Failure` code per stroke.
        landed: (N,) bool, the return came down on the table plane.
        landing: (N, 2) m, measured landing point (0 where not ``landed``).
        net_crossed: (N,) bool, the return reached the net plane y = 0.
        net_z: (N,) m, measured net-crossing height (0 where not ``net_crossed``).
        has_spin: (N,) bool, the policy reported the spin it used.
        spin: (N, 3) rad/s, that spin (0 where not ``has_spin``).
        serve: (N,) str, the serve's kind ("" where unknown).
    """

    stroke: NDArray[np.int64]
    times: FloatArray
    positions: FloatArray
    y_hit: FloatArray
    target: FloatArray
    net_height: FloatArray
    feasible: NDArray[np.bool_]
    racket_velocity: FloatArray
    racket_normal: FloatArray
    outcome: NDArray[np.int8]
    landed: NDArray[np.bool_]
    landing: FloatArray
    net_crossed: NDArray[np.bool_]
    net_z: FloatArray
    has_spin: NDArray[np.bool_]
    spin: FloatArray
    serve: NDArray[np.str_]

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=np.float64)
        if times.ndim != 2 or times.shape[1] < 1:
            raise ValueError(f"StrokeLog.times must be (N, K) with K ≥ 1, got {times.shape}")
        for name, (shape, dtype) in _shapes(*times.shape).items():
            object.__setattr__(self, name, _array(getattr(self, name), shape, dtype, name))
        problem = _first_problem({f.name: getattr(self, f.name) for f in fields(self)})
        if problem is not None:
            row, message = problem
            raise ValueError(f"stroke log row {row}: {message}")

    def __len__(self) -> int:
        return int(self.stroke.shape[0])

    @property
    def n_points(self) -> int:
        """K, frames per stroke."""
        return int(self.times.shape[1])

    @property
    def streaming(self) -> bool:
        """True when some strokes have fewer frames than K (a streaming window, padded)."""
        return bool(np.any(np.isnan(self.times)))

    @property
    def success(self) -> NDArray[np.bool_]:
        """(N,) bool, the return cleared the net and landed inside the opponent's half."""
        return self.outcome == Failure.NONE

    @property
    def obs_dt(self) -> float:
        """s, the frame interval, the same for every stroke (ValueError otherwise)."""
        if len(self) == 0 or self.n_points < 2:
            raise ValueError("the frame interval needs at least one stroke with two frames")
        dt = np.diff(self.times, axis=1)
        given = np.isfinite(dt)
        if not given.any():
            raise ValueError("the frame interval needs at least one stroke with two frames")
        # The paper's window (every stamp given) averages exactly as it always did.
        step = float(np.mean(dt)) if given.all() else float(np.mean(dt[given]))
        off = given & (np.abs(dt - step) > 1e-6)
        if off.any():
            row = int(np.flatnonzero(off.any(axis=1))[0])
            raise ValueError(
                f"stroke log row {row}: frames are not evenly spaced at {step!r} s "
                f"(intervals {dt[row].tolist()})"
            )
        return step

    def request(self, lead: float | None = None) -> StrokeRequest:
        """The policies' input for these strokes (observations and targets; no truth).

        Args:
            lead: s, the lead the strokes' streaming windows were cut with (a log does not
                record it); given, the request carries the frames' stamps as well.
        """
        y_hit = np.unique(self.y_hit)
        if y_hit.size != 1:
            raise ValueError(f"the strokes use several hitting planes: {y_hit.tolist()}")
        return StrokeRequest(
            positions=np.array(self.positions),
            obs_dt=self.obs_dt,
            target=np.array(self.target),
            net_height=np.array(self.net_height),
            y_hit=float(y_hit[0]),
            truth=None,
            times=None if lead is None else np.array(self.times),
            lead=lead,
        )

    def outcome_record(self) -> ReturnOutcome:
        """The logged outcomes as the typed record the environment's reward reads."""
        return ReturnOutcome(
            success=np.array(self.success),
            failure=np.array(self.outcome),
            landed=np.array(self.landed),
            landing=np.array(self.landing),
            net_crossed=np.array(self.net_crossed),
            net_height=np.array(self.net_z),
        )

    def select(self, index: ArrayLike) -> StrokeLog:
        """A subset of the strokes (boolean mask or integer index)."""
        idx = np.asarray(index)
        return StrokeLog(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @classmethod
    def concatenate(cls, logs: Sequence[StrokeLog]) -> StrokeLog:
        """Join logs (stroke ids must stay unique).

        Logs with fewer frames than the longest are padded to it (:meth:`padded`), as the
        batches of a streaming window, whose length depends on its balls, must be.
        """
        if not logs:
            raise ValueError("concatenate needs at least one log")
        k = max(log.n_points for log in logs)
        logs = [log.padded(k) for log in logs]
        return cls(
            **{f.name: np.concatenate([getattr(x, f.name) for x in logs]) for f in fields(cls)}
        )

    def padded(self, k: int) -> StrokeLog:
        """The same strokes with K = ``k`` frames: the added trailing frames are padding."""
        extra = k - self.n_points
        if extra < 0:
            raise ValueError(f"cannot pad {self.n_points} frames to {k}")
        if extra == 0:
            return self
        n = len(self)
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["times"] = np.concatenate([self.times, np.full((n, extra), np.nan)], axis=1)
        values["positions"] = np.concatenate(
            [self.positions, np.full((n, extra, 3), np.nan)], axis=1
        )
        return StrokeLog(**values)


def _first_problem(a: dict[str, NDArray]) -> tuple[int, str] | None:
    """The first row (and why) that breaks a rule of the module docstring, or None.

    Args:
        a: the :class:`StrokeLog` fields by name, as arrays of the shapes of :func:`_shapes`.
    """
    log = _Fields(a)
    n = log.stroke.shape[0]
    checks: list[tuple[NDArray[np.bool_], Callable[[int], str]]] = []

    def add(bad: NDArray[np.bool_], message: Callable[[int], str]) -> None:
        checks.append((np.asarray(bad, dtype=bool), message))

    finite_head = (
        np.isfinite(log.y_hit)
        & np.all(np.isfinite(log.target), axis=1)
        & np.isfinite(log.net_height)
    )
    add(~finite_head, lambda i: "y_hit, target_x, target_y and net_height_set must be given")
    stamped = ~np.isnan(log.times)
    # Only trailing frames may lack a timestamp (the padding of a streaming window).
    gap = ~stamped[:, :1].all(axis=1) | np.any(~stamped[:, :-1] & stamped[:, 1:], axis=1)
    add(gap, lambda i: f"frame timestamps must be given, got {log.times[i].tolist()}")
    with np.errstate(invalid="ignore"):
        not_increasing = np.any(np.diff(log.times, axis=1) <= 0, axis=1)
    add(not_increasing, lambda i: f"frame timestamps must increase, got {log.times[i].tolist()}")
    padding_seen = np.any(~stamped & np.isfinite(log.positions).any(axis=2), axis=1)
    add(padding_seen, lambda i: "a frame without a timestamp must have x, y, z empty")
    frame_ok = np.isfinite(log.positions)
    partial = np.any(frame_ok.any(axis=2) & ~frame_ok.all(axis=2), axis=1)
    add(partial, lambda i: "a frame has some but not all of x, y, z (all empty = dropped)")
    codes = log.outcome.astype(np.int64)
    known = np.isin(codes, list(OUTCOME_NAMES))
    add(~known, lambda i: f"unknown outcome code {int(codes[i])}")
    with np.errstate(invalid="ignore", over="ignore"):
        norm = np.linalg.norm(log.racket_normal, axis=1)
        command_ok = (
            np.all(np.isfinite(log.racket_velocity), axis=1)
            & np.isfinite(norm)
            & (np.abs(norm - 1.0) <= _UNIT_TOL)
        )
    add(
        log.feasible & ~command_ok,
        lambda i: (
            "a swung stroke needs a finite racket velocity and a unit normal, got "
            f"vr={log.racket_velocity[i].tolist()}, n={log.racket_normal[i].tolist()}"
        ),
    )
    add(
        ~np.all(np.isfinite(log.racket_velocity), axis=1)
        | ~np.all(np.isfinite(log.racket_normal), axis=1),
        lambda i: "racket velocity and normal must be finite (0 where not given)",
    )
    no_hit = codes == Failure.NO_HIT
    add(
        ~log.feasible & ~no_hit, lambda i: f"a refused stroke must be no_hit, not {_name(codes[i])}"
    )
    success = codes == Failure.NONE
    add(
        success & ~(log.landed & log.net_crossed),
        lambda i: "a success needs its landing point (land_x, land_y) and net height (net_z)",
    )
    add(
        no_hit & (log.landed | log.net_crossed),
        lambda i: "a no_hit stroke has no return: land_x, land_y and net_z must be empty",
    )
    add(
        ~np.all(np.isfinite(log.landing), axis=1)
        | ~np.isfinite(log.net_z)
        | ~np.all(np.isfinite(log.spin), axis=1),
        lambda i: "landing, net_z and spin must be finite (0 where not given)",
    )
    with np.errstate(invalid="ignore"):
        far_frames = np.any(np.abs(log.positions) > _REACH, axis=(1, 2))
        late = np.any(np.abs(log.times) > _MAX_TIME, axis=1)
    add(far_frames, lambda i: f"a frame lies more than {_REACH:g} m from the table")
    add(late, lambda i: f"a timestamp is beyond ±{_MAX_TIME:g} s")
    add(
        np.any(np.abs(log.landing) > _REACH, axis=1) | (np.abs(log.net_z) > _REACH),
        lambda i: (
            f"land_x, land_y or net_z lies more than {_REACH:g} m from the table: "
            f"{log.landing[i].tolist()}, {float(log.net_z[i])!r}"
        ),
    )
    table = Table()
    x, y = log.landing[:, 0], log.landing[:, 1]
    off_half = (
        (np.abs(x) > table.half_width + _LANDING_TOL)
        | (y < -table.half_length - _LANDING_TOL)
        | (y > _LANDING_TOL)
    )
    add(
        success & log.landed & off_half,
        lambda i: (
            f"a success must land in the opponent's half, got (land_x, land_y) = "
            f"{log.landing[i].tolist()} m"
        ),
    )
    add(
        success & log.net_crossed & (log.net_z < table.net_top - _LANDING_TOL),
        lambda i: (
            f"a success must cross the net plane above the net ({table.net_top} m), got net_z = "
            f"{float(log.net_z[i])!r} m"
        ),
    )
    _, first = np.unique(log.stroke, return_index=True)
    repeated = np.ones(n, dtype=bool)
    repeated[first] = False
    add(repeated, lambda i: f"stroke id {int(log.stroke[i])} is repeated")
    found = [(int(np.flatnonzero(bad)[0]), message) for bad, message in checks if bad.any()]
    if not found:
        return None
    row, message = min(found, key=lambda item: item[0])
    return row, message(row)


class _Fields:
    """Attribute access to a dict of field arrays (so that the rules read like the dataclass)."""

    def __init__(self, arrays: dict[str, NDArray]) -> None:
        self.__dict__.update(arrays)


def _name(code: int) -> str:
    return OUTCOME_NAMES.get(int(code), f"code {int(code)}")


def _fmt(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ""


def write_strokes(path: str | Path, log: StrokeLog) -> None:
    """Write a stroke log as CSV (module docstring), atomically.

    Every float is written with Python's shortest round-trip repr, so :func:`read_strokes`
    gives back the same numbers bit for bit.

    Args:
        path: the file to write (its folder is created).
        log: the strokes.
    """
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")
    out.writerow(stroke_columns(log.n_points))
    for i in range(len(log)):
        given = bool(log.feasible[i]) or bool(np.any(log.racket_normal[i] != 0))
        action = [*log.racket_velocity[i], *log.racket_normal[i]] if given else [math.nan] * 6
        spin = log.spin[i] if log.has_spin[i] else [math.nan] * 3
        land = log.landing[i] if log.landed[i] else [math.nan] * 2
        net = log.net_z[i] if log.net_crossed[i] else math.nan
        frames = []
        for k in range(log.n_points):
            frames.append(_fmt(log.times[i, k]))
            frames.extend(_fmt(x) for x in log.positions[i, k])
        out.writerow(
            [
                int(log.stroke[i]),
                str(log.serve[i]),
                _fmt(log.y_hit[i]),
                _fmt(log.target[i, 0]),
                _fmt(log.target[i, 1]),
                _fmt(log.net_height[i]),
                int(bool(log.feasible[i])),
                *(_fmt(x) for x in action),
                *(_fmt(x) for x in spin),
                OUTCOME_NAMES[int(log.outcome[i])],
                *(_fmt(x) for x in land),
                _fmt(net),
                *frames,
            ]
        )
    atomic_write_text(Path(path), buf.getvalue())


class _Rows:
    """Field access for the rows of one CSV file, with errors naming file, row and line."""

    def __init__(self, path: Path, header: list[str]) -> None:
        self.path = path
        self.col = {name: j for j, name in enumerate(header)}

    def where(self, row: int, line: int) -> str:
        return f"{self.path}, row {row} (line {line})"

    def number(self, fields_: list[str], name: str, row: int, line: int) -> float:
        text = fields_[self.col[name]].strip()
        if text == "":
            return math.nan
        try:
            return float(text)
        except ValueError:
            raise ValueError(
                f"{self.where(row, line)}: column {name}: {text!r} is not a number"
            ) from None

    def required(self, fields_: list[str], name: str, row: int, line: int) -> float:
        value = self.number(fields_, name, row, line)
        if not math.isfinite(value):
            raise ValueError(f"{self.where(row, line)}: column {name} must be a finite number")
        return value

    def group(self, fields_: list[str], names: Sequence[str], row: int, line: int) -> list[float]:
        """Numbers that are given together or not at all (all NaN then)."""
        values = [self.number(fields_, name, row, line) for name in names]
        given = [math.isfinite(v) for v in values]
        if any(given) and not all(given):
            raise ValueError(
                f"{self.where(row, line)}: columns {', '.join(names)} must be all given or all "
                f"empty, got {[fields_[self.col[c]] for c in names]}"
            )
        return values


def read_strokes(path: str | Path) -> StrokeLog:
    """Read and validate a stroke log (CSV of the module docstring).

    Args:
        path: the file.

    Returns:
        The strokes, in file order.

    Raises:
        ValueError: the file is unreadable or breaks a rule of the format; the message names
            the file, the data row (0-based, the first after the header is row 0) and the line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the stroke log ({exc})") from exc
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise ValueError(f"{path}: empty file, expected a header line") from None
    k = 0
    while frame_columns(k)[0] in header:
        k += 1
    if k == 0:
        raise ValueError(f"{path}: no frame columns (t_00, x_00, y_00, z_00, ...)")
    expected = stroke_columns(k)
    missing = [c for c in expected if c not in header and c not in _OPTIONAL]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
    spin_given = [c in header for c in _SPIN]
    if any(spin_given) and not all(spin_given):
        raise ValueError(f"{path}: spin columns must be all present or all absent ({_SPIN})")
    extra = [c for c in header if c not in expected]
    if extra:
        raise ValueError(f"{path}: unknown column(s) {', '.join(extra)}")
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: repeated column names in the header")
    rows = _Rows(path, header)
    parsed: dict[str, list] = {f.name: [] for f in fields(StrokeLog)}
    lines: list[int] = []
    for row, fields_ in enumerate(reader):
        line = reader.line_num
        if not fields_ or all(not x.strip() for x in fields_):
            raise ValueError(f"{rows.where(row, line)}: empty line")
        if len(fields_) != len(header):
            raise ValueError(
                f"{rows.where(row, line)}: {len(fields_)} fields, the header has {len(header)}"
            )
        lines.append(line)
        stroke = rows.required(fields_, "stroke", row, line)
        if stroke != int(stroke):
            raise ValueError(f"{rows.where(row, line)}: column stroke must be an integer")
        feasible = fields_[rows.col["feasible"]].strip()
        if feasible not in ("0", "1"):
            raise ValueError(
                f"{rows.where(row, line)}: column feasible must be 0 or 1, got {feasible!r}"
            )
        outcome = fields_[rows.col["outcome"]].strip()
        if outcome not in _OUTCOME_CODES:
            raise ValueError(
                f"{rows.where(row, line)}: column outcome: unknown outcome {outcome!r}; expected "
                f"one of {', '.join(_OUTCOME_CODES)}"
            )
        action = [rows.number(fields_, c, row, line) for c in _ACTION]
        spin = rows.group(fields_, _SPIN, row, line) if all(spin_given) else [math.nan] * 3
        land = rows.group(fields_, ("land_x", "land_y"), row, line)
        net = rows.number(fields_, "net_z", row, line)
        times, positions = [], []
        for j in range(k):
            t, *xyz = frame_columns(j)
            # Checked with the log: only a streaming window's trailing padding may be empty.
            times.append(rows.number(fields_, t, row, line))
            positions.append(rows.group(fields_, xyz, row, line))
        has_spin = math.isfinite(spin[0])
        landed = math.isfinite(land[0])
        parsed["stroke"].append(int(stroke))
        parsed["serve"].append(fields_[rows.col["serve"]].strip() if "serve" in rows.col else "")
        parsed["y_hit"].append(rows.required(fields_, "y_hit", row, line))
        parsed["target"].append(
            [rows.required(fields_, c, row, line) for c in ("target_x", "target_y")]
        )
        parsed["net_height"].append(rows.required(fields_, "net_height_set", row, line))
        parsed["feasible"].append(feasible == "1")
        parsed["racket_velocity"].append([x if math.isfinite(x) else 0.0 for x in action[:3]])
        parsed["racket_normal"].append([x if math.isfinite(x) else 0.0 for x in action[3:]])
        parsed["outcome"].append(_OUTCOME_CODES[outcome])
        parsed["landed"].append(landed)
        parsed["landing"].append(land if landed else [0.0, 0.0])
        parsed["net_crossed"].append(math.isfinite(net))
        parsed["net_z"].append(net if math.isfinite(net) else 0.0)
        parsed["has_spin"].append(has_spin)
        parsed["spin"].append(spin if has_spin else [0.0, 0.0, 0.0])
        parsed["times"].append(times)
        parsed["positions"].append(positions)
        if feasible == "1" and not all(math.isfinite(x) for x in action):
            raise ValueError(
                f"{rows.where(row, line)}: a swung stroke (feasible = 1) needs vr_x..n_z given"
            )
    arrays = {
        name: np.array(parsed[name], dtype=dtype).reshape(shape)
        for name, (shape, dtype) in _shapes(len(lines), k).items()
    }
    problem = _first_problem(arrays)
    if problem is not None:
        row, message = problem
        raise ValueError(f"{rows.where(row, lines[row])}: {message}")
    return StrokeLog(**arrays)


def reward_from_log(log: StrokeLog, config: RewardConfig | None = None) -> FloatArray:
    """Eq. (24) of every logged stroke, by the environment's reward functions.

    Args:
        log: the strokes.
        config: the reward constants (docs/physics.md §4 by default).

    Returns:
        (N,) rewards in [−1, 1]: −1 for a failure, else 1 − distance_loss(ΔP) − height_loss(ΔH)
        (floored at −1) with the measured ΔP, ΔH.
    """
    return outcome_reward(log.outcome_record(), log.target, log.net_height, config)
