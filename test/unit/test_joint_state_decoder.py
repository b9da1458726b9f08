"""nodes/messages.JointStateDecoder: serialized joint_states to values, checked like
joint_state_from_msg, with the work skipped for a reading that did not change."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from orthoglide_ros.core.errors import MessageError
from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.nodes.messages import JointStateDecoder, joint_state_from_msg


def serialized(position, effort=(1.0, 2.0, 3.0), stamp_s: int = 1, velocity=(0.0, 0.0, 0.0),
               names=JOINT_NAMES) -> bytes:
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=list(effort))
    msg.header.stamp.sec = stamp_s
    return serialize_message(msg)


def test_an_unchanged_reading_gives_the_same_arrays_with_its_own_stamp() -> None:
    decoder = JointStateDecoder()
    first = decoder.decode(serialized([0.2, 0.21, 0.22], effort=(1.0, 2.0, 3.0), stamp_s=1))
    again = decoder.decode(serialized([0.2, 0.21, 0.22], effort=(4.0, 5.0, 6.0), stamp_s=2))
    assert (first[0], again[0]) == (1_000_000_000, 2_000_000_000)
    assert again[1] is first[1] and again[2] is first[2]
    assert np.array_equal(first[1], [0.2, 0.21, 0.22])


def test_a_changed_reading_is_converted_again_in_joint_order() -> None:
    decoder = JointStateDecoder()
    first = decoder.decode(serialized([0.2, 0.2, 0.2]))
    moved = decoder.decode(serialized([0.2, 0.2, 0.2], velocity=(0.0, 0.0, 0.1)))
    assert moved[2] is not first[2] and np.array_equal(moved[2], [0.0, 0.0, 0.1])
    swapped = decoder.decode(serialized([0.3, 0.1, 0.2], names=reversed(JOINT_NAMES)))
    assert np.array_equal(swapped[1], [0.2, 0.1, 0.3])


@pytest.mark.parametrize('message, reason', [
    (serialized([0.2, 0.2, float('nan')]), 'NaN or Inf'),
    (serialized([0.2, 0.2]), 'position has 2 values'),
    (serialized([0.2] * 3, names=('a', 'b', 'c')), 'joint names'),
])
def test_a_malformed_reading_is_refused_every_time_it_comes(message: bytes, reason: str) -> None:
    decoder = JointStateDecoder()
    good = serialized([0.2, 0.2, 0.2])
    decoder.decode(good)
    for _ in range(2):
        with pytest.raises(MessageError, match=reason):
            decoder.decode(message)
    assert np.array_equal(decoder.decode(good)[1], [0.2, 0.2, 0.2])


def test_a_reading_in_the_same_layout_is_read_without_deserialisation(monkeypatch) -> None:
    """The driver's messages keep one layout: after the first, a message whose bytes outside
    the stamp and the values equal the last good one's is read at the same offsets, not
    deserialized, and checked just the same; at rest (the stamp and the efforts change) it
    gives the same arrays. Another layout (names in another order, two efforts) is decoded."""
    import orthoglide_ros.nodes.messages as messages
    calls = []
    original = messages.deserialize_message
    monkeypatch.setattr(messages, 'deserialize_message',
                        lambda data, kind: calls.append(1) or original(data, kind))
    decoder = JointStateDecoder()
    first = decoder.decode(serialized([0.2, 0.21, 0.22], stamp_s=1))
    again = decoder.decode(serialized([0.2, 0.21, 0.22], effort=(7.0, 8.0, 9.0), stamp_s=5))
    assert len(calls) == 1 and again[0] == 5_000_000_000 and again[1] is first[1]
    moved = decoder.decode(serialized([0.2, 0.21, 0.23], velocity=(0.0, 0.0, 0.5), stamp_s=6))
    assert len(calls) == 1 and moved[0] == 6_000_000_000
    assert np.array_equal(moved[1], [0.2, 0.21, 0.23]) and np.array_equal(moved[2], [0, 0, 0.5])
    for bad, reason in (([0.2, 0.21, float('nan')], 'position contains NaN'),
                        ([0.2, float('inf'), 0.2], 'position contains NaN')):
        with pytest.raises(MessageError, match=reason):
            decoder.decode(serialized(bad, stamp_s=7))
    with pytest.raises(MessageError, match='velocity contains NaN'):
        decoder.decode(serialized([0.2] * 3, velocity=(0.0, float('nan'), 0.0), stamp_s=7))
    assert len(calls) == 1
    swapped = decoder.decode(serialized([0.3, 0.1, 0.2], names=list(reversed(JOINT_NAMES))))
    assert len(calls) == 2 and np.array_equal(swapped[1], [0.2, 0.1, 0.3])
    swapped = decoder.decode(serialized([0.4, 0.1, 0.2], names=list(reversed(JOINT_NAMES))))
    assert len(calls) == 2 and np.array_equal(swapped[1], [0.2, 0.1, 0.4])
    two_efforts = decoder.decode(serialized([0.2, 0.21, 0.23], effort=(1.0, 2.0), stamp_s=8))
    assert len(calls) == 3 and two_efforts[0] == 8_000_000_000
    decoder.decode(serialized([0.2, 0.21, 0.23], effort=(1.0, 2.0), stamp_s=9))
    assert len(calls) == 4, 'efforts not one per joint: every message is deserialized'


@settings(max_examples=80, deadline=None)
@given(readings=st.lists(st.tuples(st.lists(st.floats(width=64), min_size=3, max_size=3),
                                   st.booleans(), st.booleans()), min_size=1, max_size=12))
def test_every_reading_decodes_as_joint_state_from_msg_does(readings) -> None:
    """A sequence of readings, some repeated, some with NaN, some without velocities: the
    decoder's answer for each is joint_state_from_msg's, refusal reasons included."""
    decoder = JointStateDecoder()
    for stamp, (values, with_velocity, repeat) in enumerate(readings):
        velocity = [v * 0.5 for v in values] if with_velocity else []
        for again in range(1 + repeat):
            msg = JointState(name=list(JOINT_NAMES), position=values, velocity=velocity,
                             effort=[1.0, 2.0, float(again)])
            msg.header.stamp.sec = stamp
            try:
                expected = joint_state_from_msg(msg)
            except MessageError as error:
                with pytest.raises(MessageError) as refused:
                    decoder.decode(serialize_message(msg))
                assert str(refused.value) == str(error)
                continue
            got = decoder.decode(serialize_message(msg))
            assert got[0] == expected[0] and np.array_equal(got[1], expected[1])
            assert (got[2] is None) == (expected[2] is None)
            assert got[2] is None or np.array_equal(got[2], expected[2])
