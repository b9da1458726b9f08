"""Checks of a recorded part-program run against its program (pure).

The bag holds every job the trajectory node ran (``orthoglide_program`` metadata records,
:mod:`orthoglide_ros.bag.metadata`: the text, the machine position it started from and the
work offsets it was interpreted with) and ``program_status`` (when each job ran, where it
stopped, the overrides in force). The program is interpreted again exactly as the runner did
and cut into the same planner commands (:mod:`orthoglide_ros.program.sequence`); then, over
the job's samples:

- path: every commanded sample (cartesian_reference) within the path tolerance of the
  programmed toolpath (its nearest segment; arcs as chords within 1 um); every measured tool
  point (FK of joint_states) within the path tolerance plus check.max_contour_error;
- feed: on feed moves (G1/G2/G3) the commanded speed never above F x the highest feed
  override of the job (and the machine's feed limit), rapids within the machine's feed limit x
  the rapid override; the worst ratio says how close the run came to the programmed feed;
- dwell: the reference rests at each G4's point for at least its time;
- stops: every M0 (and every M1 the job stopped at) was a stop at rest until resumed.

Each failure names the worst line (``file:line``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from orthoglide_ros.analysis.result import CheckResult
from orthoglide_ros.analysis.run_data import RunData, Stream
from orthoglide_ros.core.errors import OrthoglideError
from orthoglide_ros.core.kinematics import FloatArray, forward_kinematics
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.sequence import PathRun, SequenceSettings, sequence
from orthoglide_ros.program.settings import InterpreterSettings
from orthoglide_ros.program.toolpath import Dwell, Program, ProgramStop, Source

_ACTIVE = ('running', 'held', 'stopped')
_ENDED = ('done', 'aborted')
_WINDOW = 64             # segments ahead a sample is matched among
_REST = 1e-12            # m/s: a sample at rest
_DWELL_SLACK = 2e-3      # s a dwell may come short (sample grid, the last tick)
_STOP_SETTLE = 0.5       # s after an M0 status before the reference must be at rest (lead)


@dataclass
class JobRun:
    """One job of the bag: its record, its program, when it ran (log times, ns)."""

    name: str
    program: Program
    runs: list[PathRun]
    dwells: list[tuple[Dwell, FloatArray]]        # each G4 and the point it dwells at
    stops: list[ProgramStop]
    from_line: int
    start_ns: int
    end_ns: int
    feed_override: float = 1.0
    rapid_override: float = 1.0
    stopped: list[tuple[int, int, int]] = field(default_factory=list)   # (line, from, to) ns


def job_intervals(run: RunData) -> list[tuple[int, int]]:
    """(first, last) log times (ns) of every job in program_status: running until done or
    aborted (the end of the bag when neither came)."""
    intervals, start = [], None
    for log_time, topic, status in run.statuses:
        if topic != 'program_status':
            continue
        state = status.values.get('state', '')
        if start is None and state in _ACTIVE:
            start = log_time
        elif start is not None and state in _ENDED + ('refused', 'loaded', 'idle'):
            intervals.append((start, log_time))
            start = None
    if start is not None:
        intervals.append((start, run.t0 + int(run.duration * 1e9)))
    return intervals


def _job_runs(run: RunData) -> list[JobRun]:
    """The bag's jobs with their programs interpreted as the runner did."""
    jobs = []
    sequence_settings = SequenceSettings.from_settings(run.settings)
    for record, (start, end) in zip(run.programs, job_intervals(run)):
        settings = InterpreterSettings(np.array(json.loads(record['work_offsets']), dtype=np.float64),
                                   np.array(json.loads(record['g28_position']), dtype=np.float64),
                                   float(record['path_tolerance']))
        origin = np.array(json.loads(record['origin']), dtype=np.float64)
        program = interpret(record['text'], record['name'], settings, start=origin)
        commands = sequence(program, SequenceSettings(
            sequence_settings.rapid_speed, settings.path_tolerance, sequence_settings.max_points))
        runs = [command for command in commands if isinstance(command, PathRun)]
        dwells, last = [], origin
        for command in commands:
            if isinstance(command, PathRun):
                last = command.end
            elif isinstance(command, Dwell):
                dwells.append((command, last))
        job = JobRun(record['name'], program, runs, dwells,
                     [c for c in commands if isinstance(c, ProgramStop)],
                     int(record.get('from_line', '0')), start, end)
        _read_statuses(run, job)
        jobs.append(job)
    return jobs


def _read_statuses(run: RunData, job: JobRun) -> None:
    """The overrides in force and the stops of ``job`` from its program_status messages."""
    stop: tuple[int, int] | None = None
    for log_time, topic, status in run.statuses:
        if topic != 'program_status' or not job.start_ns <= log_time <= job.end_ns:
            continue
        values = status.values
        job.feed_override = max(job.feed_override, float(values.get('feed_override', 1.0)))
        job.rapid_override = max(job.rapid_override, float(values.get('rapid_override', 1.0)))
        state = values.get('state')
        if state == 'stopped' and values.get('reason') in ('M0', 'M1') and stop is None:
            stop = (int(values.get('line', '0')), log_time)
        elif state != 'stopped' and stop is not None:
            job.stopped.append((stop[0], stop[1], log_time))
            stop = None
    if stop is not None:
        job.stopped.append((stop[0], stop[1], job.end_ns))


def _segments(job: JobRun, rapid_limit: float, feed_limit: float
              ) -> tuple[FloatArray, FloatArray, np.ndarray, np.ndarray, list[Source], float]:
    """Programmed segments (starts, ends), each one's speed limit, rapid flag and block; the
    largest path tolerance."""
    starts, ends, speeds, rapid, sources = [], [], [], [], []
    for path in job.runs:
        vertices = np.vstack([path.start, path.points])
        starts.append(vertices[:-1])
        ends.append(vertices[1:])
        limit = rapid_limit if path.rapid else feed_limit
        speeds.append(np.minimum(path.speeds * (1.0 if path.rapid else job.feed_override), limit))
        rapid.append(np.full(len(path.points), path.rapid))
        sources.extend(path.sources)
    tolerance = max((path.tolerance for path in job.runs), default=0.0)
    return (np.concatenate(starts), np.concatenate(ends), np.concatenate(speeds),
            np.concatenate(rapid), sources, tolerance)


def _nearest(points: FloatArray, starts: FloatArray, ends: FloatArray) -> tuple[np.ndarray, np.ndarray]:
    """The segment each point (in time order) is on and the distance to it (m).

    Along the program: each point is matched among the segments from the previous point's on
    (the next _WINDOW), so that a move retracing an earlier one (a retract up the plunge) is
    matched to itself, not to the earlier move; the nearest in the window wins (the first of
    equals)."""
    direction = ends - starts
    length2 = np.maximum(np.einsum('ij,ij->i', direction, direction), 1e-30)
    index, distance = np.zeros(len(points), np.intp), np.zeros(len(points))
    current = 0
    for number, point in enumerate(points):
        window = slice(current, min(len(starts), current + _WINDOW))
        fraction = np.clip(np.einsum('ij,ij->i', point - starts[window], direction[window])
                           / length2[window], 0.0, 1.0)
        gaps = np.linalg.norm(point - (starts[window] + fraction[:, np.newaxis]
                                       * direction[window]), axis=1)
        best = int(np.argmin(gaps))
        current += best
        index[number], distance[number] = current, gaps[best]
    return index, distance


def _job_samples(stream: Stream, job: JobRun) -> np.ndarray:
    """Indices of the reference samples of ``job``: from its start to its end, and after the
    end up to the first sample at rest (the last samples are produced ahead of the status)."""
    times = stream.times
    inside = np.flatnonzero((times >= job.start_ns) & (times <= job.end_ns))
    after = np.flatnonzero(times > job.end_ns)
    if after.size:
        speed = np.linalg.norm(stream.velocities[after], axis=1)
        resting = np.flatnonzero(speed <= _REST)
        last = after[resting[0]] if resting.size else after[-1]
        inside = np.concatenate([inside, np.arange(after[0], last + 1)])
    return inside


def program_checks(run: RunData) -> list[CheckResult]:
    """The checks of the module docstring for every job of the bag (none without jobs)."""
    if not run.programs:
        return []
    try:
        jobs = _job_runs(run)
    except (OrthoglideError, KeyError, ValueError) as error:
        return [CheckResult('program', False, f'the bag\'s program record cannot be used: {error}')]
    stream = run.streams.get('cartesian_reference')
    results = []
    for number, job in enumerate(jobs, 1):
        label = f'program {job.name}' + (f' (job {number})' if len(jobs) > 1 else '')
        if stream is None or len(stream) == 0 or not job.runs:
            results.append(CheckResult(label, None, 'no commanded motion of the job'))
            continue
        results += _path_and_feed(run, job, stream, label)
        results.append(_dwell_check(job, stream, label))
        results.append(_stop_check(job, stream, label))
    return results


def _where(run: RunData, source: Source, ns: int) -> str:
    return f'at {source} ({source.text.strip()}), t={run.seconds(ns):.3f} s'


def _path_and_feed(run: RunData, job: JobRun, stream: Stream, label: str) -> list[CheckResult]:
    if job.from_line > 1:
        return [CheckResult(f'{label}: path', None, f'run from line {job.from_line}: the approach '
                            '(retract, cross, down) is not in the program; path and feed not checked')]
    machine = run.machine
    starts, ends, speeds, rapid, sources, tolerance = _segments(
        job, machine.max_feed_velocity * job.rapid_override, machine.max_feed_velocity)
    samples = _job_samples(stream, job)
    checks = []
    if samples.size == 0:
        return [CheckResult(f'{label}: path', None, 'no commanded sample during the job')]
    points, times = stream.positions[samples], stream.times[samples]
    nearest, distance = _nearest(points, starts, ends)
    worst = int(np.argmax(distance))
    over = int(np.sum(distance > tolerance + 1e-9))
    checks.append(CheckResult(
        f'{label}: commanded path', over == 0,
        f'worst {distance[worst] * 1e3:.4g} mm from the programmed toolpath '
        f'{_where(run, sources[nearest[worst]], int(times[worst]))}; tolerance '
        f'{tolerance * 1e3:.3g} mm, {len(samples)} samples', distance[worst] * 1e3, tolerance * 1e3,
        'mm', float(run.seconds(int(times[worst]))), over))
    checks.append(_measured_check(run, job, starts, ends, sources, tolerance, label))
    ratio = np.linalg.norm(stream.velocities[samples], axis=1) / speeds[nearest]
    slack = 1.0 + run.settings.check.limit_tolerance
    feed = ~rapid[nearest]
    worst = int(np.argmax(np.where(feed, ratio, -1.0))) if feed.any() else int(np.argmax(ratio))
    over = int(np.sum(ratio > slack))
    overridden = f' x feed override {job.feed_override:g}' if job.feed_override != 1.0 else ''
    checks.append(CheckResult(
        f'{label}: programmed feed', over == 0,
        f'feed moves reach at most {ratio[worst] * 100:.4g} % of F{overridden} '
        f'{_where(run, sources[nearest[worst]], int(times[worst]))}'
        + (f'; {over} samples above F' if over else ''), ratio[worst] * 100, slack * 100, '%',
        float(run.seconds(int(times[worst]))), over))
    return checks


def _measured_check(run: RunData, job: JobRun, starts: FloatArray, ends: FloatArray,
                    sources: list[Source], tolerance: float, label: str) -> CheckResult:
    name = f'{label}: measured path'
    measured = run.measured
    if measured is None or len(measured.times) == 0:
        return CheckResult(name, None, 'no joint_states')
    keep = (measured.times >= job.start_ns) & (measured.times <= job.end_ns)
    if not keep.any():
        return CheckResult(name, None, 'no joint_states during the job')
    times = measured.times[keep]
    points = forward_kinematics(measured.positions[keep], run.machine.leg_length)
    nearest, distance = _nearest(points, starts, ends)
    limit = tolerance + run.settings.check.max_contour_error
    worst = int(np.argmax(distance))
    over = int(np.sum(distance > limit))
    return CheckResult(name, over == 0, f'worst {distance[worst] * 1e3:.4g} mm from the programmed '
                  f'toolpath {_where(run, sources[nearest[worst]], int(times[worst]))}; allowed '
                  f'{limit * 1e3:.3g} mm (path tolerance + check.max_contour_error)',
                  distance[worst] * 1e3, limit * 1e3, 'mm', float(run.seconds(int(times[worst]))), over)


def _dwell_check(job: JobRun, stream: Stream, label: str) -> CheckResult:
    name = f'{label}: dwell'
    if not job.dwells:
        return CheckResult(name, None, 'no G4 in the program')
    samples = _job_samples(stream, job)
    times, points = stream.times[samples], stream.positions[samples]
    speed = np.linalg.norm(stream.velocities[samples], axis=1)
    # Time from each sample to the next (the stream pauses at rest between motions).
    following = np.append(np.diff(times), max(0, job.end_ns - times[-1])) * 1e-9
    short = []
    worst, worst_source = np.inf, job.dwells[0][0].source
    for dwell, point in job.dwells:
        at_point = (speed <= _REST) & (np.linalg.norm(points - point, axis=1) <= 1e-9)
        rested = float(np.max(following[at_point])) if at_point.any() else 0.0
        if rested / dwell.seconds < worst:
            worst, worst_source = rested / dwell.seconds, dwell.source
        if rested < dwell.seconds - _DWELL_SLACK:
            short.append(f'{dwell.source}: {rested:.3f} s of {dwell.seconds:g} s')
    if short:
        return CheckResult(name, False, f'{len(short)} dwells too short: ' + '; '.join(short[:3]),
                      worst * 100, 100.0, '%', None, len(short))
    return CheckResult(name, True, f'{len(job.dwells)} dwells at rest for their time (shortest '
                  f'{worst * 100:.4g} % of the programmed time, {worst_source})', worst * 100, 100.0, '%')


def _stop_check(job: JobRun, stream: Stream, label: str) -> CheckResult:
    name = f'{label}: M0/M1'
    mandatory = [stop for stop in job.stops if not stop.optional]
    if not job.stops:
        return CheckResult(name, None, 'no M0/M1 in the program')
    stopped_lines = {line for line, _, _ in job.stopped}
    missed = [stop for stop in mandatory if stop.source.line not in stopped_lines]
    moving = []
    for line, first, last in job.stopped:
        inside = (stream.times >= first + int(_STOP_SETTLE * 1e9)) & (stream.times <= last)
        if np.any(np.linalg.norm(stream.velocities[inside], axis=1) > _REST):
            moving.append(line)
    if missed or moving:
        problems = [f'{stop.source}: no stop' for stop in missed]
        problems += [f'{job.name}:{line}: moved while stopped' for line in moving]
        return CheckResult(name, False, '; '.join(problems[:3]), None, None, '', None,
                      len(missed) + len(moving))
    return CheckResult(name, True, f'{len(job.stopped)} program stops at rest until resumed '
                  f'({len(job.stops) - len(mandatory)} M1 in the program)')
