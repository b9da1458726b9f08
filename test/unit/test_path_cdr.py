"""Serialized paths (bag/cdr.decode_path, nodes/messages.path_from_cdr): what the trajectory
node reads from its raw `path` subscription is what rclpy's own type support deserializes, for
poses whose frames share one size (read at once) and for mixed ones (pose by pose); a pose in
another frame and a malformed message are refused with the reason."""
from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message

from orthoglide_ros.core.errors import MessageError
from orthoglide_ros.nodes.messages import path_from_cdr

FRAME = 'orthoglide_base'
COORDINATE = st.floats(allow_nan=False, width=64)


def path_message(points: list[tuple[float, float, float]], frames: list[str],
                 header_frame: str = FRAME) -> Path:
    msg = Path()
    msg.header.frame_id = header_frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000, 123_456_789
    for (x, y, z), frame in zip(points, frames):
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.header.stamp.sec = 7
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


@settings(max_examples=80, deadline=None)
@given(points=st.lists(st.tuples(COORDINATE, COORDINATE, COORDINATE), max_size=30),
       data=st.data())
def test_a_serialized_path_reads_as_rclpy_deserializes_it(points, data) -> None:
    frames = data.draw(st.lists(st.sampled_from(['', FRAME]), min_size=len(points),
                                max_size=len(points)))
    data_bytes = serialize_message(path_message(points, frames))
    header, decoded = path_from_cdr(data_bytes, FRAME)
    reference = deserialize_message(data_bytes, Path)
    assert header == reference.header
    expected = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                         for p in reference.poses]).reshape(-1, 3)
    assert decoded.shape == expected.shape and np.array_equal(decoded, expected)


def test_a_long_path_in_one_frame_reads_back_exactly() -> None:
    rng = np.random.default_rng(3)
    points = rng.normal(size=(5000, 3))
    header, decoded = path_from_cdr(serialize_message(path_message(
        [tuple(p) for p in points], [FRAME] * len(points))), FRAME)
    assert header.frame_id == FRAME and header.stamp.nanosec == 123_456_789
    assert np.array_equal(decoded, points)


@pytest.mark.parametrize('frames, refused', [
    ([FRAME, FRAME, 'map', FRAME], "pose 2: frame_id must be 'orthoglide_base' or empty, got 'map'"),
    ([FRAME, 'orthoglide_bass', FRAME], "pose 1: frame_id must be 'orthoglide_base' or empty, got 'orthoglide_bass'"),
    (['', '', FRAME, 'a', 'b'], "pose 3: frame_id must be 'orthoglide_base' or empty, got 'a'"),
])
def test_a_pose_in_another_frame_is_refused_with_its_index(frames, refused) -> None:
    data_bytes = serialize_message(path_message([(0.0, 0.0, 0.0)] * len(frames), frames))
    with pytest.raises(MessageError) as error:
        path_from_cdr(data_bytes, FRAME)
    assert str(error.value) == refused


def test_a_truncated_or_foreign_message_is_refused() -> None:
    data_bytes = serialize_message(path_message([(0.1, 0.2, 0.3)] * 10, [FRAME] * 10))
    for cut in (1, 8, 57, 300, len(data_bytes) - 8):
        with pytest.raises(MessageError, match='nav_msgs/msg/Path'):
            path_from_cdr(data_bytes[:-cut], FRAME)
    with pytest.raises(MessageError, match='encapsulation'):
        path_from_cdr(b'\x00\x00' + data_bytes[2:], FRAME)
    with pytest.raises(MessageError, match='too short'):
        path_from_cdr(data_bytes[:3], FRAME)
