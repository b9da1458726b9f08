"""The whole suite as real processes, launch_testing style: up, driven as a user, checked after.

One suite per module (homing takes ~11 s): recorder, driver, guard, kinematics and trajectory
on a domain of their own with localhost discovery, readiness by the graph and the services.
The tests send setpoints, a Path and hold / resume / stop, and check what comes out; the last
test shuts the suite down and checks exit codes, logs, and the bag (rosbags reads it and
``orthoglide check`` passes on it).
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2.storage_mcap import McapReader

from orthoglide_ros.tools.process import BIN_DIR
from support.running_suite import (FRAME, MACHINE, NODES, TIMEOUT, RunningSuite,
                                   command_violations, measured_motion)
from support.ros import wait_until

WORKSPACE = MACHINE.workspace
MIDDLE = 0.5 * (WORKSPACE.cube_min + WORKSPACE.cube_max)
TOLERANCE = 5e-4    # m, the tool at a target (SuiteClient.run_path's default)


def test_readiness(running: RunningSuite) -> None:
    """Every node is in the graph, the driver homed in operation, the planner measuring."""
    names = {name for name, _ in running.client.node.get_node_names_and_namespaces()}
    assert set(NODES) <= names
    driver = running.status('driver')
    assert driver['state'] == 'operation' and driver['homed'] == 'True' and driver['publishers'] == '1'
    assert running.status('guard')['state'] == 'ok'
    running.wait_at_rest()
    assert np.linalg.norm(running.tool()) < TOLERANCE    # homing leaves the tool at p = 0


def test_setpoints_arrive_within_tolerance_and_limits_hold(running: RunningSuite) -> None:
    running.joint_command.clear()
    targets = [np.array([0.04, -0.03, 0.02]), np.array([MIDDLE, MIDDLE, MIDDLE]), np.zeros(3)]
    for target in targets:
        running.move_to(target)
        assert np.linalg.norm(running.tool() - target) < TOLERANCE
        tool = running.client.tool.latest(TIMEOUT, 'tool_state')
        assert tool.header.frame_id == FRAME
    assert running.joint_command.messages, 'no joint_command seen'
    assert command_violations(running.joint_command.messages) == []
    assert running.status('guard')['state'] in ('ok', 'slowing')
    assert running.status('driver')['state'] == 'operation'


def test_path_runs_to_its_end_within_limits(running: RunningSuite) -> None:
    running.joint_command.clear()
    running.joint_states.clear()
    square = np.array([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.03, 0.03, 0.0], [0.0, 0.03, 0.01],
                       [0.0, 0.0, 0.0]])
    running.client.run_path(square, FRAME, timeout=TIMEOUT)
    assert np.linalg.norm(running.tool() - square[-1]) < TOLERANCE
    assert command_violations(running.joint_command.messages) == []
    _, positions, velocities, _ = measured_motion(running.measured())
    assert np.abs(velocities).max() > 0.01, 'the axes did not move'
    assert np.all(np.abs(velocities) <= MACHINE.max_actuator_velocity * 1.05)


def test_hold_resume_and_stop(running: RunningSuite) -> None:
    far = np.array([WORKSPACE.cube_min * 0.8, WORKSPACE.cube_min * 0.8, WORKSPACE.cube_max * 0.8])
    running.set_feed_override(0.2)      # slow enough that the hold lands well before the target
    running.client.status['trajectory'].clear()
    running.publish_setpoint(far)
    running.wait_status('trajectory', lambda v: v['state'] == 'moving', 'the trajectory moving')
    held = running.trigger('trajectory/hold')
    assert held.success, held.message
    running.wait_status('trajectory', lambda v: v['state'] == 'holding', 'the trajectory holding')
    rest = running.wait_at_rest()
    assert np.linalg.norm(running.tool() - far) > 0.01      # held short of the target
    resumed = running.trigger('trajectory/resume')
    assert resumed.success, resumed.message
    running.wait_arrived(far)
    assert running.trigger('trajectory/resume').success is False    # "not holding"
    running.client.status['trajectory'].clear()      # 'moving' from this setpoint, not before
    running.publish_setpoint(np.zeros(3))
    running.wait_status('trajectory', lambda v: v['state'] == 'moving', 'the trajectory moving home')
    running.client.status['trajectory'].clear()      # an 'idle' from before the move must not count
    assert running.trigger('trajectory/stop').success
    running.wait_status('trajectory', lambda v: v['state'] == 'idle', 'the trajectory idle after stop')
    stopped = running.wait_at_rest()
    assert np.linalg.norm(running.tool()) > 0.01           # stopped short of the origin
    assert not np.allclose(stopped, rest)
    running.set_feed_override(1.0)
    running.move_to(np.zeros(3))
    assert command_violations(running.joint_command.messages) == []


def test_bad_setpoint_is_refused_and_nothing_moves(running: RunningSuite) -> None:
    before = running.wait_at_rest()
    running.client.status['trajectory'].clear()
    running.publish_setpoint([0.0, 0.0, 0.0], frame_id='world')
    refused = running.wait_status('trajectory', lambda v: v['reason'].startswith('setpoint: frame_id'),
                                  'the wrong frame refused')
    assert 'world' in refused['reason']
    running.publish_setpoint([1.0, 1.0, 1.0])                        # far outside the cube
    running.wait_status('trajectory', lambda v: v['state'] == 'refused', 'the unreachable setpoint refused')
    assert np.allclose(running.wait_at_rest(), before, atol=2e-6)
    assert running.dead() == []


def test_shutdown_exit_codes_logs_and_bag(running: RunningSuite) -> None:
    """Post-shutdown: every process exits 0, no traceback, the bag reads and checks clean."""
    codes = running.close()
    assert codes == {name: 0 for name in codes} and set(codes) == set(NODES), codes
    for name, text in running.logs().items():
        assert 'Traceback' not in text, f'{name}:\n{text[-3000:]}'
    assert running.bag.stat().st_size > 0
    storage = McapReader(running.bag)
    storage.open()
    topics = {connection.topic for connection in storage.connections}
    count = sum(1 for _ in storage.messages(storage.connections))
    storage.close()
    assert {'/joint_states', '/joint_command', '/setpoint', '/path', '/driver_status'} <= topics
    assert count > 1000
    checked = subprocess.run([str(BIN_DIR / 'orthoglide'), 'check', str(running.bag)],
                             capture_output=True, text=True, timeout=300)
    assert checked.returncode == 0, checked.stdout + checked.stderr
