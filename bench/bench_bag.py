"""Bag benchmarks: the recorder keeps up with 1 kHz reference samples + 500 Hz joint states,
and the checker's throughput against reading and decoding the same bag with ``rosbags``.

1. recorder_node and a baseline process that only counts raw messages subscribe to the same
   streams (1000 JointTrajectory/s on joint_command, one sample each, the worst case of
   unchunked references, plus 500 JointState/s), published by this process for a fixed time;
   drops = published - received, and the CPU each process used.
2. ``orthoglide check``'s pure path (decode + rebuild + every check) on a synthetic run at the
   suite's rates, in messages/s, against rosbags (McapReader + deserialize_cdr of every message).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))

from bench.report import machine_line, table  # noqa: E402

PUBLISH_SECONDS = 10.0
REFERENCE_RATE, STATE_RATE = 1000, 500
BASELINE = r'''
import signal, sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from rclpy.executors import ExternalShutdownException
rclpy.init()
node = Node('baseline')
count = [0]
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
for kind, topic in ((JointState, 'joint_states'), (JointTrajectory, 'joint_command')):
    node.create_subscription(kind, topic, lambda data: count.__setitem__(0, count[0] + 1), qos, raw=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
print(count[0], flush=True)
'''


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def recorder_benchmark() -> list[list[object]]:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from orthoglide_ros.bag import BagReader
    from support.ros import DomainLease, RosClient, wait_until

    lease = DomainLease()
    directory = Path(tempfile.mkdtemp(prefix='bench_bag_'))
    bag = directory / 'bench.mcap'
    env = lease.environment()
    recorder = subprocess.Popen([str(Path(sys.executable).parent / 'recorder_node'), '--ros-args', '-p',
                                 f'recorder.output:={bag}'], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    baseline = subprocess.Popen([sys.executable, '-c', BASELINE], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, text=True)
    client = RosClient(lease, 'bench_publisher')
    try:
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        states = client.publisher(JointState, 'joint_states', qos)
        references = client.publisher(JointTrajectory, 'joint_command', qos)
        for publisher in (states, references):
            wait_until(lambda: publisher.get_subscription_count() >= 2, 60.0, 'both subscribers')
        state = JointState(name=['actuator_x', 'actuator_y', 'actuator_z'], position=[0.31] * 3,
                           velocity=[0.0] * 3)
        reference = JointTrajectory(joint_names=['actuator_x', 'actuator_y', 'actuator_z'], points=[
            JointTrajectoryPoint(positions=[0.31] * 3, velocities=[0.0] * 3, accelerations=[0.0] * 3)])
        cpu = (_cpu_seconds(recorder.pid), _cpu_seconds(baseline.pid))
        published, start = 0, time.monotonic()
        sent_references = sent_states = 0
        while (elapsed := time.monotonic() - start) < PUBLISH_SECONDS:
            while sent_references < elapsed * REFERENCE_RATE:
                references.publish(reference)
                sent_references += 1
            while sent_states < elapsed * STATE_RATE:
                states.publish(state)
                sent_states += 1
            time.sleep(0.0005)
        published = sent_references + sent_states
        rate = published / (time.monotonic() - start)
        time.sleep(1.0)   # let both subscribers take the last messages before stopping them
        cpu = (_cpu_seconds(recorder.pid) - cpu[0], _cpu_seconds(baseline.pid) - cpu[1])
        for process in (recorder, baseline):
            process.send_signal(signal.SIGINT)
        recorder.wait(60)
        counted = int(baseline.communicate(timeout=60)[0].split()[-1])
    finally:
        client.close()
        for process in (recorder, baseline):
            if process.poll() is None:
                process.kill()
        lease.release()
    with BagReader(bag) as reader:
        recorded = reader.info.message_count
        size = reader.info.size
    return [['recorder_node (bag)', published, recorded, published - recorded, f'{cpu[0] / PUBLISH_SECONDS * 100:.0f} %',
             f'{size / 1e6:.2f} MB'],
            ['baseline (count only)', published, counted, published - counted, f'{cpu[1] / PUBLISH_SECONDS * 100:.0f} %', '-'],
            ['ratio recorder/baseline', '', f'{recorded / max(1, counted):.3f}', '',
             f'{cpu[0] / max(cpu[1], 1e-9):.2f}', f'({rate:.0f} msg/s sent)']]


def checker_benchmark() -> tuple[list[list[object]], str]:
    from rosbags.rosbag2.storage_mcap import McapReader

    from orthoglide_ros.bag import BagReader
    from orthoglide_ros.analysis.checker import check_run
    from orthoglide_ros.analysis.run_data import load_run
    from support.synthetic import STORE, RunSpec, write_run

    directory = Path(tempfile.mkdtemp(prefix='bench_check_'))
    loop = RunSpec().moves + (((-0.02, 0.01, 0.02), (0.0, 0.0, 0.0), 0.5),)   # ends where it starts
    bag = write_run(directory / 'run.mcap', RunSpec(moves=loop), repeat=30)
    start = time.perf_counter()
    with BagReader(bag) as reader:
        count = reader.info.message_count
        duration = reader.info.duration
        report = check_run(load_run(reader))
    checker = time.perf_counter() - start
    assert report.passed
    start = time.perf_counter()
    storage = McapReader(bag)
    storage.open()
    decoded = sum(1 for connection, _, data in storage.messages(storage.connections)
                  if STORE.deserialize_cdr(data, connection.msgtype) is not None)
    storage.close()
    baseline = time.perf_counter() - start
    assert decoded == count
    rows = [['orthoglide check (decode + all checks)', count, f'{checker:.2f}', f'{count / checker:,.0f}'],
            ['rosbags read + deserialize', count, f'{baseline:.2f}', f'{count / baseline:,.0f}'],
            ['ratio check/rosbags (throughput)', '', '', f'{baseline / checker:.2f}']]
    note = (f'The bag: {duration:.0f} s of motion and rest at the suite\'s rates (joint_states 500 Hz, three '
            f'chunk streams of 10 samples at 100 Hz while moving). At this speed one hour of such a '
            f'recording checks in at most {checker / duration * 3600:.0f} s (the fixed start-up, '
            'mostly the workspace design, is scaled up too; topics the checker does not decode, such '
            'as tool_state, are only counted).')
    return rows, note


def main() -> str:
    recorder_rows = recorder_benchmark()
    recorder_table = table(['subscriber', 'published', 'received', 'lost', 'CPU', 'bag'], recorder_rows)
    print(recorder_table)
    checker_rows, note = checker_benchmark()
    checker_table = table(['reader', 'messages', 's', 'messages/s'], checker_rows)
    print(checker_table)
    print(note)
    return '\n'.join([
        '## Bags (bench/bench_bag.py)', '', machine_line(), '',
        f'Recorder: {REFERENCE_RATE} JointTrajectory/s + {STATE_RATE} JointState/s for {PUBLISH_SECONDS:.0f} s, '
        'recorder_node next to a subscriber that only counts (same QoS, same run):', '', recorder_table, '',
        'Checker throughput on the same bag as rosbags reads and decodes it:', '', checker_table, '', note, ''])


if __name__ == '__main__':
    main()
