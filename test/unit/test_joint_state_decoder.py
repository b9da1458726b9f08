"""nodes/messages.JointStateDecoder: serialized joint_states to values, checked like
joint_state_from_msg, with the work skipped for a reading that did not change."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from orthoglide_ros.core.errors import MessageError
from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.nodes.messages import JointStateDecoder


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


def test_a_reading_that_differs_only_in_stamp_and_effort_skips_deserialisation(monkeypatch) -> None:
    """At rest every message differs from the last only in its stamp and efforts: its bytes
    say so and it is not deserialized; any other difference (a position, the number of
    efforts) is decoded and checked again."""
    import orthoglide_ros.nodes.messages as messages
    calls = []
    original = messages.deserialize_message
    monkeypatch.setattr(messages, 'deserialize_message',
                        lambda data, kind: calls.append(1) or original(data, kind))
    decoder = JointStateDecoder()
    first = decoder.decode(serialized([0.2, 0.21, 0.22], stamp_s=1))
    again = decoder.decode(serialized([0.2, 0.21, 0.22], effort=(7.0, 8.0, 9.0), stamp_s=5))
    assert len(calls) == 1 and again[0] == 5_000_000_000 and again[1] is first[1]
    moved = decoder.decode(serialized([0.2, 0.21, 0.23], stamp_s=6))
    assert len(calls) == 2 and np.array_equal(moved[1], [0.2, 0.21, 0.23])
    with pytest.raises(MessageError, match='NaN'):
        decoder.decode(serialized([0.2, 0.21, float('nan')], stamp_s=7))
    two_efforts = decoder.decode(serialized([0.2, 0.21, 0.23], effort=(1.0, 2.0), stamp_s=8))
    assert len(calls) == 4 and two_efforts[0] == 8_000_000_000
    decoder.decode(serialized([0.2, 0.21, 0.23], effort=(1.0, 2.0), stamp_s=9))
    assert len(calls) == 5, 'without three efforts at the end every message is decoded'
