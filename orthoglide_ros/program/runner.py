"""The job runner (pure, no rclpy): a checked part program executed through the planner.

A job is a program interpreted from where the machine is, checked as a whole
(:func:`orthoglide_ros.program.check.check_program`; a program that fails is refused at load)
and cut into planner commands (:func:`orthoglide_ros.program.sequence.sequence`). The runner
issues them one after the other: a :class:`PathRun` is one ``Planner.follow`` (its segments
capped at the programmed feed, a rapid run scaled by the rapid override), a dwell keeps the
machine at rest for its time, M0 (and M1 with the optional-stop switch on) stops at rest until
resume. Consecutive commands follow each other without a gap: the next run is planned as soon
as the previous one's last sample (at rest) has been produced, so the run takes what the
whole-program check's cycle-time estimate says (it times the same calls the same way).

States (:class:`JobState`): idle -> loaded -> running <-> held (feed hold); running -> stopped
(M0, M1, single block; resume continues) -> running; running/held/stopped -> aborted; running
-> done; a failed load -> refused. The caller (the trajectory node) passes two sample indices:
``now`` (the clock) and ``at`` (the first sample a command may change, now + replan delay).

Run from line N (:meth:`Runner.start` with ``line``): the whole program is interpreted, so the
modal state (units, feed, offsets, plane) is the one it has at line N; the machine first
retracts straight up (+z) at rapid to the safe height (the highest z the program reaches, or
where it is if higher), crosses at that height to above the start of line N, goes down to it
(at line N's feed; rapid if line N is a rapid), then runs line N and the rest as programmed.
LinuxCNC (AXIS "Run from here") moves straight from where the tool is to the start of the line,
leaving collisions to the operator; the retract first is the safer choice for a machine tool.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

from orthoglide_ros.core.errors import JobError, PlanningError, ProgramError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.motion.planner import Planner
from orthoglide_ros.program.check import ProgramCheckSettings, check_program
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.sequence import Command, PathRun, sequence
from orthoglide_ros.core.settings import Settings
from orthoglide_ros.program.settings import InterpreterSettings
from orthoglide_ros.program.toolpath import Dwell, Notice, Program, ProgramStop, Source
from orthoglide_ros.safety.rules import check_positions

_AT_END = 1e-6            # m: a run is over when the motion rests this close to its end
_MOVED = 1e-6             # m: the machine moved since the program was loaded: check it again
_APPROACH_STEP = 1e-3     # m between the points of the run-from-line approach that are checked
_LOCATE_WINDOW = 64       # segments ahead searched for where the tool is


class JobState(str, Enum):
    IDLE = 'idle'
    LOADED = 'loaded'
    RUNNING = 'running'
    HELD = 'held'
    STOPPED = 'stopped'
    DONE = 'done'
    ABORTED = 'aborted'
    REFUSED = 'refused'


_ACTIVE = (JobState.RUNNING, JobState.HELD, JobState.STOPPED)


@dataclass(frozen=True)
class RunnerSettings:
    """What a job needs besides its text: the interpreter's and the check's settings."""

    program: InterpreterSettings
    check: ProgramCheckSettings

    @classmethod
    def from_settings(cls, machine: MachineDescription, settings: Settings) -> 'RunnerSettings':
        return cls(InterpreterSettings.from_settings(settings),
                   ProgramCheckSettings.from_settings(machine, settings))


@dataclass(frozen=True)
class Job:
    """A checked program ready to run from ``origin`` (m, where the machine was)."""

    name: str
    program: Program
    commands: tuple[Command, ...]
    times: tuple[float, ...]      # s, each command's planner estimate at override 1
    origin: FloatArray
    warnings: tuple[str, ...]
    settings: InterpreterSettings     # what it was interpreted with (work offsets, G28, tolerance)

    @property
    def estimate(self) -> float:
        """The cycle time, s (M0/M1 waits not counted)."""
        return float(sum(self.times))

    @property
    def safe_height(self) -> float:
        """The highest z the program's toolpath reaches, m."""
        runs = [command for command in self.commands if isinstance(command, PathRun)]
        return max([float(self.origin[2])] + [float(np.max(run.points[:, 2])) for run in runs])

    def toolpath(self) -> FloatArray:
        """Every vertex of every move in order from ``origin``, (n, 3) m (arcs as chords)."""
        points = [self.origin[np.newaxis, :]]
        points += [command.points for command in self.commands if isinstance(command, PathRun)]
        return np.vstack(points)


def prepare(name: str, text: str, position: FloatArray, settings: RunnerSettings) -> Job:
    """Interpret ``text`` from ``position`` (m) and check it; raises ProgramError (unreadable
    or refused, ``name:line: reason``) or JobError (a machine check failed, same form)."""
    position = np.asarray(position, dtype=np.float64).copy()
    program = interpret(text, name, settings.program, start=position)
    report = check_program(program, settings.check, start=position)
    if not report.ok:
        raise JobError(str(report.failure))
    commands = sequence(program, settings.check.sequence)
    return Job(name, program, commands, _command_times(commands, report.cycle_time or 0.0),
               position, report.warnings, settings.program)


def _command_times(commands: tuple[Command, ...], cycle_time: float) -> tuple[float, ...]:
    """Each command's share of the check's cycle time, s: a dwell its seconds, a stop none, a
    run its nominal time (length / programmed speed per segment) scaled so that the runs add
    up to the planner's estimate of them (progress and remaining time only)."""
    nominal = []
    for command in commands:
        if isinstance(command, PathRun):
            lengths = np.linalg.norm(np.diff(np.vstack([command.start, command.points]), axis=0),
                                     axis=1)
            nominal.append(float(np.sum(lengths / command.speeds)))
        else:
            nominal.append(0.0)
    dwell = sum(command.seconds for command in commands if isinstance(command, Dwell))
    runs = sum(nominal)
    scale = max(0.0, cycle_time - dwell) / runs if runs > 0.0 else 0.0
    return tuple(command.seconds if isinstance(command, Dwell) else share * scale
                 for command, share in zip(commands, nominal))


@dataclass(frozen=True)
class _Work:
    """What is left to do: a command (a run from its segment ``first`` on), and the index of
    the job command it is (None for the moves that approach a line to run from)."""

    command: Command
    index: int | None
    first: int = 0


@dataclass(frozen=True)
class JobStatus:
    """What ``program_status`` reports (times s, progress 0..1)."""

    state: JobState
    file: str
    loaded: str
    line: int
    text: str
    progress: float
    elapsed: float
    remaining: float
    estimate: float
    warning: str
    reason: str
    single_block: bool
    optional_stop: bool

    def values(self) -> dict[str, str]:
        """The status as DiagnosticStatus key/values (strings)."""
        return {'state': self.state.value, 'file': self.file, 'loaded': self.loaded,
                'line': str(self.line), 'text': self.text, 'progress': f'{self.progress:.4f}',
                'elapsed': f'{self.elapsed:.3f}', 'remaining': f'{self.remaining:.3f}',
                'estimate': f'{self.estimate:.3f}', 'warning': self.warning,
                'reason': self.reason, 'single_block': str(self.single_block).lower(),
                'optional_stop': str(self.optional_stop).lower()}


class Runner:
    """Runs one job at a time through ``planner`` (see the module docstring).

    Not thread-safe: the node calls it from the executor thread that owns the planner.
    Commands raise JobError with the reason when they cannot be done (nothing changes then).
    """

    def __init__(self, planner: Planner, settings: RunnerSettings) -> None:
        self._planner = planner
        self._settings = settings
        self._dt = settings.check.planner.sample_period
        self.state = JobState.IDLE
        self.single_block = False
        self.optional_stop = False
        self.warning = ''
        self.reason = ''
        self._loaded: Job | None = None
        self._job: Job | None = None          # the job running, or the last one run
        self._pending: deque[_Work] = deque()
        self._current: _Work | None = None
        self._issued = (0, 0)                 # segments [first, end) of the run being followed
        self._segment = 0                     # the segment the tool is on
        self._lengths = np.zeros(1)           # cumulative segment lengths of the current run
        self._dwell_end: int | None = None    # sample index a dwell ends at
        self._dwell_left = 0                  # samples of a dwell left while held
        self._stopping: str | None = None     # stop (M0, M1, single block) once at rest
        self._quiet = 0                       # sample from which the job's motion is at rest
        self._started: int | None = None      # sample index the job started at
        self._ended: int | None = None
        self._done = 0.0                      # s of the estimate done by finished commands
        self._notices: deque[Notice] = deque()
        self._source: Source | None = None
        self._from_line = 0

    # --- what is reported ---------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Is a job running, held or stopped (other motion commands are refused then)?"""
        return self.state in _ACTIVE

    @property
    def loaded(self) -> Job | None:
        return self._loaded

    @property
    def job(self) -> Job | None:
        """The job running (or the last one run)."""
        return self._job

    @property
    def from_line(self) -> int:
        """The line the job was started from (0: the beginning)."""
        return self._from_line

    def status(self, now: int) -> JobStatus:
        """The status at sample ``now`` (locates the tool on the current run)."""
        job = self._job if self._job is not None else self._loaded
        done = self._locate(now)
        total = job.estimate if job is not None else 0.0
        if self.state == JobState.DONE:
            done = total
        end = now if self._ended is None else self._ended
        source = self._source
        return JobStatus(
            state=self.state, file='' if job is None else job.name,
            loaded='' if self._loaded is None else self._loaded.name,
            line=0 if source is None else source.line, text='' if source is None else source.text,
            progress=min(1.0, done / total) if total > 0.0 else float(self.state == JobState.DONE),
            elapsed=0.0 if self._started is None else max(0, end - self._started) * self._dt,
            remaining=max(0.0, total - done), estimate=total, warning=self.warning,
            reason=self.reason, single_block=self.single_block, optional_stop=self.optional_stop)

    # --- commands -----------------------------------------------------------------------------
    def configure(self, settings: RunnerSettings) -> None:
        """New settings for the programs loaded from now on (the sample period stays)."""
        self._settings = settings

    def load(self, name: str, text: str, position: FloatArray) -> Job:
        """Interpret and check a program from ``position`` (m); it becomes the loaded program.
        A program that fails is refused (state refused, nothing loaded) and the error raised."""
        self._require_inactive('load a program')
        try:
            job = prepare(name or 'program', text, position, self._settings)
        except (JobError, PlanningError, ProgramError) as error:
            self._refuse(str(error))
            raise JobError(str(error)) from None
        self._loaded, self._job = job, None
        self.state, self.reason = JobState.LOADED, ''
        self.warning = job.warnings[-1] if job.warnings else ''
        self._source, self._started, self._ended = None, None, None
        return job

    def mdi(self, text: str, position: FloatArray, now: int, at: int) -> None:
        """Run one block of G-code at once (checked as a program named ``mdi``)."""
        self._require_inactive('run MDI')
        try:
            job = prepare('mdi', text, position, self._settings)
        except (JobError, PlanningError, ProgramError) as error:
            raise JobError(str(error)) from None
        self._begin(job, deque(_Work(command, index) for index, command in enumerate(job.commands)),
                    0.0, now, at)

    def start(self, position: FloatArray, now: int, at: int, line: int = 0) -> None:
        """Start the loaded program (from ``line`` when > 1: see the module docstring)."""
        self._require_inactive('start')
        if self._loaded is None:
            raise JobError('no program loaded')
        job = self._loaded
        position = np.asarray(position, dtype=np.float64)
        if np.linalg.norm(position - job.origin) > _MOVED:
            # The machine moved since the program was loaded: its first move starts elsewhere.
            job = self.load(job.name, job.program.text, position)
        if line > 1:
            work, done = self._work_from_line(job, line, position)
        else:
            work, done = deque(_Work(c, i) for i, c in enumerate(job.commands)), 0.0
        self._begin(job, work, done, now, at)
        self._from_line = max(line, 0)

    def hold(self, at: int) -> None:
        """Feed hold: decelerate to rest on the path (a dwell's clock pauses)."""
        if self.state != JobState.RUNNING:
            raise JobError(f'not running ({self.state.value})')
        if self._dwell_end is not None:
            self._dwell_left = max(0, self._dwell_end - at)
        elif self._planner.state == 'moving':
            self._planner.hold(at)
        self.state, self.reason = JobState.HELD, 'feed hold'

    def resume(self, now: int, at: int) -> None:
        """Continue after a feed hold, an M0/M1 or a single-block stop."""
        if self.state not in (JobState.HELD, JobState.STOPPED):
            raise JobError(f'nothing to resume ({self.state.value})')
        if self.state == JobState.HELD:
            if self._planner.state == 'holding':
                self._planner.resume(at)
            if self._dwell_end is not None:
                self._dwell_end = at + self._dwell_left
        self.state, self.reason = JobState.RUNNING, ''
        self.tick(now, at)

    def abort(self, at: int, reason: str = 'aborted') -> None:
        """Stop the job: a jerk-limited stop on the path, the rest dropped."""
        if not self.active:
            raise JobError(f'no job to abort ({self.state.value})')
        self._planner.stop(at)
        self._finish(JobState.ABORTED, reason, at)

    def set_single_block(self, on: bool) -> None:
        self.single_block = bool(on)

    def set_optional_stop(self, on: bool) -> None:
        self.optional_stop = bool(on)

    # --- the clock ----------------------------------------------------------------------------
    def tick(self, now: int, at: int) -> None:
        """Advance the job: a run over (its last sample at rest produced) starts the next
        command, a dwell over too; called before the planner is sampled."""
        if self.state != JobState.RUNNING:
            return
        planner = self._planner
        if planner.fault:
            self._finish(JobState.ABORTED, planner.fault, now)
            return
        while self.state == JobState.RUNNING:
            if self._current is None and (self._stopping or not self._pending):
                # A stop or the end is reported once the motion is over (its last sample due).
                if planner.state != 'idle':
                    return
                if self._stopping:
                    self.state, self.reason, self._stopping = JobState.STOPPED, self._stopping, None
                else:
                    self._finish(JobState.DONE, '', max(self._quiet, self._started or 0))
                return
            if self._current is None:
                self._current = self._pending.popleft()
                try:
                    self._issue(self._current, now, at)
                except (PlanningError, JobError) as error:
                    self._planner.stop(at)
                    self._finish(JobState.ABORTED, f'{self._source}: {error}', now)
                    return
                continue
            if not self._step_done(now, at):
                return
            self._complete(now)

    # --- internals ----------------------------------------------------------------------------
    def _require_inactive(self, what: str) -> None:
        if self.active:
            raise JobError(f'cannot {what}: a job is {self.state.value}')
        if self._planner.state != 'idle':
            raise JobError(f'cannot {what}: the machine is moving')

    def _refuse(self, reason: str) -> None:
        self._loaded, self._job = None, None
        self.state, self.reason = JobState.REFUSED, reason
        self._source, self._started, self._ended = None, None, None

    def _begin(self, job: Job, work: deque[_Work], done: float, now: int, at: int) -> None:
        self._job, self._pending, self._current = job, work, None
        self._from_line = 0
        self._done, self._started, self._ended = done, at, None
        self._dwell_end = self._stopping = None
        self._quiet = at
        self._notices = deque(job.program.notices)
        self._source = None
        self.state, self.reason = JobState.RUNNING, ''
        self.tick(now, at)

    def _finish(self, state: JobState, reason: str, index: int) -> None:
        self.state, self.reason = state, reason
        self._pending.clear()
        self._current, self._dwell_end, self._stopping = None, None, None
        self._ended = index
        if state == JobState.DONE and self._job is not None and self._job.program.end is not None:
            self._source = self._job.program.end

    def _rest_index(self, now: int) -> int:
        """The sample at which the motion produced so far rests (or ``now`` when idle)."""
        return self._planner.next_index - 1 if self._planner.state == 'moving' else now

    def _next_at(self, at: int) -> int:
        """Where the next motion may begin: right after the last sample produced when the stream
        has ended at rest but is not yet over (no gap, as the estimate), never before ``at``
        (the node's replan delay: the time planning and the hops downstream may take)."""
        return max(self._planner.next_index, at) if self._planner.state == 'moving' else at

    def _issue(self, work: _Work, now: int, at: int) -> None:
        command = work.command
        if isinstance(command, PathRun):
            self._follow(command, work.first, self._next_at(at))
        elif isinstance(command, Dwell):
            self._source = command.source
            self._dwell_end = self._rest_index(now) + int(round(command.seconds / self._dt))
        elif isinstance(command, ProgramStop):
            self._source = command.source
            if command.optional and not self.optional_stop:
                self.warning = f'{command.source}: M1 skipped (optional stop off)'
            else:
                self._stopping = 'M1' if command.optional else 'M0'

    def _follow(self, run: PathRun, first: int, at: int) -> None:
        """Follow the run from segment ``first``: to its end, or to the end of that segment's
        block in single-block mode."""
        expected = run.start if first == 0 else run.points[first - 1]
        rest = self._planner.rest_position
        if rest is not None and np.linalg.norm(rest - expected) > _AT_END:
            # Moved since the job left it there (re-synchronised to where the machine is).
            raise JobError(f'the machine is at {", ".join(f"{v:.6f}" for v in rest)} m, not where '
                           f'the program left it ({", ".join(f"{v:.6f}" for v in expected)} m)')
        end = len(run.points)
        if self.single_block:
            line = run.sources[first].line
            end = first + 1
            while end < len(run.points) and run.sources[end].line == line:
                end += 1
        self._planner.follow(run.points[first:end], at, speeds=run.speeds[first:end],
                             rapid=run.rapid, tolerance=run.tolerance)
        self._issued = (first, end)
        self._segment = first
        vertices = np.vstack([run.start[np.newaxis, :], run.points])
        self._lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(vertices, axis=0),
                                                                         axis=1))])
        self._source = run.sources[first]

    def _step_done(self, now: int, at: int) -> bool:
        """Is the current command over (a run at rest at its end, a dwell's time up)?"""
        command = self._current.command
        if isinstance(command, ProgramStop):
            return True         # consumed: a stop it asks for waits for rest (_stopping)
        if isinstance(command, Dwell):
            return at >= self._dwell_end
        planner = self._planner
        rest = planner.rest_position
        if planner.state == 'holding' or rest is None:
            return False
        end = command.points[self._issued[1] - 1]
        if np.linalg.norm(rest - end) > _AT_END:
            self._locate(now)          # the block where the tool stopped
            self._finish(JobState.ABORTED, f'{self._source}: the motion stopped before the end '
                         f'of the block (at {", ".join(f"{v:.6f}" for v in rest)} m)', now)
            return False
        return True

    def _complete(self, now: int) -> None:
        """The current command (or its part up to a single-block stop) is over."""
        work = self._current
        self._current = None
        command = work.command
        if isinstance(command, Dwell):
            # Over once ``at`` reaches its end: the next motion starts then (within a tick).
            self._quiet, self._dwell_end = self._dwell_end, None
        elif isinstance(command, PathRun):
            self._quiet = self._rest_index(now)
        if isinstance(command, PathRun) and self._issued[1] < len(command.points):
            self._pending.appendleft(replace(work, first=self._issued[1]))
        elif work.index is not None:
            self._done += self._job.times[work.index]
        if self.single_block and not isinstance(command, ProgramStop):
            self._stopping = self._stopping or 'single block'

    def _locate(self, now: int) -> float:
        """Estimated seconds of the job done at ``now``; updates the current block (source) and
        the warnings of notices passed."""
        work = self._current
        done = self._done
        if work is not None and isinstance(work.command, PathRun) and self.active:
            run = work.command
            first, end = self._issued
            position = self._planner.position_at(now)
            vertices = np.vstack([run.start[np.newaxis, :], run.points])
            window = np.arange(max(self._segment, first), min(end, self._segment + _LOCATE_WINDOW))
            if window.size:
                a, b = vertices[window], vertices[window + 1]
                span = b - a
                squared = np.maximum(np.einsum('ij,ij->i', span, span), 1e-30)
                fraction = np.clip(np.einsum('ij,ij->i', position - a, span) / squared, 0.0, 1.0)
                distance = np.linalg.norm(a + fraction[:, np.newaxis] * span - position, axis=1)
                best = int(np.argmin(distance))
                self._segment = int(window[best])
                along = self._lengths[self._segment] + fraction[best] * math.sqrt(squared[best])
                if work.index is not None and self._lengths[-1] > 0.0:
                    done += self._job.times[work.index] * along / self._lengths[-1]
                self._source = run.sources[self._segment]
        elif work is not None and isinstance(work.command, Dwell) and self._dwell_end is not None:
            left = (self._dwell_left if self.state == JobState.HELD
                    else max(0, self._dwell_end - now)) * self._dt
            done += max(0.0, work.command.seconds - left)
        if self._source is not None:
            while self._notices and self._notices[0].source.line <= self._source.line:
                notice = self._notices.popleft()
                self.warning = f'{notice.source}: {notice.message}'
        return done

    def _work_from_line(self, job: Job, line: int, position: FloatArray
                        ) -> tuple[deque[_Work], float]:
        """The work to run the job from ``line``: the approach, then the rest; and the seconds
        of the estimate skipped."""
        for index, command in enumerate(job.commands):
            if isinstance(command, PathRun):
                first = next((i for i, source in enumerate(command.sources) if source.line >= line),
                             None)
                if first is None:
                    continue
                target = command.start if first == 0 else command.points[first - 1]
                skipped = sum(job.times[:index])
                if first > 0:
                    lengths = np.linalg.norm(np.diff(np.vstack([command.start, command.points]),
                                                     axis=0), axis=1)
                    skipped += job.times[index] * lengths[:first].sum() / lengths.sum()
                approach = self._approach(job, position, target, command, first)
                return deque(approach + [_Work(command, index, first)]
                             + [_Work(c, i) for i, c in enumerate(job.commands) if i > index]), skipped
            if command.source.line >= line:
                # A dwell or stop first: go to where the previous motion ended.
                target = next((c.end for c in reversed(job.commands[:index])
                               if isinstance(c, PathRun)), job.origin)
                approach = self._approach(job, position, target, None, 0)
                return deque(approach + [_Work(c, i) for i, c in enumerate(job.commands)
                                         if i >= index]), sum(job.times[:index])
        raise JobError(f'{job.name}: no block at or after line {line}')

    def _approach(self, job: Job, position: FloatArray, target: FloatArray,
                  run: PathRun | None, first: int) -> list[_Work]:
        """Up to the safe height, across, down to ``target`` (see the module docstring); every
        point checked against the guard rules first (JobError: nothing moves)."""
        height = max(job.safe_height, float(position[2]))
        up = np.array([position[0], position[1], height])
        over = np.array([target[0], target[1], height])
        source = Source(job.name, 0, 'approach') if run is None else run.sources[first]
        rapid_speed = self._settings.check.sequence.rapid_speed
        path = [position, up, over, target]
        dense = np.vstack([a + np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / _APPROACH_STEP) + 2)
                                           )[:, np.newaxis] * (b - a) for a, b in zip(path, path[1:])])
        verdict = check_positions(self._settings.check.machine, self._settings.check.guard, dense)
        if not verdict.ok:
            raise JobError(f'{source}: the approach to line {source.line} would leave the allowed '
                           f'region: {verdict.reason}')
        tolerance = self._settings.check.sequence.path_tolerance

        def run_of(start: FloatArray, points: list[FloatArray], speed: float, rapid: bool) -> PathRun:
            return PathRun(start, np.array(points), np.full(len(points), speed),
                           (source,) * len(points), tolerance, rapid, True)
        # Three runs, each to rest: no corner of the approach is blended.
        down_rapid = run is None or run.rapid
        speed = rapid_speed if down_rapid else float(run.speeds[first])
        return [_Work(run_of(position, [up], rapid_speed, True), None),
                _Work(run_of(up, [over], rapid_speed, True), None),
                _Work(run_of(over, [target], speed, down_rapid), None)]
