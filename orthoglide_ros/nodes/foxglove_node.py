"""Shell only: the suite live in Foxglove (foxglove-sdk WebSocket server, docs/panel.md).

Every configured topic that has a publisher becomes a channel with its ros2msg schema (the
full definition, as in our bags) and ``cdr`` encoding; the bytes DDS delivers to a raw
subscription are forwarded unchanged, logged at their receive time. On top, ``/scene``
(foxglove.SceneUpdate: base, sliders, legs, platform, workspace cube, commanded and measured
tool path, :mod:`orthoglide_ros.viz.scene`) and ``/tf`` (foxglove.FrameTransforms) and ``/actuator_limits`` (JSON) at
``foxglove.scene_rate``, from the newest joint_states and the cartesian_reference chunks.
"""
from __future__ import annotations

import time
from typing import Any

import foxglove
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import KinematicsError, MessageError
from orthoglide_ros.core.kinematics import forward_kinematics
from orthoglide_ros.nodes.common import COMMAND_QOS, STATE_QOS, SuiteNode, declare_machine, run
from orthoglide_ros.nodes.messages import cartesian_chunk_from_msg, joint_state_from_msg
from orthoglide_ros.nodes.discovery import discover
from orthoglide_ros.viz.scene import (LIMITS_SCHEMA, ToolPath, actuator_limits, machine_scene,
                                     machine_transforms)

SUBSCRIPTION_DEPTH = 100      # messages per forwarded topic


class FoxgloveNode(SuiteNode):
    """Serves the configured topics and the machine's scene to Foxglove."""

    def __init__(self) -> None:
        super().__init__('foxglove')
        self.machine, settings = declare_machine(self, params.FOXGLOVE)
        values = settings.foxglove
        self._server = foxglove.start_server(name='orthoglide', host=values.host,
                                             port=values.port)
        self._wanted = {self.resolve_topic_name(topic) for topic in values.topics}
        self._forwarding: dict[str, tuple[Any, foxglove.Channel]] = {}
        self._skipped: set[str] = set()
        self._scene = SceneUpdateChannel('/scene')
        self._tf = FrameTransformsChannel('/tf')
        # The limits as a topic, so that Foxglove's plots can draw them next to the signals.
        self._limits = foxglove.Channel('/actuator_limits', schema=LIMITS_SCHEMA)
        self._limit_values = actuator_limits(self.machine)
        self._commanded = ToolPath(size=values.path_points)
        self._measured = ToolPath(size=values.path_points)
        self._joint_state: bytes | None = None
        # Our own decoded views (the forwarded copies stay raw): only the newest joint_states is
        # decoded, once per scene update.
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, STATE_QOS, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, 'cartesian_reference', self._on_reference,
                                 COMMAND_QOS)
        self.create_timer(values.discovery_period, self._discover)
        self.create_timer(1.0 / values.scene_rate, self._publish_scene)
        self._discover()
        self.get_logger().info(f'foxglove server ready at ws://{values.host}:'
                               f'{self._server.port}')

    def _on_joint_state(self, data: bytes) -> None:
        self._joint_state = data

    def _on_reference(self, message: MultiDOFJointTrajectory) -> None:
        try:
            chunk = cartesian_chunk_from_msg(message, self.machine.frame_id)
        except MessageError:
            return              # refused by the kinematics node, which says why
        self._commanded.extend(chunk.positions)

    def _discover(self) -> None:
        """A channel and a raw subscription for every configured topic that has a publisher."""
        for found in discover(self, self._wanted, self._forwarding, self._skipped, 'forwarding'):
            channel = foxglove.Channel(found.topic, message_encoding='cdr', schema=foxglove.Schema(
                name=found.type_name, encoding='ros2msg', data=found.definition.encode()))
            subscription = self.create_subscription(
                found.msg_type, found.topic,
                lambda data, channel=channel: self._forward(channel, data),
                found.qos(SUBSCRIPTION_DEPTH), raw=True)
            self._forwarding[found.topic] = (subscription, channel)
            self.get_logger().info(f'forwarding {found.topic} ({found.type_name})')

    @staticmethod
    def _forward(channel: foxglove.Channel, data: bytes) -> None:
        channel.log(data, log_time=time.time_ns())

    def _publish_scene(self) -> None:
        if self._joint_state is None:
            return
        try:
            stamp, actuators, _ = joint_state_from_msg(deserialize_message(self._joint_state, JointState))
            scene_time = time.time_ns()
            self._measured.add(forward_kinematics(actuators, self.machine.leg_length))
            transforms = machine_transforms(self.machine, actuators, stamp)
            scene = machine_scene(self.machine, actuators, stamp, self._commanded.array(),
                                  self._measured.array())
        except (MessageError, KinematicsError):
            return              # the driver and guard report such states
        self._tf.log(transforms, log_time=scene_time)
        self._limits.log(self._limit_values, log_time=scene_time)
        self._scene.log(scene, log_time=scene_time)

    def destroy_node(self) -> None:
        self._server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run(FoxgloveNode, args)
