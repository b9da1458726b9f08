"""The whole node suite as real processes for integration and fault tests, driven as a user does.

Built from :class:`orthoglide_ros.tools.suite.Suite` (the five node processes, one parameter file)
and :class:`orthoglide_ros.tools.suite.SuiteClient` (readiness, enable and home, paths), on a domain of
the test's own with localhost discovery. Adds what tests need on top: the joint_states and
joint_command streams, setpoints, service calls, kill / restart of one node, the reset that
brings a halted or faulted suite back to operation, and the measured-motion checks.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from orthoglide_ros.core.kinematics import forward_kinematics
from orthoglide_ros.core.machine import JOINT_NAMES, load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.nodes.common import COMMAND_QOS, INPUT_QOS, STATE_QOS
from orthoglide_ros.core.paths import default_config_path
from orthoglide_ros.core.errors import SuiteError
from orthoglide_ros.tools.suite import Suite, SuiteClient
from support.pipeline import newest_status_where, status_values
from support.ros import DomainLease, wait_until

MACHINE = load_machine()
SETTINGS = load_settings()
L = MACHINE.leg_length
FRAME = MACHINE.frame_id
V_MAX = MACHINE.max_actuator_velocity
A_MAX = MACHINE.max_actuator_acceleration
# The driver's soft limits (docs/driver.md): the workspace's actuator range widened by the margin.
SOFT_MIN = MACHINE.workspace.actuator_min - SETTINGS.driver.soft_limit_margin
SOFT_MAX = MACHINE.workspace.actuator_max + SETTINGS.driver.soft_limit_margin
QUICK_STOP_DECELERATION = SETTINGS.driver.quick_stop_deceleration
# Slack on the planner's limits for commanded samples: the guard's own rate tolerance.
RATE_TOLERANCE = SETTINGS.guard.rate_tolerance
STARTUP_TIMEOUT = 90.0
TIMEOUT = 60.0
NODES = ('recorder', 'driver', 'guard', 'kinematics', 'trajectory')
# Polls of the measured state: often enough for the tests, rare enough not to load the machine
# the suite runs on (each poll decodes joint_states in Python).
POLL_PERIOD = 0.05
GHOST_SETTLE_S = 2.0     # s after a killed node left this client's graph


REPAIR_WAIT_S = 3.5     # s before the suite stops: Fast DDS's 3 s heartbeat period and a margin


class RunningSuite:
    """The suite up, enabled and homed; ``close()`` stops it and returns every exit code."""

    def __init__(self, directory: Path) -> None:
        self.lease = DomainLease()
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'    # this process's client
        self.directory = directory
        self.bag = directory / 'run.mcap'
        self.suite = Suite(log_dir=directory / 'logs', config=default_config_path(), bag=self.bag,
                           env=self.lease.environment())
        self.client: SuiteClient | None = None
        self.exit_codes: dict[str, int] | None = None
        self.link_times: list[float] = []     # s from a restarted node up to its links complete
        try:
            self.suite.start()
            self.client = SuiteClient(self.lease.domain_id)
            # Raw: decoding 500 messages a second in Python would load the 2-core machine enough
            # to delay the suite's own command stream (docs/performance.md); decoded on demand.
            self.joint_states = self.client.subscribe(JointState, 'joint_states', STATE_QOS,
                                                      raw=True, keep=30000, polled=True)
            self.joint_command = self.client.subscribe(JointTrajectory, 'joint_command', COMMAND_QOS,
                                                       keep=20000, polled=True)
            self._setpoint = self.client.node.create_publisher(PointStamped, 'setpoint', INPUT_QOS)
            self.client.wait_for_nodes(self.suite.names(), STARTUP_TIMEOUT, self.suite.dead)
            self._enable_and_home()
        except BaseException:
            self.close()
            raise

    def _enable_and_home(self) -> None:
        """Enable and home; once more if a stall of the loaded machine faulted the homing.

        The driver faults on a clock jump during a motion (docs/driver.md); on a 2-core machine
        shared with other jobs a stall of over a second happens during the 11 s of homing.
        """
        try:
            self.client.enable_and_home(STARTUP_TIMEOUT)
        except SuiteError:
            driver = self.status('driver')
            if driver['state'] != 'fault' or 'clock jumped' not in driver['reason']:
                raise
            assert self.trigger('driver/reset').success
            self.wait_status('driver', lambda v: v['state'] == 'disabled', 'the driver disabled')
            self.client.enable_and_home(STARTUP_TIMEOUT)

    # --- observing ----------------------------------------------------------------------------
    def status(self, node: str, timeout: float = TIMEOUT) -> dict[str, str]:
        """The newest status of ``node`` as a dict."""
        return status_values(self.client.status[node].latest(timeout, f'{node}_status'))

    def wait_status(self, node: str, predicate: Callable[[dict[str, str]], bool], what: str,
                    timeout: float = TIMEOUT) -> dict[str, str]:
        """The first status of ``node`` (newest first among those kept) that satisfies ``predicate``."""
        try:
            return self.client.status[node].wait_for(newest_status_where(predicate), timeout, what)
        except SuiteError as error:
            newest = self.client.status[node].newest()
            raise AssertionError(f'{error}; newest {node}_status: '
                                 f'{status_values(newest) if newest else None}') from None

    def measured(self, newest: int | None = None, step: int = 1) -> list[JointState]:
        """The joint_states received (the ``newest`` ones only, if given; every ``step``-th
        counted back from the newest), decoded."""
        raw = self.joint_states.messages[-newest if newest else 0:]
        return [deserialize_message(data, JointState) for data in raw[::-1][::step][::-1]]

    def actuators(self) -> np.ndarray:
        """The newest measured actuator positions rho (m), in JOINT_NAMES order."""
        self.joint_states.latest(TIMEOUT, 'joint_states')
        return driver_positions(self.measured(1)[-1])

    def tool(self) -> np.ndarray:
        """FK of the newest joint_states (m)."""
        return forward_kinematics(self.actuators(), L)

    def wait_at_rest(self, timeout: float = TIMEOUT, window: int = 50, speed: float = 2e-3) -> np.ndarray:
        """Wait until the last ``window`` joint_states show |velocity| < ``speed``; rho (m).

        Every 5th of them is decoded: a poll decoding all 50 every 50 ms cost this process a
        third of a core next to the suite.
        """
        def resting() -> list[np.ndarray] | None:
            recent = [m for m in self.measured(window, step=5) if is_driver_state(m)]
            if len(recent) < window // 5:
                return None
            speeds = np.abs([driver_velocities(m) for m in recent])
            return [driver_positions(recent[-1])] if np.all(speeds < speed) else None
        return wait_until(resting, timeout, 'the axes to come to rest',
                          period=POLL_PERIOD)[0]

    # --- commanding ---------------------------------------------------------------------------
    def publish_setpoint(self, point: Sequence[float], frame_id: str = FRAME) -> None:
        message = PointStamped()
        message.header.frame_id = frame_id
        message.header.stamp = self.client.node.get_clock().now().to_msg()
        message.point.x, message.point.y, message.point.z = (float(v) for v in point)
        self._setpoint.publish(message)

    def move_to(self, point: Sequence[float], timeout: float = TIMEOUT, tolerance: float = 5e-4) -> None:
        """Send a setpoint and wait until the trajectory is idle with the tool at it."""
        self.client.status['trajectory'].clear()
        self.publish_setpoint(point)
        self.wait_arrived(point, timeout, tolerance)

    def wait_arrived(self, point: Sequence[float], timeout: float = TIMEOUT,
                     tolerance: float = 5e-4) -> None:
        target = np.asarray(point, dtype=float)
        wait_until(lambda: (np.linalg.norm(self.tool() - target) < tolerance
                            and self.status('trajectory')['state'] == 'idle'),
                   timeout, f'the tool at {np.round(target * 1e3, 3)} mm, trajectory idle '
                            f'(tool at {np.round(self.tool() * 1e3, 3)} mm, '
                            f'{self.status("trajectory")})', period=POLL_PERIOD)

    def trigger(self, service: str) -> Any:
        return self.client.call(Trigger, service, Trigger.Request(), TIMEOUT)

    def set_feed_override(self, value: float) -> None:
        """Set the trajectory node's dynamic ``trajectory.feed_override`` parameter."""
        request = SetParameters.Request(parameters=[Parameter(
            name='trajectory.feed_override',
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        result = self.client.call(SetParameters, 'trajectory/set_parameters', request, TIMEOUT).results[0]
        assert result.successful, result.reason

    def enable(self) -> Any:
        return self.client.call(SetBool, 'driver/enable', SetBool.Request(data=True), TIMEOUT)

    # --- faults and recovery ------------------------------------------------------------------
    def kill(self, node: str) -> None:
        """SIGKILL one node process (its whole process group)."""
        self.suite.processes[node].kill()

    def restart(self, node: str) -> None:
        """Start a killed node again and wait until it is up.

        The graph alone does not tell: a node killed with SIGKILL stays in it (with its
        subscriptions) until its DDS lease runs out, so the new process counts as up only once
        its first status arrives (the recorder's: once its new bag exists).
        """
        status = self.client.status.get(node)
        if status is not None:
            status.clear()
        self.client.tool.clear()
        # The killed participant leaves the graph when its lease (config/fastdds.xml) runs out.
        wait_until(lambda: node not in {name for name, _ in
                                        self.client.node.get_node_names_and_namespaces()},
                   STARTUP_TIMEOUT, f'the killed {node} to leave the graph')
        # Each peer drops the dead participant on its own lease timer (announcements come every
        # second): let them all, before a new one may take the same ports. Suspected, not
        # proven: a restarted guard or kinematics that received nothing for 60 s (2 of ~11 runs).
        time.sleep(GHOST_SETTLE_S)
        self.suite.start(only=[node])
        self.client.wait_for_nodes([node], STARTUP_TIMEOUT, self.suite.dead)
        if status is not None:
            status.latest(STARTUP_TIMEOUT, f'the first {node}_status after the restart')
            if node == 'kinematics':     # and spinning with its publishers matched: tool_state
                self.client.tool.latest(STARTUP_TIMEOUT, 'tool_state from the new kinematics')
            up = time.monotonic()
            self.wait_linked()
            self.link_times.append(time.monotonic() - up)
        else:
            wait_until(self.bag.exists, STARTUP_TIMEOUT, f'the new bag {self.bag}')

    def wait_linked(self, timeout: float = STARTUP_TIMEOUT) -> None:
        """Until every link of the chain is matched in DDS as the graph lists it (the statuses'
        ``links``, docs/architecture.md "Restarts") and the driver counts one commander: after a
        restart, discovery of the new participant completes on each peer on its own time."""
        for name in LINKED:
            self.client.status[name].clear()
            self.wait_status(name, lambda v: linked(v.get('links', '')),
                             f'the links of {name} complete', timeout)
        self.client.status['driver'].clear()
        self.wait_status('driver', lambda v: v['publishers'] == '1', 'one commander at the driver',
                         timeout)

    def reset(self) -> None:
        """Bring the suite back to operation: guard reset, driver reset / enable / home."""
        # Each status inbox is cleared before its service call: a status from before the fault
        # must not count as the answer.
        self.client.status['guard'].clear()
        guard = self.trigger('guard/reset')
        assert guard.success, f'guard reset refused: {guard.message}'
        self.wait_status('guard', lambda v: v['state'] == 'ok', 'the guard to be ok after reset')
        driver = self.status('driver')
        if driver['state'] == 'fault':
            self.client.status['driver'].clear()
            response = self.trigger('driver/reset')
            assert response.success, f'driver reset refused: {response.message}'
            self.wait_status('driver', lambda v: v['state'] == 'disabled', 'the driver disabled after reset')
        if self.status('driver')['state'] != 'operation':
            self.client.status['driver'].clear()
            response = self.enable()
            assert response.success, f'driver enable refused: {response.message}'
            if self.status('driver')['homed'] != 'True':
                assert self.trigger('driver/home').success
        self.wait_status('driver', lambda v: v['state'] == 'operation', 'the driver in operation',
                         timeout=STARTUP_TIMEOUT)
        self.wait_status('trajectory', lambda v: v['state'] == 'idle' and v['measured'] not in ('', 'none'),
                         'the trajectory idle and measuring')

    def dead(self) -> list[str]:
        return self.suite.dead()

    def close(self) -> dict[str, int]:
        """Stop the suite (SIGINT in pipeline order) and the client; every node's exit code."""
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.exit_codes is None:
            # A reliable writer resends a datagram the recorder's socket dropped (a loaded
            # machine) on its next heartbeat, every 3 s (Fast DDS's default); the last chunk of a
            # motion has no later sample to reveal the gap. Stopping the writers sooner loses it
            # from the bag (seen: a motion's last joint_command, then a following-error check).
            time.sleep(REPAIR_WAIT_S)
            self.exit_codes = self.suite.stop()
            for process in self.suite.processes.values():
                process.kill()
            self.lease.release()
        return self.exit_codes

    def logs(self) -> dict[str, str]:
        """Every node log (a restarted node starts its log afresh)."""
        return {path.name: path.read_text(errors='replace')
                for path in sorted((self.directory / 'logs').glob('*.log'))}


# --- message helpers --------------------------------------------------------------------------
LINKED = ('trajectory', 'kinematics', 'guard')     # the nodes whose status carries links


def linked(links: str) -> bool:
    """Whether every ``topic matched/listed`` of a status's links is complete: as many peers
    matched as the graph lists, at least one."""
    words = links.split()
    counts = [word.split('/') for word in words[1::2]]
    return bool(counts) and all(matched == listed != '0' for matched, listed in counts)


def is_driver_state(message: JointState) -> bool:
    """A well-formed joint_states message (the driver's; garbage a test publishes never is)."""
    return (sorted(message.name) == sorted(JOINT_NAMES) and len(message.position) == 3
            and len(message.velocity) == 3 and bool(np.all(np.isfinite(message.position))))


def driver_positions(message: JointState) -> np.ndarray:
    names = list(message.name)
    return np.array([message.position[names.index(n)] for n in JOINT_NAMES])


def driver_velocities(message: JointState) -> np.ndarray:
    names = list(message.name)
    return np.array([message.velocity[names.index(n)] for n in JOINT_NAMES])


def stamp_s(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def measured_motion(messages: Sequence[JointState], window: float = 0.01
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, positions, velocities and accelerations of the driver's joint_states.

    Velocity and acceleration are central differences of the encoder positions over ``window``
    seconds (the encoder has 1 um steps, so a 1 ms difference quantises velocity to 1 mm/s);
    shapes (N,), (N, 3), (M, 3), (K, 3).
    """
    states = [m for m in messages if is_driver_state(m)]
    times = np.array([stamp_s(m.header.stamp) for m in states])
    order = np.argsort(times, kind='stable')
    times = times[order]
    keep = np.concatenate([[True], np.diff(times) > 0])
    times = times[keep]
    positions = np.array([driver_positions(states[i]) for i in order])[keep]
    step = max(1, int(round(window / np.median(np.diff(times))))) if times.size > 2 else 1
    velocities = (positions[step:] - positions[:-step]) / (times[step:] - times[:-step])[:, None]
    mid = 0.5 * (times[step:] + times[:-step])
    accelerations = (velocities[step:] - velocities[:-step]) / (mid[step:] - mid[:-step])[:, None]
    return times, positions, velocities, accelerations


def command_violations(messages: Sequence[JointTrajectory]) -> list[str]:
    """Every joint_command sample beyond the actuator velocity / acceleration limits (with the
    guard's rate tolerance), or positions outside the soft limits, described; [] when all hold."""
    problems = []
    for message in messages:
        names = list(message.joint_names)
        order = [names.index(n) for n in JOINT_NAMES]
        for index, point in enumerate(message.points):
            position = np.array(point.positions)[order]
            velocity = np.array(point.velocities)[order]
            acceleration = np.array(point.accelerations)[order]
            if np.any(np.abs(velocity) > V_MAX * (1 + RATE_TOLERANCE)):
                problems.append(f'{stamp_s(message.header.stamp):.3f} s sample {index}: v {velocity}')
            if np.any(np.abs(acceleration) > A_MAX * (1 + RATE_TOLERANCE)):
                problems.append(f'{stamp_s(message.header.stamp):.3f} s sample {index}: a {acceleration}')
            if np.any(position < SOFT_MIN) or np.any(position > SOFT_MAX):
                problems.append(f'{stamp_s(message.header.stamp):.3f} s sample {index}: rho {position}')
    return problems
