"""trajectory_node (node ``trajectory``): setpoints, paths, jog and part programs in,
cartesian_reference out.

A thin shell around :class:`orthoglide_ros.motion.planner.Planner`: it turns messages into planner
commands at the sample index ``now + replan_delay`` (``now + start_lead`` from rest), publishes
the planner's chunks until the reference is ``lead_time + stall_margin`` ahead of the clock, and
reports the planner's state. A jog (:class:`orthoglide_ros.motion.jog.Jog`) takes the planner's
place while it runs, published only ``jog_lead`` ahead so that a new jog command acts soon.
Part programs (G-code jobs) run through the same planner:
:class:`orthoglide_ros.nodes.program_interface.ProgramInterface` wires the job runner.
The timer only decides how far ahead to fill; every sample comes from the planner or the jog at
its exact time on the grid n * sample_period.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable

import numpy as np
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Path
from std_msgs.msg import Float64, Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import JobError, MessageError, PlanningError
from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import Settings
from orthoglide_ros.motion.jog import Jog, jog_limits
from orthoglide_ros.motion.planner import Planner, PlannerSettings
from orthoglide_ros.motion.stream import StreamTiming
from orthoglide_ros.nodes.common import (
    COMMAND_QOS, INPUT_QOS, STATE_QOS, Level, PolledSubscription, StatusReporter, SuiteNode,
    link_counts,
    declare_machine, run,
)
from orthoglide_ros.nodes.messages import cartesian_chunk_to_cdr, path_from_cdr, time_to_ns
from orthoglide_ros.nodes.program_interface import ProgramInterface

_STATUS_PERIOD = 1.0    # s between periodic status messages (more often on every change)
# s between the tick's work while nothing runs or waits: every command acts (and publishes) when
# it arrives; at rest the tick only drains tool_state.
_IDLE_TICK_PERIOD = 0.05
_LEVELS = {'idle': Level.OK, 'moving': Level.OK, 'holding': Level.OK, 'jogging': Level.OK,
           'refused': Level.WARN, 'fault': Level.ERROR}


def _without_overrides(settings: Settings) -> Settings:
    """``settings`` with the feed and rapid overrides left out of a comparison."""
    return replace(settings, trajectory=replace(settings.trajectory, feed_override=0.0,
                                                rapid_override=0.0))


def _finite_point(msg: PointStamped) -> FloatArray:
    """The point of a PointStamped (m); MessageError when it is NaN or Inf."""
    point = np.array([msg.point.x, msg.point.y, msg.point.z])
    if not np.all(np.isfinite(point)):
        raise MessageError('the point is NaN or Inf')
    return point


def _point_text(point: FloatArray | None) -> str:
    return '' if point is None else ' '.join(f'{value:.6f}' for value in point)


class TrajectoryNode(SuiteNode):
    """Wires the planner to topics, services and a fill timer."""

    def __init__(self) -> None:
        super().__init__('trajectory')
        self._machine, self._settings = declare_machine(
            self, params.TRAJECTORY + params.GUARD + params.PROGRAM, on_change=self._on_settings)
        trajectory = self._settings.trajectory
        # Real-time priority decides the start lead (motion/stream.py).
        self._realtime = self.use_realtime_priority(trajectory.realtime_priority)
        planner_settings = PlannerSettings.from_settings(trajectory)
        self._planner = Planner(self._machine,
                                GuardLimits.from_settings(self._machine, self._settings.guard),
                                planner_settings)
        self._period_ns = planner_settings.period_ns
        self._measured: FloatArray | None = None        # m, the latest tool_state
        self._refusal = ''          # reason of the last refusal
        self._refusals = 0          # refusals so far (a client cannot miss one in the status)
        self._refused_now = False   # the next status says state=refused
        # Chunk sizes, the start lead and a late start's delay (the planner's clock runs that
        # far behind the ROS clock).
        self._stream = StreamTiming(self._period_ns)
        self._guard_halted = False   # speed_scale 0 seen and no positive one since
        self._reported: tuple[str, str] | None = None
        self._resyncs = 0
        self._handovers = 0         # the planner's engine hand-overs already logged
        # ns (system clock) the path being commanded was received (DDS), until its first chunk
        # is published; and ms from one to the other for the last path that got one out.
        self._path_received_ns: int | None = None
        self._path_start_ms = math.nan
        self._pending_setpoint: PointStamped | None = None   # the latest, waiting for its turn
        self._setpoint_planned_ns = -(1 << 62)   # clock when a setpoint was last planned
        self._jog: Jog | None = None            # the jog stream while one runs
        self._jog_velocity = np.zeros(3)         # m/s, the latest jog command (0: stopping)
        self._jog_heard_ns = 0                   # clock of the latest accepted jog message
        self._status = StatusReporter(self, 'trajectory_status')
        self._reference = self.create_publisher(MultiDOFJointTrajectory, 'cartesian_reference',
                                                COMMAND_QOS)
        self._setpoints = PolledSubscription(self, PointStamped, 'setpoint', INPUT_QOS,
                                             on_arrival=self._plan_pending_setpoint)
        self._jogs = PolledSubscription(self, TwistStamped, 'jog', INPUT_QOS,
                                        on_arrival=self._take_jogs)
        # Raw: a path of 100,000 poses takes rclpy 3.5 s to deserialise, numpy a few ms.
        self.create_subscription(Path, 'path', self._on_path, INPUT_QOS, raw=True)
        self.create_subscription(Float64, 'speed_scale', self._on_speed_scale, INPUT_QOS)
        # The measured tool point (the start state, the re-sync): kinematics' tool_state (FK of
        # joint_states, 100 Hz), not the driver's 500 Hz joint_states: one reader fewer for the
        # driver to send each of them to (~2 % of a core each, docs/performance.md). Only the
        # newest matters: polled each tick and before every command.
        self._tool_states = PolledSubscription(self, PointStamped, 'tool_state', STATE_QOS)
        self._program = ProgramInterface(
            self, self._planner, self._machine, self._settings,
            clock=lambda: (self._now_ns() // self._period_ns, self._command_index()),
            prepare=self._prepare_job, started=self._motion_started)
        self.create_service(Trigger, '~/hold', self._service(self._hold, 'holding',
                                                             stops_jog=True))
        self.create_service(Trigger, '~/resume', self._service(self._resume, 'resumed'))
        self.create_service(Trigger, '~/stop', self._service(self._stop, 'stopping',
                                                             stops_jog=True))
        self.create_timer(_STATUS_PERIOD, lambda: self._report(force=True))
        self.get_logger().info(
            f'sampling every {planner_settings.sample_period * 1e3:g} ms, '
            f'{trajectory.lead_time * 1e3:g} ms ahead; waiting for tool_state')
        self._report(force=True)
        self._idle_tick_ns = 0       # clock of the last tick's work while idle
        self.create_loop(max(0.001, 0.5 * trajectory.chunk_duration), self._tick, 'tick')

    # --- time ---------------------------------------------------------------------------------
    def _clock_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _now_ns(self) -> int:
        """The planner's clock: the ROS clock less the delay of a late-planned motion."""
        return self._clock_ns() - self._stream.delay_ns

    def _start_lead(self) -> float:
        """s from a motion-from-rest's first chunk to its first sample (motion/stream.py)."""
        return self._stream.start_lead(self._settings.trajectory, self._realtime)

    def _command_index(self, from_rest: bool = False) -> int:
        """The first sample a command may change: now + replan_delay, on the sample grid;
        ``from_rest`` (idle: every sample sent is due, nothing buffered downstream to
        replace): now + start lead."""
        delay = self._start_lead() if from_rest else self._settings.trajectory.replan_delay
        at_ns = self._now_ns() + int(delay * 1e9)
        return -(-at_ns // self._period_ns)

    # --- inputs -------------------------------------------------------------------------------
    def _take_setpoints(self, poll: bool = False) -> None:
        """Drain the setpoint queue (polled each tick and before every other command; the first
        setpoint after a tick wakes the node at once).

        The newest valid one waits to be planned, at once or when setpoint_interval has passed
        since the last (latest wins). Every re-plan re-sends the samples from now +
        replan_delay to the horizon (~100) through kinematics, guard, driver and recorder, so a
        flood costs one re-plan per interval, not one per message. Each setpoint's header and
        numbers are checked as it is taken: a bad one is refused by itself and never replaces
        a good one that is waiting.
        """
        for msg in self._setpoints.poll() if poll else self._setpoints.take():
            self._check_setpoint(msg)

    def _check_setpoint(self, msg: PointStamped) -> None:
        try:
            self._check_header(msg.header)
            _finite_point(msg)
        except MessageError as error:
            self._refuse(f'setpoint: {error}')
            return
        self._pending_setpoint = msg

    def _plan_pending_setpoint(self, when_due: bool = True, poll: bool = False) -> None:
        """Take queued setpoints, then plan the one waiting (``when_due``: only once
        setpoint_interval has passed since the last; ``poll``: from the tick)."""
        self._take_setpoints(poll)
        now = self._clock_ns()
        interval_ns = int(self._settings.trajectory.setpoint_interval * 1e9)
        if when_due and now - self._setpoint_planned_ns < interval_ns:
            return
        msg, self._pending_setpoint = self._pending_setpoint, None
        if msg is not None:
            self._setpoint_planned_ns = now
            target = np.array([msg.point.x, msg.point.y, msg.point.z])
            self._command('setpoint', None, lambda at: self._planner.move_to(target, at))

    def _take_jogs(self, poll: bool = False) -> None:
        """Drain the jog queue (each tick; the first message after a tick wakes the node): the
        latest valid command wins, a bad one is refused by itself."""
        latest = None
        for msg in self._jogs.poll() if poll else self._jogs.take():
            try:
                latest = self._check_jog(msg)
            except MessageError as error:
                self._refuse(f'jog: {error}')
        if latest is not None:
            velocity = latest
            self._act('jog', lambda: self._jog_command(velocity))

    def _check_jog(self, msg: TwistStamped) -> FloatArray:
        """The linear velocity (m/s) of a jog message whose frame, stamp and numbers are good."""
        self._check_header(msg.header)
        linear, angular = msg.twist.linear, msg.twist.angular
        velocity = np.array([linear.x, linear.y, linear.z])
        turn = np.array([angular.x, angular.y, angular.z])
        if not (np.all(np.isfinite(velocity)) and np.all(np.isfinite(turn))):
            raise MessageError('the twist is NaN or Inf')
        if np.any(turn):
            raise MessageError(f'the angular velocity must be zero (the tool only translates), '
                               f'got {_point_text(turn)} rad/s')
        return velocity

    def _jog_command(self, velocity: FloatArray) -> None:
        """Follow a jog command: start a jog from rest, or change the running one's velocity."""
        self._jog_heard_ns = self._clock_ns()
        if self._jog is None:
            if not np.any(velocity):
                return                                   # a release while at rest
            if self._program.active:                     # also stopped at M0/M1, single block
                raise JobError('a program is running (abort it first)')
            if self._planner.state != 'idle':
                raise PlanningError('busy with a motion (stop it first)')
            if self._guard_halted:
                raise PlanningError('the guard has halted (reset it first)')
            if self._planner.position is None:
                raise PlanningError('no measured state yet (waiting for tool_state)')
            if self._planner.speed_factor <= 0.0:
                raise PlanningError('the speed factor (feed override x speed scale) is 0')
            self._stream.from_rest()
            jog = Jog(self._machine, jog_limits(self._machine, self._settings.trajectory.jog_speed),
                      self._planner.position, self._command_index(from_rest=True), self._period_ns)
            if not np.any(jog.blocked(velocity)):
                return                                   # into the face it rests against
            self._jog = jog
            self._stream.started(from_rest=True)
        self._jog_velocity = velocity

    def _jog_deadman(self) -> None:
        """No jog message for jog_timeout while jogging: stop (jerk-limited)."""
        timeout = self._settings.trajectory.jog_timeout
        if (self._jog is not None and np.any(self._jog_velocity)
                and self._clock_ns() - self._jog_heard_ns > timeout * 1e9):
            self._jog_velocity = np.zeros(3)
            self.get_logger().warning(f'jog: no jog message for {timeout:g} s (deadman): stopping')

    def _on_path(self, data: bytes, info: dict[str, int]) -> None:
        try:
            header, points = path_from_cdr(data, self._machine.frame_id)
        except MessageError as error:
            self._refuse(f'path: {error}')
            return
        self._path_received_ns = info['received_timestamp']
        self._command('path', header, lambda at: self._planner.follow(points, at))
        self._path_received_ns = None       # refused, or its samples are not due yet

    def _on_speed_scale(self, msg: Float64, info: dict[str, int]) -> None:
        # The guard's publication stamp of its answer (motion/lead.py), not when this node,
        # often still publishing the chunks behind the one answered, got round to it.
        self._stream.latency.answered(info['source_timestamp'])
        value = float(msg.data)
        if value == 0.0:
            action = self._on_guard_halt
        elif self._guard_halted and 0.0 < value <= 1.0:
            action = lambda: self._on_guard_reset(value)  # noqa: E731
        else:
            action = lambda: self._planner.set_speed_scale(value, self._command_index())  # noqa: E731
        self._act('speed_scale', action)

    def _on_guard_halt(self) -> None:
        """speed_scale 0: the guard has halted (its slow-down band never sends 0).

        The guard sends its own stop and refuses every chunk until it is reset, so the motion
        is dropped at once: braking along a path the machine no longer follows would only
        leave chunks in flight that a just-reset guard could forward from the wrong place.
        """
        self._planner.set_speed_scale(0.0, self._command_index())
        self._stream.latency.forget_unanswered()
        if self._jog is not None:
            self._jog = None        # the guard stops the machine; its reset re-synchronises
            self.get_logger().warning('guard halt (speed_scale 0): jog dropped')
        if not self._guard_halted:
            self._guard_halted = True
            if self._program.active:
                self._program.abort(self._command_index(), 'guard halt (speed_scale 0)')
            if self._planner.state != 'idle':
                self._planner.abandon()
                self.get_logger().warning('guard halt (speed_scale 0): motion dropped; '
                                          're-synchronising from tool_state after its reset')

    def _on_guard_reset(self, value: float) -> None:
        """The first positive speed_scale after 0: the guard was reset, which it allows only
        with the machine at rest where its stop left it; start from there."""
        self._guard_halted = False
        self._stream.latency.forget_unanswered()
        self._resync_if_settled(settled=True)
        self._planner.set_speed_scale(value, self._command_index())

    def _take_tool_state(self) -> None:
        """The newest valid tool_state since the last call (older ones are superseded); each
        malformed one (frame, NaN) is refused by itself, also when good ones follow it."""
        newest = None
        for msg in self._tool_states.take():
            try:
                self._check_frame(msg.header)
                newest = _finite_point(msg)
            except MessageError as error:
                if f'tool_state: {error}' != self._refusal:
                    self._refuse(f'tool_state: {error}')
        if newest is None:
            return
        self._measured = newest
        if not self._planner.ready:
            self._planner.reset(newest)
            self.get_logger().info(f'initialised from tool_state at {_point_text(newest)} m')
            self._report()

    def _on_settings(self, old: Settings, new: Settings) -> None:
        """A ``ros2 param set``: the feed override re-plans the motion; limits.*, guard.* and
        the other trajectory.* values apply to the moves planned from now on."""
        self._settings = new
        feed_override = new.trajectory.feed_override
        if feed_override != old.trajectory.feed_override:
            self._act('feed_override', lambda: self._planner.set_feed_override(
                feed_override, self._command_index()))
        rapid_override = new.trajectory.rapid_override
        if rapid_override != old.trajectory.rapid_override:
            self._act('rapid_override', lambda: self._planner.set_rapid_override(
                rapid_override, self._command_index()))
        if _without_overrides(new) != _without_overrides(old):
            if new.limits != old.limits:
                self._machine = MachineDescription.from_settings(new)
            self._planner.configure(self._machine,
                                    GuardLimits.from_settings(self._machine, new.guard),
                                    PlannerSettings.from_settings(new.trajectory))
            self._program.configure(self._machine, new)

    def _service(self, action: Callable[[int], None], done: str, stops_jog: bool = False
                 ) -> Callable[[Trigger.Request, Trigger.Response], Trigger.Response]:
        """A Trigger service running ``action`` at the command index; ``stops_jog``: while
        jogging it stops the jog instead (jerk-limited)."""
        def serve(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if self._jog is not None:
                if stops_jog:
                    self._jog_velocity = np.zeros(3)
                response.success = stops_jog
                response.message = 'stopping the jog' if stops_jog else 'jogging'
                return response
            self._plan_pending_setpoint(when_due=False)
            self._take_tool_state()
            self._resync_if_settled()
            try:
                action(self._command_index())
                response.success, response.message = True, done
            except (PlanningError, JobError) as error:
                response.success, response.message = False, str(error)
            self._fill()
            self._report()
            self._program.publish(force=True)
            return response
        return serve

    def _hold(self, at: int) -> None:
        """Feed hold of the job when one is active, else of the planner's motion."""
        if self._program.active:
            self._program.hold(at)
        else:
            self._planner.hold(at)

    def _resume(self, at: int) -> None:
        if self._program.active:
            self._program.resume(self._now_ns() // self._period_ns, at)
        else:
            self._planner.resume(at)

    def _stop(self, at: int) -> None:
        if self._program.active:
            self._program.abort(at, 'stopped (~/stop)')
        else:
            self._planner.stop(at)

    # --- acting on commands -------------------------------------------------------------------
    def _check_frame(self, header: Header) -> None:
        if header.frame_id != self._machine.frame_id:
            raise MessageError(f'frame_id must be {self._machine.frame_id!r}, '
                               f'got {header.frame_id!r}')

    def _check_header(self, header: Header) -> None:
        """A command's frame must be the machine frame and its stamp (if set) near the clock."""
        self._check_frame(header)
        stamp = time_to_ns(header.stamp)
        tolerance = self._settings.trajectory.stamp_tolerance
        if stamp != 0 and abs(stamp - self._now_ns()) > tolerance * 1e9:
            raise MessageError(f'stamp is {(stamp - self._now_ns()) * 1e-9:+.3f} s off the '
                               f'clock (tolerance {tolerance:g} s)')

    def _command(self, what: str, header: Header | None, action: Callable[[int], None]) -> None:
        """Check the header (unless checked on arrival), re-synchronise if idle and off, then
        run the planner command. A waiting setpoint is planned first: motion commands keep
        their order (speed changes apply to whatever moves, so they do not wait for it)."""
        self._plan_pending_setpoint(when_due=False)

        def checked() -> None:
            if self._program.active:
                raise JobError('a program is running')
            if header is not None:
                self._check_header(header)
            if self._jog is not None:
                raise PlanningError('jogging (release the jog or call ~/stop first)')
            starting = self._planner.state == 'idle'
            if starting:
                self._stream.from_rest()
            action(self._command_index(from_rest=starting))
            self._stream.started(from_rest=starting)
        self._act(what, checked)

    def _motion_started(self) -> None:
        """The job runner started a motion from rest: check that it is not late downstream."""
        self._stream.check_next_start()

    def _act(self, what: str, action: Callable[[], None]) -> None:
        self._take_tool_state()
        self._resync_if_settled()
        try:
            action()
        except (PlanningError, MessageError, JobError) as error:
            self._refuse(f'{what}: {error}')
            return
        self._fill()
        self._report()

    def _prepare_job(self) -> None:
        """Before a job command: none while a jog runs (the planner does not know where the jog
        has taken the tool), else the re-synchronisation every command gets."""
        if self._jog is not None:
            raise JobError('jogging (stop the jog first)')
        self._resync_if_settled()

    def _resync_if_settled(self, settled: bool = False) -> None:
        """After a stop by the guard or the driver, start from where the machine really is.

        Before any command, once the stream sent has ended at rest (idle, or held at rest) and
        its last sample has been due for a lead time (``settled``: known to be at rest anyway,
        as after the guard's reset): until then the machine may still be on its way to it. A
        held motion is dropped then.
        """
        rest = self._planner.rest_position
        if self._measured is None or rest is None or self._jog is not None:
            return
        settled_ns = (self._planner.next_index * self._period_ns
                      + int(self._settings.trajectory.lead_time * 1e9))
        if not settled and self._now_ns() < settled_ns:
            return
        offset = float(np.linalg.norm(self._measured - rest))
        if offset > self._settings.trajectory.resync_tolerance:
            dropped = ', the held motion dropped' if self._planner.state == 'holding' else ''
            self._planner.reset(self._measured)
            self._resyncs += 1
            self.get_logger().warning(f're-synchronised to the measured position '
                                      f'{_point_text(self._measured)} m ({offset * 1e3:.3f} mm off'
                                      f'{dropped})')

    def _refuse(self, reason: str) -> None:
        self._refusal = reason
        self._refusals += 1
        self._refused_now = True
        self.get_logger().warning(f'refused: {reason}')
        self._report(force=True)

    # --- output -------------------------------------------------------------------------------
    def _tick(self) -> None:
        """Every chunk_duration / 2 while anything runs or waits (a motion, a jog, a job, a
        setpoint due later), every _IDLE_TICK_PERIOD otherwise."""
        if not (self._planner.state != 'idle' or self._jog is not None or self._program.active
                or self._pending_setpoint is not None):
            now = self._clock_ns()
            if now - self._idle_tick_ns < _IDLE_TICK_PERIOD * 1e9:
                return
            self._idle_tick_ns = now
        self._take_tool_state()
        self._plan_pending_setpoint(poll=True)
        self._take_jogs(poll=True)
        self._jog_deadman()
        self._program.tick()
        self._fill()

    def _fill(self) -> None:
        """Publish chunks until the reference reaches now + lead_time + stall_margin (a jog:
        now + its jog lead); chunk sizes and a late start as motion/stream.py says."""
        trajectory = self._settings.trajectory
        samples = max(1, int(round(trajectory.chunk_duration * 1e9 / self._period_ns)))
        now = self._now_ns()
        source: Planner | Jog
        if self._jog is not None:
            source = self._jog
            self._jog.command(self._jog_velocity * self._planner.speed_factor)
            horizon = now + int(self._stream.jog_lead(trajectory, self._realtime) * 1e9)
        else:
            source = self._planner
            self._planner.advance(now // self._period_ns)
            horizon = now + int((trajectory.lead_time + trajectory.stall_margin) * 1e9)
        for chunk in self._stream.chunks(source, horizon, samples,
                                         lambda: self._clock_ns() + int(self._start_lead() * 1e9)):
            self._reference.publish(cartesian_chunk_to_cdr(chunk, self._machine.frame_id))
            sent_ns = time.time_ns()        # DDS's clock
            self._stream.latency.sent(sent_ns, short=len(chunk) <= samples)
            if self._path_received_ns is not None:
                self._path_start_ms = (sent_ns - self._path_received_ns) * 1e-6
                self._path_received_ns = None
        late = self._stream.take_late_start()
        if late > trajectory.chunk_duration * 1e9:              # more than a chunk: log it
            self.get_logger().info(f'planning took {late * 1e-6:.1f} ms of the start lead: '
                                   'motion start delayed by as much')
        jog = self._jog
        if jog is not None and jog.ended and now // self._period_ns >= jog.next_index - 1:
            self._planner.reset(jog.position)    # the jog is over once its last sample is due
            self._jog = None
        handovers, reason = self._planner.engine_handovers
        if handovers != self._handovers:
            self._handovers = handovers
            self.get_logger().warning(f'path engine: {reason}; stopping on the curve, the '
                                      'chord pieces go on from there')
        self._report()

    def _report(self, force: bool = False) -> None:
        planner = self._planner
        planner_state = 'jogging' if self._jog is not None else (
            'fault' if planner.fault else planner.state)
        state = 'refused' if self._refused_now else planner_state
        # A refusal changes nothing: the planner's state after it is no news, so the refused
        # status stays the latest (status is keep-last 1) until a real change or the period.
        key = (planner_state, self._refusal, self._refusals)
        if not force and key == self._reported:
            return
        self._reported = key
        self._refused_now = False
        reason = planner.fault if state == 'fault' else self._refusal
        message = {'refused': reason, 'fault': reason,
                   'idle': 'waiting for tool_state' if not planner.ready else 'at rest',
                   'moving': 'moving', 'holding': 'holding', 'jogging': 'jogging'}[state]
        self._status.publish(_LEVELS[state], message, {
            'state': state,
            'target': _point_text(planner.target),
            'measured': _point_text(self._measured),
            'remaining_time': planner.remaining_time(self._now_ns() // self._period_ns),
            'speed_factor': planner.speed_factor,
            'resyncs': self._resyncs,
            'engine_handovers': self._handovers,
            'start_lead': self._start_lead(),
            'path_start_ms': self._path_start_ms,
            'jog_velocity': _point_text(self._jog_velocity) if self._jog is not None else '',
            'reason': reason,
            'refused': self._refusals,
            'links': link_counts(self, [self._reference], [self._tool_states.subscription]),
        })


def main(args: list[str] | None = None) -> int:
    return run(TrajectoryNode, args)
