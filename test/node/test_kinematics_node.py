"""kinematics_node over real DDS, in its own process: IK of cartesian_reference sample for sample,
refusals with status, FK of joint_states and the machine markers."""
from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, TwistStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from orthoglide_ros.mapping.joint_space import joint_chunk
from orthoglide_ros.core.kinematics import forward_kinematics, inverse_jacobian, inverse_kinematics
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.nodes.common import COMMAND_QOS, STATE_QOS, STATUS_QOS
from orthoglide_ros.nodes.messages import (
    cartesian_chunk_to_msg, joint_chunk_from_msg, ns_to_time, time_to_ns,
)
from support.pipeline import prime, status_values
from support.ros import wait_until
from support.streams import cartesian_walk

MACHINE = load_machine()
L = MACHINE.leg_length
FRAME = MACHINE.frame_id
PROBE_STAMP_NS = 1      # the priming chunk's stamp; a repeated probe may come through late


def mapped(inbox) -> list:
    """joint_reference messages other than the probes."""
    return [m for m in inbox.messages if time_to_ns(m.header.stamp) != PROBE_STAMP_NS]


@pytest.fixture
def kinematics(launcher, ros_client):
    node = launcher.start('kinematics_node')
    client = ros_client
    inboxes = {
        'joint_reference': client.subscribe(JointTrajectory, 'joint_reference', COMMAND_QOS),
        'status': client.subscribe(DiagnosticStatus, 'kinematics_status', STATUS_QOS),
    }
    publisher = client.publisher(MultiDOFJointTrajectory, 'cartesian_reference', COMMAND_QOS)
    client.wait_for_subscribers(publisher)
    probe = cartesian_walk(np.zeros(3), np.zeros(3), PROBE_STAMP_NS, 1)
    prime(lambda: publisher.publish(cartesian_chunk_to_msg(probe, FRAME)), inboxes['joint_reference'])
    yield node, client, publisher, inboxes
    assert node.alive(), node.output()


def test_ik_output_matches_the_pure_core_sample_for_sample(kinematics) -> None:
    _, _, publisher, inboxes = kinematics
    chunks = [cartesian_walk(np.array([0.01, -0.02, 0.03]), np.array([0.2, 0.1, -0.15]),
                             10_000_000_000 + k * 20_000_000, 20, first_index=20 * k)
              for k in range(5)]
    for chunk in chunks:
        publisher.publish(cartesian_chunk_to_msg(chunk, FRAME))
    received = wait_until(lambda: len(mapped(inboxes['joint_reference'])) >= 5
                          and mapped(inboxes['joint_reference']), 20.0, 'five joint_reference chunks')
    for chunk, msg in zip(chunks, received):
        assert list(msg.joint_names) == ['actuator_x', 'actuator_y', 'actuator_z']
        joints, expected = joint_chunk_from_msg(msg), joint_chunk(chunk, L)
        assert joints.stamp_ns == chunk.stamp_ns
        assert np.array_equal(joints.times_ns, chunk.times_ns)
        assert np.array_equal(joints.positions, expected.positions)
        assert np.array_equal(joints.velocities, expected.velocities)
        assert np.array_equal(joints.accelerations, expected.accelerations)


def test_a_chunk_with_an_unreachable_sample_is_refused_and_named(kinematics) -> None:
    node, _, publisher, inboxes = kinematics
    bad = cartesian_walk(np.zeros(3), np.array([0.0, 100.0, 0.0]), 20_000_000_000, 6)  # 0.1 m/ms
    good = cartesian_walk(np.zeros(3), np.zeros(3), 30_000_000_000, 3)
    publisher.publish(cartesian_chunk_to_msg(bad, FRAME))
    status = inboxes['status'].wait_for(
        lambda ms: next((m for m in ms if status_values(m).get('state') == 'refused'), None),
        20.0, 'a refusal on kinematics_status')
    values = status_values(status)
    assert values['sample'] == '4' and 'out of reach' in values['reason']   # y = 0.4 m > L
    # (The good chunk only now: its 'ok' status could replace the refusal in the keep-last-1
    # status history before this client has it.)
    publisher.publish(cartesian_chunk_to_msg(good, FRAME))
    ok = inboxes['status'].wait_for(
        lambda ms: status_values(ms[-1]) if status_values(ms[-1])['state'] == 'ok' else None,
        20.0, 'ok again after the good chunk')
    assert 'out of reach' in ok['last_refusal'] and ok['refused'] == '1'
    received = wait_until(lambda: mapped(inboxes['joint_reference']), 20.0, 'the good chunk')
    # Messages on one topic arrive in order: the refused chunk would have come first.
    assert [time_to_ns(m.header.stamp) for m in received] == [good.stamp_ns]
    assert node.alive()


@pytest.mark.parametrize('mutate, reason', [
    (lambda msg: setattr(msg.header, 'frame_id', 'world'), 'frame_id'),
    (lambda msg: setattr(msg, 'points', []), 'no points'),
    (lambda msg: setattr(msg.points[1].transforms[0].translation, 'y', float('nan')), 'NaN'),
    (lambda msg: setattr(msg, 'joint_names', ['tool', 'spindle']), 'joint_names'),
])
def test_malformed_chunks_are_refused_with_a_reason(kinematics, mutate, reason) -> None:
    node, _, publisher, inboxes = kinematics
    msg = cartesian_chunk_to_msg(cartesian_walk(np.zeros(3), np.zeros(3), 40_000_000_000, 3), FRAME)
    mutate(msg)
    publisher.publish(msg)
    status = inboxes['status'].wait_for(
        lambda ms: next((m for m in ms if status_values(m).get('state') == 'refused'), None),
        20.0, 'a refusal on kinematics_status')
    assert reason in status_values(status)['reason']
    assert not mapped(inboxes['joint_reference']) and node.alive()


def test_joint_states_give_tool_state_twist_and_markers(launcher, ros_client) -> None:
    launcher.start('kinematics_node')
    client = ros_client
    tool_state = client.subscribe(PointStamped, 'tool_state', STATE_QOS)
    tool_twist = client.subscribe(TwistStamped, 'tool_twist', STATE_QOS)
    markers = client.subscribe(MarkerArray, 'machine_markers', STATE_QOS)
    publisher = client.publisher(JointState, 'joint_states', STATE_QOS)
    client.wait_for_subscribers(publisher)
    point, velocity = np.array([0.03, -0.04, 0.02]), np.array([0.1, -0.2, 0.05])
    rho = inverse_kinematics(point, L)
    rho_dot = inverse_jacobian(point, L) @ velocity
    order = [2, 0, 1]              # any joint order is accepted
    names = ['actuator_x', 'actuator_y', 'actuator_z']
    msg = JointState(name=[names[i] for i in order], position=rho[order].tolist(),
                     velocity=rho_dot[order].tolist())
    msg.header.stamp = ns_to_time(123_456_789)
    prime(lambda: publisher.publish(msg), tool_state)
    state = tool_state.latest()
    assert time_to_ns(state.header.stamp) == 123_456_789 and state.header.frame_id == FRAME
    measured = np.array([state.point.x, state.point.y, state.point.z])
    assert np.allclose(measured, forward_kinematics(rho, L), atol=1e-15)
    assert np.allclose(measured, point, atol=1e-12)
    twist = tool_twist.latest(20.0, 'tool_twist').twist.linear
    assert np.allclose([twist.x, twist.y, twist.z], velocity, atol=1e-12)
    array = markers.latest(20.0, 'machine_markers')
    by_ns = {marker.ns: marker for marker in array.markers}
    assert set(by_ns) == {'rails', 'sliders', 'legs', 'platform', 'workspace'}
    legs = np.array([[p.x, p.y, p.z] for p in by_ns['legs'].points]).reshape(3, 2, 3)
    assert np.allclose(legs[:, 1], point, atol=1e-9)
    assert np.allclose(np.linalg.norm(legs[:, 1] - legs[:, 0], axis=1), L)
    assert len(by_ns['workspace'].points) == 24


def test_every_malformed_joint_state_is_refused(launcher, ros_client) -> None:
    """kinematics is the chain's only reader of joint_states that checks them (the trajectory
    node takes tool_state): each malformed message is refused, not only the ones its
    decimation maps (every 5th), and good ones around them still map."""
    launcher.start('kinematics_node')
    client = ros_client
    tool_state = client.subscribe(PointStamped, 'tool_state', STATE_QOS)
    status = client.subscribe(DiagnosticStatus, 'kinematics_status', STATUS_QOS)
    publisher = client.publisher(JointState, 'joint_states', STATE_QOS)
    client.wait_for_subscribers(publisher)
    names = ['actuator_x', 'actuator_y', 'actuator_z']
    good = JointState(name=names, position=[L] * 3)
    prime(lambda: publisher.publish(good), tool_state)
    status.wait_for(lambda ms: any('refused' in status_values(m) for m in ms), 20.0, 'a status')
    before = int(status_values(status.messages[-1])['refused'])
    bad = [JointState(name=['a', 'b', 'c'], position=[L] * 3),
           JointState(name=names, position=[L] * 2),
           JointState(name=names, position=[L, float('nan'), L]),
           JointState(name=names, position=[L] * 3, velocity=[0.0])]
    for msg in bad:              # 8 messages: a decimation of 5 maps at most 2 of them
        publisher.publish(msg)
        publisher.publish(good)
    refused = status.wait_for(
        lambda ms: next((m for m in ms if int(status_values(m).get('refused', -1)) >= before + 4),
                        None), 20.0, 'four refusals counted')
    assert int(status_values(refused)['refused']) == before + 4
    assert status_values(refused)['last_refusal'].startswith('joint_states: ')
