"""guard_node over real DDS, in its own process; the test client plays the kinematics node
(upstream chunks built with the pure core) and the driver (it records joint_command)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticStatus
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from orthoglide_ros.safety.rules import ActuatorLimits, GuardLimits, check_actuator_samples
from orthoglide_ros.core.chunk import at_rest
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.nodes.common import COMMAND_QOS, STATUS_QOS
from orthoglide_ros.nodes.messages import joint_chunk_from_msg, joint_chunk_to_msg, time_to_ns
from support.pipeline import prime, status_values
from support.ros import wait_until
from support.streams import PERIOD, PERIOD_NS, joint_walk, rest_chunk

SCALES_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=1000)

SETTINGS = load_settings()
MACHINE = MachineDescription.from_settings(SETTINGS)
LIMITS = GuardLimits.from_settings(MACHINE, SETTINGS.guard)
ACTUATOR_LIMITS = ActuatorLimits.from_settings(MACHINE, SETTINGS.guard)
L = MACHINE.leg_length
DIAGONAL = np.ones(3) / math.sqrt(3.0)
SUPPORT = Path(__file__).resolve().parents[1] / 'support'


class Guard:
    """The guard process and the test's ends of its topics."""

    def __init__(self, launcher, client) -> None:
        self.process = launcher.start('guard_node')
        self.client = client
        self.commands = client.subscribe(JointTrajectory, 'joint_command', COMMAND_QOS)
        # Deep: the guard (SCHED_FIFO) answers a burst of chunks with a burst of scales faster
        # than this client takes them; keep-last 10 dropped the first ones.
        self.scales = client.subscribe(Float64, 'speed_scale', SCALES_QOS)
        self.statuses = client.subscribe(DiagnosticStatus, 'guard_status', STATUS_QOS)
        self.references = client.publisher(JointTrajectory, 'joint_reference', COMMAND_QOS)
        client.wait_for_subscribers(self.references)
        client.wait_for_publishers('speed_scale')
        self._probes: set[int] = set()

    def now_ns(self) -> int:
        return self.client.node.get_clock().now().nanoseconds

    def prime(self) -> None:
        """A rest sample at the isotropic point until it comes through; then clean inboxes.
        It is due 1 s ahead, so that it is not stale even when discovery delays it."""
        def probe() -> None:
            chunk = rest_chunk(np.zeros(3), self.now_ns() + 1_000_000_000, 1, L)
            self._probes.add(chunk.stamp_ns)
            self.send(chunk)
        prime(probe, self.commands)
        self.scales.clear()

    def wait_commands(self, predicate, what: str, timeout: float = 20.0) -> list:
        """joint_command messages other than the probes (a repeated probe may come late)."""
        return self.commands.wait_for(lambda ms: predicate(self.commands_sent()), timeout, what)

    def commands_sent(self) -> list:
        return [m for m in self.commands.messages
                if time_to_ns(m.header.stamp) not in self._probes]

    def send(self, chunk) -> None:
        self.references.publish(joint_chunk_to_msg(chunk))

    def status_where(self, predicate, what: str, timeout: float = 20.0) -> dict[str, str]:
        return self.statuses.wait_for(
            lambda ms: next((status_values(m) for m in reversed(ms) if predicate(status_values(m))),
                            None), timeout, what)

    def reset(self) -> Trigger.Response:
        return self.client.call(Trigger, '/guard/reset', Trigger.Request())


@pytest.fixture
def guard(launcher, ros_client):
    guard = Guard(launcher, ros_client)
    guard.prime()
    yield guard
    assert guard.process.alive(), guard.process.output()


def walk(speed: float, chunks: int, start_ns: int, chunk_size: int = 10) -> list:
    """A diagonal walk from the isotropic point, chunk by chunk, the first due at start_ns."""
    return [joint_walk(np.zeros(3), speed * DIAGONAL, start_ns + k * chunk_size * PERIOD_NS,
                       chunk_size, L, first_index=k * chunk_size) for k in range(chunks)]


def test_passing_chunks_are_forwarded_unchanged(guard: Guard) -> None:
    chunks = walk(0.1, 5, guard.now_ns() + 200_000_000)
    chunks.append(rest_chunk(np.full(3, 0.1 * 0.05 / math.sqrt(3.0)), chunks[-1].end_ns + PERIOD_NS, 1, L))
    sent = [joint_chunk_to_msg(chunk) for chunk in chunks]
    for msg in sent:
        guard.references.publish(msg)
    received = guard.wait_commands(lambda ms: ms if len(ms) >= len(sent) else None,
                                       'every chunk on joint_command')
    assert len(received) == len(sent)
    for out, into in zip(received, sent):
        assert out.header.stamp == into.header.stamp and out.joint_names == into.joint_names
        assert out.points == into.points
    assert {scale.data for scale in guard.scales.wait_for(
        lambda ms: ms if len(ms) >= len(sent) else None, 20.0, 'speed_scale')} == {1.0}
    assert guard.status_where(lambda v: int(v['forwarded']) >= 7, 'forwarded count')['state'] == 'ok'


def test_walk_toward_a_bound_is_slowed_then_halted_by_a_jerk_limited_stop(guard: Guard) -> None:
    start_ns = guard.now_ns() + 2_000_000_000      # the whole walk runs seconds ahead
    chunks = walk(0.3, 80, start_ns)        # 0.24 m along the diagonal: beyond the corner
    for chunk in chunks:
        guard.send(chunk)
    halted = guard.status_where(lambda v: v['state'] == 'halted', 'the halt')
    assert halted['rule'] in ('stopping', 'workspace', 'psi_max', 'actuator_position')
    assert halted['reason'] and float(halted['stop_lead']) > 0.0
    scales = [m.data for m in guard.scales.wait_for(lambda ms: ms if ms and ms[-1].data == 0.0
                                                    else None, 20.0, 'speed_scale 0 on the halt')]
    slowing = [s for s in scales[:-1] if s < 1.0]
    assert scales[0] == 1.0 and slowing and min(slowing) < 0.6
    assert slowing == sorted(slowing, reverse=True)       # falls with the margin left
    commands = guard.wait_commands(
        lambda ms: ms if ms and at_rest(joint_chunk_from_msg(ms[-1]).velocities[-1],
                                        joint_chunk_from_msg(ms[-1]).accelerations[-1]) else None,
        'the stop trajectory')
    *forwarded, stop_msg = [joint_chunk_from_msg(m) for m in commands]
    # Forwarded: exactly a prefix of what was sent, the chunks before the one refused.
    assert len(forwarded) < len(chunks)
    for out, sent in zip(forwarded, chunks):
        assert np.array_equal(out.positions, sent.positions) and out.stamp_ns == sent.stamp_ns
    stop, last = stop_msg, forwarded[-1]
    assert stop.stamp_ns == last.end_ns + PERIOD_NS and np.all(np.diff(stop.times_ns) == PERIOD_NS)
    assert np.all(np.abs(stop.velocities) <= MACHINE.max_actuator_velocity * (1 + 1e-9))
    assert np.all(np.abs(stop.accelerations) <= MACHINE.max_actuator_acceleration * (1 + 1e-9))
    jerk = np.diff(np.vstack([last.accelerations[-1:], stop.accelerations]), axis=0) / PERIOD
    assert np.all(np.abs(jerk) <= MACHINE.max_actuator_jerk * (1 + 1e-6))
    assert np.allclose(stop.positions[0], last.positions[-1] + last.velocities[-1] * PERIOD, atol=1e-6)
    assert check_actuator_samples(MACHINE, LIMITS, ACTUATOR_LIMITS, stop.positions,
                                  stop.velocities, stop.accelerations).verdict.ok

    # The fault latches: a valid chunk is not forwarded, and reset waits for the stop to end.
    guard.send(rest_chunk(np.zeros(3), stop.end_ns + 10 * PERIOD_NS, 1, L))
    guard.status_where(lambda v: 'reset first' in v['last_refusal'], 'the refusal while halted')
    response = guard.reset()
    assert not response.success and 'still stopping' in response.message
    wait_until(lambda: guard.now_ns() > stop.end_ns, 20.0, 'the stop to run out')
    response = guard.reset()
    assert response.success, response.message
    assert guard.status_where(lambda v: v['state'] == 'ok', 'ok after the reset')['rule'] == ''
    guard.scales.wait_for(lambda ms: ms and ms[-1].data == 1.0, 20.0, 'speed_scale back to 1')
    assert len(guard.commands_sent()) == len(commands)


@pytest.mark.parametrize('mutate, reason', [
    (lambda msg: setattr(msg, 'joint_names', ['actuator_x', 'actuator_y', 'spindle']), 'joint names'),
    (lambda msg: setattr(msg.points[1], 'positions', [0.3, 0.3]), 'positions has 2 values'),
    (lambda msg: msg.points[2].velocities.__setitem__(0, float('nan')), 'NaN'),
    (lambda msg: setattr(msg, 'points', []), 'no points'),
    (lambda msg: msg.points.append(JointTrajectoryPoint(
        positions=[L] * 3, velocities=[0.0] * 3, accelerations=[0.0] * 3,
        time_from_start=msg.points[0].time_from_start)), 'not strictly increasing'),
])
def test_malformed_chunks_are_refused_with_status(guard: Guard, mutate, reason) -> None:
    msg = joint_chunk_to_msg(rest_chunk(np.zeros(3), guard.now_ns() + 100_000_000, 3, L))
    mutate(msg)
    guard.references.publish(msg)
    refused = guard.status_where(lambda v: v['state'] == 'halted', 'the refusal')
    assert refused['rule'] == 'malformed' and reason in refused['reason']
    # At rest the reset succeeds once the samples forwarded before (the probe) are due.
    wait_until(lambda: guard.reset().success, 20.0, 'a successful reset', period=0.05)
    good = rest_chunk(np.zeros(3), guard.now_ns() + 100_000_000, 1, L)
    guard.send(good)
    received = guard.wait_commands(lambda ms: ms or None, 'the good chunk')
    assert [time_to_ns(m.header.stamp) for m in received] == [good.stamp_ns]


def test_stale_chunk_is_refused(guard: Guard) -> None:
    guard.send(rest_chunk(np.zeros(3), guard.now_ns() - 1_000_000_000, 2, L))
    refused = guard.status_where(lambda v: v['state'] == 'halted', 'the refusal')
    assert refused['rule'] == 'stale' and refused['sample'] == '0'
    assert not guard.commands_sent()


def test_watchdog_stops_the_machine_when_the_upstream_process_dies(launcher, ros_client) -> None:
    guard = Guard(launcher, ros_client)
    upstream = launcher.start(Path(sys.executable).name, str(SUPPORT / 'reference_publisher.py'),
                              '--lead', '0.3', '--speed', '0.02', name='reference_publisher')
    guard.wait_commands(lambda ms: len(ms) >= 20 or None, '20 forwarded chunks', 30.0)
    assert guard.statuses.latest()
    upstream.kill()
    halted = guard.status_where(lambda v: v['state'] == 'halted', 'the watchdog halt', 30.0)
    assert halted['rule'] == 'watchdog' and 'no joint_reference' in halted['reason']
    # Sent before the driver's buffer ran out: the stop's first sample was still ahead.
    assert float(halted['stop_lead']) > 0.0
    commands = [joint_chunk_from_msg(m) for m in guard.wait_commands(
        lambda ms: ms if int(halted['forwarded']) < len(ms) else None, 'the stop')]
    *forwarded, stop = commands
    assert len(forwarded) == int(halted['forwarded'])
    assert stop.stamp_ns == forwarded[-1].end_ns + PERIOD_NS
    assert at_rest(stop.velocities[-1], stop.accelerations[-1])
    assert np.all(np.abs(stop.accelerations) <= MACHINE.max_actuator_acceleration * (1 + 1e-9))
    assert guard.process.alive()


@pytest.mark.parametrize('override, key', [
    ('guard.watchdog_timeout:=-1.0', 'guard.watchdog_timeout'),
    ('guard.slow_psi_max:=3.5', 'guard.slow_psi_max'),
])
def test_invalid_parameters_end_the_node_with_exit_code_2(launcher, override, key) -> None:
    process = launcher.start('guard_node', ros_args=['-p', override])
    wait_until(lambda: not process.alive(), 30.0, 'guard_node to exit')
    assert process.process.returncode == 2
    lines = [line for line in process.output().splitlines() if line.strip()]
    assert key in lines[-1] and 'Traceback' not in process.output()
