"""Fault campaign on the whole suite as real processes: kill -9 of each node mid-move, a
setpoint flood, garbage on every input topic (hypothesis) and a second commander on
joint_command. The two-host run is test/test_two_hosts.py (its own suite, after this one is down).

One suite per module (homing takes ~11 s); every test leaves it in operation (reset) for the
next. Bags that are truncated, empty or not MCAP are covered by
test/test_checker.py::test_unreadable_input_exits_2_with_one_line (checker exit 2).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from hypothesis import HealthCheck, given, settings, strategies as st
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory,
                                 MultiDOFJointTrajectoryPoint)

from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.nodes.common import COMMAND_QOS, INPUT_QOS, STATE_QOS
from orthoglide_ros.tools.process import BIN_DIR
from support.running_suite import (A_MAX, FRAME, MACHINE, QUICK_STOP_DECELERATION, SOFT_MAX,
                                   SOFT_MIN, TIMEOUT, V_MAX, SETTINGS, RunningSuite,
                                   command_violations, measured_motion, stamp_s)
from support.ros import wait_until

WORKSPACE = MACHINE.workspace
FAR = np.array([WORKSPACE.cube_min * 0.8, WORKSPACE.cube_min * 0.8, WORKSPACE.cube_max * 0.8])
# Measured motion is the servo following the command (plus 1 um encoder steps differentiated
# over 10 ms): velocity within 5 % of the limit, acceleration within what the stop commands
# (the planner's limit, or the driver's quick-stop deceleration when it is the driver that
# stops: its braking is jerk-limited, so the servo does not overshoot it).
VELOCITY_SLACK = 1.05
FLOOD_RATE, FLOOD_SECONDS = 10_000.0, 3.0
MAX_RSS_GROWTH = 50 * 2 ** 20    # bytes


# A full-speed move across the cube lasts about the trajectory node's lead (0.25 s): by the time
# the tool is under way all of it has been sent, ending at rest, and a kill changes nothing.
# At this feed override it lasts over a second.
FAULT_FEED_OVERRIDE = 0.2


def start_far_move(running: RunningSuite) -> None:
    """Home, then a long, slow move; returns once the axes are well under way."""
    running.move_to(np.zeros(3))
    running.set_feed_override(FAULT_FEED_OVERRIDE)
    running.joint_states.clear()
    running.client.status['trajectory'].clear()
    running.publish_setpoint(FAR)
    wait_until(lambda: np.linalg.norm(running.tool()) > 0.01, TIMEOUT, 'the tool under way')


def assert_controlled_stop(running: RunningSuite, max_acceleration: np.ndarray) -> np.ndarray:
    """The axes come to rest short of the target, within the limits and the soft limits."""
    rest = running.wait_at_rest()
    _, positions, velocities, accelerations = measured_motion(running.measured())
    assert np.all(positions >= SOFT_MIN) and np.all(positions <= SOFT_MAX)
    assert np.abs(velocities).max() > 0.05, 'the move was not under way'
    assert np.all(np.abs(velocities) <= V_MAX * VELOCITY_SLACK), np.abs(velocities).max(axis=0)
    assert np.all(np.abs(accelerations) <= max_acceleration), \
        f'peak measured acceleration {np.abs(accelerations).max(axis=0)} m/s^2'
    return rest


def recover(running: RunningSuite, node: str) -> None:
    running.restart(node)
    running.reset()
    running.set_feed_override(1.0)
    running.move_to(np.array([0.02, 0.02, -0.02]))
    assert running.dead() == []


@pytest.mark.parametrize('node', ['trajectory', 'kinematics'])
def test_kill_upstream_of_the_guard_stops_by_the_guard(running: RunningSuite, node: str) -> None:
    start_far_move(running)
    running.kill(node)
    halted = running.wait_status('guard', lambda v: v['state'] == 'halted', 'the guard halted')
    assert halted['rule'] == 'watchdog' and 'no joint_reference' in halted['reason']
    assert_controlled_stop(running, A_MAX)
    assert running.status('driver')['state'] == 'operation'    # the guard's stop ends at rest
    assert command_violations(running.joint_command.messages) == []
    recover(running, node)


def test_kill_guard_quick_stops_the_driver(running: RunningSuite) -> None:
    start_far_move(running)
    running.kill('guard')
    fault = running.wait_status('driver', lambda v: v['state'] == 'fault', 'the driver fault')
    assert fault['reason'], fault
    assert_controlled_stop(running, np.full(3, QUICK_STOP_DECELERATION))
    recover(running, 'guard')


def test_kill_recorder_does_not_disturb_the_motion(running: RunningSuite) -> None:
    start_far_move(running)
    running.kill('recorder')
    running.wait_arrived(FAR)                          # the move completes
    assert running.status('guard')['state'] in ('ok', 'slowing')
    assert running.status('driver')['state'] == 'operation'
    killed_bag = running.bag
    running.suite.bag = running.bag = killed_bag.with_name('after_kill.mcap')
    recover(running, 'recorder')
    checked = subprocess.run([str(BIN_DIR / 'orthoglide'), 'check', '--json', str(killed_bag)],
                             capture_output=True, text=True, timeout=300)
    assert checked.returncode in (0, 1), checked.stderr     # readable up to its last chunk


def rss_bytes(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    raise AssertionError(f'no VmRSS for {pid}')


FLOOD = Path(__file__).resolve().parents[1] / 'support' / 'flood.py'


def test_setpoint_flood_latest_wins_bounded_memory(running: RunningSuite) -> None:
    """10 kHz setpoints for 3 s from another process: the suite keeps running within its
    limits, the trajectory node's memory stays bounded, and the last setpoint wins."""
    running.move_to(np.zeros(3))
    pid = running.suite.processes['trajectory'].pid
    before = rss_bytes(pid)
    last = np.array([0.03, -0.02, 0.025])
    running.joint_command.clear()
    started = time.monotonic()
    flood = subprocess.Popen([sys.executable, str(FLOOD), str(FLOOD_RATE),
                              str(FLOOD_SECONDS), '7', *(str(value) for value in last)],
                             env=running.lease.environment(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    peak = before
    try:
        while flood.poll() is None:
            peak = max(peak, rss_bytes(pid))
            time.sleep(0.1)
        out, err = flood.communicate()
    finally:
        if flood.poll() is None:
            flood.kill()
            flood.wait()
    assert flood.returncode == 0, err
    elapsed = time.monotonic() - started
    count = float(out.split()[1])
    running.wait_arrived(last, timeout=2 * TIMEOUT)
    peak = max(peak, rss_bytes(pid))
    # Every setpoint went out (the rate the sender reached depends on the machine's load: 7.7-10
    # kHz on a quiet machine, 3.7 kHz with a browser test beside it; no timed assertion here).
    assert count == FLOOD_RATE * FLOOD_SECONDS, out
    assert peak - before < MAX_RSS_GROWTH, (before, peak)
    assert running.dead() == []
    assert running.status('guard')['state'] in ('ok', 'slowing')
    assert command_violations(running.joint_command.messages) == []
    # Latest wins: about one re-plan (a chunk replacing buffered samples) per interval, not one
    # per setpoint (30 000); the guard's speed-scale changes in its slow-down band re-plan too
    # (measured: 28-50 re-plans in 3.0-3.6 s).
    allowed = elapsed / SETTINGS.trajectory.setpoint_interval * 2 + 20
    replanned = replacements(running.joint_command.messages)
    print(f'flood: {out.strip()} ({count / elapsed:.0f} Hz), {replanned} re-plans')
    assert 0 < replanned <= allowed, (replanned, allowed)


def replacements(messages: list[JointTrajectory]) -> int:
    """How many chunks start before the end of the samples sent before them (re-plans)."""
    count, end = 0, None
    for message in messages:
        start = stamp_s(message.header.stamp)
        last = start + (message.points[-1].time_from_start.sec
                        + message.points[-1].time_from_start.nanosec * 1e-9)
        if end is not None and start <= end:
            count += 1
        end = last if end is None else max(end, last)
    return count


# --- garbage on every input topic -------------------------------------------------------------
BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308])
ANY_FLOATS = st.one_of(BAD_FLOATS, st.floats(-1.0, 1.0))
BAD_NAMES = st.lists(st.sampled_from(['', 'actuator_x', 'joint_1', 'actuator_w', 'tool']), max_size=4
                     ).filter(lambda names: sorted(names) != sorted(JOINT_NAMES))


@st.composite
def garbage(draw: Any) -> tuple[str, Any]:
    """(topic, message): a message every consumer must refuse."""
    topic = draw(st.sampled_from(['setpoint', 'path', 'speed_scale', 'cartesian_reference',
                                  'joint_reference', 'joint_command', 'joint_states']))
    frame = draw(st.sampled_from([FRAME, 'world', '']))
    if topic == 'setpoint':
        message = PointStamped()
        message.header.frame_id = frame
        bad = draw(st.integers(0, 2))
        values = [draw(ANY_FLOATS) for _ in range(3)]
        if frame == FRAME and all(math.isfinite(v) and abs(v) <= 1 for v in values):
            values[bad] = draw(BAD_FLOATS)
        message.point.x, message.point.y, message.point.z = values
    elif topic == 'path':
        message = PathMsg()
        message.header.frame_id = frame
        kind = draw(st.sampled_from(['empty', 'nan', 'huge', 'pose_frame']))
        size = {'empty': 0, 'nan': 3, 'huge': SETTINGS.trajectory.max_path_segments + 2,
                'pose_frame': 2}[kind]
        for index in range(size):
            pose = PoseStamped()
            pose.header.frame_id = 'world' if kind == 'pose_frame' else ''
            pose.pose.position.x = draw(BAD_FLOATS) if kind == 'nan' and index == 1 else 0.001 * (index % 2)
            message.poses.append(pose)
    elif topic == 'speed_scale':
        message = Float64(data=draw(st.one_of(BAD_FLOATS, st.floats(1.001, 1e6), st.floats(-1e6, -0.001))))
    elif topic == 'cartesian_reference':
        message = MultiDOFJointTrajectory()
        message.header.frame_id = frame
        message.joint_names = draw(st.sampled_from([[], ['tool', 'tool'], ['actuator_x']]))
        for _ in range(draw(st.integers(0, 3))):
            message.points.append(MultiDOFJointTrajectoryPoint())
    else:
        if topic == 'joint_states':
            message = JointState()
            message.name = draw(BAD_NAMES)
            message.position = [draw(ANY_FLOATS) for _ in range(draw(st.integers(0, 4)))]
        else:
            message = JointTrajectory()
            message.joint_names = draw(st.one_of(BAD_NAMES, st.just(list(JOINT_NAMES))))
            count = draw(st.integers(0, 3))
            message.points = [JointTrajectoryPoint(positions=[draw(BAD_FLOATS)] * 3,
                                                   velocities=[0.0] * 3, accelerations=[0.0] * 3)
                              for _ in range(count)]
    return topic, message


TYPES = {'setpoint': PointStamped, 'path': PathMsg, 'speed_scale': Float64,
         'cartesian_reference': MultiDOFJointTrajectory, 'joint_reference': JointTrajectory,
         'joint_command': JointTrajectory, 'joint_states': JointState}


@pytest.fixture(scope='module')
def garbage_publishers(running: RunningSuite) -> dict[str, Any]:
    qos = {'setpoint': INPUT_QOS, 'path': INPUT_QOS, 'speed_scale': INPUT_QOS,
           'joint_states': STATE_QOS}
    return {topic: running.client.node.create_publisher(msg_type, topic, qos.get(topic, COMMAND_QOS))
            for topic, msg_type in TYPES.items() if topic != 'joint_command'}


def refusal_counts(running: RunningSuite) -> tuple[int, ...]:
    """Counters that grow with refusals: kinematics, guard, driver."""
    return (int(running.status('kinematics')['refused']), int(running.status('guard')['refused']),
            int(running.status('driver')['refused_commands']))


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=garbage())
def test_garbage_is_refused_and_nothing_moves(running: RunningSuite, garbage_publishers: dict[str, Any],
                                              case: tuple[str, Any]) -> None:
    topic, message = case
    before = running.wait_at_rest()
    if topic == 'joint_command':     # a publisher of its own, so that the driver counts it
        publisher = running.client.node.create_publisher(JointTrajectory, topic, COMMAND_QOS)
        wait_until(lambda: running.status('driver')['publishers'] == '2', TIMEOUT, 'two publishers')
    else:
        publisher = garbage_publishers[topic]
    counts = refusal_counts(running)
    refused = int(running.status('trajectory')['refused'])
    publisher.publish(message)
    if topic in ('setpoint', 'path', 'speed_scale'):
        # The refusal count, not state=refused: the status topic keeps the latest message only,
        # and a status right after the refusal may replace it before this client has it.
        running.wait_status('trajectory', lambda v: int(v['refused']) > refused
                            and v['reason'].startswith(topic), f'the {topic} refused')
    elif topic == 'cartesian_reference':
        wait_until(lambda: refusal_counts(running)[0] > counts[0], TIMEOUT, 'kinematics to refuse')
    elif topic == 'joint_reference':
        wait_until(lambda: refusal_counts(running)[1] > counts[1], TIMEOUT, 'the guard to refuse')
    elif topic == 'joint_command':
        wait_until(lambda: refusal_counts(running)[2] > counts[2], TIMEOUT, 'the driver to refuse')
        running.client.node.destroy_publisher(publisher)
    else:
        # kinematics checks every joint_states message (the trajectory node takes tool_state)
        wait_until(lambda: refusal_counts(running)[0] > counts[0]
                   and 'joint_states' in running.status('kinematics')['last_refusal'], TIMEOUT,
                   'kinematics to refuse the joint_states')
    assert np.allclose(running.wait_at_rest(), before, atol=2e-6)
    assert running.dead() == []
    if running.status('guard')['state'] == 'halted':     # a refused reference latches a halt
        running.reset()


def test_second_commander_is_refused(running: RunningSuite) -> None:
    running.move_to(np.zeros(3))
    before = running.wait_at_rest()
    intruder = running.client.node.create_publisher(JointTrajectory, 'joint_command', COMMAND_QOS)
    wait_until(lambda: running.status('driver')['publishers'] == '2', TIMEOUT, 'the second commander seen')
    counts = refusal_counts(running)
    now = running.client.node.get_clock().now().nanoseconds + 200_000_000
    message = JointTrajectory(joint_names=list(JOINT_NAMES))
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(now, 1_000_000_000)
    target = before + 0.001
    message.points = [JointTrajectoryPoint(positions=list(target), velocities=[0.0] * 3,
                                           accelerations=[0.0] * 3)]
    intruder.publish(message)
    wait_until(lambda: refusal_counts(running)[2] > counts[2], TIMEOUT, 'the driver to refuse')
    status = running.status('driver')
    assert 'publisher' in status['reason'], status
    assert np.allclose(running.wait_at_rest(), before, atol=2e-6)
    running.client.node.destroy_publisher(intruder)
    wait_until(lambda: running.status('driver')['publishers'] == '1', TIMEOUT, 'the commander gone')
    running.reset()
    running.move_to(np.array([0.01, 0.0, 0.0]))



# --- restarts: every node of the motion chain rejoins --------------------------------------------
# kill -9 mid-move and restart, each node of the chain in turn; RESTART_CYCLES rounds (2 in CI,
# 20 for the 80-cycle soak in docs/performance.md: ORTHOGLIDE_RESTART_CYCLES=20).
RESTART_CYCLES = int(os.environ.get('ORTHOGLIDE_RESTART_CYCLES', '2'))
CHAIN = ('trajectory', 'kinematics', 'guard', 'driver')


def test_every_node_of_the_chain_rejoins_after_kill_9(running: RunningSuite) -> None:
    """Each restarted node is matched again: after reset, the next setpoint moves the machine."""
    delays: list[float] = []
    targets = (np.array([0.02, -0.01, 0.01]), np.array([-0.01, 0.02, -0.01]))
    for cycle in range(RESTART_CYCLES):
        for index, node in enumerate(CHAIN):
            start_far_move(running)
            running.kill(node)
            if node != 'driver':          # a killed driver is the machine: its states stop
                running.wait_at_rest()
            running.restart(node)
            up = time.monotonic()
            running.reset()
            running.set_feed_override(1.0)
            start = running.tool()
            target = targets[index % 2]
            running.publish_setpoint(target)
            wait_until(lambda: np.linalg.norm(running.tool() - start) > 1e-3, TIMEOUT,
                       f'motion after the restart of the {node} (round {cycle + 1})')
            delays.append(time.monotonic() - up)
            running.wait_arrived(target)
            assert running.dead() == []
    links = running.link_times[-len(delays):]
    print(f'restarts: {len(delays)} of {len(delays)} rejoined; up -> links complete: median '
          f'{np.median(links):.1f} s, max {max(links):.1f} s; links complete -> moving again '
          f'(reset, re-homing after a driver restart): median {np.median(delays):.1f} s, '
          f'max {max(delays):.1f} s')
