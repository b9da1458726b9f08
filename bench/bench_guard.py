"""Kinematics and guard cost per sample and per chunk, and the latency each node adds over DDS.

Processing (in-process, no DDS): the IK mapping of a Cartesian chunk (joint_space.joint_chunk)
and the guard's decision on an actuator chunk (GuardMonitor.on_chunk: every halt-band rule on
every sample plus the Ruckig stop from the chunk's last sample, itself checked), for chunks of
10 and 100 samples at 1 ms; baseline: the same functions called sample by sample.

Latency (real processes, real DDS, an isolated domain): round trips from this process through
ik_node, guard_node and both, against a bare rclpy relay of the same JointTrajectory chunk
(bench/relay.py) measured in the same run; added latency per hop = node round trip - relay
round trip, in ms.
"""
from __future__ import annotations

import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from bench.report import machine_line, table
from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.safety.rules import ActuatorLimits, GuardLimits
from orthoglide_ros.safety.monitor import GuardMonitor, MonitorSettings
from orthoglide_ros.mapping.joint_space import joint_chunk
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.nodes.common import COMMAND_QOS
from orthoglide_ros.nodes.messages import cartesian_chunk_to_msg, joint_chunk_to_msg

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
from support.ros import DomainLease, Launcher, RosClient, wait_until  # noqa: E402

SETTINGS = load_settings()
MACHINE = MachineDescription.from_settings(SETTINGS)
L = MACHINE.leg_length
PERIOD_NS = 1_000_000
LEAD_NS = 100_000_000                      # chunks arrive this long before they are due
SPEED = 0.005 * np.ones(3) / np.sqrt(3.0)   # m/s: a slow diagonal walk that stays inside
REPEATS = 200
ROUND_TRIPS = 400


def _walk(first_index: int, count: int, stamp_ns: int) -> TrajectoryChunk:
    """Samples of a slow diagonal walk from the isotropic point (Cartesian)."""
    steps = np.arange(first_index, first_index + count)[:, np.newaxis] * 1e-3
    return TrajectoryChunk(stamp_ns=stamp_ns, time_from_start=np.arange(count) * 1e-3,
                           positions=steps * SPEED, velocities=np.tile(SPEED, (count, 1)),
                           accelerations=np.zeros((count, 3)))


def _monitor() -> GuardMonitor:
    return GuardMonitor(MACHINE, GuardLimits.from_settings(MACHINE, SETTINGS.guard),
                        ActuatorLimits.from_settings(MACHINE, SETTINGS.guard),
                        MonitorSettings.from_settings(SETTINGS.guard))


def _median_us(function: Callable[[int], object]) -> float:
    """Median wall time of function(k) over REPEATS calls, µs."""
    times = []
    for k in range(REPEATS):
        start = time.perf_counter()
        function(k)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def processing_rows() -> list[tuple]:
    rows = []
    for size in (10, 100):
        cartesian = [_walk(k * size, size, (k + 1) * size * PERIOD_NS) for k in range(REPEATS)]
        joints = [joint_chunk(chunk, L) for chunk in cartesian]
        single = [[_walk(k * size + i, 1, 0) for i in range(size)] for k in range(REPEATS)]
        ik = _median_us(lambda k: joint_chunk(cartesian[k], L))
        ik_loop = _median_us(lambda k: [joint_chunk(s, L) for s in single[k]])
        rows.append(('IK (joint_chunk)', size, ik, ik / size, ik_loop / size, ik_loop / ik))
        monitor = _monitor()
        guard = _median_us(lambda k: monitor.on_chunk(joints[k], joints[k].stamp_ns - LEAD_NS))
        assert not monitor.halted, monitor.status.reason
        looped = _monitor()
        single_joints = [[joint_chunk(_walk(k * size + i, 1, (k * size + i + 1) * PERIOD_NS), L)
                          for i in range(size)] for k in range(REPEATS)]

        def one_by_one(k: int) -> None:
            for chunk in single_joints[k]:
                looped.on_chunk(chunk, chunk.stamp_ns - LEAD_NS)
        guard_loop = _median_us(one_by_one)
        assert not looped.halted, looped.status.reason
        rows.append(('guard (on_chunk)', size, guard, guard / size, guard_loop / size,
                     guard_loop / guard))
    return rows


class _RoundTrip:
    """Publish a chunk, wait for the node's output, time it (one at a time)."""

    def __init__(self, client: RosClient, out_type: type, out_topic: str, in_type: type,
                 in_topic: str) -> None:
        self._event = threading.Event()
        client.node.create_subscription(in_type, in_topic, lambda _: self._event.set(), COMMAND_QOS)
        self.publisher = client.node.create_publisher(out_type, out_topic, COMMAND_QOS)
        wait_until(lambda: self.publisher.get_subscription_count() > 0, 30.0, f'{out_topic} subscriber')
        wait_until(lambda: client.node.count_publishers(in_topic) > 0, 30.0, f'{in_topic} publisher')

    def once(self, msg: object, timeout: float = 2.0) -> float | None:
        self._event.clear()
        start = time.perf_counter()
        self.publisher.publish(msg)
        if not self._event.wait(timeout):
            return None
        return time.perf_counter() - start


def _measure(trip: _RoundTrip, message: Callable[[int], object]) -> np.ndarray:
    """ROUND_TRIPS round trips (after priming until one comes back), ms."""
    wait_until(lambda: trip.once(message(0), 1.0) is not None, 30.0, 'a first round trip')
    times = [trip.once(message(k)) for k in range(1, ROUND_TRIPS + 1)]
    lost = sum(t is None for t in times)
    assert lost == 0, f'{lost} round trips lost'
    return np.array(times) * 1e3


def round_trips(commands: list[tuple[str, ...]], out_topic: str, in_topic: str, kind: str) -> np.ndarray:
    """ROUND_TRIPS round trips (ms) of a 10-sample chunk through ``commands`` started as processes
    on a fresh isolated domain: published on ``out_topic`` (``kind`` 'cartesian' or 'joint'),
    received back on ``in_topic``. bench_pipeline uses it for the bare-relay floor too."""
    lease = DomainLease()
    launcher = Launcher(lease, Path(tempfile.mkdtemp(prefix='bench_guard-')))
    client = RosClient(lease, 'bench_guard')
    try:
        for command in commands:
            launcher.start(*command)
        out_type = MultiDOFJointTrajectory if kind == 'cartesian' else JointTrajectory
        trip = _RoundTrip(client, out_type, out_topic, JointTrajectory, in_topic)

        def message(k: int) -> object:
            # Due one lead from now, as the trajectory node sends it (it replaces what the
            # previous round trip put beyond that time, so the guard's horizon stays ~lead).
            # The priming chunk (k = 0) is due 1 s ahead: it may wait for discovery.
            lead_ns = 1_000_000_000 if k == 0 else LEAD_NS
            chunk = _walk(10 * k, 10, client.node.get_clock().now().nanoseconds + lead_ns)
            if kind == 'cartesian':
                return cartesian_chunk_to_msg(chunk, MACHINE.frame_id)
            return joint_chunk_to_msg(joint_chunk(chunk, L))
        return _measure(trip, message)
    finally:
        client.close()
        launcher.shutdown()
        lease.release()


RELAY = ([('python', '-m', 'bench.relay')], 'ping', 'pong', 'joint')


def latency_rows() -> list[tuple]:
    cases = (
        ('bare rclpy relay (baseline)', *RELAY),
        ('ik_node', [('ik_node',)], 'cartesian_reference', 'joint_reference', 'cartesian'),
        ('guard_node', [('guard_node',)], 'joint_reference', 'joint_command', 'joint'),
        ('ik_node + guard_node', [('ik_node',), ('guard_node',)], 'cartesian_reference',
         'joint_command', 'cartesian'),
    )
    results = [(name, len(commands), round_trips(commands, out_topic, in_topic, kind))
               for name, commands, out_topic, in_topic, kind in cases]
    baseline = np.median(results[0][2])
    return [(name, hops, float(np.median(t)), float(np.percentile(t, 99)),
             (float(np.median(t)) - baseline) / hops if hops and name != results[0][0] else 0.0)
            for name, hops, t in results]


def main() -> str:
    processing = processing_rows()
    latency = latency_rows()
    processing_table = table(
        ('step', 'samples/chunk', 'µs/chunk', 'µs/sample', 'µs/sample one by one', 'speed-up'),
        [(step, size, chunk, sample, single, f'{ratio:.1f}x')
         for step, size, chunk, sample, single, ratio in processing])
    latency_table = table(
        ('path (10-sample chunk)', 'relays', 'RTT p50 ms', 'RTT p99 ms', 'added per hop p50 ms'),
        latency)
    print(processing_table, latency_table, sep='\n\n')
    return '\n\n'.join([
        '## Kinematics and guard nodes (bench_guard)', machine_line(),
        'Processing per chunk, median of 200 chunks; "one by one" is the same work on '
        'single-sample chunks (the baseline). The guard\'s cost includes the Ruckig stop from each '
        'chunk\'s last sample and its check.', processing_table,
        f'Round trips over DDS (Fast DDS, localhost), {ROUND_TRIPS} per path, one at a time, '
        'against a bare rclpy relay of the same 10-sample JointTrajectory in the same run; '
        'added per hop = (RTT p50 - relay RTT p50) / relays: a node\'s work plus, for two '
        'relays, the third transport.',
        latency_table])
