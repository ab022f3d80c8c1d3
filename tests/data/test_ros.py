"""The ROS 2 MCAP reader: stamps and points of a PointStamped topic, topic choice, bad files."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.data import DataError, load_trajectories, mcap_point_topics, read_mcap
from spinback.data.frames import frame_from_dict
from tests.data.mcap_files import START_NS, point_message, write_points

T = np.arange(6) * 0.005
P = np.column_stack([0.02 * np.arange(6), -1.2 + 0.03 * np.arange(6), 0.3 - 0.01 * np.arange(6)])


def test_round_trip_of_stamps_points_and_frame_id(tmp_path) -> None:
    path = write_points(tmp_path / "ball.mcap", T, P, frame_id="table_link", chatter=True)
    assert mcap_point_topics(path) == {
        "/ball/position": "geometry_msgs/msg/PointStamped",
        "/rosout": "std_msgs/msg/String",
    }
    tr = read_mcap(path)
    # t from the first stamp, to the nanosecond (not Unix seconds rounded in float64).
    np.testing.assert_allclose(tr.t, T, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tr.positions, P)
    assert tr.source == f"{path}:/ball/position"
    assert tr.frame.name == "world"
    assert "'table_link'" in tr.frame.notes and str(START_NS) in tr.frame.notes
    assert len(read_mcap(path, max_rows=4)) == 4


def test_a_frame_maps_the_points_and_keeps_its_name(tmp_path) -> None:
    path = write_points(tmp_path / "ball.mcap", T, P)
    frame = frame_from_dict({"name": "rig", "translation": [0.0, 0.0, -0.76]})
    tr = read_mcap(path, frame=frame)
    np.testing.assert_allclose(tr.positions, P - [0.0, 0.0, 0.76])
    assert tr.frame.name == "rig" and "'table'" in tr.frame.notes


def test_topic_choice(tmp_path) -> None:
    path = write_points(tmp_path / "two.mcap", T, P, extra_topics=["/ball/raw"])
    with pytest.raises(DataError, match=r"2 geometry_msgs/msg/PointStamped topics.*--topic"):
        read_mcap(path)
    assert len(read_mcap(path, topic="/ball/raw")) == len(T)
    with pytest.raises(DataError, match=r"no topic '/nope' \(topics: /ball/position"):
        read_mcap(path, topic="/nope")
    chat = write_points(tmp_path / "chat.mcap", T, P, chatter=True)
    with pytest.raises(DataError, match="holds std_msgs/msg/String, not"):
        read_mcap(chat, topic="/rosout")


def test_dropouts_are_skipped(tmp_path) -> None:
    q = P.copy()
    q[2] = np.nan
    q[4] = q[3]  # a tracker holding its last value
    tr = read_mcap(write_points(tmp_path / "d.mcap", T, q))
    np.testing.assert_allclose(tr.t, T[[0, 1, 3, 5]], atol=1e-12)


def test_bad_files_are_data_errors(tmp_path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(DataError, match=r"junk\.mcap: not a readable MCAP file"):
        read_mcap(junk)
    good = write_points(tmp_path / "ball.mcap", T, P).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good[: len(good) // 2])
    with pytest.raises(DataError, match=r"cut\.mcap"):
        read_mcap(cut)
    back = write_points(tmp_path / "back.mcap", T[[0, 1, 1, 2]], P[:4])
    with pytest.raises(DataError, match=r"message 2: header\.stamp is not increasing"):
        read_mcap(back)
    far = P.copy()
    far[1, 0] = 1e12
    with pytest.raises(DataError, match=r"message 1: point.x .* not a position"):
        read_mcap(write_points(tmp_path / "far.mcap", T, far))


def test_mixed_frame_ids_are_refused(tmp_path) -> None:
    from mcap_ros2.writer import Writer

    from tests.data.mcap_files import POINT_STAMPED_DEF

    path = tmp_path / "mixed.mcap"
    with path.open("wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef("geometry_msgs/msg/PointStamped", POINT_STAMPED_DEF)
        for k, fid in enumerate(["table", "table", "camera"]):
            ns = START_NS + k * 5_000_000
            writer.write_message("/ball", schema, point_message(ns, P[k], fid), log_time=ns)
        writer.finish()
    with pytest.raises(DataError, match=r"message 2: header.frame_id 'camera' differs"):
        read_mcap(path)


def test_load_trajectories_reads_mcap_files_and_folders(tmp_path) -> None:
    write_points(tmp_path / "a.mcap", T, P)
    write_points(tmp_path / "b.mcap", T, P + 0.1)
    trajs = load_trajectories(tmp_path)
    assert [tr.source for tr in trajs] == [f"{tmp_path / n}.mcap:/ball/position" for n in "ab"]
    np.testing.assert_allclose(trajs[1].positions, P + 0.1)
    with pytest.raises(ValueError, match="units='mm' applies to CSV"):
        load_trajectories(tmp_path / "a.mcap", units="mm")


def test_damaged_files_give_data_errors_only(tmp_path) -> None:
    """Every truncation and many corrupted bytes of a good file: a result or a DataError, never
    another exception (the parser's own errors are the file's)."""
    good = write_points(tmp_path / "good.mcap", T, P, chatter=True).read_bytes()
    rng = np.random.default_rng(0)
    damaged = [good[:n] for n in range(0, len(good), 23)]
    for _ in range(150):
        b = bytearray(good)
        for k in rng.integers(0, len(b), size=3):
            b[int(k)] = int(rng.integers(0, 256))
        damaged.append(bytes(b))
    bad = tmp_path / "bad.mcap"
    refused = 0
    for data in damaged:
        bad.write_bytes(data)
        try:
            tr = read_mcap(bad)
        except DataError:
            refused += 1
            continue
        assert len(tr) <= len(T)
    assert refused > len(damaged) // 4
