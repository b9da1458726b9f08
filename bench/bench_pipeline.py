"""The whole suite as separate processes: reaction from a setpoint and from a jog to measured
motion, latency per hop, late samples at the driver, CPU per node idle and moving, unloaded and
with a busy-loop process on one core.

The suite (orthoglide_ros.tools.suite: trajectory, kinematics, guard, driver and recorder, default
config/orthoglide.yaml) runs on an isolated domain; this process is its only client and the one
subscriber that times every stream. For WINDOW_S it sends a loop of setpoints (random targets
in the middle 40 % of the workspace cube; the next one as soon as trajectory_status goes from
moving to idle, i.e. the last sample is due), so the
machine moves nearly all the time. Per setpoint and per jog (publish time t0, system clock =
ROS clock):

- -> the first cartesian_reference chunk after t0 published by the trajectory node (its DDS
  source stamp: intake and planning), and that chunk's stamp (its first sample's time: the
  start lead after it);
- -> that chunk received as cartesian_reference / joint_reference / joint_command
  (the pipeline's transport and work), matched hop to hop by chunk stamp;
- setpoint -> the first joint_command sample in motion (its planned time: from rest, about
  trajectory.start_lead after the first chunk is published) and -> the first joint_states
  sample whose speed exceeds
  MOVING_SPEED (its stamp: the simulated actuator's first motion; its arrival).

Arrival is DDS's reception stamp in this process (``received_timestamp``, see
:meth:`Probe.attach`), the time a message reached this client.

Per chunk, over every chunk of the window: kinematics hop (joint_reference publication - the
cartesian_reference publication of the same stamp, by their DDS source stamps), guard hop
(joint_command - joint_reference, the same way),
the driver's margin (chunk stamp - joint_command arrival; negative = late), the driver's
publication (joint_states publication - stamp) and the transport to this client (arrival -
publication). Driver counters late_samples and missing_steps are
the difference of driver_status between the window's ends; CPU per process from
/proc/<pid>/stat (utime + stime) over the window.

Jog: after the setpoints, JOGS jogs from rest, each a TwistStamped on `jog` at JOG_RATE for
JOG_S towards the cube's centre, then a zero twist; the same rows from the first jog message
(reaction = first moving joint_states sample, received). Idle: IDLE_S homed and recording, nothing moving, CPU
per node.

This process is the outside client. It runs under SCHED_FIFO CLIENT_PRIORITY (below the motion
chain) when it may: on this shared machine other engineers' tests keep both cores busy, and a
normal-priority client then waits tens of milliseconds for the CPU, so its arrival times would
measure the machine's load, not the pipeline.

Baseline: bench_guard.round_trips through the bare rclpy relay (bench/relay.py), measured in the
same run under the same load; ratios are latency p50 / relay round trip p50.

    ./run bench pipeline                       # WINDOW_S per condition, writes docs/performance.md
    .venv/bin/python -m bench.bench_pipeline --quick    # QUICK_WINDOW_S, prints only
"""
from __future__ import annotations

import bisect
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, TwistStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from bench.bench_driver import _cpu_seconds
from bench.bench_guard import RELAY, round_trips
from bench.report import machine_line, table
from orthoglide_ros.core.kinematics import forward_kinematics
from orthoglide_ros.core.machine import JOINT_NAMES, load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.nodes.common import COMMAND_QOS, INPUT_QOS, STATE_QOS
from orthoglide_ros.core.paths import default_config_path
from orthoglide_ros.motion.lead import MIN_ROUND_TRIPS
from orthoglide_ros.tools.process import ChildProcess, set_realtime_priority
from orthoglide_ros.core.errors import SuiteError
from orthoglide_ros.tools.suite import SHUTDOWN_ORDER, Suite, SuiteClient, status_value

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
from support.ros import DomainLease, wait_until  # noqa: E402

WINDOW_S = 300.0             # per condition (unloaded, loaded): the numbers in docs/performance.md
QUICK_WINDOW_S = 20.0        # --quick
WARM_UP_SETPOINTS = MIN_ROUND_TRIPS   # the start lead is replan_delay until this many are known
MOVING_SPEED = 1e-3          # m/s: a joint_states sample faster than this is in motion
REST_SPEED = 1e-4            # m/s: the machine rests when every axis is slower than this
SETPOINT_TIMEOUT_S = 10.0    # a setpoint whose motion has not ended by then counts as lost
TARGET_SPAN = 0.4            # targets in the middle 40 % of the cube side
SEED = 20261213
JOGS, QUICK_JOGS = 100, 20   # jogs per condition
JOG_RATE, JOG_S = 50.0, 0.2  # Hz, s of each jog
JOG_SPEED = 0.03             # m/s per axis, towards the centre
IDLE_S, QUICK_IDLE_S = 30.0, 10.0
CLIENT_PRIORITY = 5
MACHINE = load_machine()
START_LEAD_MS = load_settings().trajectory.start_lead * 1e3


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@dataclass
class Probe:
    """What the one subscriber saw: (arrival ns, stamp ns[, extra]) per message, per stream.

    joint_states (500 Hz) are kept raw and decoded only where a latency needs them: decoding
    every one in Python took 36 % of a core and delayed this process's own arrival times.
    """

    # (arrival, stamp, publication by its node); joint_command also the first moving sample
    cartesian: list[tuple[int, int, int]] = field(default_factory=list)
    joint_reference: list[tuple[int, int, int]] = field(default_factory=list)
    joint_command: list[tuple[int, int, int | None, int]] = field(default_factory=list)
    joint_states: list[tuple[int, bytes, int]] = field(default_factory=list)   # arrival, raw, pub.
    # joint_states decoded so far, by index: (stamp, whether it is moving)
    _decoded: dict[int, tuple[int, bool]] = field(default_factory=dict)

    def attach(self, client: SuiteClient) -> None:
        """Arrival = the DDS reception stamp in this process (``received_timestamp``): when a
        message reached the client, not when this process's Python, which takes every stream
        and is the busiest Python process here, got round to it (10-20 ms later at a motion's
        start). Publication = the DDS source stamp, set by the publishing node: hops are timed
        from one node's publication to the next one's, whatever this client's delays."""
        node = client.node
        node.create_subscription(
            MultiDOFJointTrajectory, 'cartesian_reference',
            lambda m, info: self.cartesian.append(
                (info['received_timestamp'], _stamp_ns(m.header), info['source_timestamp'])),
            COMMAND_QOS)
        node.create_subscription(
            JointTrajectory, 'joint_reference',
            lambda m, info: self.joint_reference.append(
                (info['received_timestamp'], _stamp_ns(m.header), info['source_timestamp'])),
            COMMAND_QOS)
        node.create_subscription(JointTrajectory, 'joint_command', self._on_command, COMMAND_QOS)
        node.create_subscription(
            JointState, 'joint_states',
            lambda raw, info: self.joint_states.append(
                (info['received_timestamp'], raw, info['source_timestamp'])),
            STATE_QOS, raw=True)

    def _on_command(self, msg: JointTrajectory, info: dict[str, int]) -> None:
        arrival, stamp = info['received_timestamp'], _stamp_ns(msg.header)
        moving = next((stamp + p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
                       for p in msg.points if max(map(abs, p.velocities), default=0.0) > MOVING_SPEED),
                      None)
        self.joint_command.append((arrival, stamp, moving, info['source_timestamp']))

    def tool(self) -> np.ndarray:
        """FK of the newest joint_states (m)."""
        state = deserialize_message(self.joint_states[-1][1], JointState)
        rho = np.array([state.position[list(state.name).index(n)] for n in JOINT_NAMES])
        return forward_kinematics(rho, MACHINE.leg_length)

    def first_motion(self, start_ns: int) -> tuple[int, int, int] | None:
        """(arrival, stamp, publication) of the first joint_states sample stamped at or after
        ``start_ns`` (a motion's first sample, at rest) whose speed exceeds MOVING_SPEED; None
        if none."""
        first = bisect.bisect_left(self.joint_states, start_ns, key=lambda sample: sample[0])
        for index in range(first, len(self.joint_states)):
            stamp, moving = self._state(index)
            if stamp >= start_ns and moving:
                arrival, _, published = self.joint_states[index]
                return arrival, stamp, published
        return None

    def _state(self, index: int) -> tuple[int, bool]:
        """Stamp and motion of joint_states sample ``index``, each decoded once (a command
        that led to no motion scans to the end: in a window of guard halts, decoded again
        for every command, that took the analysis over 20 minutes)."""
        known = self._decoded.get(index)
        if known is None:
            state = deserialize_message(self.joint_states[index][1], JointState)
            known = (_stamp_ns(state.header),
                     max(map(abs, state.velocity), default=0.0) > MOVING_SPEED)
            self._decoded[index] = known
        return known


class JogLoop:
    """Jogs from rest towards the cube's centre, one after another, and times them."""

    def __init__(self, client: SuiteClient) -> None:
        self.client = client
        self.publisher = client.node.create_publisher(TwistStamped, 'jog', INPUT_QOS)
        wait_until(lambda: self.publisher.get_subscription_count() > 0, 30.0, 'the jog subscriber')

    def _message(self, velocity: np.ndarray) -> TwistStamped:
        message = TwistStamped()
        message.header.frame_id = MACHINE.frame_id
        message.twist.linear.x, message.twist.linear.y, message.twist.linear.z = (float(v) for v in velocity)
        return message

    def send(self, probe: Probe) -> tuple[int, bool]:
        """One jog; (first publish time ns, whether the jog started and ended in time)."""
        statuses = self.client.status['trajectory']
        statuses.clear()
        tool = probe.tool()
        centre = np.full(3, 0.5 * (MACHINE.workspace.cube_min + MACHINE.workspace.cube_max))
        offset = centre - tool
        velocity = JOG_SPEED * np.where(np.abs(offset) > 1e-3, np.sign(offset), 1.0)
        sent = time.time_ns()
        end = time.monotonic() + JOG_S
        while time.monotonic() < end:
            self.publisher.publish(self._message(velocity))
            time.sleep(1.0 / JOG_RATE)
        self.publisher.publish(self._message(np.zeros(3)))

        def over(messages: list[DiagnosticStatus]) -> bool:
            states = [status_value(m, 'state') for m in messages]
            return 'jogging' in states and states[-1] == 'idle'
        try:
            statuses.wait_for(over, SETPOINT_TIMEOUT_S, 'the jog')
        except SuiteError:
            return sent, False
        time.sleep(0.1)          # the servo settles before the next one
        return sent, True


def _first_after(samples: list[tuple], time_ns: int) -> tuple | None:
    """The first sample (in arrival order) that arrived after ``time_ns``, or None."""
    index = bisect.bisect_right(samples, time_ns, key=lambda sample: sample[0])
    return samples[index] if index < len(samples) else None


def _arrivals_by_stamp(samples: list[tuple]) -> dict[int, int]:
    """First arrival per chunk stamp."""
    first: dict[int, int] = {}
    for arrival, stamp, *_ in samples:
        first.setdefault(stamp, arrival)
    return first


def _publications_by_stamp(samples: list[tuple]) -> dict[int, int]:
    """First publication per chunk stamp (the last field of each sample)."""
    first: dict[int, int] = {}
    for sample in samples:
        first.setdefault(sample[1], sample[-1])
    return first


@dataclass
class Window:
    """One measured condition: the setpoint loop's latencies, hops, counters and CPU."""

    label: str
    floor_ms: np.ndarray
    setpoints: int = 0
    lost_setpoints: int = 0
    latencies: dict[str, list[float]] = field(default_factory=dict)   # ms
    events: dict[str, int] = field(default_factory=lambda: {
        'guard halts (reset by the benchmark)': 0, 'driver left operation (reset, re-homed)': 0,
        'recoveries that timed out': 0})
    counters: dict[str, int] = field(default_factory=dict)
    cpu: dict[str, float] = field(default_factory=dict)                # % of one core
    idle_cpu: dict[str, float] = field(default_factory=dict)           # % of one core, idle
    jogs: int = 0
    lost_jogs: int = 0
    wall_s: float = 0.0
    load_average: float = 0.0

    def add(self, what: str, values_ms: list[float]) -> None:
        self.latencies.setdefault(what, []).extend(values_ms)


def _counters(client: SuiteClient) -> dict[str, int]:
    status: DiagnosticStatus = client.status['driver'].latest(10.0, 'driver_status')
    guard: DiagnosticStatus = client.status['guard'].latest(10.0, 'guard_status')
    return {'late_samples': int(status_value(status, 'late_samples') or 0),
            'missing_steps': int(status_value(status, 'missing_steps') or 0),
            'refused_commands': int(status_value(status, 'refused_commands') or 0),
            'guard refused': int(status_value(guard, 'refused') or 0)}


class SetpointLoop:
    """Sends setpoints one after another (each once the last motion is over) and times them."""

    def __init__(self, client: SuiteClient) -> None:
        self.client = client
        self.publisher = client.node.create_publisher(PointStamped, 'setpoint', INPUT_QOS)
        wait_until(lambda: self.publisher.get_subscription_count() > 0, 30.0, 'the setpoint subscriber')
        cube = MACHINE.workspace
        middle, half = 0.5 * (cube.cube_min + cube.cube_max), 0.5 * TARGET_SPAN * cube.side
        self.rng = np.random.default_rng(SEED)
        self.low, self.high = middle - half, middle + half

    def send(self) -> tuple[int, bool]:
        """One setpoint; (publish time ns, whether the trajectory node went from moving to idle
        in time: its motion is over once its last sample is due)."""
        statuses = self.client.status['trajectory']
        statuses.clear()
        message = PointStamped()
        message.header.frame_id = MACHINE.frame_id
        message.header.stamp = self.client.node.get_clock().now().to_msg()
        message.point.x, message.point.y, message.point.z = (float(v) for v in
                                                             self.rng.uniform(self.low, self.high, 3))
        sent = time.time_ns()
        self.publisher.publish(message)

        def over(messages: list[DiagnosticStatus]) -> bool:
            states = [status_value(m, 'state') for m in messages]
            return 'moving' in states and states[-1] == 'idle' and states.index('moving') < len(states) - 1
        try:
            statuses.wait_for(over, SETPOINT_TIMEOUT_S, 'the setpoint motion')
        except SuiteError:
            return sent, False
        return sent, True


def recover(client: SuiteClient, window: Window) -> None:
    """After a lost setpoint: reset a halted guard, reset, re-enable and re-home a driver that
    left operation (each counted), so that one overload event does not end the run."""
    try:
        guard = client.status['guard'].newest()
        if guard is not None and status_value(guard, 'state') == 'halted':
            window.events['guard halts (reset by the benchmark)'] += 1
            client.call(Trigger, 'guard/reset', Trigger.Request())
        driver = client.status['driver'].newest()
        if driver is not None and status_value(driver, 'state') != 'operation':
            window.events['driver left operation (reset, re-homed)'] += 1
            client.call(Trigger, 'driver/reset', Trigger.Request())
            client.enable_and_home(120.0)
    except SuiteError:      # an overloaded machine: counted, tried again after the next loss
        window.events['recoveries that timed out'] += 1


def _reaction_latencies(probe: Probe, sent_ns: list[int], window: Window, what: str) -> int:
    """Per command sent (``what``: setpoint, jog): its first cartesian_reference chunk (the
    first to arrive after it), that chunk's publication, the same stamp downstream, the first
    moving sample planned and the first motion measured (stamped at or after that chunk's
    start: the servo may still settle the previous motion when the next command is sent).
    Returns how many had no such chain."""
    ms = 1e-6
    joint = _arrivals_by_stamp(probe.joint_reference)
    commands = {stamp: (arrival, moving) for arrival, stamp, moving, _ in reversed(probe.joint_command)}
    missing = 0
    for t0 in sent_ns:
        cartesian = _first_after(probe.cartesian, t0)
        motion = None if cartesian is None else probe.first_motion(cartesian[1])
        if motion is None or cartesian[1] not in joint or cartesian[1] not in commands:
            missing += 1
            continue
        stamp = cartesian[1]
        moving = next((m for _, s, m, _ in probe.joint_command if s >= stamp and m is not None), None)
        window.add(f'{what} -> its first cartesian_reference chunk published', [(cartesian[2] - t0) * ms])
        window.add(f'{what} -> that chunk\'s first sample (its stamp)', [(stamp - t0) * ms])
        window.add(f'{what} -> its first cartesian_reference chunk received', [(cartesian[0] - t0) * ms])
        window.add(f'{what} -> that chunk as joint_reference received', [(joint[stamp] - t0) * ms])
        window.add(f'{what} -> that chunk as joint_command received', [(commands[stamp][0] - t0) * ms])
        if moving is not None:
            window.add(f'{what} -> first moving joint_command sample (planned time)', [(moving - t0) * ms])
        window.add(f'{what} -> first moving joint_states sample (stamp)', [(motion[1] - t0) * ms])
        window.add(f'{what} -> first moving joint_states sample (published)', [(motion[2] - t0) * ms])
        window.add(f'{what} -> first moving joint_states sample (received)', [(motion[0] - t0) * ms])
    return missing


def _hop_latencies(probe: Probe, since_ns: int, window: Window) -> None:
    """Per chunk of the window: each hop by stamp, the driver's margin and joint_states delay."""
    ms = 1e-6
    cartesian = _publications_by_stamp([c for c in probe.cartesian if c[0] > since_ns])
    joint = _publications_by_stamp([c for c in probe.joint_reference if c[0] > since_ns])
    published = _publications_by_stamp([c for c in probe.joint_command if c[0] > since_ns])
    command = _arrivals_by_stamp([c for c in probe.joint_command if c[0] > since_ns])
    window.add('kinematics hop: joint_reference - cartesian_reference published (same stamp)',
               [(joint[s] - a) * ms for s, a in cartesian.items() if s in joint])
    window.add('guard hop: joint_command - joint_reference published (same stamp)',
               [(published[s] - a) * ms for s, a in joint.items() if s in published])
    window.add('driver margin: joint_command stamp - its arrival', [(s - a) * ms for s, a in command.items()])
    states = [(arrival, _stamp_ns(deserialize_message(raw, JointState).header), published)
              for arrival, raw, published in probe.joint_states[::50] if arrival > since_ns]
    window.add('driver publication: joint_states published - stamp (every 50th)',
               [(published - stamp) * ms for _, stamp, published in states])
    window.add('joint_states transport: arrival here - publication (every 50th)',
               [(arrival - published) * ms for arrival, _, published in states])


def _cpu_shares(processes: dict[str, int], seconds: float) -> dict[str, float]:
    """% of one core per process over the next ``seconds`` (utime + stime from /proc)."""
    before = {name: _cpu_seconds(pid) for name, pid in processes.items()}
    start = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - start
    return {name: (_cpu_seconds(pid) - before[name]) / wall * 100 for name, pid in processes.items()}


def measure(label: str, suite: Suite, client: SuiteClient, probe: Probe, loop: SetpointLoop,
            jog: JogLoop, floor_ms: np.ndarray, window_s: float, jogs: int, idle_s: float,
            extra: dict[str, ChildProcess]) -> Window:
    """Idle CPU, the setpoint loop for ``window_s``, then ``jogs`` jogs: one condition."""
    window = Window(label, floor_ms, load_average=os.getloadavg()[0])
    processes = {name: suite.processes[name].pid for name in SHUTDOWN_ORDER if name in suite.processes}
    processes['bench client (subscriber)'] = os.getpid()
    processes.update({name: child.pid for name, child in extra.items()})
    window.idle_cpu = _cpu_shares(processes, idle_s)
    before = _counters(client)
    cpu_before = {name: _cpu_seconds(pid) for name, pid in processes.items()}
    start_ns, start = time.time_ns(), time.monotonic()
    sent = []
    while time.monotonic() - start < window_s:
        t0, completed = loop.send()
        window.setpoints += 1
        if completed:
            sent.append(t0)
        else:
            window.lost_setpoints += 1
            recover(client, window)
    window.wall_s = time.monotonic() - start
    window.cpu = {name: (_cpu_seconds(pid) - cpu_before[name]) / window.wall_s * 100
                  for name, pid in processes.items()}
    jogged = []
    for _ in range(jogs):
        t0, completed = jog.send(probe)
        window.jogs += 1
        if completed and probe.first_motion(t0) is not None:
            jogged.append(t0)
        else:
            window.lost_jogs += 1
            recover(client, window)
    after = _counters(client)
    window.counters = {key: after[key] - before[key] for key in after}
    window.lost_setpoints += _reaction_latencies(probe, sent, window, 'setpoint')
    window.lost_jogs += _reaction_latencies(probe, jogged, window, 'jog')
    _hop_latencies(probe, start_ns, window)
    return window


def busy_loop() -> int:
    """The load: one core busy with Python arithmetic until SIGINT."""
    value = 0
    try:
        while True:
            value = (value * 1103515245 + 12345) % 2147483648
    except KeyboardInterrupt:
        return 0


def _start_load(log_dir: Path) -> ChildProcess:
    return ChildProcess('python', ['-m', 'bench.bench_pipeline', '--busy-loop'], os.environ,
                        log_dir / 'busy_loop.log', 'busy loop')


def _relay_floor() -> np.ndarray:
    return round_trips(*RELAY)


def _client_priority(client: SuiteClient) -> str:
    """SCHED_FIFO CLIENT_PRIORITY for this process, if permitted; what it runs under.

    The DDS threads go one above it (set_realtime_priority), and so would the client's spin
    thread, which existed already: it runs the callbacks, which decode every chunk in Python
    (up to a few ms each at a motion's start). At the DDS threads' priority it held up their
    reception stamps on its core (two threads of equal SCHED_FIFO priority wait for each
    other): the first moving joint_states sample arrived 9 ms after its publication at a
    jog's start (p50), 27 ms at p99. It runs at CLIENT_PRIORITY, like the main thread."""
    try:
        set_realtime_priority(CLIENT_PRIORITY)
        os.sched_setscheduler(client.spin_thread_id, os.SCHED_FIFO,
                              os.sched_param(CLIENT_PRIORITY))
    except PermissionError:
        return 'normal scheduling (no real-time privilege)'
    return f'SCHED_FIFO {CLIENT_PRIORITY}, DDS threads {CLIENT_PRIORITY + 1}'


def run(window_s: float, jogs: int, idle_s: float) -> list[Window]:
    """Floors, then the suite unloaded, then with the busy loop; one suite for both windows."""
    log_dir = Path(tempfile.mkdtemp(prefix='bench_pipeline-'))
    floor_unloaded = _relay_floor()
    load = _start_load(log_dir)
    try:
        floor_loaded = _relay_floor()
    finally:
        load.stop()
    lease = DomainLease()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    suite = Suite(log_dir=log_dir, config=default_config_path(), bag=log_dir / 'pipeline.mcap',
                  env=lease.environment())
    client = None
    try:
        suite.start()
        client = SuiteClient(lease.domain_id)
        probe = Probe()
        probe.attach(client)
        client.wait_for_nodes(suite.names(), 60.0, suite.dead)
        client.enable_and_home(120.0)
        print(f'bench client: {_client_priority(client)}', file=sys.stderr)
        loop, jog = SetpointLoop(client), JogLoop(client)
        for _ in range(WARM_UP_SETPOINTS):
            loop.send()
        windows = [measure('unloaded', suite, client, probe, loop, jog, floor_unloaded, window_s,
                           jogs, idle_s, {})]
        load = _start_load(log_dir)
        try:
            windows.append(measure('busy loop on one core', suite, client, probe, loop, jog,
                                   floor_loaded, window_s, jogs, idle_s, {'busy loop': load}))
        finally:
            load.stop()
        if suite.dead():
            raise RuntimeError(f'node died during the benchmark: {", ".join(suite.dead())}')
        return windows
    finally:
        if client is not None:
            client.close()
        suite.stop()
        lease.release()
        print(f'logs and bag in {log_dir}', file=sys.stderr)


def _percentiles(values: list[float]) -> tuple[float, float, float]:
    data = np.asarray(values)
    return float(np.percentile(data, 50)), float(np.percentile(data, 99)), float(data.max())


def tables(windows: list[Window]) -> tuple[str, str, str]:
    """Latency (side by side, ratios to the floor), driver counters, CPU per process."""
    unloaded, loaded = windows
    headers = ['latency (ms)', 'n', 'p50', 'p99', 'max', 'p50 / RTT floor', 'loaded n', 'loaded p50',
               'loaded p99', 'loaded max', 'loaded p50 / RTT floor']
    floors = [float(np.median(w.floor_ms)) for w in windows]
    rows = [['bare rclpy relay round trip (floor)', len(unloaded.floor_ms),
             *_percentiles(list(unloaded.floor_ms)), 1.0, len(loaded.floor_ms),
             *_percentiles(list(loaded.floor_ms)), 1.0]]
    for what in unloaded.latencies:
        row: list[object] = [what]
        for window, floor in zip(windows, floors):
            values = window.latencies.get(what, [])
            if values:
                p50, p99, worst = _percentiles(values)
                row += [len(values), p50, p99, worst, f'{p50 / floor:.1f}x']
            else:
                row += [0, '', '', '', '']
        rows.append(row)
    latency = table(headers, rows)
    counter_rows = [['setpoints sent', unloaded.setpoints, loaded.setpoints],
                    ['setpoints lost (no motion or no rest within '
                     f'{SETPOINT_TIMEOUT_S:g} s, or a stream missing)',
                     unloaded.lost_setpoints, loaded.lost_setpoints],
                    ['jogs sent', unloaded.jogs, loaded.jogs],
                    ['jogs lost (no motion or no end)', unloaded.lost_jogs, loaded.lost_jogs],
                    *[[f'driver {key}' if 'guard' not in key else key, unloaded.counters[key],
                       loaded.counters[key]] for key in unloaded.counters],
                    *[[key, unloaded.events[key], loaded.events[key]] for key in unloaded.events],
                    ['window s', unloaded.wall_s, loaded.wall_s],
                    ['1-min load average at start', unloaded.load_average, loaded.load_average]]
    counters = table(['over the window', unloaded.label, loaded.label], counter_rows)
    names = list(dict.fromkeys([*unloaded.cpu, *loaded.cpu]))

    def suite_total(shares: dict[str, float]) -> float:
        return sum(v for k, v in shares.items() if k in SHUTDOWN_ORDER)
    cpu = table(['process', f'idle, {unloaded.label}', f'moving, {unloaded.label}',
                 f'idle, {loaded.label}', f'moving, {loaded.label}'],
                [[name, unloaded.idle_cpu.get(name, ''), unloaded.cpu.get(name, ''),
                  loaded.idle_cpu.get(name, ''), loaded.cpu.get(name, '')] for name in names]
                + [['all suite nodes', suite_total(unloaded.idle_cpu), suite_total(unloaded.cpu),
                    suite_total(loaded.idle_cpu), suite_total(loaded.cpu)]])
    return latency, counters, cpu


def main(window_s: float = WINDOW_S, jogs: int = JOGS, idle_s: float = IDLE_S) -> str:
    windows = run(window_s, jogs, idle_s)
    latency, counters, cpu = tables(windows)
    print(latency, counters, cpu, sep='\n\n', flush=True)
    return '\n\n'.join([
        '## Pipeline, whole suite (bench/bench_pipeline.py)', machine_line(),
        f'The five nodes as separate processes (default config, recorder on), {window_s:g} s per '
        'condition of a loop of setpoints (random targets in the middle 40 % of the workspace '
        'cube, the next one as soon as the trajectory node reports the motion over), then the '
        'same with a second process '
        'busy-looping on one core. One subscriber process (the benchmark) times every stream on '
        'the system clock. The machine has 2 cores shared with other engineers running tests '
        '(see the load average), so the "unloaded" column is not idle either. Floor: a bare '
        f'rclpy relay round trip (bench/relay.py, {len(windows[0].floor_ms)} 10-sample '
        'JointTrajectory chunks one at a time) measured in the same run under the same load; '
        'one hop costs at least about half of it. A setpoint that does not lead to motion and '
        'rest within the time-out is counted as lost; the benchmark then resets a halted guard '
        '(or resets and re-homes a driver out of operation), counts that, and carries on.',
        'The setpoint rows measure from the setpoint\'s publication; a motion from rest starts '
        f'at least trajectory.start_lead ({START_LEAD_MS:g} ms) after its first chunk is '
        'published, more when the chain\'s measured round trips call for it; before the window, '
        f'{WARM_UP_SETPOINTS} setpoints let it measure them (until then the lead is '
        'replan_delay). The reaction is "first moving joint_states sample (received)": its '
        'reception by DDS in this client (received_timestamp). Jog rows: '
        f'{jogs} jogs from rest per condition ({JOG_RATE:g} Hz TwistStamped for {JOG_S:g} s, then '
        'zero), from the first jog message. Hops are matched by chunk stamp over every chunk of '
        'the window and timed from publication to publication (DDS source stamps); the driver '
        'margin is how long before it is due a joint_command chunk arrives here (below 0 = '
        'late). The client ran under SCHED_FIFO '
        f'{CLIENT_PRIORITY} (below the chain), see the module docstring.',
        latency,
        'Driver counters are the change of driver_status over the window (late_samples: '
        'samples that arrived after their time; missing_steps: servo steps without a sample '
        'mid-motion).', counters,
        f'CPU per process from /proc/<pid>/stat (utime + stime), in % of one core (200 % = both '
        f'cores): idle = {idle_s:g} s homed and recording, nothing moving; moving = over the '
        'setpoint window.', cpu])


if __name__ == '__main__':
    if '--busy-loop' in sys.argv:
        sys.exit(busy_loop())
    quick = '--quick' in sys.argv
    print(main(*((QUICK_WINDOW_S, QUICK_JOGS, QUICK_IDLE_S) if quick else (WINDOW_S, JOGS, IDLE_S))))
