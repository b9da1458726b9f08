"""Record a real run of the pipeline (bags/reference_run.mcap is made with it).

test/support/make_reference_bag.py re-records it; test/test_reference_bag.py checks it.

Assumptions about the other nodes (adjust here when they differ): the driver starts disabled and
is enabled by ~/enable (SetBool) and homed by ~/home (Trigger) to the isotropic point; a
setpoint is a geometry_msgs/PointStamped in machine.frame_id; the machine comes to rest at the
target (joint_states velocities zero, FK at the target).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from orthoglide_ros.bag import BagReader
from orthoglide_ros.analysis.checker import check_run, motion_segments
from orthoglide_ros.core.kinematics import forward_kinematics
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.nodes.common import STATE_QOS, STATUS_QOS
from orthoglide_ros.analysis.run_data import load_run
from orthoglide_ros.tools.suite import status_value
from support.ros import Inbox, wait_until

PIPELINE = ('driver_node', 'guard_node', 'kinematics_node', 'trajectory_node')
TARGETS = ((0.02, 0.01, -0.01), (-0.015, 0.02, 0.01), (0.0, 0.0, 0.0))   # m, a short run


def start_pipeline(launcher, ros_client, output: Path) -> object:
    """The four nodes and the recorder; returns the recorder process once the driver is ready."""
    recorder = launcher.start('recorder_node', ros_args=['-p', f'recorder.output:={output}'])
    for executable in PIPELINE:
        launcher.start(executable)
    assert ros_client.call(SetBool, '/driver/enable', SetBool.Request(data=True), timeout=60.0).success
    assert ros_client.call(Trigger, '/driver/home', Trigger.Request(), timeout=60.0).success
    driver = ros_client.subscribe(DiagnosticStatus, 'driver_status', STATUS_QOS)
    driver.wait_for(lambda ms: ms and status_value(ms[-1], 'state') == 'operation', 60.0,
                    'the driver to finish homing')
    return recorder


def watch_joint_states(ros_client) -> Inbox:
    """joint_states as raw CDR (decoded on demand): decoding 500 messages a second in the test
    process loads the 2-core machine enough to delay the pipeline's command stream."""
    return ros_client.subscribe(JointState, 'joint_states', STATE_QOS, raw=True, keep=100,
                                polled=True)


def _at_rest_at(joint_states: Inbox, target: tuple[float, float, float], leg_length: float) -> bool:
    last = joint_states.newest()
    if last is None:
        return False
    state = deserialize_message(last, JointState)
    position = forward_kinematics(np.array(state.position[:3]), leg_length)
    # At rest within a few encoder counts (1 um): the servo may dither by one count.
    return bool(np.linalg.norm(position - target) < 1e-5 and np.all(np.abs(state.velocity[:3]) < 1e-3))


def _wait_settled(joint_states: Inbox, quiet_s: float = 0.5) -> None:
    """Until the encoder reading has not changed for ``quiet_s``: right after homing the servo
    still dithers by a count, and the first motion starts from the reading it is given (the
    trajectory node re-synchronises to it), so two runs compared to 1e-9 m must start settled."""
    last: dict[str, object] = {'reading': None, 'since': time.monotonic()}

    def settled() -> bool:
        newest = joint_states.newest()
        if newest is None:
            return False
        reading = tuple(deserialize_message(newest, JointState).position[:3])
        if reading != last['reading']:
            last['reading'], last['since'] = reading, time.monotonic()
        return time.monotonic() - float(last['since']) >= quiet_s
    wait_until(settled, 60.0, 'the machine to settle after homing', period=0.02)


def _wait_at_rest(joint_states: Inbox, target: tuple[float, float, float], what: str) -> None:
    leg_length = load_machine().leg_length
    wait_until(lambda: _at_rest_at(joint_states, target, leg_length), 60.0, what, period=0.05)


def record_reference_run(launcher, ros_client, output: Path) -> Path:
    """Run TARGETS through the live pipeline while recording; returns the finished, checked bag."""
    machine = load_machine()
    joint_states = watch_joint_states(ros_client)
    recorder = start_pipeline(launcher, ros_client, output)
    _wait_settled(joint_states)
    setpoints = ros_client.publisher(PointStamped, 'setpoint', 10)
    ros_client.wait_for_subscribers(setpoints, 2)          # trajectory node and recorder
    for target in TARGETS:
        message = PointStamped()
        message.header.frame_id = machine.frame_id
        message.header.stamp = ros_client.node.get_clock().now().to_msg()
        message.point.x, message.point.y, message.point.z = target
        setpoints.publish(message)
        _wait_at_rest(joint_states, target, f'rest at {target}')
    assert recorder.stop() == 0
    with BagReader(output) as reader:
        report = check_run(load_run(reader))
    assert report.passed, report.table()
    return output


def replay_into_fresh_pipeline(launcher, ros_client, bag_a: Path, output: Path) -> Path:
    """Replay bag A's setpoints with replay_node into a new pipeline while recording run B.

    With the default stamp rule (replay.restamp): the replayed setpoints' stamps move onto the
    live clock, so run B's trajectory node takes them with its default stamp_tolerance.
    """
    joint_states = watch_joint_states(ros_client)
    recorder = start_pipeline(launcher, ros_client, output)
    _wait_settled(joint_states)
    replay = launcher.start('replay_node', ros_args=['-p', f'replay.bag:={bag_a}',
                                                     '-p', 'replay.topics:=setpoint'])
    wait_until(lambda: not replay.alive(), 120.0, 'the replay of A to finish')
    assert replay.process.returncode == 0, replay.output()
    _wait_at_rest(joint_states, TARGETS[-1], 'rest at the end of run B')
    assert recorder.stop() == 0
    return output


def motions(bag: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The rest-to-rest motions of a bag's joint_command stream: (times from the motion's first
    sample (s), actuator positions (N, 3) m) each."""
    with BagReader(bag) as reader:
        run = load_run(reader)
    stream = run.streams['joint_command']
    return [((stream.times[a:b + 1] - stream.times[a]) * 1e-9, stream.positions[a:b + 1])
            for a, b in motion_segments(stream, run.settings.check.rest_speed)]


def compare_actuator_trajectories(bag_a: Path, bag_b: Path) -> float:
    """Largest |rho_A - rho_B| (m) over the motions of two runs, motion by motion, each timed
    from its own first sample (the pauses between motions differ by the replay's jitter)."""
    runs_a, runs_b = motions(bag_a), motions(bag_b)
    assert len(runs_a) == len(runs_b) == len(TARGETS), (len(runs_a), len(runs_b))
    worst = 0.0
    for (t_a, rho_a), (t_b, rho_b) in zip(runs_a, runs_b):
        assert abs(t_a[-1] - t_b[-1]) < 2e-3, (t_a[-1], t_b[-1])     # same duration, +-2 samples
        common = t_a[t_a <= t_b[-1]]
        rho_b_at_a = np.stack([np.interp(common, t_b, rho_b[:, i]) for i in range(3)], axis=1)
        worst = max(worst, float(np.max(np.abs(rho_a[:len(common)] - rho_b_at_a))))
    return worst
