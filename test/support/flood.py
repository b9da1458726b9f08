"""A setpoint flood from its own process: ``flood.py RATE SECONDS SEED X Y Z`` (Hz, s, m).

Publishes RATE * SECONDS random setpoints within 15 % of the workspace cube around its centre,
paced by the clock in 1 ms bursts, the last one at (X, Y, Z); prints ``sent N in T s``.
The messages are serialized before the flood starts, with stamp 0 (not checked against the
clock): publishing a message object costs rclpy ~70 us here, too much for 10 kHz next to the
suite on two cores; publishing bytes costs a fraction of that.
"""
from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.serialization import serialize_message

from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.nodes.common import INPUT_QOS


def main() -> int:
    rate, seconds, seed = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    last = np.array([float(value) for value in sys.argv[4:7]])
    machine = load_machine()
    workspace = machine.workspace
    span = 0.3 * (workspace.cube_max - workspace.cube_min)
    centre = 0.5 * (workspace.cube_max + workspace.cube_min)
    count = int(rate * seconds)
    points = centre + np.random.default_rng(seed).uniform(-span / 2, span / 2, size=(count, 3))
    points[-1] = last
    rclpy.init()
    node = rclpy.create_node('setpoint_flood')
    publisher = node.create_publisher(PointStamped, 'setpoint', INPUT_QOS)
    deadline = time.monotonic() + 30.0
    while publisher.get_subscription_count() < 2 and time.monotonic() < deadline:
        time.sleep(0.01)    # the trajectory node and the recorder
    message = PointStamped()
    message.header.frame_id = machine.frame_id
    serialized = []
    for point in points:
        message.point.x, message.point.y, message.point.z = (float(value) for value in point)
        serialized.append(serialize_message(message))
    start = time.perf_counter()
    for index, data in enumerate(serialized):
        ahead = start + index / rate - time.perf_counter()
        if ahead > 0.001:
            time.sleep(ahead)
        publisher.publish(data)
    elapsed = time.perf_counter() - start
    time.sleep(0.5)     # reliable: let the last ones be acknowledged before the node goes
    print(f'sent {count} in {elapsed:.3f} s', flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
