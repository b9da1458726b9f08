"""The part-program interface of the trajectory node: topics and services around the job runner.

Wiring only: the job logic is :class:`orthoglide_ros.program.runner.Runner` (pure). The
trajectory node builds one :class:`ProgramInterface` (it owns the planner the runner drives)
and calls :meth:`ProgramInterface.tick` before it samples the planner. Interface (see
docs/interfaces.md, "Part programs"): topics ``program`` (diagnostic_msgs/KeyValue: name, text),
``mdi`` (std_msgs/String), ``program_run_from`` (std_msgs/UInt32); services
``~/program/start``, ``~/program/abort`` (Trigger), ``~/program/single_block``,
``~/program/optional_stop`` (SetBool); the node's ``~/hold``, ``~/resume``, ``~/stop`` act on an
active job; outputs ``program_status`` (DiagnosticStatus) and ``program_path`` (nav_msgs/Path).
"""
from __future__ import annotations

import json
from typing import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import String, UInt32
from std_srvs.srv import SetBool, Trigger

from orthoglide_ros.core.errors import JobError, PlanningError
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import Settings
from orthoglide_ros.motion.planner import Planner
from orthoglide_ros.nodes.common import INPUT_QOS, STATUS_QOS, Level, StatusReporter, SuiteNode
from orthoglide_ros.program.runner import Job, JobState, Runner, RunnerSettings

_PERIOD = 1.0             # s between periodic program_status messages
_RUNNING_PERIOD = 0.2     # s between them while a job runs (line, progress)
_LOCATE_PERIOD = 0.05     # s between the tick's locations of the tool on the program
_LEVELS = {JobState.REFUSED: Level.WARN, JobState.ABORTED: Level.WARN}

Clock = Callable[[], tuple[int, int]]     # (now, at) sample indices


class ProgramInterface:
    """Runner, topics, services and status of part programs on ``node``.

    ``clock`` gives (now, at): the sample index of the planner's clock and the first one a
    command may change. ``prepare`` runs before every command (the node's re-synchronisation);
    ``started`` is called when the runner started a motion from rest (the node's late-start
    check).
    """

    def __init__(self, node: SuiteNode, planner: Planner, machine: MachineDescription,
                 settings: Settings, clock: Clock, prepare: Callable[[], None],
                 started: Callable[[], None]) -> None:
        self._node = node
        self._planner = planner
        self._frame = machine.frame_id
        self._clock = clock
        self._prepare = prepare
        self._started = started
        self._settings = settings     # the node's settings (kept up to date by it)
        self._runner = Runner(planner, RunnerSettings.from_settings(machine, settings))
        self._status = StatusReporter(node, 'program_status',
                                      name=f'{node.get_fully_qualified_name()}/program')
        self._path = node.create_publisher(Path, 'program_path', STATUS_QOS)
        self._job = node.create_publisher(DiagnosticStatus, 'program_job', STATUS_QOS)
        self._reported: tuple | None = None
        self._last_ns = 0
        self._events: tuple | None = None     # the runner's state etc. when last located
        self._located_ns = 0
        node.create_subscription(KeyValue, 'program', self._on_program, INPUT_QOS)
        node.create_subscription(String, 'mdi', self._on_mdi, INPUT_QOS)
        node.create_subscription(UInt32, 'program_run_from', self._on_run_from, INPUT_QOS)
        node.create_service(Trigger, '~/program/start', self._trigger(
            lambda now, at: self._runner.start(self._position(), now, at), 'started'))
        node.create_service(Trigger, '~/program/abort', self._trigger(
            lambda now, at: self._runner.abort(at), 'aborted'))
        node.create_service(SetBool, '~/program/single_block',
                            self._switch(self._runner.set_single_block, 'single block'))
        node.create_service(SetBool, '~/program/optional_stop',
                            self._switch(self._runner.set_optional_stop, 'optional stop'))
        self.publish(force=True)

    # --- what the node asks -------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """A job is running, held or stopped: other motion commands are refused."""
        return self._runner.active

    def configure(self, machine: MachineDescription, settings: Settings) -> None:
        """New parameters: the next program loaded is interpreted and checked with them."""
        self._settings = settings
        self._runner.configure(RunnerSettings.from_settings(machine, settings))

    def hold(self, at: int) -> None:
        self._runner.hold(at)

    def resume(self, now: int, at: int) -> None:
        self._runner.resume(now, at)

    def abort(self, at: int, reason: str = 'aborted') -> None:
        self._runner.abort(at, reason)

    def tick(self) -> None:
        """Advance the job (before the node samples the planner) and report it."""
        if self._runner.active:
            self._run(lambda now, at: self._runner.tick(now, at))
        self.publish()

    def publish(self, force: bool = False) -> None:
        """program_status on every change of state, reason, warning or switches; the line and
        progress periodically (a dense contour changes lines hundreds of times a second).

        Locating the tool on the program (the line, the progress, the notices passed) costs
        a planner state lookup: it is done at most every _LOCATE_PERIOD from the tick unless
        the runner's state, reason, warning or switches changed (a command forces it)."""
        runner = self._runner
        clock_ns = self._node.get_clock().now().nanoseconds
        events = (runner.state, runner.reason, runner.warning, runner.single_block,
                  runner.optional_stop)
        if (not force and events == self._events
                and clock_ns - self._located_ns < _LOCATE_PERIOD * 1e9):
            return
        self._events, self._located_ns = events, clock_ns
        now, _ = self._clock()
        status = runner.status(now)
        key = (status.state, status.file, status.loaded, status.warning, status.reason,
               status.single_block, status.optional_stop)
        period = _RUNNING_PERIOD if status.state == JobState.RUNNING else _PERIOD
        if not force and key == self._reported and clock_ns - self._last_ns < period * 1e9:
            return
        self._reported, self._last_ns = key, clock_ns
        message = status.reason or status.state.value
        values = status.values()
        # The overrides in force: what the checker allows the feed to reach.
        trajectory = self._settings.trajectory
        for name, value in (('feed_override', trajectory.feed_override),
                            ('rapid_override', trajectory.rapid_override)):
            values[name] = f'{value:g}'
        self._status.publish(_LEVELS.get(status.state, Level.OK), message, values)

    # --- inputs -------------------------------------------------------------------------------
    def _on_program(self, msg: KeyValue) -> None:
        def load(now: int, at: int) -> None:
            job = self._runner.load(msg.key or 'program', msg.value, self._position())
            self._publish_path(job)
        self._command('program', load)

    def _on_mdi(self, msg: String) -> None:
        self._command('mdi', lambda now, at: self._runner.mdi(msg.data, self._position(), now, at))

    def _on_run_from(self, msg: UInt32) -> None:
        self._command('program_run_from', lambda now, at: self._runner.start(
            self._position(), now, at, line=int(msg.data)))

    def _command(self, what: str, action: Callable[[int, int], None]) -> None:
        """A topic command: refused with its reason in program_status (and the log)."""
        try:
            self._run(action)
        except JobError as error:
            if self._runner.reason != str(error):      # (a refused load has set its own)
                self._runner.reason = f'{what}: {error}'
            self._node.get_logger().warning(f'refused: {what}: {error}')
        self.publish(force=True)

    def _trigger(self, action: Callable[[int, int], None], done: str
                 ) -> Callable[[Trigger.Request, Trigger.Response], Trigger.Response]:
        def serve(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                self._run(action)
                response.success, response.message = True, done
            except JobError as error:
                response.success, response.message = False, str(error)
            self.publish(force=True)
            return response
        return serve

    def _switch(self, action: Callable[[bool], None], what: str
                ) -> Callable[[SetBool.Request, SetBool.Response], SetBool.Response]:
        def serve(request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
            action(request.data)
            response.success, response.message = True, f'{what} {"on" if request.data else "off"}'
            self.publish(force=True)
            return response
        return serve

    # --- internals ----------------------------------------------------------------------------
    def _run(self, action: Callable[[int, int], None]) -> None:
        """Run a runner call at the node's (now, at); tell the node when a motion starts from
        rest. A planner refusal is a job refusal."""
        self._prepare()
        idle = self._planner.state == 'idle'
        active = self._runner.active
        now, at = self._clock()
        try:
            action(now, at)
        except PlanningError as error:
            raise JobError(str(error)) from None
        finally:
            if idle and self._planner.state != 'idle':
                self._started()
            if not active and self._runner.active:
                self._publish_job(self._runner.job, self._runner.from_line)

    def _position(self) -> np.ndarray:
        position = self._planner.rest_position
        if position is None:
            raise JobError('the machine is moving')
        return position

    def _publish_job(self, job: Job, from_line: int) -> None:
        """program_job: what a recorder stores so that the run can be checked against the
        program (bag/metadata.py): the text and everything it was interpreted with."""
        settings = job.settings
        values = {'name': job.name, 'text': job.program.text,
                  'origin': json.dumps(job.origin.tolist()),
                  'work_offsets': json.dumps(settings.work_offsets.tolist()),
                  'g28_position': json.dumps(settings.g28_position.tolist()),
                  'path_tolerance': repr(settings.path_tolerance), 'from_line': str(from_line)}
        self._job.publish(DiagnosticStatus(
            name=f'{self._node.get_fully_qualified_name()}/program', message=job.name,
            values=[KeyValue(key=key, value=value) for key, value in values.items()]))

    def _publish_path(self, job: Job) -> None:
        msg = Path()
        msg.header.frame_id = self._frame
        msg.header.stamp = self._node.get_clock().now().to_msg()
        for point in job.toolpath():
            pose = PoseStamped()
            pose.header.frame_id = self._frame
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in point)
            pose.pose.orientation.w = 1.0
            msg.poses.append(pose)
        self._path.publish(msg)

