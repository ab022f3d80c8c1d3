"""Readers of recorded ball data into :class:`~spinback.data.trajectory.Trajectory` (world frame).

Formats:

* CSV with a header ``t,x,y,z`` (s, m; world frame, docs/architecture.md), optional ``vx,vy,vz``;
  a lab's own delimiter, header aliases and units are accepted (:mod:`spinback.data.columns`),
  positions in mm with ``units="mm"``, a lab frame with ``frame``; a row whose x, y or z is
  empty or ``nan`` is a dropout and is skipped.
* MPI HDF5 launcher files (intelligent-soft-robots/ball_prediction): groups
  ``originals/<i>`` with ``time_stamps`` (T,), ``positions`` (T, 3), ``velocities`` (T, 3).
* MPI ball-gun JSON zip (intelligent-soft-robots/pam_configuration): members
  ``<group>/<timestamp>.json`` holding ``{"ob": [[x, y, z, vx, vy, vz], ...]}`` sampled every
  10 ms with no timestamps.
* ROS 2 MCAP files (``ros2 bag record -s mcap``): one ``geometry_msgs/msg/PointStamped`` topic
  → one trajectory (:mod:`spinback.data.ros`; the ``[ros]`` extra).
* DeepMind ball states (google-deepmind/competitive_robot_table_tennis): a JSON list of
  ``{"id", "pos_x", ..., "w_vel_z"}`` records, one state per shot → :class:`BallStates`.

Malformed files raise :class:`~spinback.data.trajectory.DataError` naming the file and the row
(CSV: the line number; HDF5: group and row; zip: member and row; MCAP: topic and message;
DeepMind: record index).
Tracker dropouts (:func:`~spinback.data.segment.dropout_mask`) are dropped, not errors.
"""

from __future__ import annotations

import csv
import json
import math
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from spinback._util.io import read_json
from spinback.data.columns import (
    LENGTH_UNITS,
    SPEED_UNITS,
    TIME_UNITS,
    parse_header_name,
    sniff_delimiter,
)
from spinback.data.frames import deepmind_frame, mpi_ballgun_frame, mpi_launcher_frame
from spinback.data.ros import read_mcap
from spinback.data.segment import dropout_mask, frame_steps, jump_index
from spinback.data.trajectory import WORLD, BallStates, DataError, FrameTransform, Trajectory

__all__ = [
    "CSV_UNITS",
    "FIXTURES",
    "MAX_CSV_BYTES",
    "MAX_VALUE",
    "SUFFIXES",
    "fixture_path",
    "load_trajectories",
    "read_csv",
    "read_deepmind_states",
    "read_mcap",
    "read_mpi_ballgun_zip",
    "read_mpi_hdf5",
    "read_recording",
    "trajectory_csv",
]

#: Suffixes :func:`load_trajectories` reads (a folder: every file with one of them).
SUFFIXES = (".csv", ".hdf5", ".h5", ".zip", ".mcap")

#: Copies of the real data sets shipped with spinback (licences and provenance beside them).
FIXTURES = Path(__file__).parent / "fixtures"

_LAUNCHER_LABELS = {
    "mn5008_backspin": "backspin",
    "mn5008_no_spin": "no_spin",
    "mn5008_topspin": "topspin",
    "no_spin_robot_simple": "no_spin_robot",
}


def fixture_path(*parts: str) -> Path:
    """Path of a shipped data file, e.g. ``fixture_path("mpi_ball_prediction",
    "mn5008_topspin.hdf5")``; raises FileNotFoundError naming it if absent."""
    path = FIXTURES.joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"no shipped data file {path}")
    return path


def _check_rows(where: str, t: np.ndarray, p: np.ndarray, v: np.ndarray | None) -> None:
    """Raise DataError for bad shapes, non-finite values, or time that does not increase."""
    if p.ndim != 2 or p.shape[1] != 3:
        raise DataError(f"{where}: positions must be (T, 3), got shape {p.shape}")
    if t.shape != (p.shape[0],):
        raise DataError(f"{where}: {t.shape[0]} timestamps for {p.shape[0]} positions")
    if v is not None and v.shape != p.shape:
        raise DataError(f"{where}: velocities shape {v.shape} != positions shape {p.shape}")
    for name, arr in (("time", t), ("position", p), ("velocity", v)):
        if arr is None:
            continue
        finite = np.isfinite(arr) if arr.ndim == 1 else np.all(np.isfinite(arr), axis=1)
        if not finite.all():
            raise DataError(f"{where} row {int(np.flatnonzero(~finite)[0])}: non-finite {name}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        before, after = float(t[i - 1]), float(t[i])
        raise DataError(f"{where} row {i}: time is not increasing (t = {before!r} then {after!r})")


def _build(
    where: str,
    t: np.ndarray,
    p: np.ndarray,
    v: np.ndarray | None,
    *,
    label: str | None,
    frame: FrameTransform,
) -> Trajectory:
    """Checked raw arrays → a lab-frame Trajectory without dropout rows."""
    _check_rows(where, t, p, v)
    keep = ~dropout_mask(p, v)
    if not keep.any():
        raise DataError(f"{where}: no valid sample (every row is a dropout)")
    return Trajectory(
        t=t[keep],
        positions=p[keep],
        velocities=None if v is None else v[keep],
        source=where,
        frame=frame,
        label=label,
    )


def _to_world(trajs: list[Trajectory], frame: FrameTransform) -> list[Trajectory]:
    return [
        tr.replace(
            positions=frame.positions(tr.positions),
            velocities=None if tr.velocities is None else frame.vectors(tr.velocities),
            frame=frame,
        )
        for tr in trajs
    ]


# --------------------------------------------------------------------------------------------
# CSV (world frame)
# --------------------------------------------------------------------------------------------


#: bytes, the largest CSV :func:`read_csv` reads whole (about a million rows, an hour of one
#: camera at 200 Hz; a recorded flight is a few kB); a larger file is refused unless only its
#: first rows are asked for (``max_rows``).
MAX_CSV_BYTES = 64 * 2**20

#: The largest magnitude of any number in a recording (SI units; 1e10 s leaves room for Unix
#: timestamps): a larger value is a corrupt field, refused where it is read.
MAX_VALUE = 1e10

#: Position units ``read_csv`` takes (``--units``).
CSV_UNITS = ("m", "mm")
# m: no table-tennis flight reaches this far from the table centre; a file beyond it is in
# millimetres (a ball 1.37 m from the centre is 1370 there).
_MAX_METRES = 30.0
# m: a flight spans more than this; a metre file read as millimetres spans less.
_MIN_SPAN = 0.05
# s: a tracker samples a flight far more often; slower steps are a time column in ms or ns.
_MAX_STEP = 0.25
_MISSING = {"", "nan", "na", "n/a", "null", "none"}


def _number(text: str, decimal_comma: bool) -> float:
    try:
        return float(text)
    except ValueError:
        if decimal_comma and text.count(",") == 1:
            return float(text.replace(",", "."))
        raise


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return next(csv.reader([line], delimiter=delimiter), [])


def _length_factor(path: Path, header_units: set[str | None], units: str | None) -> float | None:
    """Metres per position unit: the header's, else ``units``; None when neither says."""
    stated = {u for u in header_units if u is not None}
    if len(stated) > 1 or (stated and None in header_units):
        raise DataError(f"{path} line 1: the x, y, z columns state different units {header_units}")
    if units is not None and units not in CSV_UNITS:
        raise ValueError(f"units must be one of {CSV_UNITS}, got {units!r}")
    if stated:
        unit = stated.pop()
        if units is not None and units != unit:
            raise DataError(f"{path} line 1: the header says {unit}, but units={units!r} was given")
        return LENGTH_UNITS[unit]
    return None if units is None else LENGTH_UNITS[units]


def _content_lines(path: Path, limit: int | None) -> list[tuple[int, str]]:
    """(line number, text) of the header and data lines (no blank or ``#`` comment lines), at
    most ``limit`` of them, read as a stream."""
    out: list[tuple[int, str]] = []
    with path.open(encoding="utf-8-sig", newline="") as handle:
        for i, line in enumerate(handle, start=1):
            if line.strip() and not line.lstrip().startswith("#"):
                out.append((i, line.rstrip("\r\n")))
                if limit is not None and len(out) >= limit:
                    break
    return out


def read_csv(
    path: str | Path,
    *,
    label: str | None = None,
    units: str | None = None,
    frame: FrameTransform | None = None,
    max_rows: int | None = None,
) -> Trajectory:
    """Read a trajectory CSV: time, x, y, z [, vx, vy, vz] (:mod:`spinback.data.columns`).

    The plain form is a header ``t,x,y,z`` in s and m, world frame. A lab's own file may use
    another delimiter, header aliases and units in the header (``time;x [mm];...``), and
    ``#`` comment lines. A row whose x, y or z is empty or ``nan`` (``NaN``, ``NA``, ``null``)
    is a dropout and is skipped; if a kept row lacks a velocity, the velocities are left out.

    Args:
        path: the file.
        label: optional class label.
        units: ``"m"`` or ``"mm"``, the position unit (velocities: per second) when the header
            states none; None: metres, and a file whose values cannot be metres is refused.
        frame: a rigid transform from the file's lab frame into the world frame
            (:func:`spinback.data.frames.read_frame`), applied after the units; None: the file
            is in the world frame.
        max_rows: read only the first this many data lines (the file is streamed, so a huge
            recording costs no more than a short one); None reads them all, which files larger
            than :data:`MAX_CSV_BYTES` refuse.

    Returns:
        The trajectory, world frame, SI units.

    Raises:
        DataError: missing columns, a row that does not parse, a non-finite value or one
            beyond :data:`MAX_VALUE`, time that does not increase, values that look like
            millimetres (or like metres read as millimetres), a file too large; the message
            names the file and the line.
    """
    path = Path(path)
    if max_rows is None and path.stat().st_size > MAX_CSV_BYTES:
        raise DataError(
            f"{path}: {path.stat().st_size} bytes is more than a trajectory CSV spinback reads "
            f"whole ({MAX_CSV_BYTES}); split it into one file per flight"
        )
    try:
        lines = _content_lines(path, None if max_rows is None else max_rows + 1)
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not a text file ({exc})") from exc
    if not lines:
        raise DataError(f"{path}: empty file (expected a header t,x,y,z)")
    header_no, header = lines[0]
    delimiter = sniff_delimiter(header)
    names = [f.strip() for f in _split(header, delimiter)]
    columns: dict[str, tuple[int, str | None]] = {}
    for k, field in enumerate(names):
        try:
            column = parse_header_name(field)
        except ValueError as exc:
            raise DataError(f"{path} line {header_no}: {exc}") from exc
        if column is not None and column.name not in columns:
            columns[column.name] = (k, column.unit)
    missing = [c for c in ("t", "x", "y", "z") if c not in columns]
    if missing:
        raise DataError(
            f"{path} line {header_no}: missing column(s) {', '.join(missing)} in {names} "
            "(accepted: t/time/timestamp, x/y/z or pos_x/..., units like 'x [mm]'; "
            "docs/cli.md)"
        )
    has_v = all(c in columns for c in ("vx", "vy", "vz"))
    wanted = ["t", "x", "y", "z"] + (["vx", "vy", "vz"] if has_v else [])
    decimal_comma = delimiter == ";"
    rows: list[list[float]] = []
    row_lines: list[int] = []
    for line_no, line in lines[1:]:
        row = _split(line, delimiter)
        if all(not f.strip() for f in row):
            continue
        if len(row) != len(names):
            raise DataError(f"{path} line {line_no}: {len(row)} fields, header has {len(names)}")
        fields = {c: row[columns[c][0]].strip() for c in wanted}
        if any(fields[c].lower() in _MISSING for c in ("x", "y", "z")):
            continue  # dropout: the tracker saw no ball
        values = []
        for c in wanted:
            if c[0] == "v" and fields[c].lower() in _MISSING:
                values.append(math.nan)
                continue
            try:
                value = _number(fields[c], decimal_comma)
            except ValueError as exc:
                msg = f"{path} line {line_no}: column {c}: {fields[c]!r} is not a number"
                raise DataError(msg) from exc
            if not math.isfinite(value):
                raise DataError(f"{path} line {line_no}: column {c} is {fields[c]!r}")
            if abs(value) > MAX_VALUE:
                raise DataError(
                    f"{path} line {line_no}: column {c} = {fields[c]} is beyond any recorded "
                    f"ball's (|value| ≤ {MAX_VALUE:g} in SI units): a corrupt field?"
                )
            values.append(value)
        rows.append(values)
        row_lines.append(line_no)
    if not rows:
        raise DataError(f"{path}: no data rows")
    a = np.asarray(rows, dtype=np.float64)
    t_unit = columns["t"][1]
    t = a[:, 0] * TIME_UNITS[t_unit or "s"]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise DataError(
            f"{path} line {row_lines[i]}: time is not increasing "
            f"(t = {float(a[i - 1, 0])!r} then {float(a[i, 0])!r})"
        )
    if t_unit is None and t.size > 1 and float(np.median(np.diff(t))) > _MAX_STEP:
        raise DataError(
            f"{path}: the time column steps by {float(np.median(np.diff(t))):g} s per sample; "
            "if it is in ms or ns, say so in the header (e.g. 't [ms]' or 'time_ns')"
        )
    factor = _length_factor(path, {columns[c][1] for c in ("x", "y", "z")}, units)
    p = a[:, 1:4] * (factor or 1.0)
    reach = float(np.abs(p).max())
    if reach > _MAX_METRES:
        said = "the header or units says metres" if factor is not None else "no unit is stated"
        raise DataError(
            f"{path}: positions reach {reach:.0f} m from the table centre, but {said}: the file "
            "looks like millimetres; pass --units mm (read_csv(..., units='mm')) or name the "
            "columns 'x [mm]', ..."
        )
    span = float(np.ptp(p, axis=0).max()) if len(p) > 1 else math.inf
    if factor is not None and factor < 1.0 and span < _MIN_SPAN:
        raise DataError(
            f"{path}: read as millimetres the ball moves only {1e3 * span:.1f} mm: the file "
            "looks like metres; drop --units mm"
        )
    v = None
    if has_v and np.all(np.isfinite(a[:, 4:7])):
        v_units = {columns[c][1] for c in ("vx", "vy", "vz")}
        stated = {u for u in v_units if u is not None}
        if len(stated) > 1:
            raise DataError(f"{path}: the vx, vy, vz columns state different units {v_units}")
        v = a[:, 4:7] * (SPEED_UNITS[stated.pop()] if stated else (factor or 1.0))
    transform = frame or WORLD
    return Trajectory(
        t=t,
        positions=transform.positions(p),
        velocities=None if v is None else transform.vectors(v),
        source=str(path),
        frame=transform,
        label=label,
    )


def trajectory_csv(trajectory: Trajectory) -> str:
    """The CSV text of a trajectory (``t,x,y,z`` [+ ``vx,vy,vz``]), for a caller to write."""
    cols = [trajectory.t[:, None], trajectory.positions]
    header = "t,x,y,z"
    if trajectory.velocities is not None:
        cols.append(trajectory.velocities)
        header += ",vx,vy,vz"
    a = np.hstack(cols)
    body = "\n".join(",".join(repr(float(x)) for x in row) for row in a)
    return header + "\n" + body + "\n"


# --------------------------------------------------------------------------------------------
# MPI HDF5 launcher files
# --------------------------------------------------------------------------------------------


def read_mpi_hdf5(
    path: str | Path,
    *,
    to_world: bool = True,
    frame: FrameTransform | None = None,
    label: str | None = None,
) -> list[Trajectory]:
    """Read an MPI launcher HDF5 file (one launcher setting = one spin class per file).

    Args:
        path: the ``.hdf5`` file.
        to_world: map into the world frame (derived by :func:`mpi_launcher_frame` from this
            file's bounces unless ``frame`` is given); False keeps the lab frame.
        frame: a transform to use instead of deriving one.
        label: class label; by default from the file name (``backspin``, ``no_spin``,
            ``topspin``, ``no_spin_robot``), else the file's stem.

    Returns:
        The trajectories in the order of their group index.
    """
    import h5py

    path = Path(path)
    label = label or _LAUNCHER_LABELS.get(path.stem, path.stem)
    lab = FrameTransform(name=f"{path.name} lab (not converted)")
    try:
        handle = h5py.File(path, "r")
    except OSError as exc:
        raise DataError(f"{path}: not a readable HDF5 file ({exc})") from exc
    out: list[Trajectory] = []
    with handle:
        if "originals" not in handle:
            raise DataError(f"{path}: no group 'originals' (groups: {sorted(handle.keys())})")
        group = handle["originals"]
        if not isinstance(group, h5py.Group):
            raise DataError(f"{path}: 'originals' is not a group")
        keys = sorted(group.keys(), key=lambda k: (not k.isdigit(), int(k) if k.isdigit() else 0))
        for key in keys:
            where = f"{path}:originals/{key}"
            g = group[key]
            if not isinstance(g, h5py.Group):
                raise DataError(f"{where}: not a group of datasets")
            for ds in ("time_stamps", "positions"):
                if ds not in g:
                    raise DataError(f"{where}: missing dataset '{ds}'")
            t = _hdf5_floats(where, g, "time_stamps").reshape(-1)
            p = _hdf5_floats(where, g, "positions")
            v = _hdf5_floats(where, g, "velocities") if "velocities" in g else None
            out.append(_build(where, t, p, v, label=label, frame=lab))
    if not out:
        raise DataError(f"{path}: group 'originals' is empty")
    if not to_world:
        return out
    return _to_world(out, frame or mpi_launcher_frame(out, "mpi_ball_prediction " + path.stem))


#: The most numbers one HDF5 dataset or zip member may hold (a recording holds thousands).
MAX_ELEMENTS = 10_000_000


def _hdf5_floats(where: str, group: object, name: str) -> np.ndarray:
    """A dataset of ``group`` as float64, or a DataError naming it."""
    import h5py

    ds = group[name]  # type: ignore[index]
    if not isinstance(ds, h5py.Dataset):
        raise DataError(f"{where}: '{name}' is not a dataset")
    if ds.size is None or ds.size > MAX_ELEMENTS:
        raise DataError(f"{where}: dataset '{name}' is empty or holds more than {MAX_ELEMENTS}")
    try:
        return np.asarray(ds, dtype=np.float64)
    except (OSError, TypeError, ValueError) as exc:
        raise DataError(f"{where}: dataset '{name}' is not numbers ({exc})") from exc


# --------------------------------------------------------------------------------------------
# MPI ball-gun JSON zip
# --------------------------------------------------------------------------------------------


def read_mpi_ballgun_zip(
    path: str | Path,
    *,
    timing: str = "frames",
    frame_period: float = 1.0 / 180.0,
    sample_period: float = 0.010,
    max_gap_frames: int = 8,
    to_world: bool = True,
    frame: FrameTransform | None = None,
) -> list[Trajectory]:
    """Read the MPI ball-gun zip (JSON members ``{"ob": [[x, y, z, vx, vy, vz], ...]}``).

    There are no timestamps. The upstream reader assumes one sample per 10 ms
    (``timing="nominal"``: t = k · ``sample_period``), but the steps are really one or two
    (sometimes three) frames of a ~180 Hz camera (:func:`~spinback.data.segment.frame_steps`),
    so by default (``timing="frames"``) each step is counted in frames and t = frames ·
    ``frame_period``. Either way ``Trajectory.nominal_dt`` records the unit, so that a
    calibration may fit its true length. Held and zero rows are dropped; a recording is cut
    before a gap longer than ``max_gap_frames`` frames (``"frames"``) or before its first jump
    (``"nominal"``, :func:`~spinback.data.segment.jump_index`), after which its time axis
    would be unreliable.

    Args:
        path: the ``.zip`` file.
        timing: ``"frames"`` or ``"nominal"``.
        frame_period: s, the camera frame period for ``"frames"``.
        sample_period: s per sample for ``"nominal"``.
        max_gap_frames: longest trusted gap, frames.
        to_world: map into the world frame (derived by :func:`mpi_ballgun_frame` from the
            bounces of all recordings of the zip unless ``frame`` is given).
        frame: a transform to use instead of deriving one.

    Returns:
        One trajectory per JSON member, sorted by member name; ``label`` is the member's folder
        (``ball_gun_pos_2``, ``new_ball_gun``, ...).
    """
    path = Path(path)
    if timing not in ("frames", "nominal"):
        raise ValueError(f"timing must be 'frames' or 'nominal', got {timing!r}")
    unit = frame_period if timing == "frames" else sample_period
    if not unit > 0:
        raise ValueError(f"the sample or frame period must be positive, got {unit!r}")
    lab = FrameTransform(name=f"{path.name} lab (not converted)")
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise DataError(f"{path}: not a zip file ({exc})") from exc
    out: list[Trajectory] = []
    with archive:
        members = sorted(n for n in archive.namelist() if n.endswith(".json"))
        for member in members:
            where = f"{path}:{member}"
            a = _ballgun_rows(where, _member_bytes(archive, member, where))
            raw = _build(
                where,
                np.arange(a.shape[0]) * unit,
                a[:, :3],
                a[:, 3:],
                label=member.rsplit("/", 2)[-2] if "/" in member else None,
                frame=lab,
            )
            p, v = raw.positions, raw.velocities
            assert v is not None
            if timing == "frames":
                steps = frame_steps(p, v, frame_period)
                long = np.flatnonzero(steps > max_gap_frames)
                n = int(long[0]) + 1 if long.size else p.shape[0]
                t = np.concatenate([[0.0], np.cumsum(steps)])[:n] * frame_period
            else:
                cut = jump_index(raw.t, p)
                n = p.shape[0] if cut is None else cut
                t = raw.t[:n]
            out.append(raw.replace(t=t, positions=p[:n], velocities=v[:n], nominal_dt=unit))
    if not out:
        raise DataError(f"{path}: no JSON member")
    if not to_world:
        return out
    return _to_world(out, frame or mpi_ballgun_frame(out, "mpi_pam_ball_trajectories"))


def _member_bytes(archive: zipfile.ZipFile, member: str, where: str) -> bytes:
    """A zip member's bytes, refused when it unpacks to more than 8 bytes per element bound."""
    if archive.getinfo(member).file_size > 32 * MAX_ELEMENTS:
        raise DataError(f"{where}: the member unpacks to more than {32 * MAX_ELEMENTS} bytes")
    try:
        return archive.read(member)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError) as exc:
        raise DataError(f"{where}: the member cannot be unpacked ({exc})") from exc


def _ballgun_rows(where: str, data: bytes) -> np.ndarray:
    try:
        doc = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{where}: not valid JSON ({exc})") from exc
    except RecursionError:
        raise DataError(f"{where}: not valid JSON here (nested too deeply)") from None
    if not isinstance(doc, dict) or "ob" not in doc:
        raise DataError(f"{where}: missing key 'ob'")
    rows = doc["ob"]
    if not isinstance(rows, list) or not rows:
        raise DataError(f"{where}: 'ob' must be a non-empty list of rows")
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != 6:
            raise DataError(f"{where} row {i}: expected [x, y, z, vx, vy, vz], got {row!r}")
        if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in row):
            raise DataError(f"{where} row {i}: non-numeric value in {row!r}")
    return np.asarray(rows, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# DeepMind ball states
# --------------------------------------------------------------------------------------------

_DM_KEYS = (
    "pos_x",
    "pos_y",
    "pos_z",
    "vel_x",
    "vel_y",
    "vel_z",
    "w_vel_x",
    "w_vel_y",
    "w_vel_z",
)


def read_deepmind_states(path: str | Path, *, to_world: bool = True) -> BallStates:
    """Read DeepMind's post-hit ball states (``serves.json`` / ``rallies.json``).

    Args:
        path: the JSON file (a list of records).
        to_world: turn into the world frame (:func:`deepmind_frame`); False keeps theirs.

    Returns:
        The states, in file order.
    """
    path = Path(path)
    try:
        doc = read_json(path)
    except ValueError as exc:
        raise DataError(str(exc)) from exc
    if not isinstance(doc, list) or not doc:
        raise DataError(f"{path}: expected a non-empty JSON list of state records")
    a = np.empty((len(doc), 9))
    ids = np.empty(len(doc), dtype=np.int64)
    for i, rec in enumerate(doc):
        if not isinstance(rec, dict):
            raise DataError(f"{path} record {i}: not an object")
        missing = [k for k in ("id", *_DM_KEYS) if k not in rec]
        if missing:
            raise DataError(f"{path} record {i}: missing key(s) {', '.join(missing)}")
        for j, k in enumerate(_DM_KEYS):
            value = rec[k]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise DataError(f"{path} record {i}: {k} = {value!r} is not a number")
            if not math.isfinite(value):
                raise DataError(f"{path} record {i}: {k} is {value!r}")
            a[i, j] = value
        ident = rec["id"]
        if isinstance(ident, bool) or not isinstance(ident, int) or abs(ident) >= 2**63:
            raise DataError(f"{path} record {i}: id = {ident!r} is not an integer")
        ids[i] = ident
    frame = deepmind_frame() if to_world else FrameTransform(name=f"{path.name} (not converted)")
    return BallStates(
        positions=frame.positions(a[:, 0:3]),
        velocities=frame.vectors(a[:, 3:6]),
        spins=frame.vectors(a[:, 6:9]),
        ids=ids,
        source=str(path),
        frame=frame,
    )


# --------------------------------------------------------------------------------------------
# Dispatch
# --------------------------------------------------------------------------------------------


def read_recording(
    path: str | Path,
    *,
    units: str | None = None,
    frame: FrameTransform | None = None,
    max_rows: int | None = None,
    topic: str | None = None,
) -> Trajectory:
    """Read a file of one recording, by suffix: a CSV (:func:`read_csv`) or an MCAP topic
    (:func:`~spinback.data.ros.read_mcap`).

    Args:
        path: the file.
        units: the CSV's position unit; an MCAP file is in m (None or ``"m"``).
        frame: the file's lab frame (None: world frame).
        max_rows: read only the first this many samples (None: all).
        topic: the MCAP topic (None: its only PointStamped topic); CSV files have none.

    Raises:
        DataError: a malformed file; ValueError: another suffix, or an option the format lacks.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        if units not in (None, "m"):
            raise ValueError(f"{path}: units={units!r} applies to CSV files; MCAP points are in m")
        return read_mcap(path, topic=topic, frame=frame, max_rows=max_rows)
    if topic is not None:
        raise ValueError(f"{path}: a topic applies to .mcap files, not {suffix or 'this file'}")
    return read_csv(path, units=units, frame=frame, max_rows=max_rows)


def load_trajectories(
    paths: str | Path | Sequence[str | Path],
    *,
    units: str | None = None,
    frame: FrameTransform | None = None,
    topic: str | None = None,
) -> list[Trajectory]:
    """Read trajectory files of any supported kind, by suffix (.csv, .hdf5/.h5, .zip, .mcap).

    A folder is read as every supported file inside it (sorted, not recursive).

    Args:
        paths: files or folders.
        units: the CSV files' position unit (:func:`read_csv`); the other formats are in
            metres, so it must be None or ``"m"`` for them.
        frame: the lab frame of every file (:func:`read_csv`; for .hdf5 and .zip it replaces
            the frame derived from their bounces).
        topic: the topic of the .mcap files (None: each file's only PointStamped topic).

    Raises:
        DataError: a malformed file; ValueError: an unsupported suffix, or ``units`` for a
            format that has its own.
    """
    if isinstance(paths, str | Path):
        paths = [paths]
    out: list[Trajectory] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            files = sorted(f for f in path.iterdir() if f.suffix.lower() in SUFFIXES)
            if not files:
                raise ValueError(f"{path}: no .csv, .hdf5, .zip or .mcap file inside")
            out.extend(load_trajectories(files, units=units, frame=frame, topic=topic))
            continue
        suffix = path.suffix.lower()
        if not path.exists():
            raise FileNotFoundError(f"no such data file: {path}")
        if suffix != ".csv" and units not in (None, "m"):
            raise ValueError(f"{path}: units={units!r} applies to CSV files; this format is in m")
        if suffix == ".csv":
            out.append(read_csv(path, units=units, frame=frame))
        elif suffix == ".mcap":
            out.append(read_mcap(path, topic=topic, frame=frame))
        elif suffix in {".hdf5", ".h5"}:
            out.extend(read_mpi_hdf5(path, frame=frame))
        elif suffix == ".zip":
            out.extend(read_mpi_ballgun_zip(path, frame=frame))
        else:
            raise ValueError(
                f"{path}: unsupported data file (expected .csv, .hdf5/.h5, .zip or .mcap; "
                "DeepMind states are read with read_deepmind_states)"
            )
    return out
