"""recorder_node as a real process over DDS: topics published by the test client are recorded;
SIGINT and SIGTERM finalise the bag with nothing lost, SIGKILL leaves it readable up to its last
complete chunk and the checker says it is truncated; ~/split; a bad parameter exits 2."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2.storage_mcap import McapReader
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from orthoglide_ros.bag import BagReader, cdr
from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.bag.metadata import parameters_from_metadata
from support.ros import wait_until
from support.synthetic import STORE

COMMAND_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
STATUS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def joint_state(index: int) -> JointState:
    message = JointState(name=list(JOINT_NAMES), position=[0.31, 0.31, 0.31 + index * 1e-6],
                         velocity=[0.0, 0.0, 1e-3])
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(index * 2_000_000, 1_000_000_000)
    return message


def chunk(index: int) -> JointTrajectory:
    message = JointTrajectory(joint_names=list(JOINT_NAMES))
    message.header.stamp.sec = index
    message.points = [JointTrajectoryPoint(positions=[0.31, 0.31, 0.31 + k * 1e-6], velocities=[0.0] * 3,
                                           accelerations=[0.0] * 3) for k in range(10)]
    for k, point in enumerate(message.points):
        point.time_from_start.nanosec = k * 1_000_000
    return message


def start_recorder(launcher, output: Path, *extra: str):
    return launcher.start('recorder_node', ros_args=['-p', f'recorder.output:={output}', *extra])


def publish_paced(publisher, messages, rate: float) -> None:
    """Publish at about ``rate`` Hz (pacing only; nothing waits on timing)."""
    start = time.monotonic()
    for index, message in enumerate(messages):
        publisher.publish(message)
        delay = start + (index + 1) / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def record_some(launcher, ros_client, output: Path, states: int = 1000, chunks: int = 100, *extra: str):
    recorder = start_recorder(launcher, output, *extra)
    status = ros_client.publisher(DiagnosticStatus, 'guard_status', STATUS_QOS)
    status.publish(DiagnosticStatus(level=b'\x00', name='/guard', message='ok',
                                    values=[KeyValue(key='state', value='ready')]))
    states_pub = ros_client.publisher(JointState, 'joint_states', COMMAND_QOS)
    chunks_pub = ros_client.publisher(JointTrajectory, 'joint_command', COMMAND_QOS)
    for publisher in (status, states_pub, chunks_pub):
        ros_client.wait_for_subscribers(publisher, timeout=30.0)
    messages = [joint_state(i) for i in range(states)]
    trajectory = [chunk(i) for i in range(chunks)]
    interleaved = []
    for index, message in enumerate(messages):
        interleaved.append((states_pub, message))
        if index % (states // chunks) == 0 and trajectory:
            interleaved.append((chunks_pub, trajectory.pop(0)))
    start = time.monotonic()
    for index, (publisher, message) in enumerate(interleaved):
        publisher.publish(message)
        delay = start + (index + 1) / 1000.0 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    # Delivered before the test goes on: a datagram the recorder's socket dropped (a loaded
    # machine) is sent again on this process's next heartbeat, up to 3 s later; what the
    # recorder loses after that is its own doing.
    for publisher in (status, states_pub, chunks_pub):
        assert publisher.wait_for_all_acked(Duration(seconds=30)), f'{publisher.topic_name} not acked'
    return recorder


@pytest.mark.parametrize('stop', ['stop', 'terminate'])
def test_sigint_and_sigterm_finalise_with_nothing_lost(launcher, ros_client, tmp_path: Path, stop: str) -> None:
    output = tmp_path / 'run.mcap'
    recorder = record_some(launcher, ros_client, output)
    assert getattr(recorder, stop)() == 0, recorder.output()
    with BagReader(output) as reader:
        info = reader.info
        assert info.has_summary and not info.truncated, info.truncation
        counts = {reader.info.channels[cid].topic: n for cid, n in info.channel_message_counts.items()}
        assert counts == {'/joint_states': 1000, '/joint_command': 100, '/guard_status': 1}, counts
        decode = cdr.decoder('sensor_msgs/msg/JointState')
        states = [decode(m.data) for m in reader.messages(['/joint_states'])]
        assert [round((s.position[2] - 0.31) * 1e6) for s in states] == list(range(1000))
        stored = parameters_from_metadata(info.metadata)
        assert stored['machine.leg_length'] == 0.31025 and stored['recorder.output'] == str(output)
        assert stored['guard.halt_kappa'] == 7.5
        qos = info.channels_by_topic()['/guard_status'].offered_qos[0]
        assert qos.durability == 'transient_local' and qos.reliability == 'reliable'
        assert info.channels_by_topic()['/joint_states'].metadata['topic_type_hash'].startswith('RIHS01_')
    storage = McapReader(output)      # the independent reader decodes what DDS delivered
    storage.open()
    decoded = [STORE.deserialize_cdr(data, c.msgtype) for c, _, data in storage.messages(storage.connections)]
    storage.close()
    assert len(decoded) == 1101


def test_sigkill_leaves_a_bag_readable_up_to_its_last_chunk(launcher, ros_client, tmp_path: Path) -> None:
    output = tmp_path / 'killed.mcap'
    recorder = record_some(launcher, ros_client, output, 1000, 100, '-p', 'recorder.chunk_interval:=0.1')
    wait_until(lambda: output.stat().st_size > 20_000, 30.0, 'chunks on disk')
    recorder.kill()
    with BagReader(output) as reader:
        assert reader.info.truncated and not reader.info.has_summary
        messages = list(reader.messages())
    assert 100 < len(messages) <= 1101
    decode = cdr.decoder('sensor_msgs/msg/JointState')
    states = [decode(m.data) for m in messages if m.channel.topic == '/joint_states']
    assert [round((s.position[2] - 0.31) * 1e6) for s in states] == list(range(len(states)))
    completed = subprocess.run([str(Path(sys.executable).parent / 'orthoglide'), 'check', str(output), '--json'],
                               capture_output=True, text=True, timeout=120)
    assert completed.returncode == 1, completed.stderr
    report = json.loads(completed.stdout)
    assert report['complete'] is False and 'truncated' in report['truncation']
    assert next(c for c in report['checks'] if c['name'] == 'bag complete')['status'] == 'FAIL'


def test_split_continues_in_a_new_bag(launcher, ros_client, tmp_path: Path) -> None:
    recorder = launcher.start('recorder_node', ros_args=['-p', f'recorder.directory:={tmp_path}',
                                                         '-p', 'recorder.prefix:=run'])
    publisher = ros_client.publisher(JointState, 'joint_states', COMMAND_QOS)
    ros_client.wait_for_subscribers(publisher, timeout=30.0)
    publish_paced(publisher, [joint_state(i) for i in range(50)], 500.0)
    response = ros_client.call(Trigger, '/recorder/split', Trigger.Request())
    assert response.success, response.message
    second = Path(response.message)
    publish_paced(publisher, [joint_state(i) for i in range(50, 80)], 500.0)
    assert recorder.stop() == 0
    bags = sorted(tmp_path.glob('run_*.mcap'))
    assert second in bags and len(bags) == 2
    counts = []
    for bag in bags:
        with BagReader(bag) as reader:
            assert reader.info.has_summary
            counts.append(reader.info.message_count)
    assert sum(counts) == 80 and min(counts) > 0


def test_invalid_parameter_exits_2(launcher, tmp_path: Path) -> None:
    recorder = start_recorder(launcher, tmp_path / 'x.mcap', '-p', 'recorder.chunk_size:=10')
    wait_until(lambda: not recorder.alive(), 60.0, 'the recorder to exit')
    assert recorder.process.returncode == 2
    assert 'recorder.chunk_size' in recorder.output() and 'Traceback' not in recorder.output()


def test_split_of_a_named_output_continues_beside_it(launcher, ros_client, tmp_path: Path) -> None:
    output = tmp_path / 'job.mcap'
    (tmp_path / 'job_1.mcap').write_bytes(b'')          # a part of an earlier run: skipped
    recorder = start_recorder(launcher, output)
    publisher = ros_client.publisher(JointState, 'joint_states', COMMAND_QOS)
    ros_client.wait_for_subscribers(publisher, timeout=30.0)
    parts = []
    for first in (0, 40):
        publish_paced(publisher, [joint_state(i) for i in range(first, first + 40)], 500.0)
        response = ros_client.call(Trigger, '/recorder/split', Trigger.Request())
        assert response.success, response.message
        parts.append(Path(response.message))
    publish_paced(publisher, [joint_state(i) for i in range(80, 100)], 500.0)
    assert recorder.stop() == 0
    assert parts == [tmp_path / 'job_2.mcap', tmp_path / 'job_3.mcap']
    counts = []
    for bag in (output, *parts):
        with BagReader(bag) as reader:
            assert reader.info.has_summary
            counts.append(reader.info.message_count)
    assert sum(counts) == 100 and min(counts) > 0
