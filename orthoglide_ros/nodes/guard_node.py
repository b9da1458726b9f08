"""guard_node (node `guard`): the runtime safety layer between kinematics and driver.

ROS wiring only: every decision is :class:`orthoglide_ros.safety.monitor.GuardMonitor`'s.
joint_reference in; passing chunks out unchanged on joint_command, the stop trajectory on a
halt or when the watchdog fires; speed_scale for the trajectory node; guard_status and
/diagnostics; ~/reset (std_srvs/Trigger) clears a latched halt once the machine is safe.
"""
from __future__ import annotations

from rclpy.timer import Timer
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import ConfigError, MessageError
from orthoglide_ros.core.settings import GuardSettings, Settings, changed_values
from orthoglide_ros.safety.rules import ActuatorLimits, GuardLimits
from orthoglide_ros.safety.monitor import Decision, GuardMonitor, GuardState, MonitorSettings
from orthoglide_ros.nodes.common import (
    COMMAND_QOS, INPUT_QOS, Level, StatusReporter, SuiteNode, declare_machine, link_counts, run,
)
from orthoglide_ros.nodes.messages import joint_chunk_from_cdr, joint_chunk_to_cdr

_LEVELS = {GuardState.OK: Level.OK, GuardState.SLOWING: Level.WARN, GuardState.HALTED: Level.ERROR}


_STATUS_REPEAT_NS = 1_000_000_000    # ns: the status is repeated this often at least (links current)


class GuardNode(SuiteNode):
    """Checks every joint_reference sample before the driver sees it."""

    def __init__(self) -> None:
        super().__init__('guard')
        self._machine, settings = declare_machine(self, params.GUARD, self._on_settings)
        guard = settings.guard
        self.use_realtime_priority(guard.realtime_priority)
        limits, actuator_limits, monitor_settings = self._configuration(guard)
        self._monitor = GuardMonitor(self._machine, limits, actuator_limits, monitor_settings)
        self.get_logger().info(
            f'slow-down band psi outside [{limits.slow_psi_min:g}, {limits.slow_psi_max:g}] or '
            f'kappa > {limits.slow_kappa:g}; halt band psi outside [{limits.halt_psi_min:.4g}, '
            f'{limits.halt_psi_max:g}], kappa > {limits.halt_kappa:g}, actuators outside '
            f'[{actuator_limits.position_min * 1e3:.2f}, {actuator_limits.position_max * 1e3:.2f}] mm; '
            f'watchdog {monitor_settings.watchdog_timeout_ns * 1e-9:g} s')
        self._command = self.create_publisher(JointTrajectory, 'joint_command', COMMAND_QOS)
        self._speed_scale = self.create_publisher(Float64, 'speed_scale', INPUT_QOS)
        self._status = StatusReporter(self, 'guard_status')
        # Raw: the chunk is decoded with numpy and forwarded as the bytes that came.
        self._references = self.create_subscription(JointTrajectory, 'joint_reference',
                                                    self._on_reference, COMMAND_QOS, raw=True)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._watchdog = self._watchdog_timer(guard.watchdog_timeout)
        self._status_period_ns = round(guard.status_period * 1e9)
        self._status_sent_ns = 0
        self._status_dirty = False
        self._speed_scale.publish(Float64(data=1.0))
        self._publish_status()

    def _configuration(self, guard: GuardSettings
                       ) -> tuple[GuardLimits, ActuatorLimits, MonitorSettings]:
        return (GuardLimits.from_settings(self._machine, guard),
                ActuatorLimits.from_settings(self._machine, guard),
                MonitorSettings.from_settings(guard))

    def _on_settings(self, old: Settings, new: Settings) -> None:
        """A validated ``ros2 param set``: re-derive the bands (refused if they stop nesting)."""
        try:
            configuration = self._configuration(new.guard)
        except ConfigError as error:
            self.get_logger().error(f'{", ".join(changed_values(old, new))} not applied: {error}')
            raise
        self._monitor.configure(*configuration)
        self._status_period_ns = round(new.guard.status_period * 1e9)
        if new.guard.watchdog_timeout != old.guard.watchdog_timeout:
            self._watchdog.cancel()
            self._watchdog = self._watchdog_timer(new.guard.watchdog_timeout)

    def _watchdog_timer(self, timeout: float) -> Timer:
        """The watchdog (and periodic status) tick: four per timeout, so it fires <= 1.25 x late."""
        return self.create_timer(timeout / 4.0, self._on_tick)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_reference(self, data: bytes) -> None:
        now_ns = self._now_ns()
        try:
            chunk = joint_chunk_from_cdr(data)
        except MessageError as error:
            self.get_logger().warning(f'joint_reference refused: {error}')
            self._apply(self._monitor.refuse(str(error), now_ns), forward_msg=None)
            return
        self._apply(self._monitor.on_chunk(chunk, now_ns), forward_msg=data)

    def _on_tick(self) -> None:
        decision = self._monitor.on_tick(self._now_ns())
        if decision.status_changed:
            self._apply(decision, forward_msg=None)
        since = self._now_ns() - self._status_sent_ns
        if (self._status_dirty and since >= self._status_period_ns) or since >= _STATUS_REPEAT_NS:
            self._publish_status()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self._monitor.reset(self._now_ns())
        if response.success:
            self._speed_scale.publish(Float64(data=self._monitor.status.speed_scale))
            self._publish_status()
        return response

    def _apply(self, decision: Decision, forward_msg: bytes | None) -> None:
        """Publish what the monitor decided: the chunk as received, the stop, the scale."""
        if decision.forward is not None and forward_msg is not None:
            self._command.publish(forward_msg)
        if decision.stop is not None:
            self._command.publish(joint_chunk_to_cdr(decision.stop))
        if decision.speed_scale is not None:
            self._speed_scale.publish(Float64(data=decision.speed_scale))
        if decision.status_changed:
            if self._monitor.halted:
                self.get_logger().error(f'halted ({self._monitor.status.rule}): '
                                        f'{self._monitor.status.reason}')
            self._publish_status()
        else:
            self._status_dirty = True

    def _publish_status(self) -> None:
        status = self._monitor.status
        self._status.publish(_LEVELS[status.state], f'{status.state.value}: {status.reason}',
                             {**status.values(), 'links': link_counts(self, [self._command],
                                                                      [self._references])})
        self._status_sent_ns = self._now_ns()
        self._status_dirty = False


def main(args: list[str] | None = None) -> int:
    return run(GuardNode, args)
