"""Tiny ROS 2 MCAP files written with mcap-ros2-support's own writer, for the reader's tests."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="the [ros] extra (mcap, mcap-ros2-support) is missing")

from mcap_ros2.writer import Writer

#: The concatenated message definition ``ros2 bag record`` stores for PointStamped.
POINT_STAMPED_DEF = """std_msgs/Header header
geometry_msgs/Point point
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
"""

#: ns, a Unix time of a recording (2023-11-14).
START_NS = 1_700_000_000_123_456_789


def point_message(ns: int, p: Sequence[float], frame_id: str = "table") -> dict:
    """A PointStamped as the writer's dict: stamp ``ns`` (Unix ns), point ``p`` (m)."""
    return {
        "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": frame_id},
        "point": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
    }


def write_points(
    path: Path,
    t: np.ndarray,
    positions: np.ndarray,
    *,
    topic: str = "/ball/position",
    frame_id: str = "table",
    extra_topics: Sequence[str] = (),
    chatter: bool = False,
) -> Path:
    """Write ``positions`` (T, 3) m stamped ``START_NS + t`` (s) on ``topic``; the same points
    on each of ``extra_topics``; with ``chatter`` a std_msgs/String topic beside them."""
    with path.open("wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef("geometry_msgs/msg/PointStamped", POINT_STAMPED_DEF)
        string = writer.register_msgdef("std_msgs/msg/String", "string data\n")
        for ti, p in zip(t, positions, strict=True):
            ns = START_NS + round(float(ti) * 1e9)
            for name in (topic, *extra_topics):
                writer.write_message(name, schema, point_message(ns, p, frame_id), log_time=ns)
            if chatter:
                writer.write_message("/rosout", string, {"data": "hello"}, log_time=ns)
        writer.finish()
    return path
