"""Reader of ROS 2 recordings: MCAP files (``ros2 bag record -s mcap``) of ball positions.

A tracker publishes the ball centre as ``geometry_msgs/msg/PointStamped``: ``header.stamp``
(sec, nanosec) is the time of the frame, ``point`` (x, y, z) the position in m, in the frame
``header.frame_id``. One topic of one file is one :class:`~spinback.data.trajectory.Trajectory`:
t is the stamp less the first stamp (s; exact to the nanosecond), and the frame_id travels in
``Trajectory.frame.notes`` and ``Trajectory.source`` (``FILE.mcap:/topic``).

The ``mcap`` and ``mcap-ros2-support`` packages (the ``[ros]`` extra) are imported only when a
file is read.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from spinback.data.segment import dropout_mask
from spinback.data.trajectory import WORLD, DataError, FrameTransform, Trajectory

__all__ = ["MAX_MESSAGES", "MAX_RECORD_BYTES", "POINT_STAMPED", "mcap_point_topics", "read_mcap"]

#: The message type read.
POINT_STAMPED = "geometry_msgs/msg/PointStamped"

#: The most messages of one topic read whole: about a million, an hour of one camera at 200 Hz
#: (as a CSV spinback reads whole); a longer topic is refused unless only its first messages
#: are asked for (``max_rows``).
MAX_MESSAGES = 1_000_000

#: The largest magnitude of a coordinate, m (the readers' :data:`MAX_VALUE` bound on a corrupt
#: field; a ROS point is in metres, so anything beyond is not a ball near a table either).
_MAX_COORDINATE = 1e10

_HINT = "install the [ros] extra: pip install 'spinback[ros]' (mcap, mcap-ros2-support)"


#: bytes, the largest record (a chunk of messages) read: a bag's chunks are a few MiB; a
#: corrupt length field must not allocate gigabytes.
MAX_RECORD_BYTES = 256 * 2**20


def _reader(handle: Any, decoders: bool = False) -> Any:
    """An MCAP reader of an open file, or a DataError naming the missing extra."""
    try:
        from mcap.reader import SeekingReader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError as exc:
        raise DataError(f"reading .mcap files needs the mcap packages: {_HINT} ({exc})") from exc
    return SeekingReader(
        handle,
        decoder_factories=[DecoderFactory()] if decoders else (),
        record_size_limit=MAX_RECORD_BYTES,
    )


def _corrupt(path: Path, exc: BaseException) -> DataError:
    return DataError(f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc})")


def mcap_point_topics(path: str | Path) -> dict[str, str]:
    """Every topic of an MCAP file with its message type (``/ball`` → ``geometry_msgs/...``).

    Raises:
        DataError: not an MCAP file, or one without a summary and unreadable to its end.
    """
    path = Path(path)
    with path.open("rb") as handle:  # a missing or unreadable file is an OSError, as elsewhere
        try:
            reader = _reader(handle)
            summary = reader.get_summary()
            if summary is not None:
                return {
                    c.topic: (summary.schemas[c.schema_id].name if c.schema_id else "")
                    for c in summary.channels.values()
                }
            # No summary (a recording cut short): the channels are found by reading it through.
            topics: dict[str, str] = {}
            for schema, channel, _message in reader.iter_messages(log_time_order=False):
                topics.setdefault(channel.topic, schema.name if schema is not None else "")
            return topics
        except (DataError, MemoryError):
            raise
        except Exception as exc:  # the parser raises many kinds on corrupt bytes (a seek past
            # the start of a short file is an OSError): all of them are the file's
            raise _corrupt(path, exc) from exc


def _pick_topic(path: Path, topics: dict[str, str], topic: str | None) -> str:
    listed = ", ".join(f"{name} ({kind or 'no schema'})" for name, kind in sorted(topics.items()))
    if topic is not None:
        if topic not in topics:
            raise DataError(f"{path}: no topic {topic!r} (topics: {listed or 'none'})")
        if topics[topic] != POINT_STAMPED:
            raise DataError(
                f"{path}: topic {topic!r} holds {topics[topic] or 'messages without a schema'}, "
                f"not {POINT_STAMPED}"
            )
        return topic
    points = sorted(name for name, kind in topics.items() if kind == POINT_STAMPED)
    if not points:
        raise DataError(f"{path}: no {POINT_STAMPED} topic (topics: {listed or 'none'})")
    if len(points) > 1:
        raise DataError(
            f"{path}: {len(points)} {POINT_STAMPED} topics ({', '.join(points)}); choose one "
            "with --topic"
        )
    return points[0]


def _number(where: str, name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DataError(f"{where}: {name} = {value!r} is not a number")
    x = float(value)
    if np.isnan(x):
        return x  # a dropout: the tracker saw no ball
    if not abs(x) <= _MAX_COORDINATE:
        raise DataError(f"{where}: {name} = {value!r} is not a position near a table")
    return x


def read_mcap(
    path: str | Path,
    *,
    topic: str | None = None,
    frame: FrameTransform | None = None,
    label: str | None = None,
    max_rows: int | None = None,
) -> Trajectory:
    """Read the ball positions of one ``geometry_msgs/msg/PointStamped`` topic of an MCAP file.

    Messages are taken in the order they were logged; their header stamps must increase. A
    point with a ``nan`` coordinate, at (0, 0, 0) or repeating the previous one exactly is a
    tracker dropout and is skipped (:func:`~spinback.data.segment.dropout_mask`).

    Args:
        path: the ``.mcap`` file.
        topic: the topic; None: the file's only PointStamped topic.
        frame: the rigid transform from the messages' frame_id into the world frame
            (:func:`spinback.data.frames.read_frame`); None: the points are in the world frame.
        label: optional class label.
        max_rows: read only the first this many messages; None reads them all, which a topic of
            more than :data:`MAX_MESSAGES` refuses.

    Returns:
        The trajectory, world frame, m; t in s from the first stamp.

    Raises:
        DataError: not an MCAP file, no (or no single) PointStamped topic, a message that does
            not decode, mixed frame_ids, stamps that do not increase, a coordinate beyond any
            table's reach, too many messages; the message names the file, topic and message.
    """
    path = Path(path)
    if max_rows is not None and max_rows < 1:
        raise ValueError(f"max_rows must be at least 1, got {max_rows!r}")
    chosen = _pick_topic(path, mcap_point_topics(path), topic)
    where = f"{path}:{chosen}"
    stamps: list[int] = []
    points: list[tuple[float, ...]] = []
    frame_id: str | None = None
    with path.open("rb") as handle:
        try:
            reader = _reader(handle, decoders=True)
            summary = reader.get_summary()
            for chunk in summary.chunk_indexes if summary is not None else ():
                # A corrupt size field must not make the decompressor allocate gigabytes.
                if chunk.uncompressed_size > MAX_RECORD_BYTES:
                    raise DataError(
                        f"{path}: a chunk unpacks to {chunk.uncompressed_size} bytes, more than "
                        f"{MAX_RECORD_BYTES}: a corrupt file?"
                    )
            messages = reader.iter_decoded_messages(topics=[chosen])
            for k, (_schema, _channel, _message, msg) in enumerate(messages):
                if max_rows is not None and k >= max_rows:
                    break
                if k >= MAX_MESSAGES:
                    raise DataError(
                        f"{where}: more than {MAX_MESSAGES} messages, more than one recording "
                        "spinback reads whole; cut the bag into one file per flight"
                    )
                at = f"{where} message {k}"
                stamp, point = msg.header.stamp, msg.point
                sec, nanosec = stamp.sec, stamp.nanosec
                if not all(isinstance(s, int) and not isinstance(s, bool) for s in (sec, nanosec)):
                    raise DataError(f"{at}: header.stamp is not integer sec, nanosec")
                stamps.append(sec * 1_000_000_000 + nanosec)
                points.append(tuple(_number(at, f"point.{c}", getattr(point, c)) for c in "xyz"))
                fid = str(msg.header.frame_id)
                if frame_id is None:
                    frame_id = fid
                elif fid != frame_id:
                    raise DataError(
                        f"{at}: header.frame_id {fid!r} differs from the first message's "
                        f"{frame_id!r}; one trajectory is in one frame"
                    )
        except (DataError, MemoryError):
            raise
        except Exception as exc:  # the parser raises many kinds on corrupt bytes
            raise DataError(
                f"{where}: a message cannot be read ({type(exc).__name__}: {exc})"
            ) from exc
    if not stamps:
        raise DataError(f"{where}: the topic holds no message")
    ns = np.asarray(stamps, dtype=np.int64)
    back = np.flatnonzero(np.diff(ns) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise DataError(
            f"{where} message {i}: header.stamp is not increasing "
            f"({int(ns[i - 1])} ns then {int(ns[i])} ns)"
        )
    p = np.asarray(points, dtype=np.float64)
    seen = np.all(np.isfinite(p), axis=1)
    keep = seen & ~dropout_mask(np.where(seen[:, None], p, 0.0), None)
    if not keep.any():
        raise DataError(f"{where}: no valid point (every message is a dropout)")
    t = (ns - ns[0]).astype(np.float64) * 1e-9
    transform = frame or WORLD
    said = f"ROS frame_id {frame_id!r} of {chosen}, first stamp {int(ns[0])} ns"
    transform = dataclasses.replace(
        transform, notes=f"{transform.notes}; {said}" if transform.notes else said
    )
    return Trajectory(
        t=t[keep],
        positions=transform.positions(p[keep]),
        source=where,
        frame=transform,
        label=label,
    )
