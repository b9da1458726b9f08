"""ROS wiring every node shell shares: parameters from the schema, status, QoS and main().

Nothing here knows kinematics or planning; it turns the pure core's specs and errors into ROS
descriptors, DiagnosticStatus messages and exit codes.
"""
from __future__ import annotations

import enum
import gc
import inspect
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.callback_groups import CallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import ConfigError, OrthoglideError
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import (
    Settings, load_parameters, settings_from_values, with_values,
)
from orthoglide_ros.core.dds import ensure_dds_profile
from orthoglide_ros.core.paths import ensure_ament_prefix_path
from orthoglide_ros.tools.process import set_realtime_priority

RCLError = rclpy_implementation.RCLError

# Commands and references: reliable, deep enough for the lead time at default chunk rates.
COMMAND_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         depth=200)
# Measured state (joint_states, tool_state): reliable, a short history.
STATE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       depth=50)
# Status topics: a late subscriber gets the current state.
STATUS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Small control inputs (setpoint, path, speed_scale).
INPUT_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       depth=10)
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, depth=10)

class SuiteNode(Node):
    """A Node for this suite: lean on executor wake-ups, with loops of its own.

    - No default QoS-event handlers: rclpy adds an incompatible-QoS / incompatible-type handler
      to every publisher and subscription; each is a waitable that the single-threaded executor
      puts into its wait set on every wake-up, and the wait set is rebuilt in Python each time,
      so those handlers cost CPU on a 2-core machine (docs/performance.md). Peers still log QoS
      mismatches on their side; a handler passed explicitly is kept.
    - Fast periodic work runs in a :class:`NodeLoop` (:meth:`create_loop`), a thread of its
      own, not in an executor timer: one executor wake-up costs ~0.2 ms of CPU here, a
      sleeping thread's about a tenth of that.
    - Every callback the executor runs (subscriptions, services, timers, guard conditions,
      and so the parameter callbacks) and every loop iteration hold :attr:`lock`, so a node's
      state is only ever touched by one of them at a time.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        self.lock = threading.RLock()
        self._loops: list[NodeLoop] = []
        super().__init__(node_name, **kwargs)

    def create_loop(self, period: float, work: Callable[[], None], name: str) -> 'NodeLoop':
        """Run ``work`` every ``period`` s (under :attr:`lock`) from now until the node is
        destroyed; create it last in the node's constructor."""
        loop = NodeLoop(self, period, work, name)
        self._loops.append(loop)
        return loop

    def stop_loops(self) -> None:
        """End every loop (each call in progress first); the node's destruction does it too."""
        for loop in self._loops:
            loop.stop()

    def destroy_node(self) -> None:
        self.stop_loops()
        super().destroy_node()

    def _locked(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        lock = self.lock

        def locked(*args: Any) -> Any:
            with lock:
                return callback(*args)
        # rclpy tells a subscription callback that takes a MessageInfo by its signature.
        locked.__signature__ = inspect.signature(callback)  # type: ignore[attr-defined]
        return locked

    def use_realtime_priority(self, priority: int) -> bool:
        """SCHED_FIFO at ``priority`` for this process (0: keep normal scheduling); a warning
        when not permitted. Called once the node exists, so its DDS threads are included.
        Returns whether the process runs under SCHED_FIFO now."""
        if priority <= 0:
            return False
        try:
            set_realtime_priority(priority)
        except PermissionError as error:
            self.get_logger().warning(f'running without real-time priority {priority}: {error} '
                                      '(needs root, CAP_SYS_NICE or an rtprio limit)')
            return False
        self.get_logger().info(f'SCHED_FIFO priority {priority}')
        return True

    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault('event_callbacks', PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[..., Any],
                            *args: Any, **kwargs: Any) -> Any:
        kwargs.setdefault('event_callbacks', SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(msg_type, topic, self._locked(callback), *args, **kwargs)

    def create_service(self, srv_type: Any, srv_name: str, callback: Callable[..., Any],
                       **kwargs: Any) -> Any:
        return super().create_service(srv_type, srv_name, self._locked(callback), **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Callable[..., Any], *args: Any,
                     **kwargs: Any) -> Any:
        return super().create_timer(timer_period_sec, self._locked(callback), *args, **kwargs)

    def create_guard_condition(self, callback: Callable[..., Any], *args: Any,
                               **kwargs: Any) -> Any:
        return super().create_guard_condition(self._locked(callback), *args, **kwargs)


class NodeLoop:
    """``work()`` every ``period`` s in a thread of its own, holding the node's lock.

    The thread sleeps to absolute deadlines on the monotonic clock; after a stall it goes on
    from now rather than making the missed calls up (the work acts on clocks and stamps, not on
    call counts). It starts at once and inherits the process's scheduling (SCHED_FIFO when the
    node asked for it before). It ends when the node is destroyed or its context shuts down.
    An exception from ``work`` is raised again in the executor's thread (through a guard
    condition), so it ends ``rclpy.spin`` like an exception from a callback would.
    """

    def __init__(self, node: SuiteNode, period: float, work: Callable[[], None],
                 name: str) -> None:
        self._node = node
        self._work = work
        self._stopping = threading.Event()
        self._error: BaseException | None = None
        self._failed = Node.create_guard_condition(node, self._raise)
        self.period = period
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def period(self) -> float:
        """s between calls; a change applies from the next call."""
        return self._period

    @period.setter
    def period(self, period: float) -> None:
        if not period > 0.0:
            raise ConfigError(f'a loop period must be positive, not {period!r}')
        self._period = period

    def stop(self) -> None:
        """End the loop and wait for the call in progress."""
        self._stopping.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        context = self._node.context
        deadline = time.monotonic()
        while not self._stopping.is_set():
            deadline += self._period
            delay = deadline - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)      # cheaper than an Event's timed wait; stop() waits for it
            else:
                deadline = time.monotonic()
            try:
                with self._node.lock:
                    if self._stopping.is_set() or not context.ok():
                        return
                    self._work()
            except Exception as error:        # noqa: BLE001 - handed to the executor's thread
                if _shut_down(context):
                    return     # Ctrl-C while the work published: a clean shutdown
                self._error = error
                self._failed.trigger()
                return

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error


class _ServedWhenArmed(CallbackGroup):
    """A callback group the executor waits on only while ``armed``: polled entities that may
    wake the node once between two polls."""

    def __init__(self) -> None:
        super().__init__()
        self.armed = False

    def can_execute(self, entity: Any) -> bool:
        return self.armed

    def beginning_execution(self, entity: Any) -> bool:
        return self.armed

    def ending_execution(self, entity: Any) -> None:
        pass


class PolledSubscription:
    """A subscription the node drains itself, a whole queue per call, instead of the executor.

    The single-threaded executor serves one message per wake-up and rebuilds its wait set in
    Python each time (~150 us of a core here): a 10 kHz flood of setpoints would cost a core.
    Polled from a timer, a flood costs at most ``depth`` takes per poll; DDS drops the older
    ones (keep last). The subscription is an ordinary one in the graph.

    With ``on_arrival``, the first message after a poll also wakes the node at once (the
    executor serves the subscription until then): a command from rest is taken within the
    executor's wake-up latency, not up to a poll period later, while a flood still costs at
    most one wake-up per poll. ``on_arrival`` is called with nothing; it calls :meth:`take`.
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile,
                 on_arrival: Callable[[], None] | None = None, raw: bool = False) -> None:
        self._group = _ServedWhenArmed()
        self._node = node
        self._on_arrival = on_arrival
        self._arrived: list[Any] = []     # the message the executor took for the wake-up
        self._subscription = node.create_subscription(msg_type, topic, self._wake, qos,
                                                      callback_group=self._group, raw=raw)
        self._group.armed = on_arrival is not None

    @property
    def subscription(self) -> Subscription:
        return self._subscription

    def _wake(self, msg: Any) -> None:
        self._group.armed = False
        self._arrived.append(msg)
        if self._on_arrival is not None:
            self._on_arrival()

    def take(self) -> list[Any]:
        """Every message queued since the last call, oldest first."""
        taken, self._arrived = self._arrived, []
        return taken + [message for message, _ in self.take_with_info()]

    def take_with_info(self) -> list[tuple[Any, dict[str, int]]]:
        """Every message DDS holds, oldest first, with its info (``received_timestamp``,
        ``source_timestamp``, ... in ns); not the one an ``on_arrival`` wake-up took."""
        subscription = self._subscription
        taken = []
        with subscription.handle:
            while (item := subscription.handle.take_message(subscription.msg_type,
                                                            subscription.raw)) is not None:
                taken.append(item)
        return taken

    def poll(self) -> list[Any]:
        """:meth:`take`, from the node's timer or loop: the next message wakes the node again.

        Re-arming wakes the executor: it waits on a wait set built without the subscription
        (disarmed), and would otherwise only see it at its next wake-up for something else.
        """
        taken = self.take()
        if self._on_arrival is not None and not self._group.armed:
            self._group.armed = True
            executor = self._node.executor
            if executor is not None:
                executor.wake()
        return taken


def link_counts(node: Node, publishers: Sequence[Publisher] = (),
                subscriptions: Sequence[Subscription] = ()) -> str:
    """``topic matched/listed`` for each endpoint, space-separated: the peers DDS has matched
    against the peers the ROS graph lists (subscribers of a publisher, publishers of a
    subscription). A peer the graph lists but DDS never matched shows as ``0/1``: how a restarted
    node that receives nothing looks from its status (docs/architecture.md, "Restarts")."""
    links = [f'{p.topic_name.lstrip("/")} {p.get_subscription_count()}/'
             f'{node.count_subscribers(p.topic_name)}' for p in publishers]
    links += [f'{s.topic_name.lstrip("/")} {s.get_publisher_count()}/'
              f'{node.count_publishers(s.topic_name)}' for s in subscriptions]
    return ' '.join(links)


_PARAMETER_TYPES = {
    params.Kind.BOOL: ParameterType.PARAMETER_BOOL,
    params.Kind.INTEGER: ParameterType.PARAMETER_INTEGER,
    params.Kind.DOUBLE: ParameterType.PARAMETER_DOUBLE,
    params.Kind.STRING: ParameterType.PARAMETER_STRING,
    params.Kind.DOUBLE_ARRAY: ParameterType.PARAMETER_DOUBLE_ARRAY,
    params.Kind.STRING_ARRAY: ParameterType.PARAMETER_STRING_ARRAY,
}


def _descriptor(spec: params.ParameterSpec) -> ParameterDescriptor:
    """A ROS descriptor with the spec's description and (inclusive) range."""
    descriptor = ParameterDescriptor(name=spec.name, type=_PARAMETER_TYPES[spec.kind],
                                     description=spec.describe(), read_only=spec.read_only)
    if spec.kind is params.Kind.INTEGER and (spec.minimum is not None or spec.maximum is not None):
        low = int(spec.minimum) + (1 if spec.above else 0) if spec.minimum is not None else -2 ** 63
        high = int(spec.maximum) if spec.maximum is not None else 2 ** 63 - 1
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=0)]
    elif spec.kind is params.Kind.DOUBLE and spec.minimum is not None and spec.maximum is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0)]
    return descriptor


def declare_settings(node: Node, specs: Iterable[params.ParameterSpec],
                     on_change: Callable[[Settings, Settings], None] | None = None) -> Settings:
    """Declare ``specs`` with descriptors and return them as typed settings; defaults from the
    shipped config/orthoglide.yaml.

    A --params-file or -p override applies as usual; every value is then checked against the
    schema (ConfigError names the key). Later changes (``ros2 param set``) are validated the
    same way and refused with the reason; an accepted change calls ``on_change(old, new)`` with
    the settings before and after it, and a ConfigError from ``on_change`` (e.g. bands that no
    longer nest) refuses the change with that reason.
    """
    specs = tuple(specs)
    source = f'node {node.get_name()}'
    defaults = load_parameters(node_name=node.get_name())
    for spec in specs:
        try:
            node.declare_parameter(spec.name, defaults[spec.name], _descriptor(spec))
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParameterException) as error:
            raise ConfigError(f'{spec.name}: {error}') from None
    current = settings_from_values({spec.name: node.get_parameter(spec.name).value
                                    for spec in specs}, source)
    by_name = {spec.name: spec for spec in specs}

    def validate(changes: list[Parameter]) -> SetParametersResult:
        nonlocal current
        try:
            checked = {change.name: by_name[change.name].validate(change.value)
                       for change in changes if change.name in by_name}
            new = with_values(current, checked, source)
            if on_change is not None and new != current:
                on_change(current, new)
        except ConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        current = new
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(validate)
    return current


def declare_machine(node: Node, specs: Iterable[params.ParameterSpec] = (),
                    on_change: Callable[[Settings, Settings], None] | None = None
                    ) -> tuple[MachineDescription, Settings]:
    """Declare the machine description plus a node's own ``specs``; log the workspace once."""
    settings = declare_settings(node, params.MACHINE + tuple(specs), on_change)
    machine = MachineDescription.from_settings(settings)
    node.get_logger().info(machine.workspace.summary())
    return machine, settings


class Level(enum.IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


def _format(value: Any) -> str:
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.6g}'
    return str(value)


class StatusReporter:
    """Publishes a node's DiagnosticStatus on its status topic and on /diagnostics."""

    def __init__(self, node: Node, topic: str, name: str | None = None) -> None:
        """``name``: the status name (default the node's fully qualified name)."""
        self._node = node
        self._name = name
        self._status = node.create_publisher(DiagnosticStatus, topic, STATUS_QOS)
        self._diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)

    def publish(self, level: Level, message: str, values: Mapping[str, Any]) -> DiagnosticStatus:
        """Send one status; ``values`` become key/value pairs (floats to 6 significant digits)."""
        status = DiagnosticStatus(
            level=bytes([int(level)]), name=self._name or self._node.get_fully_qualified_name(),
            message=message, hardware_id='orthoglide',
            values=[KeyValue(key=key, value=_format(value)) for key, value in values.items()])
        self._status.publish(status)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._diagnostics.publish(array)
        return status


_SHUTDOWN_GRACE_S = 0.5


def _shut_down(context: Any) -> bool:
    """Is ``context`` shut down, or about to be within :data:`_SHUTDOWN_GRACE_S`?"""
    deadline = time.monotonic() + _SHUTDOWN_GRACE_S
    while context.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def stop_on_signals(executor: SingleThreadedExecutor) -> threading.Event:
    """After this, SIGINT and SIGTERM set the returned event and wake ``executor``; nothing
    is raised and nothing is shut down under the spinning thread.

    rclpy's own handlers chain to Python's, which raises KeyboardInterrupt wherever the main
    thread is at that moment: inside rclpy's ``Future.__init__`` that left a half-built Task
    whose ``__del__`` printed a traceback at exit (seen in CI). Shutting the context down from
    another thread instead races with the spin (the global executor is shut down with the
    context while a callback's handler still uses its guard condition: seen in CI too). So
    the handler only asks: the event, and a wake-up of the executor from a thread of its own
    (the handler runs in the main thread, which may hold the guard condition's lock); the
    spin loop sees the event and the node shuts down in order (:func:`run`).
    """
    stopping = threading.Event()

    def ask(signum: int, frame: Any) -> None:
        stopping.set()
        threading.Thread(target=executor.wake, name='stop', daemon=True).start()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, ask)
    return stopping


def run(node_factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """main() of every node executable: init, spin until Ctrl-C/SIGTERM, clean shutdown.

    A configuration error ends the process with exit code 2 and one line on stderr.
    """
    ensure_ament_prefix_path()
    ensure_dds_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor()
    stopping = stop_on_signals(executor)
    node = None
    program = Path(sys.argv[0]).name
    try:
        node = node_factory()
        # What exists now (rclpy, numpy, the node: ~40,000 objects) lives as long as the
        # process. Out of the cyclic collector's sight: a full collection over them takes
        # 8-20 ms (measured), which stalled a hop, the planning or the servo loop at random.
        gc.freeze()
        executor.add_node(node)
        while not stopping.is_set() and node.context.ok():
            executor.spin_once()
    except OrthoglideError as error:
        print(f'{program}: {error}', file=sys.stderr)
        return 2
    except ExternalShutdownException:
        pass
    except (RCLError, RuntimeError):
        # The context shut down by someone else while the executor builds its wait set
        # (RCLError) or takes a message (RuntimeError from the pybind layer): a clean shutdown.
        # The error can come a moment before the context reads as shut down, hence the grace.
        if node is None or not _shut_down(node.context):
            raise
    finally:
        if node is not None:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0
