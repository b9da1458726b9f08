"""Driver benchmark: cost of a servo step, and joint_states rate, jitter and CPU over DDS.

1. One servo step for three axes (pure, no ROS): the bare axis model (``ServoAxes.step``) is
   the baseline; the full drive step (reference from buffered samples, limits, faults) and the
   homing step (Ruckig online) are compared with it and with the 1 ms servo budget.
2. driver_node as a process for 30 s: achieved joint_states rate, arrival jitter, stamp
   regularity and CPU share, against a baseline process that only publishes JointState from
   a 500 Hz rclpy timer (``python -m bench.bench_driver --baseline-publisher``).
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from bench.report import machine_line, table
from orthoglide_ros.drive.drive import Drive
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_settings

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))

from support.moves import plan_move  # noqa: E402

MS = 1_000_000
WINDOW_S = 30.0
BASELINE_RATE_HZ = 500.0


def _drive(**overrides: object) -> Drive:
    settings = load_settings(overrides={f'driver.{k}': v for k, v in overrides.items()})
    drive = Drive.from_settings(load_machine(), settings.driver)
    drive.advance(0)
    drive.enable(True)
    return drive


def _microseconds_per_step(advance: Callable[[int], None], steps: int) -> float:
    start = time.perf_counter()
    advance(steps)
    return (time.perf_counter() - start) / steps * 1e6


def step_costs(steps: int = 3000) -> list[tuple[str, float]]:
    """(what, µs per servo step), the bare axis model first."""
    machine = load_machine()
    home = np.full(3, machine.leg_length)
    bare = _drive(require_homing=False).axes
    reference = np.zeros(3)

    def bare_steps(n: int) -> None:
        for _ in range(n):
            bare.step(home, reference, reference, True)

    following = _drive(require_homing=False)
    following.submit(plan_move(home, home + np.array([0.05, -0.06, 0.03]), MS, velocity=1.0,
                               acceleration=15.0, hold_s=steps * 1e-3))

    def following_steps(n: int) -> None:
        for _ in range(n // 10):                  # 10 ms wake-ups
            following.advance(following.time_ns + 10 * MS)

    homing = _drive(homing_speed=0.05)
    homing.home()

    def homing_steps(n: int) -> None:
        for _ in range(n // 10):
            homing.advance(homing.time_ns + 10 * MS)

    return [('axis model only (baseline)', _microseconds_per_step(bare_steps, steps)),
            ('drive step, following samples', _microseconds_per_step(following_steps, steps)),
            ('drive step, homing', _microseconds_per_step(homing_steps, steps))]


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def measure_stream(executable: str, arguments: list[str], service: str | None) -> dict[str, float]:
    """Run a publisher of joint_states for WINDOW_S; rate, jitter, stamp spread, CPU share."""
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool

    from orthoglide_ros.nodes.common import STATE_QOS
    from support.ros import DomainLease, Launcher, RosClient, wait_until

    lease = DomainLease()
    log_dir = Path(os.environ.get('TMPDIR', '/tmp')) / f'bench_driver_{os.getpid()}'
    log_dir.mkdir(exist_ok=True)
    launcher = Launcher(lease, log_dir)
    client = RosClient(lease, 'bench_client')
    arrivals: list[tuple[float, int]] = []
    try:
        process = launcher.start(executable, *arguments, ros_args=['-p', 'driver.require_homing:=false'])
        client.node.create_subscription(
            JointState, 'joint_states',
            lambda m: arrivals.append((time.monotonic(),
                                       m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)),
            STATE_QOS)
        wait_until(lambda: len(arrivals) > 50, 60.0, 'joint_states')
        if service:
            client.call(SetBool, service, SetBool.Request(data=True))
        time.sleep(1.0)           # let start-up transients pass (measurement, not synchronisation)
        first = len(arrivals)
        cpu_start, wall_start = _cpu_seconds(process.pid), time.monotonic()
        time.sleep(WINDOW_S)
        cpu = _cpu_seconds(process.pid) - cpu_start
        wall = time.monotonic() - wall_start
        window = arrivals[first:]
    finally:
        client.close()
        launcher.shutdown()
        lease.release()
    gaps = np.diff([arrival for arrival, _ in window]) * 1e3
    stamp_gaps = np.diff(np.array([stamp for _, stamp in window], dtype=np.int64)) * 1e-6
    return {'rate': len(window) / wall, 'jitter': float(gaps.std()), 'worst_gap': float(gaps.max()),
            'stamp_gap_spread': float(stamp_gaps.max() - stamp_gaps.min()), 'cpu': cpu / wall * 100}


def baseline_publisher() -> int:
    """A bare rclpy node publishing JointState from a 500 Hz timer (the stream baseline)."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from orthoglide_ros.core.machine import JOINT_NAMES
    from orthoglide_ros.nodes.common import STATE_QOS

    rclpy.init(args=sys.argv)
    node = Node('baseline_publisher')
    publisher = node.create_publisher(JointState, 'joint_states', STATE_QOS)

    def publish() -> None:
        msg = JointState(name=list(JOINT_NAMES), position=[0.0] * 3, velocity=[0.0] * 3,
                         effort=[0.0] * 3)
        msg.header.stamp = node.get_clock().now().to_msg()
        publisher.publish(msg)

    node.create_timer(1.0 / BASELINE_RATE_HZ, publish)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0


def main() -> str:
    costs = step_costs()
    baseline_us = costs[0][1]
    step_rows = [(what, us, us / baseline_us, us / 1000.0 * 100) for what, us in costs]
    step_table = table(['servo step (3 axes)', 'µs', 'ratio to axis model', '% of 1 ms'], step_rows)
    print(step_table, flush=True)
    driver = measure_stream('driver_node', [], '/driver/enable')
    baseline = measure_stream('python', ['-m', 'bench.bench_driver', '--baseline-publisher'], None)
    stream_rows = [(name, r['rate'], r['jitter'], r['worst_gap'], r['stamp_gap_spread'], r['cpu'])
                   for name, r in (('driver_node (500 Hz, enabled)', driver),
                                   ('bare 500 Hz timer publisher (baseline)', baseline))]
    stream_table = table(['joint_states publisher', 'rate Hz', 'arrival jitter σ ms',
                          'worst gap ms', 'stamp gap spread ms', 'CPU %'], stream_rows)
    print(stream_table, flush=True)
    ratio = driver['cpu'] / baseline['cpu'] if baseline['cpu'] > 0 else float('nan')
    return '\n'.join([
        '## Driver (bench/bench_driver.py)', '', machine_line(), '',
        'One servo step of the simulated drive (pure Python, 3000 steps):', '', step_table, '',
        f'joint_states over {WINDOW_S:g} s, received by a separate process on localhost DDS; '
        'stamps are simulated sample times, so their spacing stays exactly 2 ms while the '
        'arrival times carry the wake-up jitter:', '', stream_table, '',
        f'CPU of driver_node / bare publisher: {ratio:.2f}.',
    ])


if __name__ == '__main__':
    if '--baseline-publisher' in sys.argv:
        sys.exit(baseline_publisher())
    print(main())
