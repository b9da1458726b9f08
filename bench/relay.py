"""The bare-rclpy baseline of bench_guard: a node that republishes every JointTrajectory it
receives on ``ping`` on ``pong`` (deserialise + publish, like one pipeline hop without work).

    python -m bench.relay
"""
from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from orthoglide_ros.nodes.common import COMMAND_QOS


def main() -> None:
    rclpy.init()
    node = Node('relay')
    pong = node.create_publisher(JointTrajectory, 'pong', COMMAND_QOS)
    node.create_subscription(JointTrajectory, 'ping', pong.publish, COMMAND_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
