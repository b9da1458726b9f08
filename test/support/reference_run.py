"""For integration (not used by the tests yet): record a real run of the pipeline, and compare
two runs. Needs trajectory_node, ik_node, guard_node and driver_node (being written).

Typical use, in a node test with the ``launcher`` and ``ros_client`` fixtures:

    bag_a = record_reference_run(launcher, ros_client, tmp_path / 'a.mcap')
    shutil.copy(bag_a, 'bags/reference.mcap')      # the small reference bag of the repository
    # end-to-end replay test: replay A's setpoints into a fresh pipeline, record B, compare
    bag_b = replay_into_fresh_pipeline(launcher_b, ros_client_b, bag_a, tmp_path / 'b.mcap')
    assert compare_actuator_trajectories(bag_a, bag_b) < 1e-6

Assumptions about the other nodes (adjust here when they differ): the driver starts disabled and
is enabled by ~/enable (SetBool) and homed by ~/home (Trigger) to the isotropic point; a
setpoint is a geometry_msgs/PointStamped in machine.frame_id; the machine comes to rest at the
target (joint_states velocities zero, FK at the target).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from geometry_msgs.msg import PointStamped
from std_srvs.srv import SetBool, Trigger

from orthoglide_ros.bag import BagReader
from orthoglide_ros.checker import check_run
from orthoglide_ros.kinematics import forward_kinematics
from orthoglide_ros.machine import load_machine
from orthoglide_ros.run_data import load_run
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
    return recorder


def _at_rest_at(joint_states: Inbox, target: tuple[float, float, float], leg_length: float) -> bool:
    messages = joint_states.messages
    if not messages:
        return False
    last = messages[-1]
    position = forward_kinematics(np.array(last.position[:3]), leg_length)
    return bool(np.linalg.norm(position - target) < 1e-5 and np.all(np.abs(last.velocity[:3]) < 1e-6))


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


def replay_into_fresh_pipeline(launcher, ros_client, bag_a: Path, output: Path) -> Path:
    """Replay bag A's setpoints into a new pipeline while recording run B."""
    machine = load_machine()
    from sensor_msgs.msg import JointState
    joint_states = ros_client.subscribe(JointState, 'joint_states', 50)
    recorder = start_pipeline(launcher, ros_client, output)
    replay = launcher.start('replay_node', ros_args=['-p', f'replay.bag:={bag_a}', '-p', "replay.topics:='setpoint'"])
    wait_until(lambda: not replay.alive(), 120.0, 'the replay of A to finish')
    wait_until(lambda: _at_rest_at(joint_states, TARGETS[-1], machine.leg_length), 60.0, 'rest at the end')
    assert recorder.stop() == 0
    return output


def compare_actuator_trajectories(bag_a: Path, bag_b: Path) -> float:
    """Largest |rho_A - rho_B| (m) of the joint_command streams, each timed from its first sample."""
    streams = []
    for path in (bag_a, bag_b):
        with BagReader(path) as reader:
            stream = load_run(reader).streams['joint_command']
        streams.append(((stream.times - stream.times[0]) * 1e-9, stream.positions))
    (t_a, rho_a), (t_b, rho_b) = streams
    common = t_a[t_a <= t_b[-1]]
    rho_b_at_a = np.stack([np.interp(common, t_b, rho_b[:, i]) for i in range(3)], axis=1)
    return float(np.max(np.abs(rho_a[:len(common)] - rho_b_at_a)))
