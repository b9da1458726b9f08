"""driver_node (node ``driver``): three simulated linear servo axes behind a CiA 402-like drive.

ROS wiring only; the model and the drive are :mod:`orthoglide_ros.drive.servo` and
:mod:`orthoglide_ros.drive.drive` (docs/driver.md). A loop of its own (a thread, not an executor
timer: docs/architecture.md) wakes at the publish rate; each wake-up simulates every servo step
up to the ROS clock's now and publishes the joint states due in that span, stamped with their
simulated sample times.
"""
from __future__ import annotations

from typing import Any

from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from orthoglide_ros.bag.cdr import JointStateEncoder
from orthoglide_ros.core import params
from orthoglide_ros.drive.servo import InjectedFaults
from orthoglide_ros.drive.drive import Drive, DriveState
from orthoglide_ros.core.errors import OrthoglideError
from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.core.settings import Settings, changed_values
from orthoglide_ros.nodes.common import (
    COMMAND_QOS, STATE_QOS, Level, StatusReporter, SuiteNode, declare_machine, run,
)
from orthoglide_ros.nodes.messages import joint_chunk_from_cdr

COMMAND_TOPIC = 'joint_command'
STATUS_PERIOD_S = 0.1
_LEVELS = {DriveState.OPERATION: Level.OK, DriveState.FAULT: Level.ERROR}


class DriverNode(SuiteNode):
    """Subscribes joint_command; publishes joint_states and driver_status; four services."""

    def __init__(self) -> None:
        super().__init__('driver')
        machine, settings = declare_machine(self, params.DRIVER, self._on_settings)
        self.use_realtime_priority(settings.driver.realtime_priority)
        self._drive = Drive.from_settings(machine, settings.driver)
        config = self._drive.config
        self._states = self.create_publisher(JointState, 'joint_states', STATE_QOS)
        # Serialized from a template (bag/cdr.py): a third of the CPU of an rclpy message.
        self._encoder = JointStateEncoder(JOINT_NAMES)
        self._status = StatusReporter(self, 'driver_status')
        self.create_subscription(JointTrajectory, COMMAND_TOPIC, self._on_command, COMMAND_QOS,
                                 raw=True)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/home', self._trigger(self._drive.home))
        self.create_service(Trigger, '~/quick_stop', self._trigger(self._drive.quick_stop))
        self.create_service(Trigger, '~/reset', self._trigger(self._drive.reset))
        wake_period = config.servo_period_ns * config.publish_every * 1e-9
        self.create_timer(STATUS_PERIOD_S, self._publish_status)
        self.get_logger().info(
            f'servo {config.servo_period_ns * 1e-6:g} ms, joint_states every {wake_period * 1e3:g} ms; '
            f'soft limits [{config.soft_min[0] * 1e3:.2f}, {config.soft_max[0] * 1e3:.2f}] mm, '
            f'hard [{config.hard_min[0] * 1e3:.2f}, {config.hard_max[0] * 1e3:.2f}] mm, home '
            f'switches at {config.home_switch[0] * 1e3:.2f} mm, home rho = {config.home_position[0] * 1e3:.2f} mm'
            + ('' if config.require_homing else '; homing not required'))
        self._publish_status()
        self.create_loop(wake_period, self._advance, 'servo')

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _advance(self) -> None:
        """Bring the simulation up to now and publish what it produced."""
        now = self._now_ns()
        if now <= 0:
            return      # use_sim_time and no /clock yet
        for sample in self._drive.advance(now):
            self._states.publish(self._encoder.encode(sample.stamp_ns, sample.position,
                                                      sample.velocity, sample.effort))
        if self._drive.events:
            self._log_events()
            self._publish_status()

    def _on_command(self, data: bytes) -> None:
        self._advance()
        try:
            chunk = joint_chunk_from_cdr(data)
        except OrthoglideError as error:
            self._drive.refuse(f'malformed joint_command: {error}')
        else:
            try:
                self._drive.submit(chunk, self.count_publishers(COMMAND_TOPIC))
            except OrthoglideError:
                pass          # recorded by the drive, logged and reported below
        if self._drive.events:
            self._log_events()
            self._publish_status()

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        return self._respond(lambda: self._drive.enable(request.data), response)

    def _trigger(self, action: Any) -> Any:
        def callback(_: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            return self._respond(action, response)
        return callback

    def _respond(self, action: Any, response: Any) -> Any:
        """Run a drive request at the current time; success and message go back to the caller."""
        self._advance()
        try:
            response.message = action()
            response.success = True
        except OrthoglideError as error:
            response.message = str(error)
            response.success = False
            self._drive.last_refusal = str(error)
        if response.success:
            self.get_logger().info(f'ok: {response.message}')
        else:
            self.get_logger().warning(f'refused: {response.message}')
        self._log_events()
        self._publish_status()
        return response

    def _on_settings(self, old: Settings, new: Settings) -> None:
        """Fault-injection parameters apply at once (the others are read-only)."""
        if new.driver.fault_injection != old.driver.fault_injection:
            self._drive.set_faults(InjectedFaults.from_settings(
                new.driver.fault_injection, self._drive.axes.parameters.servo_period))
            for name, value in changed_values(old, new).items():
                self.get_logger().warning(f'fault injection: {name} = {value!r}')

    def _log_events(self) -> None:
        logger = self.get_logger()
        for is_error, message in self._drive.events:
            if is_error:     # one call site per severity (rclpy refuses to mix them)
                logger.error(message)
            else:
                logger.info(message)
        self._drive.events.clear()

    def _publish_status(self) -> None:
        drive = self._drive
        values = drive.status_values()
        values['publishers'] = self.count_publishers(COMMAND_TOPIC)
        message = drive.state.value + (f': {values["reason"]}' if values['reason'] else '')
        self._status.publish(_LEVELS.get(drive.state, Level.WARN), message, values)


def main(args: list[str] | None = None) -> int:
    return run(DriverNode, args)
