"""A stand-alone commanding process for the driver tests (the guard's role): it streams one
rest-to-rest move on joint_command in real time, each chunk ``--lead`` seconds ahead, and then
keeps spinning so that a test can kill it mid-motion (``kill -9``).

    python command_streamer.py --start X Y Z --target X Y Z [--velocity V] [--lead S]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import rclpy
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from orthoglide_ros.nodes.common import COMMAND_QOS  # noqa: E402
from orthoglide_ros.nodes.messages import joint_chunk_to_msg  # noqa: E402
from support.moves import plan_move, split  # noqa: E402

CHUNK_SAMPLES = 20      # 20 ms per chunk, like the guard's


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--start', type=float, nargs=3, required=True)
    parser.add_argument('--target', type=float, nargs=3, required=True)
    parser.add_argument('--velocity', type=float, default=0.3)
    parser.add_argument('--acceleration', type=float, default=5.0)
    parser.add_argument('--lead', type=float, default=0.1)
    options = parser.parse_args()
    rclpy.init()
    node = Node('command_streamer')
    publisher = node.create_publisher(JointTrajectory, 'joint_command', COMMAND_QOS)
    while publisher.get_subscription_count() < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
    begin = node.get_clock().now().nanoseconds + int(2 * options.lead * 1e9)
    move = plan_move(np.array(options.start), np.array(options.target), begin,
                     velocity=options.velocity, acceleration=options.acceleration)
    print(f'streaming {len(move)} samples from {begin}', flush=True)
    for piece in split(move, CHUNK_SAMPLES):
        while node.get_clock().now().nanoseconds < piece.stamp_ns - int(options.lead * 1e9):
            rclpy.spin_once(node, timeout_sec=0.002)
        publisher.publish(joint_chunk_to_msg(piece))
    print('move sent', flush=True)
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
