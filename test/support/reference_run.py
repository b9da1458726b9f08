"""Record a real run of the pipeline (bags/reference_run.mcap is made with it).

test/support/make_reference_bag.py re-records it; test/test_reference_bag.py checks it.

Assumptions about the other nodes (adjust here when they differ): the driver starts disabled and
is enabled by ~/enable (SetBool) and homed by ~/home (Trigger) to the isotropic point; a
setpoint is a geometry_msgs/PointStamped in machine.frame_id; the machine comes to rest at the
target (joint_states velocities zero, FK at the target).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from geometry_msgs.msg import PointStamped
from diagnostic_msgs.msg import DiagnosticStatus
from std_srvs.srv import SetBool, Trigger

from orthoglide_ros.bag import BagReader
from orthoglide_ros.checker import check_run
from orthoglide_ros.kinematics import forward_kinematics
from orthoglide_ros.machine import load_machine
from orthoglide_ros.nodes.common import STATUS_QOS
from orthoglide_ros.run_data import load_run
from orthoglide_ros.suite import status_value
from support.ros import Inbox, wait_until

PIPELINE = ('driver_node', 'guard_node', 'ik_node', 'trajectory_node')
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


def _at_rest_at(joint_states: Inbox, target: tuple[float, float, float], leg_length: float) -> bool:
    messages = joint_states.messages
    if not messages:
        return False
    last = messages[-1]
    position = forward_kinematics(np.array(last.position[:3]), leg_length)
    # At rest within a few encoder counts (1 um): the servo may dither by one count.
    return bool(np.linalg.norm(position - target) < 1e-5 and np.all(np.abs(last.velocity[:3]) < 1e-3))


def record_reference_run(launcher, ros_client, output: Path) -> Path:
    """Run TARGETS through the live pipeline while recording; returns the finished bag."""
    from sensor_msgs.msg import JointState
    machine = load_machine()
    joint_states = ros_client.subscribe(JointState, 'joint_states', 50)
    recorder = start_pipeline(launcher, ros_client, output)
    setpoints = ros_client.publisher(PointStamped, 'setpoint', 10)
    ros_client.wait_for_subscribers(setpoints, 2)          # trajectory node and recorder
    for target in TARGETS:
        message = PointStamped()
        message.header.frame_id = machine.frame_id
        message.header.stamp = ros_client.node.get_clock().now().to_msg()
        message.point.x, message.point.y, message.point.z = target
        setpoints.publish(message)
        wait_until(lambda: _at_rest_at(joint_states, target, machine.leg_length), 60.0, f'rest at {target}')
    assert recorder.stop() == 0
    with BagReader(output) as reader:
        report = check_run(load_run(reader))
    assert report.passed, report.table()
    return output
