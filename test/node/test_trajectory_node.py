"""trajectory_node as a real process over DDS: setpoints and paths in, cartesian_reference out.

There is no driver or kinematics node here: the test itself publishes tool_state (the measured
tool point) and reads the reference stream the way a receiver does (docs/interfaces.md).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.nodes.common import COMMAND_QOS, INPUT_QOS, STATE_QOS, STATUS_QOS
from orthoglide_ros.nodes.messages import cartesian_chunk_from_msg
from support.reference import ReferenceStream, actuator_ratios, distance_to_polyline, jump_sizes
from support.ros import Inbox, Launcher, RosClient, wait_until

MACHINE = load_machine()
TRAJECTORY = load_settings().trajectory
PERIOD = TRAJECTORY.sample_period
PERIOD_NS = int(round(PERIOD * 1e9))
FRAME = MACHINE.frame_id
TIMEOUT = 30.0
# The node's status QoS (transient local), with a deep history on this side so that no status
# is lost when two follow each other closely.
STATUS_HISTORY = QoSProfile(reliability=STATUS_QOS.reliability, durability=STATUS_QOS.durability,
                            history=STATUS_QOS.history, depth=100)


def point_text(point: np.ndarray) -> str:
    """How the status writes a point (m)."""
    return ' '.join(f'{x:.6f}' for x in point)


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    return {pair.key: pair.value for pair in status.values}


@dataclass
class Rig:
    """The node under test and the test's own publishers and inboxes."""

    client: RosClient
    process: Any
    tool: Any
    setpoint: Any
    path: Any
    speed_scale: Any
    reference: Inbox
    status: Inbox
    services: dict[str, Any] = field(default_factory=dict)
    matched: int = 0

    def publish_tool(self, position: Any, frame: str = FRAME) -> None:
        """The measured tool point, as kinematics publishes it (tool_state, m)."""
        msg = PointStamped()
        msg.header.frame_id = frame
        msg.point.x, msg.point.y, msg.point.z = (float(x) for x in position)
        self.tool.publish(msg)

    def send_setpoint(self, point: Any, frame: str = FRAME, stamp_ns: int = 0) -> None:
        msg = PointStamped()
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.point.x, msg.point.y, msg.point.z = (float(x) for x in point)
        self.setpoint.publish(msg)

    def send_path(self, points: Any, frame: str = FRAME, pose_frames: Any = None) -> None:
        msg = Path()
        msg.header.frame_id = frame
        for index, point in enumerate(points):
            pose = PoseStamped()
            pose.header.frame_id = pose_frames[index] if pose_frames else ''
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(x) for x in point)
            msg.poses.append(pose)
        self.path.publish(msg)

    def wait_status(self, what: str, since: int = 0, **expected: str) -> dict[str, str]:
        """The first status from message ``since`` on whose values contain ``expected``
        (substrings); its index is kept in ``self.matched``."""
        def match(messages: list[DiagnosticStatus]) -> dict[str, str] | None:
            for index in range(since, len(messages)):
                values = status_values(messages[index])
                if all(text in values.get(key, '') for key, text in expected.items()):
                    self.matched = index
                    return values
            return None
        return self.status.wait_for(match, TIMEOUT, what)

    def wait_measured(self, point: np.ndarray) -> None:
        """Wait until the node reports having taken tool_state at ``point`` (m)."""
        def taken(messages: list[DiagnosticStatus]) -> bool:
            for message in messages:
                text = status_values(message).get('measured', '')
                if text and np.allclose([float(x) for x in text.split()], point, atol=2e-6):
                    return True
            return False
        self.status.wait_for(taken, TIMEOUT, f'the node to take tool_state at {point}')

    def mark(self) -> int:
        """Where the statuses received from now on begin."""
        return len(self.status.messages)

    def stream(self) -> ReferenceStream:
        stream = ReferenceStream(PERIOD_NS)
        for msg in self.reference.messages:
            stream.add(cartesian_chunk_from_msg(msg, FRAME))
        return stream

    def wait_at_rest_at(self, target: np.ndarray, tolerance: float = 1e-9) -> ReferenceStream:
        """Wait until the received stream ends with a sample at rest at ``target``."""
        def arrived(messages: list[MultiDOFJointTrajectory]) -> bool:
            if not messages:
                return False
            point = messages[-1].points[-1]
            p, v = point.transforms[0].translation, point.velocities[0].linear
            return (np.linalg.norm([p.x - target[0], p.y - target[1], p.z - target[2]]) <= tolerance
                    and (v.x, v.y, v.z) == (0.0, 0.0, 0.0))
        self.reference.wait_for(arrived, TIMEOUT, f'the reference at rest at {target}')
        return self.stream()

    def wait_at_rest(self) -> ReferenceStream:
        def resting(messages: list[MultiDOFJointTrajectory]) -> bool:
            if not messages:
                return False
            point = messages[-1].points[-1]
            v, a = point.velocities[0].linear, point.accelerations[0].linear
            return (v.x, v.y, v.z, a.x, a.y, a.z) == (0.0,) * 6
        self.reference.wait_for(resting, TIMEOUT, 'the reference at rest')
        return self.stream()

    def trigger(self, service: str) -> Trigger.Response:
        """Call ~/hold, ~/resume or ~/stop through a client discovered at start-up."""
        future = self.services[service].call_async(Trigger.Request())
        wait_until(future.done, TIMEOUT, f'the response of {service}')
        return future.result()

    def set_parameter(self, name: str, value: float) -> Any:
        request = SetParameters.Request(parameters=[Parameter(
            name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        return self.client.call(SetParameters, '/trajectory/set_parameters', request, TIMEOUT).results[0]


def start_rig(launcher: Launcher, client: RosClient, *ros_args: str, measured: bool = True) -> Rig:
    process = launcher.start('trajectory_node', ros_args=list(ros_args) or None)
    rig = Rig(client=client, process=process,
              tool=client.publisher(PointStamped, 'tool_state', STATE_QOS),
              setpoint=client.publisher(PointStamped, 'setpoint', INPUT_QOS),
              path=client.publisher(Path, 'path', INPUT_QOS),
              speed_scale=client.publisher(Float64, 'speed_scale', INPUT_QOS),
              reference=client.subscribe(MultiDOFJointTrajectory, 'cartesian_reference', COMMAND_QOS),
              status=client.subscribe(DiagnosticStatus, 'trajectory_status', STATUS_HISTORY))
    for publisher in (rig.tool, rig.setpoint, rig.path, rig.speed_scale):
        client.wait_for_subscribers(publisher, timeout=TIMEOUT)
    client.wait_for_publishers('cartesian_reference', timeout=TIMEOUT)
    for service in ('hold', 'resume', 'stop'):
        rig.services[service] = client.node.create_client(Trigger, f'/trajectory/{service}')
        wait_until(rig.services[service].service_is_ready, TIMEOUT, f'service {service}')
    rig.wait_status('the node to start', state='idle')
    if measured:
        rig.publish_tool(np.zeros(3))
        rig.wait_measured(np.zeros(3))
    return rig


@pytest.fixture
def rig(launcher: Launcher, ros_client: RosClient) -> Rig:
    return start_rig(launcher, ros_client)


def assert_motion_ok(stream: ReferenceStream) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous, within the actuator limits on every sample, ends exactly at rest."""
    _, p, v, a = stream.arrays()
    ratios = actuator_ratios(MACHINE, p, v, a, PERIOD)
    assert ratios[0] <= 1.0 + 1e-9 and ratios[1] <= 1.0 + 1e-9, ratios
    assert ratios[2] <= 1.0 + TRAJECTORY.jerk_tolerance + 0.05, ratios
    jerk = 2.0 * MACHINE.max_feed_jerk * (1.0 + TRAJECTORY.jerk_tolerance)
    dp, dv, da = jump_sizes(p, v, a, PERIOD)
    assert dp <= jerk * PERIOD ** 3 / 6 + 1e-12 and dv <= jerk * PERIOD ** 2 / 2 + 1e-12
    assert da <= jerk * PERIOD + 1e-9
    assert not np.any(v[-1]) and not np.any(a[-1])
    return p, v, a


def test_setpoint_gives_a_continuous_reference_that_arrives(rig: Rig) -> None:
    target = np.array([0.06, -0.05, 0.04])
    since = rig.mark()
    rig.send_setpoint(target)
    moving = rig.wait_status('moving', since=since, state='moving')
    assert moving['target'] == point_text(target)
    assert float(moving['remaining_time']) > 0.0
    stream = rig.wait_at_rest_at(target)
    p, v, a = assert_motion_ok(stream)
    assert np.allclose(p[0], 0.0) and not np.any(v[0])
    assert np.max(distance_to_polyline(p, np.stack([np.zeros(3), target]))) < 1e-9
    # Chunks are contiguous and stamped on the sample grid. A motion from rest starts with one
    # chunk_duration and doubles from chunk to chunk until the reference reaches the horizon
    # (lead + stall margin), the last of these capped by it; the others hold the configured
    # size (a stall of the node can make one longer), the last what is left.
    for before, after in zip(stream.chunks, stream.chunks[1:]):
        assert after.stamp_ns == before.end_ns + PERIOD_NS
    size = int(round(TRAJECTORY.chunk_duration / PERIOD))
    horizon = int(round((TRAJECTORY.lead_time + TRAJECTORY.stall_margin) / PERIOD)) + 1
    sizes = [len(chunk) for chunk in stream.chunks]
    doubled = next(k for k, n in enumerate(sizes) if n != size << k)
    assert doubled >= 2 and sizes[doubled] <= size << doubled, sizes
    assert sum(sizes[:doubled + 1]) <= horizon + size, sizes
    middle = sizes[doubled + 1:-1]
    assert all(size <= n <= horizon for n in middle) and middle.count(size) >= 0.8 * len(middle)
    rig.wait_status('idle again', since=rig.matched, state='idle')
    # The stream stops after the sample at rest: a full status period later, nothing new came.
    count = len(rig.reference.messages)
    periodic = len(rig.status.messages)
    rig.status.wait_for(lambda ms: len(ms) >= periodic + 2, TIMEOUT, 'two more periodic statuses')
    assert len(rig.reference.messages) == count


def test_a_new_setpoint_replans_without_a_jump(launcher: Launcher, ros_client: RosClient) -> None:
    # At half speed: a motion from rest starts at once, the second setpoint takes effect
    # setpoint_interval + replan_delay after the first (0.3 s), while the first still moves.
    rig = start_rig(launcher, ros_client, '-p', 'trajectory.feed_override:=0.5')
    first, second = np.array([-0.14, -0.14, -0.12]), np.array([0.05, 0.02, 0.05])
    rig.send_setpoint(first)
    rig.reference.wait_for(lambda ms: len(ms) >= 3, TIMEOUT, 'some of the first motion')
    rig.send_setpoint(second)
    stream = rig.wait_at_rest_at(second)
    assert stream.replacements >= 1, 'the re-plan did not replace the samples sent ahead'
    p, _, _ = assert_motion_ok(stream)
    assert np.linalg.norm(p - first, axis=1).min() > 1e-3, 'the first target was not abandoned'


def test_path_runs_through_its_vertices(rig: Rig) -> None:
    vertices = np.array([[0.04, 0.0, 0.0], [0.04, 0.04, 0.0], [0.0, 0.04, 0.04], [0.0, 0.0, 0.0]])
    assert rig.wait_status('idle', state='idle')['path_start_ms'] == 'nan'   # no path yet
    since = rig.mark()
    rig.send_path(vertices)
    # From the path's reception to its first chunk's publication (the status reports it).
    started = float(rig.wait_status('moving', since=since, state='moving')['path_start_ms'])
    assert math.isfinite(started) and started > 0.0
    stream = rig.wait_at_rest_at(vertices[-1])
    p, _, _ = assert_motion_ok(stream)
    tolerance = TRAJECTORY.junction_tolerance
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) <= tolerance + 1e-12
    # A blended corner is cut, never missed: within the tolerance of both its lines, so within
    # 2 x tolerance of the vertex for these corners (90 and 120 degree turns).
    for vertex in vertices[:-1]:
        assert np.linalg.norm(p - vertex, axis=1).min() <= 2.0 * tolerance


def test_hold_resume_and_stop(launcher: Launcher, ros_client: RosClient) -> None:
    # At a quarter of the speed: hold and stop take effect replan_delay after the call (and the
    # call may come late on a loaded machine), while a motion from rest starts at once.
    rig = start_rig(launcher, ros_client, '-p', 'trajectory.feed_override:=0.25')
    target = np.array([-0.13, 0.08, -0.1])
    response = rig.trigger('hold')
    assert not response.success and 'not moving' in response.message
    rig.send_setpoint(target)
    rig.reference.wait_for(lambda ms: sum(len(m.points) for m in ms) >= 200, TIMEOUT,
                           'the motion under way (0.2 s of samples published)')
    assert rig.trigger('hold').success
    rig.wait_status('holding', state='holding')
    held = rig.wait_at_rest()
    held_at = held.last[0]
    assert np.linalg.norm(held_at - target) > 1e-3
    assert np.max(distance_to_polyline(held.arrays()[1], np.stack([np.zeros(3), target]))) < 1e-9
    assert rig.trigger('resume').success
    stream = rig.wait_at_rest_at(target)
    assert_motion_ok(stream)
    rig.wait_status('idle after the resumed motion', since=rig.matched, state='idle')
    rig.publish_tool(target)    # where a driver would say the machine is now
    rig.wait_measured(target)
    rig.reference.clear()
    rig.send_setpoint(np.zeros(3))
    rig.reference.wait_for(lambda ms: sum(len(m.points) for m in ms) >= 200, TIMEOUT,
                           'the motion back under way')
    before_stop = rig.mark()
    assert rig.trigger('stop').success
    stopped = rig.wait_at_rest()
    assert np.linalg.norm(stopped.last[0]) > 1e-3
    rig.wait_status('idle after stop', since=before_stop, state='idle', target='')
    response = rig.trigger('resume')
    assert not response.success and 'not holding' in response.message


def test_speed_scale_zero_drops_the_motion_and_the_guard_reset_resynchronises(rig: Rig) -> None:
    """speed_scale 0 is the guard's halt (it stops the machine itself and refuses every chunk
    until reset): the node stops publishing at once. The positive scale after the guard's reset
    re-initialises the reference from tool_state, and the next move starts there."""
    target = np.array([0.09, -0.14, 0.09])
    rig.send_setpoint(target)
    rig.reference.wait_for(lambda ms: sum(len(m.points) for m in ms) >= 200, TIMEOUT,
                           'the motion under way (0.2 s of samples published)')
    halt = rig.mark()
    rig.speed_scale.publish(Float64(data=0.0))
    rig.wait_status('idle after the guard halt', since=halt, state='idle')
    rig.reference.clear()
    stopped_at = np.array([0.02, -0.03, 0.02])       # where the guard's stop left the machine
    rig.publish_tool(stopped_at)
    rig.wait_measured(stopped_at)
    assert rig.reference.messages == [], 'chunks published after the guard halt'
    before = rig.mark()
    rig.speed_scale.publish(Float64(data=1.0))
    rig.wait_status('re-synchronised after the guard reset', since=before, resyncs='1')
    rig.send_setpoint(np.zeros(3))
    stream = rig.wait_at_rest_at(np.zeros(3))
    assert np.allclose(stream.chunks[0].positions[0], stopped_at, atol=1e-9)
    assert_motion_ok(stream)


REFUSALS = [
    (lambda rig: rig.send_setpoint([float('nan'), 0.0, 0.0]), 'NaN or Inf'),
    (lambda rig: rig.send_setpoint([0.0, float('inf'), 0.0]), 'NaN or Inf'),
    (lambda rig: rig.send_setpoint([0.01, 0.0, 0.0], frame='world'), "frame_id must be 'orthoglide_base'"),
    (lambda rig: rig.send_setpoint([0.12, 0.0, 0.0]), 'outside the workspace'),
    (lambda rig: rig.send_setpoint([0.01, 0.0, 0.0], stamp_ns=10 ** 9), 'off the clock'),
    (lambda rig: rig.send_path([]), 'the path is empty'),
    (lambda rig: rig.send_path([[0.01, 0.0, 0.0]] * 6), 'max_path_segments'),
    (lambda rig: rig.send_path([[0.01, 0.0, 0.0], [0.01, 0.0, -0.3]]), 'segment 1'),
    (lambda rig: rig.send_path([[0.01, 0.0, 0.0]], frame='map'), "frame_id must be"),
    (lambda rig: rig.send_path([[0.01, 0.0, 0.0], [0.02, 0.0, 0.0]], pose_frames=[FRAME, 'map']),
     "path: pose 1: frame_id must be 'orthoglide_base' or empty, got 'map'"),
    (lambda rig: rig.send_path([[0.01, 0.0, 0.0], [0.02, float('nan'), 0.0]]), 'NaN or Inf'),
    (lambda rig: rig.speed_scale.publish(Float64(data=1.5)), 'speed_scale must be in [0, 1]'),
    (lambda rig: rig.speed_scale.publish(Float64(data=float('nan'))), 'speed_scale must be in [0, 1]'),
    (lambda rig: rig.publish_tool([0.01, 0.0, 0.0], frame='world'),
     "tool_state: frame_id must be 'orthoglide_base'"),
    (lambda rig: rig.publish_tool([0.01, float('nan'), 0.0]), 'tool_state: the point is NaN'),
]


def test_invalid_input_is_refused_and_nothing_moves(launcher: Launcher, ros_client: RosClient) -> None:
    rig = start_rig(launcher, ros_client, '-p', 'trajectory.max_path_segments:=5')
    for send, reason in REFUSALS:
        since = rig.mark()
        send(rig)
        # Every status after a refusal carries its reason; the first says state=refused (the
        # node's keep-last-1 writer may replace it if another status follows within a round trip).
        values = rig.wait_status(f'a refusal with {reason!r}', since=since, reason=reason)
        assert values['reason'].startswith(('setpoint: ', 'path: ', 'speed_scale: ', 'tool_state: '))
    assert not rig.reference.messages, 'a refused input moved the machine'
    assert any(status_values(m)['state'] == 'refused' for m in rig.status.messages)
    # Still alive and still obeying: a valid setpoint moves, from where it was.
    target = np.array([0.01, 0.01, 0.0])
    rig.send_setpoint(target)
    stream = rig.wait_at_rest_at(target)
    assert np.allclose(stream.arrays()[1][0], 0.0)
    assert rig.process.alive()


def test_no_motion_before_tool_state(launcher: Launcher, ros_client: RosClient) -> None:
    rig = start_rig(launcher, ros_client, measured=False)
    rig.send_setpoint([0.01, 0.0, 0.0])
    rig.wait_status('a refusal', state='refused', reason='no measured state yet')
    start = np.array([0.02, 0.0, 0.0])
    rig.publish_tool(start)
    rig.wait_measured(start)
    assert not rig.reference.messages
    target = np.array([0.03, 0.0, 0.0])
    rig.send_setpoint(target)
    stream = rig.wait_at_rest_at(target)
    assert np.allclose(stream.arrays()[1][0], start, atol=1e-9), 'the start is not the measured point'


def test_resync_from_the_measured_state_when_idle(rig: Rig) -> None:
    first = np.array([0.03, 0.0, 0.0])
    since = rig.mark()
    rig.send_setpoint(first)
    end_ns = rig.wait_at_rest_at(first).chunks[-1].end_ns
    rig.wait_status('idle', since=since, state='idle')
    # The machine was stopped elsewhere (by the guard or the driver): the driver says where.
    measured = np.array([0.01, 0.02, 0.0])
    rig.publish_tool(measured)
    rig.wait_measured(measured)
    # The node re-synchronises only once the last sample has been due for a lead time.
    settled_ns = end_ns + int(TRAJECTORY.lead_time * 1e9)
    wait_until(lambda: rig.client.node.get_clock().now().nanoseconds > settled_ns, TIMEOUT,
               'the last sample to be due')
    rig.reference.clear()
    target = np.array([0.0, 0.0, 0.02])
    rig.send_setpoint(target)
    stream = rig.wait_at_rest_at(target)
    assert np.allclose(stream.arrays()[1][0], measured, atol=1e-9), 'did not start from the FK'
    rig.wait_status('a re-synchronisation', resyncs='1')


def test_feed_override_is_a_checked_dynamic_parameter(rig: Rig) -> None:
    rejected = rig.set_parameter('trajectory.feed_override', 2.5)
    assert not rejected.successful and rejected.reason
    assert rig.set_parameter('trajectory.feed_override', 0.5).successful
    rig.wait_status('the new speed factor', speed_factor='0.5')
    target = np.array([0.05, 0.05, 0.05])
    rig.send_setpoint(target)
    assert_motion_ok(rig.wait_at_rest_at(target))


def test_an_invalid_parameter_ends_the_node_with_exit_code_2(launcher: Launcher) -> None:
    process = launcher.start('trajectory_node', ros_args=['-p', 'trajectory.lead_time:=-1.0'])
    process.process.wait(TIMEOUT)
    assert process.process.returncode == 2
    lines = [line for line in process.output().splitlines() if line.strip()]
    assert lines[-1].startswith('trajectory_node: trajectory.lead_time')
    assert 'Traceback' not in process.output()


# --- jog (docs/interfaces.md) -------------------------------------------------------------------
JOG_SPEED = TRAJECTORY.jog_speed
JOG_RATE = 50.0      # Hz, as a pendant or the operator panel sends


def jog_message(velocity: Any, frame: str = FRAME, angular: Any = (0.0, 0.0, 0.0)) -> TwistStamped:
    msg = TwistStamped()
    msg.header.frame_id = frame
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(x) for x in velocity)
    msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (float(x) for x in angular)
    return msg


def jog_for(rig: Rig, jog: Any, velocity: Any, duration: float) -> None:
    """Hold the jog button: ``velocity`` at JOG_RATE for ``duration`` s, then let go (no
    release message: the deadman stops it)."""
    end = time.monotonic() + duration
    while time.monotonic() < end:
        jog.publish(jog_message(velocity))
        time.sleep(1.0 / JOG_RATE)


def jog_rig(launcher: Launcher, client: RosClient, start: np.ndarray = np.zeros(3)) -> tuple[Rig, Any]:
    rig = start_rig(launcher, client, measured=False)
    rig.publish_tool(start)
    rig.wait_measured(start)
    jog = client.publisher(TwistStamped, 'jog', INPUT_QOS)
    client.wait_for_subscribers(jog, timeout=TIMEOUT)
    return rig, jog


def assert_jog_stream_ok(stream: ReferenceStream) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous (ReferenceStream), within the actuator limits on every sample, inside the
    cube, from rest to rest; returns positions and velocities."""
    _, p, v, a = stream.arrays()
    ratios = actuator_ratios(MACHINE, p, v, a, PERIOD)
    assert ratios[0] <= 1.0 and ratios[1] <= 1.0, ratios
    assert ratios[2] <= 1.0 + TRAJECTORY.jerk_tolerance, ratios
    cube = MACHINE.workspace
    assert np.all(p >= cube.cube_min) and np.all(p <= cube.cube_max), 'the jog left the cube'
    assert not np.any(v[0]) and not np.any(v[-1]) and not np.any(a[-1])
    return p, v


def test_jog_moves_at_the_wanted_velocity_and_the_deadman_stops_it(
        launcher: Launcher, ros_client: RosClient) -> None:
    rig, jog = jog_rig(launcher, ros_client)
    velocity = np.array([0.6, -0.4, 0.2]) * JOG_SPEED
    since = rig.mark()
    jog_for(rig, jog, velocity, 0.6)
    rig.wait_status('jogging', since=since, state='jogging')
    stream = rig.wait_at_rest()
    p, v = assert_jog_stream_ok(stream)
    assert np.any(np.all(np.isclose(v, velocity), axis=1)), 'never at the wanted velocity'
    # Straight along the velocity (every axis ramps on its own, so only nearly).
    direction = velocity / np.linalg.norm(velocity)
    offsets = p - np.outer(p @ direction, direction)
    assert np.max(np.linalg.norm(offsets, axis=1)) < 1e-3
    rig.wait_status('idle after the deadman stop', since=rig.matched, state='idle')
    assert 'deadman' in rig.process.output()
    # The jog ended where the reference rests; a setpoint starts from there.
    rig.reference.clear()
    target = p[-1] + np.array([0.0, 0.0, 0.01])
    rig.publish_tool(p[-1])
    rig.wait_measured(p[-1])
    rig.send_setpoint(target)
    assert np.allclose(rig.wait_at_rest_at(target).arrays()[1][0], p[-1], atol=1e-9)


@pytest.mark.parametrize('axis, sign', [(0, 1.0), (2, -1.0)])
def test_jog_stops_at_the_face_of_the_cube_and_never_crosses_it(
        launcher: Launcher, ros_client: RosClient, axis: int, sign: float) -> None:
    cube = MACHINE.workspace
    face = cube.cube_max if sign > 0 else cube.cube_min
    start = np.zeros(3)
    start[axis] = face - sign * 0.004            # 4 mm from the face
    rig, jog = jog_rig(launcher, ros_client, start)
    velocity = np.zeros(3)
    velocity[axis] = sign * JOG_SPEED
    velocity[(axis + 1) % 3] = 0.5 * JOG_SPEED   # and along the face
    jog_for(rig, jog, velocity, 0.4)             # 20 mm of jog into the face
    p, v = assert_jog_stream_ok(rig.wait_at_rest())
    assert np.all(sign * (face - p[:, axis]) > 0.0), 'crossed the face'
    assert abs(p[-1, axis] - face) < 1e-4, 'did not reach the face'
    assert abs(p[-1, (axis + 1) % 3] - start[(axis + 1) % 3]) > 5e-3, 'did not slide along it'


def test_bad_jog_commands_are_refused_and_nothing_moves(launcher: Launcher, ros_client: RosClient) -> None:
    rig, jog = jog_rig(launcher, ros_client)
    for msg, reason in [(jog_message([0.01, 0.0, 0.0], frame='map'), 'frame_id must be'),
                        (jog_message([0.01, 0.0, 0.0], angular=[0.0, 0.0, 0.1]), 'angular velocity'),
                        (jog_message([float('nan'), 0.0, 0.0]), 'NaN or Inf')]:
        since = rig.mark()
        jog.publish(msg)
        values = rig.wait_status(f'a refusal with {reason!r}', since=since, reason=reason)
        assert values['reason'].startswith('jog: ')
    assert not rig.reference.messages, 'a refused jog moved the machine'
    assert rig.process.alive()


def test_jog_and_setpoints_exclude_each_other(launcher: Launcher, ros_client: RosClient) -> None:
    rig, jog = jog_rig(launcher, ros_client)
    target = np.array([-0.1, -0.1, -0.1])
    rig.send_setpoint(target)
    rig.wait_status('moving', state='moving')
    since = rig.mark()
    jog.publish(jog_message([0.01, 0.0, 0.0]))
    rig.wait_status('the jog refused', since=since, reason='jog: busy with a motion')
    rig.wait_at_rest_at(target)
    rig.wait_status('idle', since=rig.matched, state='idle')
    rig.publish_tool(target)
    rig.wait_measured(target)
    since = rig.mark()
    jog.publish(jog_message([0.01, 0.0, 0.0]))
    rig.wait_status('jogging', since=since, state='jogging')
    rig.send_setpoint(np.zeros(3))
    rig.wait_status('the setpoint refused', since=since, reason='setpoint: jogging')
    assert rig.trigger('stop').success      # stops the jog at once (no deadman needed)
    rig.wait_status('idle after the stop', since=rig.matched, state='idle')
    assert 'deadman' not in rig.process.output()
