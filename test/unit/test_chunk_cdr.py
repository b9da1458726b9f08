"""Serialized chunks (bag/cdr, nodes/messages.*_chunk_to/from_cdr): what the nodes publish
deserializes, with rclpy's own type support, to the message the *_chunk_to_msg builders make,
and what they read from raw subscriptions is what *_chunk_from_msg reads, refusals and their
reasons included."""
from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, Transform, TwistStamped
from hypothesis import given, settings, strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from orthoglide_ros.bag.cdr import (
    JointStateEncoder, StampedEncoder, decode_joint_trajectory, decode_multi_dof_trajectory,
)
from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.errors import MessageError
from orthoglide_ros.nodes.messages import (
    cartesian_chunk_from_cdr, cartesian_chunk_from_msg, cartesian_chunk_to_cdr,
    cartesian_chunk_to_msg, joint_chunk_from_cdr, joint_chunk_from_msg, joint_chunk_to_cdr,
    joint_chunk_to_msg,
)

FRAME = 'orthoglide_base'


def random_chunk(count: int, seed: int) -> TrajectoryChunk:
    rng = np.random.default_rng(seed)
    return TrajectoryChunk(stamp_ns=int(rng.integers(0, (2 ** 31 - 1) * 10 ** 9)),
                           time_from_start=np.cumsum(rng.uniform(1e-4, 0.5, count)),
                           positions=rng.normal(size=(count, 3)),
                           velocities=rng.normal(size=(count, 3)),
                           accelerations=rng.normal(size=(count, 3)))


@settings(max_examples=60, deadline=None)
@given(count=st.integers(1, 40), seed=st.integers(0, 2 ** 32 - 1))
def test_serialized_chunks_equal_the_built_messages(count: int, seed: int) -> None:
    chunk = random_chunk(count, seed)
    assert deserialize_message(joint_chunk_to_cdr(chunk), JointTrajectory) == joint_chunk_to_msg(chunk)
    assert (deserialize_message(cartesian_chunk_to_cdr(chunk, FRAME), MultiDOFJointTrajectory)
            == cartesian_chunk_to_msg(chunk, FRAME))


def test_a_long_chunk_reads_back_exactly_with_the_checkers_decoders() -> None:
    chunk = random_chunk(500, 7)
    for decoded in (decode_joint_trajectory(joint_chunk_to_cdr(chunk)),
                    decode_multi_dof_trajectory(cartesian_chunk_to_cdr(chunk, FRAME))):
        assert decoded.stamp_ns == chunk.stamp_ns
        assert np.array_equal(decoded.table[:, 1:4], chunk.positions)
        assert np.array_equal(decoded.table[:, 4:7], chunk.velocities)
        assert np.array_equal(decoded.table[:, 7:10], chunk.accelerations)
        assert np.allclose(decoded.table[:, 0], chunk.time_from_start, atol=1e-9, rtol=0)


def same_chunk(a: TrajectoryChunk, b: TrajectoryChunk) -> bool:
    return a.stamp_ns == b.stamp_ns and all(
        np.array_equal(getattr(a, name), getattr(b, name))
        for name in ('time_from_start', 'positions', 'velocities', 'accelerations'))


@settings(max_examples=40, deadline=None)
@given(count=st.integers(1, 40), seed=st.integers(0, 2 ** 32 - 1))
def test_serialized_chunks_read_back_as_the_message_readers_read_them(count: int, seed: int) -> None:
    chunk = random_chunk(count, seed)
    joint, cartesian = joint_chunk_to_msg(chunk), cartesian_chunk_to_msg(chunk, FRAME)
    joint.joint_names = list(reversed(joint.joint_names))       # any order of the actuators
    for data in (serialize_message(joint), joint_chunk_to_cdr(chunk)):
        assert same_chunk(joint_chunk_from_cdr(data), joint_chunk_from_msg(deserialize_message(
            data, JointTrajectory)))
    for data in (serialize_message(cartesian), cartesian_chunk_to_cdr(chunk, FRAME)):
        assert same_chunk(cartesian_chunk_from_cdr(data, FRAME), cartesian_chunk_from_msg(
            deserialize_message(data, MultiDOFJointTrajectory), FRAME))


def joint_message(**changes) -> JointTrajectory:
    msg = joint_chunk_to_msg(random_chunk(3, 1))
    for name, value in changes.items():
        setattr(msg, name, value)
    return msg


def short_velocities() -> JointTrajectory:
    msg = joint_message()
    msg.points[1].velocities = [0.0, 0.0]
    return msg


def nan_position() -> JointTrajectory:
    msg = joint_message()
    msg.points[2].positions = [0.0, float('nan'), 0.0]
    return msg


def two_transforms() -> MultiDOFJointTrajectory:
    msg = cartesian_chunk_to_msg(random_chunk(3, 1), FRAME)
    msg.points[1].transforms = [Transform(), Transform()]
    return msg


@pytest.mark.parametrize('msg', [
    joint_message(joint_names=['a', 'b', 'c']), joint_message(points=[]), short_velocities(),
    nan_position()], ids=['names', 'no points', 'short velocities', 'NaN'])
def test_a_malformed_joint_chunk_is_refused_with_the_message_readers_reason(msg) -> None:
    with pytest.raises(MessageError) as expected:
        joint_chunk_from_msg(msg)
    with pytest.raises(MessageError) as refused:
        joint_chunk_from_cdr(serialize_message(msg))
    assert str(refused.value) == str(expected.value)


@pytest.mark.parametrize('msg', [
    cartesian_chunk_to_msg(random_chunk(2, 1), 'world'), two_transforms(),
    MultiDOFJointTrajectory(header=cartesian_chunk_to_msg(random_chunk(1, 1), FRAME).header,
                            joint_names=['tool'])], ids=['frame', 'two transforms', 'no points'])
def test_a_malformed_cartesian_chunk_is_refused_with_the_message_readers_reason(msg) -> None:
    with pytest.raises(MessageError) as expected:
        cartesian_chunk_from_msg(msg, FRAME)
    with pytest.raises(MessageError) as refused:
        cartesian_chunk_from_cdr(serialize_message(msg), FRAME)
    assert str(refused.value) == str(expected.value)


def test_a_truncated_chunk_is_refused() -> None:
    data = joint_chunk_to_cdr(random_chunk(5, 3))
    for end in (10, 60, len(data) - 9):
        with pytest.raises(MessageError):
            joint_chunk_from_cdr(data[:end])


@settings(max_examples=60, deadline=None)
@given(stamp_ns=st.integers(0, (2 ** 31 - 1) * 10 ** 9),
       values=st.lists(st.floats(width=64, allow_nan=False), min_size=9, max_size=9))
def test_encoded_joint_states_equal_the_built_messages(stamp_ns: int, values: list[float]) -> None:
    names = ('actuator_1', 'actuator_2', 'actuator_3')
    data = JointStateEncoder(names).encode(stamp_ns, values[0:3], values[3:6], values[6:9])
    expected = JointState(name=list(names), position=values[0:3], velocity=values[3:6],
                          effort=values[6:9])
    expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    assert deserialize_message(data, JointState) == expected
    # The same reading at another time differs in the stamp's bytes only (the padding is
    # zero): what JointStateDecoder's fast path compares.
    later = JointStateEncoder(names).encode(stamp_ns + 2_000_001, values[0:3], values[3:6],
                                            values[6:9])
    assert len(later) == len(data) and later[12:] == data[12:]


@settings(max_examples=60, deadline=None)
@given(stamp_ns=st.integers(0, (2 ** 31 - 1) * 10 ** 9),
       values=st.lists(st.floats(width=64, allow_nan=False), min_size=6, max_size=6),
       frame=st.sampled_from(['', 'a', 'orthoglide_base', 'abcdefg']))
def test_encoded_stamped_points_and_twists_equal_the_built_messages(stamp_ns: int,
                                                                     values: list[float],
                                                                     frame: str) -> None:
    point = PointStamped()
    twist = TwistStamped()
    for msg in (point, twist):
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    point.point.x, point.point.y, point.point.z = values[:3]
    twist.twist.linear.x, twist.twist.linear.y, twist.twist.linear.z = values[:3]
    twist.twist.angular.x, twist.twist.angular.y, twist.twist.angular.z = values[3:]
    assert deserialize_message(StampedEncoder(frame, 3).encode(stamp_ns, values[:3]),
                               PointStamped) == point
    assert deserialize_message(StampedEncoder(frame, 6).encode(stamp_ns, values),
                               TwistStamped) == twist
