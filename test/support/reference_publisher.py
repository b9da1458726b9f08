"""A stand-in upstream process for the watchdog test: publishes a slow diagonal walk on
joint_reference in real time, each 10-sample chunk published ``--lead`` seconds before it is due,
until it is killed (after a rest sample due 1 s ahead has come through the guard).

    python reference_publisher.py --lead 0.3 --speed 0.02
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orthoglide_ros.core.machine import load_machine  # noqa: E402
from orthoglide_ros.nodes.common import COMMAND_QOS, STATUS_QOS  # noqa: E402
from orthoglide_ros.nodes.messages import joint_chunk_to_msg  # noqa: E402
from support.streams import PERIOD_NS, joint_walk  # noqa: E402

CHUNK = 10


class ReferencePublisher(Node):
    def __init__(self, lead: float, speed: float) -> None:
        super().__init__('reference_publisher')
        self._leg_length = load_machine().leg_length
        self._lead_ns = round(lead * 1e9)
        self._velocity = speed * np.ones(3) / np.sqrt(3.0)
        self._publisher = self.create_publisher(JointTrajectory, 'joint_reference', COMMAND_QOS)
        self._start_ns: int | None = None
        self._primed_ns = -10 ** 18
        self._guard_forwarded = False
        self.create_subscription(DiagnosticStatus, 'guard_status', self._on_guard_status,
                                 STATUS_QOS)
        self._sent = 0
        self.create_timer(0.005, self._tick)

    def _on_guard_status(self, status: DiagnosticStatus) -> None:
        values = {item.key: item.value for item in status.values}
        self._guard_forwarded = self._guard_forwarded or int(values.get('forwarded', 0)) > 0

    def _tick(self) -> None:
        if self._publisher.get_subscription_count() == 0:
            return
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            if not self._guard_forwarded:
                # A rest sample due 1 s ahead (not stale even if discovery delays it), every
                # 0.5 s until the guard reports it forwarded; the walk then replaces it.
                if now_ns - self._primed_ns >= 500_000_000:
                    self._primed_ns = now_ns
                    self._publisher.publish(joint_chunk_to_msg(joint_walk(
                        np.zeros(3), np.zeros(3), now_ns + 1_000_000_000, 1, self._leg_length)))
                return
            self._start_ns = now_ns + self._lead_ns
        # Publish every chunk due within the lead (catches up after a stall).
        while self._start_ns + self._sent * CHUNK * PERIOD_NS <= now_ns + self._lead_ns:
            stamp_ns = self._start_ns + self._sent * CHUNK * PERIOD_NS
            self._publisher.publish(joint_chunk_to_msg(joint_walk(
                np.zeros(3), self._velocity, stamp_ns, CHUNK, self._leg_length,
                first_index=self._sent * CHUNK)))
            self._sent += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--lead', type=float, default=0.3)
    parser.add_argument('--speed', type=float, default=0.02)
    options = parser.parse_args()
    rclpy.init()
    rclpy.spin(ReferencePublisher(options.lead, options.speed))


if __name__ == '__main__':
    main()
