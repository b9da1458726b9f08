"""The panel's ROS side: a client of the suite's topics and services, nothing more.

It subscribes to the status topics, joint_states and joint_command, publishes setpoints and
jog twists, and calls the nodes' services; every command is answered by the node that owns it
(docs/interfaces.md), so the panel refuses nothing for the machine's sake. Runs in its own
rclpy context, spun in a background thread (:class:`orthoglide_ros.tools.suite.RosSession`).
"""
from __future__ import annotations

import json
import threading
from collections import deque
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from orthoglide_ros.core.errors import MessageError
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.nodes.common import COMMAND_QOS, INPUT_QOS, STATE_QOS, STATUS_QOS
from orthoglide_ros.nodes.messages import joint_chunk_from_msg, joint_state_from_msg
from orthoglide_ros.panel.model import EventLog, readout, status_dict
from orthoglide_ros.tools.suite import RosSession

NODES = ('trajectory', 'driver', 'guard', 'kinematics')
# Status topics the panel shows: the nodes' and the trajectory node's program_status.
STATUS_TOPICS = {**{name: f'{name}_status' for name in NODES}, 'program': 'program_status'}
# Trigger services the page may call, by command name (the node answers success/refusal).
TRIGGERS = {
    'home': 'driver/home',
    'driver_reset': 'driver/reset',
    'quick_stop': 'driver/quick_stop',
    'guard_reset': 'guard/reset',
    'hold': 'trajectory/hold',
    'resume': 'trajectory/resume',
    'stop': 'trajectory/stop',
    'program_run': 'trajectory/program/start',
    'program_abort': 'trajectory/program/abort',
}
# SetBool switches of the program interface, by command name.
SWITCHES = {
    'single_block': 'trajectory/program/single_block',
    'optional_stop': 'trajectory/program/optional_stop',
}
ENABLE_SERVICE = 'driver/enable'
PARAMETERS_SERVICE = 'trajectory/set_parameters'
# Dynamic parameters of the trajectory node the page's sliders set.
OVERRIDES = {'feed_override': 'trajectory.feed_override',
             'rapid_override': 'trajectory.rapid_override'}
PREVIEW_POINTS = 20000      # most program_path poses sent to the page (every n-th beyond)
SERVICE_TIMEOUT_S = 5.0
PLOT_PERIOD_S = 0.02        # one plot sample per 20 ms of machine time
PLOT_KEEP = 1500            # samples of each series kept (30 s)
MEASURED_STRIDE = 10        # joint_states (500 Hz) decoded for the plot: one in ten


class PanelBridge(RosSession):
    """The suite as the panel sees it: the newest statuses, measured and commanded motion."""

    def __init__(self, machine: MachineDescription, domain_id: int | None = None,
                 namespace: str = '') -> None:
        super().__init__('operator_panel', domain_id, namespace)
        self.machine = machine
        self._lock = threading.Lock()
        self.events = EventLog()
        self._statuses: dict[str, dict[str, str]] = {}
        self._joint_states: deque[bytes] = deque(maxlen=50)
        self._measured: deque[tuple[float, list[float]]] = deque(maxlen=PLOT_KEEP)
        self._commanded: deque[tuple[float, list[float], list[float]]] = deque(maxlen=PLOT_KEEP)
        self._latest: tuple[np.ndarray | None, np.ndarray | None] = (None, None)
        self.program: dict[str, Any] = {'name': '', 'lines': [], 'preview': [], 'version': 0}
        for name, topic in STATUS_TOPICS.items():
            self.node.create_subscription(DiagnosticStatus, topic,
                                          lambda msg, name=name: self._on_status(name, msg),
                                          STATUS_QOS)
        self.node.create_subscription(PathMsg, 'program_path', self._on_program_path, STATUS_QOS)
        self.node.create_subscription(DiagnosticStatus, 'program_job', self._on_job, STATUS_QOS)
        self._work_offset: np.ndarray | None = None
        self._program = self.node.create_publisher(KeyValue, 'program', INPUT_QOS)
        self._mdi = self.node.create_publisher(String, 'mdi', INPUT_QOS)
        # Raw and polled: 500 Hz decoded in Python, or one executor wake-up each, would cost
        # this process a large part of a core; the newest are decoded when the page is refreshed.
        self.poll(JointState, 'joint_states', STATE_QOS, self._joint_states.extend, raw=True)
        self.node.create_subscription(JointTrajectory, 'joint_command', self._on_command, COMMAND_QOS)
        self._setpoint = self.node.create_publisher(PointStamped, 'setpoint', INPUT_QOS)
        self._jog = self.node.create_publisher(TwistStamped, 'jog', INPUT_QOS)
        # Every service the page can call, matched before the operator's first click: a feed
        # hold must not wait for discovery.
        for service in TRIGGERS.values():
            self.client(Trigger, service)
        for service in (ENABLE_SERVICE, *SWITCHES.values()):
            self.client(SetBool, service)
        self.client(SetParameters, PARAMETERS_SERVICE)

    # --- inputs -------------------------------------------------------------------------------
    def _on_status(self, node: str, message: DiagnosticStatus) -> None:
        values = status_dict(message.values)
        with self._lock:
            self._statuses[node] = values
            self.events.status(node, values)

    def _on_program_path(self, message: PathMsg) -> None:
        """The loaded program's tool path (the trajectory node's preview), for the 3D view."""
        points = [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in message.poses]
        stride = max(1, len(points) // PREVIEW_POINTS)
        with self._lock:
            self.program['preview'] = points[::stride] + ([points[-1]] if stride > 1 else [])
            self.program['version'] += 1

    def _on_job(self, message: DiagnosticStatus) -> None:
        """The G54 origin of the latest job (program_job ``work_offsets``, m): the DRO's work
        coordinates are relative to it (G55-G59 inside a program are not shown)."""
        try:
            offsets = np.asarray(json.loads(status_dict(message.values)['work_offsets']), dtype=float)
        except (KeyError, ValueError, TypeError):
            return
        if offsets.ndim == 2 and offsets.shape[1] == 3 and len(offsets) >= 1:
            with self._lock:
                self._work_offset = offsets[0]

    def _on_command(self, message: JointTrajectory) -> None:
        """Commanded actuator velocity and acceleration every PLOT_PERIOD_S of the chunk."""
        try:
            chunk = joint_chunk_from_msg(message)
        except MessageError:
            return                      # the driver refuses and reports it; nothing to plot
        times = chunk.times_ns * 1e-9
        with self._lock:
            last = self._commanded[-1][0] if self._commanded else -np.inf
            for t, v, a in zip(times, chunk.velocities, chunk.accelerations):
                if t < last:            # a re-plan replaces the buffered samples from t on
                    while self._commanded and self._commanded[-1][0] >= t:
                        self._commanded.pop()
                    last = self._commanded[-1][0] if self._commanded else -np.inf
                if t >= last + PLOT_PERIOD_S:
                    self._commanded.append((float(t), v.tolist(), a.tolist()))
                    last = t

    def _measured_state(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The newest measured positions (m) and velocities (m/s); the joint_states received
        since the last call go into the plot, one in every MEASURED_STRIDE (at 500 Hz: 50 Hz),
        counted back from the newest, so that only those are decoded."""
        raw = list(self._joint_states)
        self._joint_states.clear()
        for data in raw[::-1][::MEASURED_STRIDE][::-1]:
            try:
                stamp, positions, velocities = joint_state_from_msg(deserialize_message(data, JointState))
            except MessageError:
                continue
            self._latest = (positions, velocities)
            if velocities is not None:
                self._measured.append((stamp * 1e-9, velocities.tolist()))
        return self._latest

    # --- the page's view ----------------------------------------------------------------------
    def snapshot(self, since: float = 0.0) -> dict[str, Any]:
        """Everything the page shows: DRO, states, events, plot samples newer than ``since`` (s)."""
        with self._lock:
            positions, velocities = self._measured_state()
            statuses = {name: dict(values) for name, values in self._statuses.items()}
            dro = readout(self.machine, statuses, positions, velocities, self._work_offset)
            plot = {
                'measured': [s for s in self._measured if s[0] > since],
                'commanded': [s for s in self._commanded if s[0] > since],
            }
            events = self.events.to_json()
            version = self.program['version']
        return {'dro': dro, 'statuses': statuses, 'events': events, 'plot': plot,
                'program': statuses.get('program', {}), 'program_version': version}

    def program_view(self) -> dict[str, Any]:
        """The loaded program's name, lines and preview (sent to a page when they change)."""
        with self._lock:
            return {key: self.program[key] for key in ('name', 'lines', 'preview', 'version')}

    def note(self, level: str, text: str) -> None:
        """An event of the panel's own (a command and its answer)."""
        with self._lock:
            self.events.add('panel', level, text)

    # --- commands -----------------------------------------------------------------------------
    def trigger(self, command: str) -> tuple[bool, str]:
        """Call the Trigger service of ``command`` (TRIGGERS); (success, message)."""
        response = self.call(Trigger, TRIGGERS[command], Trigger.Request(), SERVICE_TIMEOUT_S)
        return response.success, response.message

    def enable(self, on: bool) -> tuple[bool, str]:
        response = self.call(SetBool, ENABLE_SERVICE, SetBool.Request(data=on), SERVICE_TIMEOUT_S)
        return response.success, response.message

    def switch(self, command: str, on: bool) -> tuple[bool, str]:
        """Set one of the program interface's SWITCHES."""
        response = self.call(SetBool, SWITCHES[command], SetBool.Request(data=on), SERVICE_TIMEOUT_S)
        return response.success, response.message

    def override(self, command: str, value: float) -> tuple[bool, str]:
        """Set a trajectory override parameter (OVERRIDES); the node validates the value."""
        request = SetParameters.Request(parameters=[Parameter(
            name=OVERRIDES[command],
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))])
        result = self.call(SetParameters, PARAMETERS_SERVICE, request,
                           SERVICE_TIMEOUT_S).results[0]
        return result.successful, result.reason or f'{OVERRIDES[command]} = {value:g}'

    def load_program(self, name: str, text: str) -> None:
        """Send a part program to the trajectory node, which interprets and checks it; the
        answer comes on program_status (loaded, or refused with name:line: reason)."""
        with self._lock:
            self.program.update(name=name, lines=text.splitlines(), preview=[])
            self.program['version'] += 1
        self._program.publish(KeyValue(key=name, value=text))

    def mdi(self, line: str) -> None:
        self._mdi.publish(String(data=line))

    def setpoint(self, point: list[float]) -> None:
        message = PointStamped()
        message.header.frame_id = self.machine.frame_id
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.point.x, message.point.y, message.point.z = (float(v) for v in point)
        self._setpoint.publish(message)

    def jog(self, velocity: list[float]) -> None:
        """One jog twist (m/s, docs/interfaces.md `jog`); a zero twist stops."""
        message = TwistStamped()
        message.header.frame_id = self.machine.frame_id
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.twist.linear.x, message.twist.linear.y, message.twist.linear.z = (float(v) for v in velocity)
        self._jog.publish(message)

    def jog_base(self) -> list[float] | None:
        """Where an incremental jog starts: the trajectory's target while one is set (so steps
        add up), else the measured tool point."""
        with self._lock:
            trajectory = self._statuses.get('trajectory', {})
        for key in ('target', 'measured'):
            text = trajectory.get(key, '')
            try:
                values = [float(v) for v in text.split()]
            except ValueError:
                continue
            if len(values) == 3:
                return values
        return None
