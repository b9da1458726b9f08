"""Serialized chunks (bag/cdr encoders, nodes/messages.*_chunk_to_cdr): what the nodes publish
deserializes, with rclpy's own type support, to the message the *_chunk_to_msg builders make."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from orthoglide_ros.bag.cdr import decode_multi_dof_trajectory, decode_joint_trajectory
from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.nodes.messages import (
    cartesian_chunk_to_cdr, cartesian_chunk_to_msg, joint_chunk_to_cdr, joint_chunk_to_msg,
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
