"""The node suite as separate processes, and a ROS client that brings it up and runs jobs.

``orthoglide bringup`` and ``orthoglide demo`` are built from these pieces; so are the
integration tests. The suite is the five nodes of docs/architecture.md, each started from this
environment's bin/ with the same parameter file, stopped with SIGINT in pipeline order (the
recorder last, so that it records the shutdown and finalises its bag).
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, TypeVar

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_msgs.msg import UInt32
from std_srvs.srv import SetBool, Trigger

from orthoglide_ros.core.errors import SuiteError
from orthoglide_ros.nodes import SUITE
from orthoglide_ros.nodes.common import INPUT_QOS, STATE_QOS, STATUS_QOS, PolledSubscription
from orthoglide_ros.tools.process import ChildProcess

T = TypeVar('T')

# s between two drains of a session's polled subscriptions: every message they hold is taken
# at once, instead of one executor wake-up per message (at 500 Hz a lagging client's newest
# message is a full queue old, and the wake-ups cost it a third of a core).
POLL_PERIOD_S = 0.01

SHUTDOWN_ORDER = ('trajectory', 'kinematics', 'guard', 'driver', 'recorder')
# The subscriptions a node has once it is ready (docs/interfaces.md; the recorder subscribes to
# whatever it discovers): a node is in the graph before its constructor has created them.
INPUTS: dict[str, tuple[str, ...]] = {
    'driver': ('joint_command',),
    'guard': ('joint_reference',),
    'kinematics': ('cartesian_reference', 'joint_states'),
    'trajectory': ('setpoint', 'path', 'speed_scale', 'tool_state'),
}


@dataclass
class Suite:
    """Starts and stops the node processes; ``ros_args`` go to every node after --ros-args."""

    log_dir: Path
    config: Path | None = None
    bag: Path | None = None
    record: bool = True
    env: Mapping[str, str] = field(default_factory=lambda: dict(os.environ))
    ros_args: Sequence[str] = ()
    # node name -> a command the node's executable is run through (e.g. another network
    # namespace); None runs every node directly.
    command_prefix: Callable[[str], Sequence[str]] | None = None
    processes: dict[str, ChildProcess] = field(default_factory=dict)

    def arguments(self, node: str) -> list[str]:
        """The --ros-args of one node: parameter file, the recorder's bag, extra arguments."""
        arguments = ['--ros-args']
        if self.config is not None:
            arguments += ['--params-file', str(self.config)]
        if node == 'recorder' and self.bag is not None:
            arguments += ['-p', f'recorder.output:={self.bag}']
        return arguments + list(self.ros_args)

    def start(self, only: Sequence[str] | None = None) -> None:
        """Start every node of the suite (or those named in ``only``) that is not running."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        env = dict(self.env)
        for executable, name in SUITE:
            if (name == 'recorder' and not self.record) or (only is not None and name not in only):
                continue
            if name in self.processes and self.processes[name].alive():
                continue
            prefix = self.command_prefix(name) if self.command_prefix is not None else ()
            self.processes[name] = ChildProcess(executable, self.arguments(name), env,
                                                self.log_dir / f'{name}.log', name, prefix)

    def names(self) -> list[str]:
        return [name for _, name in SUITE if name in self.processes]

    def dead(self) -> list[str]:
        """Nodes that have exited (with their exit codes)."""
        return [f'{name} (exit {p.returncode})' for name, p in self.processes.items() if not p.alive()]

    def stop(self, timeout: float = 20.0) -> dict[str, int]:
        """SIGINT in pipeline order, each waited for; returns every node's exit code."""
        codes = {}
        for name in SHUTDOWN_ORDER:
            if name in self.processes:
                codes[name] = self.processes[name].stop(timeout)
        return codes


class Inbox:
    """The messages of one subscription, thread-safe, with waits.

    With ``keep``, at least the newest ``keep`` messages are kept: the oldest are dropped in
    batches once there are twice as many, so that appending stays cheap at 500 Hz.
    """

    def __init__(self, keep: int | None = None) -> None:
        self._condition = threading.Condition()
        self._messages: list[Any] = []
        self._keep = keep

    def append(self, message: Any) -> None:
        self.extend([message])

    def extend(self, messages: Sequence[Any]) -> None:
        with self._condition:
            self._messages.extend(messages)
            if self._keep is not None and len(self._messages) > 2 * self._keep:
                del self._messages[:-self._keep]
            self._condition.notify_all()

    @property
    def messages(self) -> list[Any]:
        with self._condition:
            return list(self._messages)

    def clear(self) -> None:
        with self._condition:
            self._messages.clear()

    def wait_for(self, predicate: Callable[[list[Any]], T], timeout: float, what: str) -> T:
        """The first truthy ``predicate(messages)``; SuiteError after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._condition:
            while True:
                value = predicate(self._messages)
                if value:
                    return value
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise SuiteError(f'timed out after {timeout:g} s waiting for {what}')
                self._condition.wait(min(remaining, 0.1))

    def latest(self, timeout: float = 10.0, what: str = 'a message') -> Any:
        """The newest message, waiting up to ``timeout`` s for one."""
        return self.wait_for(lambda messages: messages[-1] if messages else None, timeout, what)

    def newest(self) -> Any:
        """The newest message, or None (no waiting)."""
        with self._condition:
            return self._messages[-1] if self._messages else None


def _point(message: PointStamped) -> np.ndarray:
    return np.array([message.point.x, message.point.y, message.point.z])


def status_value(status: DiagnosticStatus, key: str) -> str | None:
    """The value of ``key`` in a DiagnosticStatus, or None."""
    return next((kv.value for kv in status.values if kv.key == key), None)


def _latest_status(key: str, expected: Callable[[str | None], bool]) -> Callable[[list[Any]], Any]:
    """A predicate over an Inbox of statuses: the newest one whose ``key`` is as expected."""
    return lambda messages: messages[-1] if messages and expected(status_value(messages[-1], key)) else None


class RosSession:
    """An rclpy node in a context of its own on ``domain_id``, spun in a background thread."""

    def __init__(self, name: str, domain_id: int | None = None, namespace: str = '') -> None:
        self.context = Context()
        # No rclpy signal handlers: the caller decides what Ctrl-C means (orderly shutdown).
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(name, namespace=namespace or '/', context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._clients: dict[tuple[type, str], Client] = {}
        self._polled: list[tuple[PolledSubscription, Callable[[list[Any]], None]]] = []
        self._poll_timer = None
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    @property
    def spin_thread_id(self) -> int | None:
        """The native id of the thread that runs the callbacks (for its scheduling)."""
        return self._thread.native_id

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # the context shut down under us in close()
                if self.context.ok():
                    raise

    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile | int = 100,
                  raw: bool = False, keep: int | None = None, polled: bool = False) -> Inbox:
        """The messages of ``topic`` in an Inbox; ``polled`` for a high-rate topic (:meth:`poll`)."""
        inbox = Inbox(keep)
        if polled:
            self.poll(msg_type, topic, qos, inbox.extend, raw)
        else:
            self.node.create_subscription(msg_type, topic, inbox.append, qos, raw=raw)
        return inbox

    def poll(self, msg_type: type, topic: str, qos: QoSProfile | int,
             deliver: Callable[[list[Any]], None], raw: bool = False) -> None:
        """Subscribe to ``topic``, drained every :data:`POLL_PERIOD_S` by the session's timer:
        ``deliver(messages)`` with all it holds, oldest first (the QoS depth must hold a poll
        period's worth and a stall)."""
        self._polled.append((PolledSubscription(self.node, msg_type, topic, qos, raw=raw), deliver))
        if self._poll_timer is None:
            self._poll_timer = self.node.create_timer(POLL_PERIOD_S, self._drain)

    def _drain(self) -> None:
        for subscription, deliver in self._polled:
            if taken := subscription.poll():
                deliver(taken)

    def client(self, srv_type: type, name: str) -> Client:
        """The session's client of service ``name``, created on first use.

        One client per service, kept until :meth:`close`: destroying a client from this thread
        while the spin thread waits on it could kill the spin thread (and with it every
        subscription of the session), as seen once in an integration run. Creating the clients
        a session will call up front lets DDS match them before the first call, which
        otherwise waits for discovery (seconds on a loaded machine).
        """
        key = (srv_type, name)
        client = self._clients.get(key)
        if client is None:
            client = self._clients[key] = self.node.create_client(srv_type, name)
        return client

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 30.0) -> Any:
        """Call a service once it is available; the response (SuiteError on a time-out)."""
        client = self.client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise SuiteError(f'service {name} is not available after {timeout:g} s')
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                client.remove_pending_request(future)
                raise SuiteError(f'no answer from {name} within {timeout:g} s')
            time.sleep(0.005)
        return future.result()

    def close(self) -> None:
        self.context.try_shutdown()
        self._thread.join(5.0)
        self._executor.shutdown()
        self.node.destroy_node()


# The trajectory node's job services (Trigger) a caller of :meth:`SuiteClient.program_call` uses.
PROGRAM_SERVICES = ('program/start', 'program/abort', 'hold', 'resume')


class SuiteClient(RosSession):
    """The caller's view of a running suite: waits for it, enables it and runs paths."""

    def __init__(self, domain_id: int | None = None, namespace: str = '') -> None:
        super().__init__('orthoglide_cli', domain_id, namespace)
        self.status = {name: self.subscribe(DiagnosticStatus, f'{name}_status', STATUS_QOS, keep=100)
                       for name in ('trajectory', 'driver', 'guard', 'kinematics')}
        self.tool = self.subscribe(PointStamped, 'tool_state', STATE_QOS, keep=100, polled=True)
        # A deep history: the statuses of a running program come 5 a second, and a busy client
        # must not lose one (STATUS_QOS keeps only the newest).
        self.program_status = self.subscribe(DiagnosticStatus, 'program_status', QoSProfile(
            reliability=STATUS_QOS.reliability, durability=STATUS_QOS.durability,
            history=STATUS_QOS.history, depth=100))
        self._path = self.node.create_publisher(PathMsg, 'path', INPUT_QOS)
        self._program = self.node.create_publisher(KeyValue, 'program', INPUT_QOS)
        self._run_from = self.node.create_publisher(UInt32, 'program_run_from', INPUT_QOS)
        # Matched before they are needed: an abort or a hold must not wait for discovery.
        for service in PROGRAM_SERVICES:
            self.client(Trigger, f'trajectory/{service}')

    def wait_for_nodes(self, names: Sequence[str], timeout: float,
                       alive: Callable[[], list[str]] = lambda: []) -> None:
        """Wait until every node in ``names`` is in the graph with its :data:`INPUTS`
        subscribed; fail early if a process died."""
        deadline = time.monotonic() + timeout
        namespace = self.node.get_namespace().rstrip('/')

        def ready(name: str) -> bool:
            present = {f'{ns.rstrip("/")}/{n}' for n, ns in self.node.get_node_names_and_namespaces()}
            if f'{namespace}/{name}' not in present:
                return False
            topics = {topic for topic, _ in self.node.get_subscriber_names_and_types_by_node(
                name, namespace or '/')}
            return all(f'{namespace}/{topic}' in topics for topic in INPUTS.get(name, ()))
        while True:
            missing = [n for n in names if not ready(n)]
            if not missing:
                return
            if alive():
                raise SuiteError(f'node process exited: {", ".join(alive())}')
            if time.monotonic() > deadline:
                raise SuiteError(f'timed out after {timeout:g} s waiting for nodes {", ".join(missing)}')
            time.sleep(0.05)

    def call_checked(self, srv_type: type, name: str, request: Any, timeout: float = 30.0) -> Any:
        """Call a service; SuiteError if it is not there in time or answers success = false."""
        response = self.call(srv_type, name, request, timeout)
        if not response.success:
            raise SuiteError(f'{name} refused: {response.message}')
        return response

    def enable_and_home(self, timeout: float = 60.0) -> None:
        """Enable the driver, home it, and wait until it is in operation and the planner ready."""
        self.call_checked(SetBool, 'driver/enable', SetBool.Request(data=True))
        driver = self.status['driver'].wait_for(_latest_status('state', lambda v: v is not None),
                                                timeout, 'the driver status')
        if status_value(driver, 'homed') != 'True':
            self.call_checked(Trigger, 'driver/home', Trigger.Request())
        self.status['driver'].wait_for(_latest_status('state', lambda v: v == 'operation'),
                                       timeout, 'the driver to be homed and in operation')
        self.status['trajectory'].wait_for(_latest_status('measured', lambda v: v not in (None, 'none')),
                                           timeout, 'the trajectory node to know the measured state')

    def run_path(self, points: np.ndarray, frame_id: str, timeout: float,
                 arrival_tolerance: float = 5e-4) -> float:
        """Send ``points`` as one Path and wait until the tool rests at its last point; seconds."""
        message = PathMsg()
        message.header.frame_id = frame_id
        message.header.stamp = self.node.get_clock().now().to_msg()
        for point in points:
            pose = PoseStamped()
            pose.header = message.header
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in point)
            pose.pose.orientation.w = 1.0
            message.poses.append(pose)
        statuses = self.status['trajectory']
        statuses.clear()            # only statuses sent after this path count
        start = time.monotonic()
        self._path.publish(message)
        target = np.asarray(points[-1], dtype=float)
        started = False             # a status 'moving' (or 'holding') seen since the path went out
        deadline = start + timeout
        while True:
            for status in statuses.messages:
                state = status_value(status, 'state')
                if state in ('refused', 'fault'):
                    raise SuiteError(f'trajectory {state}: {status.message}')
                started = started or state in ('moving', 'holding')
            latest = statuses.newest()
            tool = self.tool.newest()
            if (started and tool is not None and latest is not None
                    and status_value(latest, 'state') == 'idle'
                    and np.linalg.norm(_point(tool) - target) < arrival_tolerance):
                return time.monotonic() - start
            if time.monotonic() > deadline:
                raise SuiteError(f'timed out after {timeout:g} s waiting for the tool to reach '
                                 f'{np.round(target * 1e3, 3)} mm'
                                 + ('' if started else ' (the path never started moving)'))
            time.sleep(0.01)

    # --- part programs (docs/interfaces.md, "Part programs") ----------------------------------
    def set_work_offset(self, offset: Sequence[float], timeout: float = 30.0) -> None:
        """G54 of the trajectory node (program.g54, m): where the program origin lies."""
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               double_array_value=[float(v) for v in offset])
        request = SetParameters.Request(parameters=[Parameter(name='program.g54', value=value)])
        result = self.call(SetParameters, 'trajectory/set_parameters', request, timeout).results[0]
        if not result.successful:
            raise SuiteError(f'program.g54 refused: {result.reason}')

    def program_call(self, service: str, timeout: float = 30.0) -> Trigger.Response:
        """Call ~/program/start, ~/program/abort, ~/hold or ~/resume of the trajectory node."""
        return self.call(Trigger, f'trajectory/{service}', Trigger.Request(), timeout)

    def load_program(self, name: str, text: str, timeout: float) -> dict[str, str]:
        """Send a program and wait until the node has checked it: the status values (state
        loaded, or refused with the reason)."""
        self._send(self._program, KeyValue(key=name, value=text), timeout)
        # This load's answer, not an older status repeated: loaded under this name, or a reason
        # naming this program (its check) or the program topic (not loadable now).
        status = self._program_status_after(
            lambda values: (values.get('state') == 'loaded' and values.get('loaded') == name)
            or values.get('reason', '').startswith((f'{name}:', 'program: ')),
            timeout, f'the check of {name}')
        if status.get('state') != 'loaded':
            status = dict(status, state='refused')
        return status

    def run_program(self, from_line: int, timeout: float,
                    watch: Callable[[dict[str, str]], str | None]) -> dict[str, str]:
        """Start the loaded program (from ``from_line`` when > 1) and follow it until done,
        aborted or refused: the final status values. ``watch`` sees every new status and may
        answer 'hold', 'resume' or 'abort' (what the caller's user asked for)."""
        self.program_status.clear()
        if from_line > 1:
            self._send(self._run_from, UInt32(data=from_line), timeout)
        else:
            answer = self.program_call('program/start')
            if not answer.success:
                raise SuiteError(f'start refused: {answer.message}')
        deadline = time.monotonic() + timeout
        started, seen, values = False, 0, {}
        while True:
            messages = self.program_status.messages
            for status in messages[seen:]:
                values = {kv.key: kv.value for kv in status.values}
                started = started or values.get('state') in ('running', 'held', 'stopped')
                if started and values.get('state') in ('done', 'aborted', 'refused'):
                    return values
            seen = len(messages)
            command = watch(values)
            if command is not None:
                service = {'hold': 'hold', 'resume': 'resume', 'abort': 'program/abort'}[command]
                self.program_call(service)
            if time.monotonic() > deadline:
                raise SuiteError(f'the program did not end within {timeout:g} s')
            time.sleep(0.05)

    def _send(self, publisher: Any, message: Any, timeout: float) -> None:
        """Publish once the trajectory node subscribes (a first message is not lost)."""
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise SuiteError(f'nobody subscribes to {publisher.topic_name} after {timeout:g} s')
            time.sleep(0.02)
        self.program_status.clear()
        publisher.publish(message)

    def _program_status_after(self, wanted: Callable[[dict[str, str]], bool], timeout: float,
                              what: str) -> dict[str, str]:
        def match(messages: list[Any]) -> dict[str, str] | None:
            for status in messages:
                values = {kv.key: kv.value for kv in status.values}
                if wanted(values):
                    return values
            return None
        return self.program_status.wait_for(match, timeout, what)
