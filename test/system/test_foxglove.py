"""The live Foxglove stream, seen by a WebSocket client speaking the SDK's `foxglove.sdk.v1`
protocol: the suite's topics advertised as ROS 2 channels (ros2msg schema, CDR), subscription,
and messages that arrive byte for byte as DDS delivered them and decode."""
from __future__ import annotations

import json
import struct
import time

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from websockets.sync.client import connect

from orthoglide_ros.bag.definitions import full_definition
from orthoglide_ros.core.machine import JOINT_NAMES
from support.panel import free_port, start_foxglove
from support.running_suite import MACHINE, RunningSuite

MESSAGE_DATA = 1          # server binary opcode: u32 subscription id, u64 log time, payload


def _advertised(socket, wanted: set[str], timeout: float = 30.0) -> dict[str, dict]:
    """topic -> channel, once every topic in ``wanted`` has been advertised."""
    channels: dict[str, dict] = {}
    deadline = time.monotonic() + timeout
    while not wanted <= set(channels):
        assert time.monotonic() < deadline, f'not advertised: {wanted - set(channels)}'
        message = socket.recv(timeout=timeout)
        if isinstance(message, str) and json.loads(message)['op'] == 'advertise':
            channels.update({c['topic']: c for c in json.loads(message)['channels']})
    return channels


def test_channels_subscription_and_raw_cdr_messages(running: RunningSuite) -> None:
    port = free_port()
    process = start_foxglove(running.lease.environment(), running.directory, port)
    try:
        with connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                     max_size=None) as socket:
            assert socket.subprotocol == 'foxglove.sdk.v1'
            assert json.loads(socket.recv(timeout=10))['op'] == 'serverInfo'
            channels = _advertised(socket, {'/joint_states', '/driver_status', '/scene', '/tf',
                                            '/actuator_limits'})
            states = channels['/joint_states']
            assert (states['encoding'], states['schemaName'], states['schemaEncoding']) == \
                ('cdr', 'sensor_msgs/msg/JointState', 'ros2msg')
            assert states['schema'] == full_definition('sensor_msgs/msg/JointState')
            assert channels['/driver_status']['schemaName'] == 'diagnostic_msgs/msg/DiagnosticStatus'
            assert channels['/scene']['schemaName'] == 'foxglove.SceneUpdate'

            topics = ('/joint_states', '/scene', '/tf', '/actuator_limits')
            socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': index, 'channelId': channels[topic]['id']} for index, topic in enumerate(topics)]}))
            received: dict[str, list[bytes]] = {topic: [] for topic in topics}
            deadline = time.monotonic() + 30.0
            while min(len(v) for v in received.values()) < 3:
                assert time.monotonic() < deadline, {k: len(v) for k, v in received.items()}
                message = socket.recv(timeout=10)
                if isinstance(message, bytes) and message[0] == MESSAGE_DATA:
                    subscription, _ = struct.unpack_from('<IQ', message, 1)
                    received[topics[subscription]].append(message[13:])
    finally:
        assert process.stop(15.0) == 0, process.output()
    assert 'Traceback' not in process.output()

    for payload in received['/joint_states']:
        state = deserialize_message(payload, JointState)
        assert list(state.name) == list(JOINT_NAMES) and len(state.position) == 3
    # No re-encoding: the forwarded bytes are those a raw subscription gets from DDS.
    raw = running.joint_states.messages
    assert set(received['/joint_states']) & set(raw)
    limits = json.loads(received['/actuator_limits'][0])
    assert limits['velocity'] == pytest.approx(float(np.min(MACHINE.max_actuator_velocity)))
    assert limits['acceleration_min'] == pytest.approx(-float(np.min(MACHINE.max_actuator_acceleration)))
    assert all(len(payload) > 100 for payload in received['/scene'])

