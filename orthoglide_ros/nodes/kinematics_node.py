"""kinematics_node (node `kinematics`; `ik_node` is its old name): cartesian_reference -> joint_reference, joint_states -> tool state.

ROS wiring only; the mapping is :mod:`orthoglide_ros.mapping.joint_space`, the drawing
:mod:`orthoglide_ros.mapping.machine_geometry`. A chunk with a sample that has no IK solution (or a
malformed chunk) is not forwarded; kinematics_status says which sample and why.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import Point, PointStamped, TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from orthoglide_ros.bag.cdr import StampedEncoder
from orthoglide_ros.core import params
from orthoglide_ros.core.errors import KinematicsError, MessageError
from orthoglide_ros.core.settings import Settings
from orthoglide_ros.mapping.joint_space import joint_chunk, tool_state
from orthoglide_ros.mapping.machine_geometry import MachineGeometry, machine_geometry
from orthoglide_ros.nodes.common import (
    COMMAND_QOS, STATE_QOS, Level, PolledSubscription, StatusReporter, SuiteNode, declare_machine,
    link_counts, run,
)
from orthoglide_ros.nodes.messages import (
    JointStateDecoder, cartesian_chunk_from_cdr, joint_chunk_to_cdr, ns_to_time,
)

_STATUS_PERIOD_S = 1.0    # s between repeats of the status (counters and links current)
_GREY = ColorRGBA(r=0.6, g=0.6, b=0.6, a=1.0)
_ORANGE = ColorRGBA(r=1.0, g=0.55, b=0.1, a=1.0)
_BLUE = ColorRGBA(r=0.2, g=0.45, b=0.9, a=1.0)
_GREEN = ColorRGBA(r=0.2, g=0.8, b=0.3, a=0.6)


class KinematicsNode(SuiteNode):
    """IK of the reference stream and FK of the measured state, with markers."""

    def __init__(self) -> None:
        super().__init__('kinematics')
        self._machine, settings = declare_machine(self, params.KINEMATICS, self._on_settings)
        self.use_realtime_priority(settings.kinematics.realtime_priority)
        self._status = StatusReporter(self, 'kinematics_status')
        self._joint_reference = self.create_publisher(JointTrajectory, 'joint_reference', COMMAND_QOS)
        self._tool_state = self.create_publisher(PointStamped, 'tool_state', STATE_QOS)
        self._tool_twist = self.create_publisher(TwistStamped, 'tool_twist', STATE_QOS)
        # Serialized from templates (bag/cdr.py): ~10 us a message instead of ~45 us.
        self._point_encoder = StampedEncoder(self._machine.frame_id, 3)
        self._twist_encoder = StampedEncoder(self._machine.frame_id, 6)
        self._markers = self.create_publisher(MarkerArray, 'machine_markers', STATE_QOS)
        self._references = self.create_subscription(MultiDOFJointTrajectory, 'cartesian_reference',
                                                    self._on_reference, COMMAND_QOS, raw=True)
        # Drained from a loop, raw: one executor wake-up per message at 500 Hz cost a tenth of a
        # core, and at rest only the stamps change (JointStateDecoder).
        self._joint_states = PolledSubscription(self, JointState, 'joint_states', STATE_QOS,
                                                raw=True)
        self._decoder = JointStateDecoder()
        self._tool: tuple[Any, Any, np.ndarray, np.ndarray] | None = None   # FK of the last state
        self._drawn: tuple[Any, MarkerArray] | None = None                 # markers of the last
        self.create_timer(_STATUS_PERIOD_S, self._repeat_status)
        self._marker_timer = self.create_timer(1.0 / settings.kinematics.marker_rate,
                                               self._publish_markers)
        self._measured: tuple[int, np.ndarray] | None = None   # stamp ns, rho of joint_states
        self._decimation = settings.kinematics.tool_state_decimation
        self._joint_states_seen = 0
        self._mapped = 0
        self._refused = 0
        self._last_refusal = ''
        self._report(Level.OK, 'ok', 'waiting for cartesian_reference')
        self._poll_loop = self.create_loop(settings.kinematics.poll_period,
                                           self._poll_joint_states, 'joint_states')

    def _on_settings(self, old: Settings, new: Settings) -> None:
        self._decimation = new.kinematics.tool_state_decimation
        self._poll_loop.period = new.kinematics.poll_period
        if new.kinematics.marker_rate != old.kinematics.marker_rate:
            self._marker_timer.cancel()
            self._marker_timer = self.create_timer(1.0 / new.kinematics.marker_rate,
                                                   self._publish_markers)

    def _on_reference(self, data: bytes) -> None:
        try:
            chunk = joint_chunk(cartesian_chunk_from_cdr(data, self._machine.frame_id),
                                self._machine.leg_length)
        except (MessageError, KinematicsError) as error:
            self._refused += 1
            self._last_refusal = str(error)
            sample = getattr(error, 'sample', None)
            self.get_logger().warning(f'cartesian_reference refused: {error}')
            self._report(Level.ERROR, 'refused', str(error),
                         sample='' if sample is None else sample)
            return
        self._joint_reference.publish(joint_chunk_to_cdr(chunk))
        self._mapped += 1
        if self._mapped == 1 or self._state != 'ok':
            self._report(Level.OK, 'ok', 'mapping cartesian_reference')

    def _poll_joint_states(self) -> None:
        for data in self._joint_states.poll():
            self._on_joint_state(data)

    def _on_joint_state(self, data: bytes) -> None:
        """Check every joint_states message (a malformed one is refused, whichever it is); map
        every ``tool_state_decimation``-th to tool_state and tool_twist."""
        self._joint_states_seen += 1
        try:
            stamp_ns, actuators, velocities = self._decoder.decode(data)
            if (self._joint_states_seen - 1) % self._decimation:
                return
            position, velocity = self._tool_point(actuators, velocities)
        except (MessageError, KinematicsError) as error:
            self._refused += 1
            self._last_refusal = f'joint_states: {error}'
            if self._state != 'refused' or self._reason != f'joint_states: {error}':
                self.get_logger().warning(f'joint_states refused: {error}')
                self._report(Level.ERROR, 'refused', f'joint_states: {error}')
            return
        self._measured = (stamp_ns, actuators)
        self._tool_state.publish(self._point_encoder.encode(stamp_ns, position))
        if velocities is not None:
            self._tool_twist.publish(self._twist_encoder.encode(stamp_ns, (*velocity, 0.0, 0.0,
                                                                           0.0)))

    def _tool_point(self, actuators: np.ndarray, velocities: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """tool_state() of a joint state, again only when the decoder's arrays are new."""
        if self._tool is None or self._tool[0] is not actuators or self._tool[1] is not velocities:
            position, velocity = tool_state(actuators, np.zeros(3) if velocities is None
                                            else velocities, self._machine.leg_length)
            self._tool = (actuators, velocities, position, velocity)
        return self._tool[2], self._tool[3]

    def _publish_markers(self) -> None:
        if self._measured is None:
            return
        stamp_ns, actuators = self._measured
        if self._drawn is None or self._drawn[0] is not actuators:
            try:
                geometry = machine_geometry(self._machine, actuators)
            except KinematicsError:
                return   # already refused (and reported) when the joint state arrived
            self._drawn = (actuators, self._marker_array(geometry))
        markers = self._drawn[1]
        for item in markers.markers:
            item.header.stamp = ns_to_time(stamp_ns)
        self._markers.publish(markers)

    def _marker_array(self, geometry: MachineGeometry) -> MarkerArray:
        """The drawing of ``geometry`` (stamped when published)."""
        def marker(ident: int, ns: str, kind: int, scale: float, color: ColorRGBA,
                   points: np.ndarray) -> Marker:
            item = Marker(ns=ns, id=ident, type=kind, action=Marker.ADD, color=color)
            item.header.frame_id = self._machine.frame_id
            item.pose.orientation.w = 1.0
            item.scale.x = item.scale.y = item.scale.z = scale
            item.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points]
            return item
        return MarkerArray(markers=[
            marker(0, 'rails', Marker.LINE_LIST, 0.004, _GREY, geometry.rails.reshape(-1, 3)),
            marker(1, 'sliders', Marker.CUBE_LIST, 0.03, _ORANGE, geometry.sliders),
            marker(2, 'legs', Marker.LINE_LIST, 0.006, _BLUE, geometry.legs.reshape(-1, 3)),
            marker(3, 'platform', Marker.SPHERE_LIST, 0.025, _ORANGE, geometry.platform[np.newaxis]),
            marker(4, 'workspace', Marker.LINE_LIST, 0.002, _GREEN,
                   geometry.cube_edges.reshape(-1, 3)),
        ])

    def _report(self, level: Level, state: str, reason: str, **values: Any) -> None:
        self._state, self._reason, self._level, self._values = state, reason, level, values
        self._status.publish(level, reason, {
            'state': state, 'reason': reason, 'mapped': self._mapped, 'refused': self._refused,
            'last_refusal': self._last_refusal,
            'links': link_counts(self, [self._joint_reference, self._tool_state],
                                 [self._references, self._joint_states.subscription]),
            **values})

    def _repeat_status(self) -> None:
        """The last status again (the counters and links are current)."""
        self._report(self._level, self._state, self._reason, **self._values)


def main(args: list[str] | None = None) -> int:
    return run(KinematicsNode, args)
