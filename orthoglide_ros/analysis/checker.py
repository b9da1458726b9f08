"""The offline run checker (pure): verifies a recorded run against its machine description.

Every check yields a :class:`CheckResult`: passed / failed / not checked (no data), the worst
value with its limit and unit, *when* (s from the start of the bag) and how many samples broke
the limit. The limits are the bag's own (machine.*, limits.*, guard.*, check.*; see
docs/bags.md for each check's method):

- bag: complete (not truncated), every message decodes;
- commands (joint_command, else joint_reference): actuator range (the IK range of the workspace
  cube), velocity, acceleration and finite-difference jerk per axis; Cartesian reference: feed
  speed, acceleration, jerk;
- guard rules along the commanded path (cartesian_reference) and the measured path (FK of
  joint_states): workspace cube, psi bounds (seed §3.3, eq. 8), kappa, serial and parallel
  singularity margins (eq. 3, 5-6);
- tracking: following error (command interpolated at the joint_states stamps minus measured),
  contour error (distance of the measured tool point from the reference path);
- geometry: straightness of every rest-to-rest motion of the Cartesian reference;
- timing: joint_states gaps and rate, late chunks, gaps mid-motion in the command streams,
  latency from a setpoint or path to the first commanded motion;
- faults: every status at level ERROR; status changes and speed_scale changes are listed as
  events;
- part programs: a run of a recorded job against its program (analysis/program_checks.py).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Callable

import numpy as np

from orthoglide_ros.core.errors import KinematicsError
from orthoglide_ros.core.geometry import segment_distance
from orthoglide_ros.core.kinematics import FloatArray, conditioning, forward_kinematics
from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.analysis.program_checks import job_intervals, program_checks
from orthoglide_ros.analysis.result import CheckResult
from orthoglide_ros.analysis.run_data import RunData, Stream

_CONTIGUOUS = 1.5          # a step longer than this many sample periods is a gap
_CONTOUR_WINDOW = 20       # reference segments either side of the time-aligned one
_CONTOUR_BLOCK = 20_000    # measured points per vectorized block
_LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


@dataclass
class Event:
    """A status change or a guard speed-scale change at ``time`` (s from the start)."""

    time: float
    source: str
    level: str
    message: str
    state: str = ''
    reason: str = ''


@dataclass
class CheckReport:
    run: RunData
    checks: list[CheckResult]
    events: list[Event]

    @property
    def passed(self) -> bool:
        return all(check.passed is not False for check in self.checks)

    @property
    def failures(self) -> list[CheckResult]:
        return [check for check in self.checks if check.passed is False]

    def to_json(self) -> dict[str, Any]:
        run = self.run
        return {
            'bag': run.path,
            'passed': self.passed,
            'complete': not run.truncated,
            'truncation': run.truncation,
            'duration': run.duration,
            'machine_source': run.machine_source,
            'topics': [{'topic': t.topic, 'type': t.type_name, 'count': t.count, 'rate': t.rate}
                       for t in run.topics],
            'checks': [dict(asdict(check), status=check.status) for check in self.checks],
            'events': [asdict(event) for event in self.events],
        }

    def table(self) -> str:
        """The summary a user reads: topics with rates, one line per check, failures last."""
        run = self.run
        lines = [f'bag      {run.path}', f'duration {run.duration:.3f} s'
                 + (f'  ** {run.truncation} **' if run.truncated else ''),
                 f'machine  from {run.machine_source}: {run.machine.workspace.summary()}', '']
        width = max([len(t.topic) for t in run.topics] + [5])
        lines.append(f'{"topic":<{width}}  {"messages":>9}  {"rate Hz":>8}  type')
        lines += [f'{t.topic:<{width}}  {t.count:>9}  {t.rate:>8.1f}  {t.type_name}' for t in run.topics]
        lines.append('')
        width = max(len(check.name) for check in self.checks)
        lines += [f'{check.status:<4}  {check.name:<{width}}  {check.detail}' for check in self.checks]
        if self.events:
            lines += ['', f'events ({len(self.events)}):']
            lines += [f'  {e.time:10.3f} s  {e.source}  {e.level}  {e.message}'
                      + (f'  state={e.state}' if e.state else '') + (f'  reason={e.reason}' if e.reason else '')
                      for e in self.events]
        failures = self.failures
        lines += ['', 'result: ' + ('PASS' if not failures else
                                    f'FAIL ({len(failures)}: {", ".join(f.name for f in failures)})')]
        return '\n'.join(lines)


def _verdict(name: str, times: np.ndarray, margin: np.ndarray, values: np.ndarray,
             limits: np.ndarray | float, unit: str, label: Callable[[int], str] = lambda i: '',
             lower: Callable[[int], bool] = lambda i: False) -> CheckResult:
    """A check from per-sample margins (> 0: limit broken; larger: worse) and the shown values."""
    if margin.size == 0:
        return CheckResult(name, None, 'no data')
    limits = np.broadcast_to(np.asarray(limits, dtype=np.float64), margin.shape)
    worst = int(np.argmax(margin))
    broken = margin > 0.0
    count = int(np.count_nonzero(broken))
    value, limit = float(values[worst]), float(limits[worst])
    what = label(worst)
    what = f'{what} ' if what else ''
    is_lower = lower(worst)
    u = f' {unit}' if unit else ''
    if count:
        first = int(np.argmax(broken))
        detail = (f'{what}{value:.6g}{u} {"<" if is_lower else ">"} {limit:.6g}{u} at '
                  f't={times[worst]:.3f} s (by {abs(value - limit):.3g}{u}); {count} samples, '
                  f'first at t={times[first]:.3f} s')
        return CheckResult(name, False, detail, value, limit, unit, float(times[first]), count)
    share = f' ({value / limit * 100:.0f} % of the limit)' if limit and not is_lower and unit else ''
    detail = f'worst {what}{value:.6g}{u} vs {limit:.6g}{u}{share} at t={times[worst]:.3f} s'
    return CheckResult(name, True, detail, value, limit, unit, float(times[worst]), 0)


def _upper(name: str, times: np.ndarray, values: np.ndarray, limits: np.ndarray | float,
           tolerance: float, unit: str, axes: tuple[str, ...] = ()) -> CheckResult:
    """|values| <= limits * (1 + tolerance); values (N,) or (N, k) with per-axis limits (k,)."""
    magnitude = np.abs(np.asarray(values, dtype=np.float64))
    if magnitude.ndim == 1:
        magnitude = magnitude[:, np.newaxis]
    ratio = magnitude / np.asarray(limits, dtype=np.float64)
    axis = np.argmax(ratio, axis=1) if ratio.size else np.zeros(0, int)
    rows = np.arange(ratio.shape[0])
    shown = magnitude[rows, axis]
    shown_limits = np.broadcast_to(np.asarray(limits, dtype=np.float64),
                                   magnitude.shape[1:])[axis] if ratio.size else np.zeros(0)
    return _verdict(name, times, ratio[rows, axis] - 1.0 - tolerance, shown, shown_limits, unit,
                    (lambda i: axes[axis[i]]) if axes else (lambda i: ''))


def _contiguous_differences(times_ns: np.ndarray, values: FloatArray) -> tuple[np.ndarray, FloatArray]:
    """d(values)/dt between neighbouring samples of one contiguous run (not across gaps)."""
    if times_ns.size < 2:
        return np.zeros(0), np.zeros((0,) + values.shape[1:])
    dt = np.diff(times_ns) * 1e-9
    period = float(np.median(dt))
    keep = (dt > 0.0) & (dt <= _CONTIGUOUS * period)
    rates = np.diff(values, axis=0)[keep] / dt[keep][:, np.newaxis]
    return times_ns[1:][keep], rates


def _command_checks(run: RunData) -> list[CheckResult]:
    name = 'joint_command' if 'joint_command' in run.streams else 'joint_reference'
    stream = run.streams.get(name)
    machine, tolerance = run.machine, run.settings.check.limit_tolerance
    labels = ('position', 'velocity', 'acceleration', 'jerk')
    if stream is None or len(stream) == 0:
        return [CheckResult(f'actuator {label}', None, 'no joint_command or joint_reference')
                for label in labels]
    t = run.seconds(stream.times)
    design = machine.workspace
    slack = run.limits.cube_tolerance
    excess = np.maximum(design.actuator_min - stream.positions, stream.positions - design.actuator_max)
    axis = np.argmax(excess, axis=1)
    rows = np.arange(len(stream))
    worst_excess = excess[rows, axis]
    position = _verdict(f'actuator position ({name})', t, worst_excess - slack,
                        stream.positions[rows, axis] * 1e3,
                        np.where(stream.positions[rows, axis] > design.actuator_max,
                                 design.actuator_max, design.actuator_min) * 1e3, 'mm',
                        lambda i: JOINT_NAMES[axis[i]])
    if position.passed:
        position.detail = (f'all within [{design.actuator_min * 1e3:.3f}, {design.actuator_max * 1e3:.3f}] '
                           f'mm (closest {-worst_excess.max() * 1e3:.3f} mm from a bound)')
    jerk_times, jerk = _contiguous_differences(stream.times, stream.accelerations)
    return [
        position,
        _upper(f'actuator velocity ({name})', t, stream.velocities, machine.max_actuator_velocity,
               tolerance, 'm/s', JOINT_NAMES),
        _upper(f'actuator acceleration ({name})', t, stream.accelerations,
               machine.max_actuator_acceleration, tolerance, 'm/s^2', JOINT_NAMES),
        _upper(f'actuator jerk ({name})', run.seconds(jerk_times), jerk, machine.max_actuator_jerk,
               max(tolerance, run.settings.trajectory.jerk_tolerance), 'm/s^3', JOINT_NAMES),
    ]


def _feed_checks(run: RunData) -> list[CheckResult]:
    stream = run.streams.get('cartesian_reference')
    if stream is None or len(stream) == 0:
        return [CheckResult(f'feed {label}', None, 'no cartesian_reference')
                for label in ('speed', 'acceleration', 'jerk')]
    machine, tolerance = run.machine, run.settings.check.limit_tolerance
    t = run.seconds(stream.times)
    jerk_times, jerk = _contiguous_differences(stream.times, stream.accelerations)
    return [
        _upper('feed speed', t, np.linalg.norm(stream.velocities, axis=1), machine.max_feed_velocity,
               tolerance, 'm/s'),
        _upper('feed acceleration', t, np.linalg.norm(stream.accelerations, axis=1),
               machine.max_feed_acceleration, tolerance, 'm/s^2'),
        _upper('feed jerk', run.seconds(jerk_times), np.linalg.norm(jerk, axis=1), machine.max_feed_jerk,
               tolerance, 'm/s^3'),
    ]


def commanded_path(run: RunData) -> tuple[np.ndarray, FloatArray] | None:
    """Times (ns) and tool points of the commanded path: the Cartesian reference, else FK of the command."""
    stream = run.streams.get('cartesian_reference')
    if stream is not None and len(stream):
        return stream.times, stream.positions
    for name in ('joint_command', 'joint_reference'):
        stream = run.streams.get(name)
        if stream is not None and len(stream):
            return stream.times, forward_kinematics(stream.positions, run.machine.leg_length)
    return None


def homing_intervals(run: RunData) -> list[tuple[int, int]]:
    """(start, end) log times (ns) during which the driver reported state ``homing``."""
    intervals, started = [], None
    for log_time, _, status in run.statuses:
        if not status.name.endswith('/driver'):
            continue
        homing = status.values.get('state') == 'homing'
        if homing and started is None:
            started = log_time
        elif not homing and started is not None:
            intervals.append((started, log_time))
            started = None
    if started is not None:
        intervals.append((started, np.iinfo(np.int64).max))
    return intervals


def measured_path(run: RunData) -> tuple[np.ndarray, FloatArray] | None:
    """Stamps (ns) and tool points of the measured path: FK of joint_states, homing left out
    (the axes then run to their home switches at the top of the actuator range by design)."""
    if run.measured is None or len(run.measured.times) == 0:
        return None
    keep = np.ones(len(run.measured.times), bool)
    for start, end in homing_intervals(run):
        keep &= ~((run.measured.times >= start) & (run.measured.times <= end))
    if not keep.any():
        return None
    return (run.measured.times[keep],
            forward_kinematics(run.measured.positions[keep], run.machine.leg_length))


def _guard_checks(run: RunData, which: str, path: Callable[[RunData], tuple | None]) -> list[CheckResult]:
    names = [f'{label} ({which})' for label in ('workspace', 'psi', 'kappa', 'singularity margins')]
    try:
        found = path(run)
        if found is None:
            return [CheckResult(name, None, f'no {which} path') for name in names]
        times, points = found
        indices = conditioning(points, run.machine.leg_length)
    except KinematicsError as error:
        return [CheckResult(names[0], False, f'the {which} path leaves the reach of the legs: {error}')]
    t = run.seconds(times)
    limits, design = run.limits, run.machine.workspace
    outside = np.max(np.maximum(design.cube_min - points, points - design.cube_max), axis=1)
    workspace = _verdict(names[0], t, outside - limits.cube_tolerance, outside * 1e3,
                         limits.cube_tolerance * 1e3, 'mm', lambda i: 'distance outside the cube')
    if workspace.passed:
        workspace.detail = (f'inside the cube [{design.cube_min * 1e3:.2f}, {design.cube_max * 1e3:.2f}] mm '
                            f'(closest {-outside.max() * 1e3:.3f} mm from a face)')
    high = indices.psi_max / limits.halt_psi_max - 1.0
    low = limits.halt_psi_min / indices.psi_min - 1.0
    use_low = low > high
    psi = _verdict(names[1], t, np.where(use_low, low, high),
                   np.where(use_low, indices.psi_min, indices.psi_max),
                   np.where(use_low, limits.halt_psi_min, limits.halt_psi_max), '',
                   lambda i: 'psi_min' if use_low[i] else 'psi_max', lambda i: bool(use_low[i]))
    kappa = _verdict(names[2], t, indices.kappa / limits.halt_kappa - 1.0, indices.kappa,
                     limits.halt_kappa, '', lambda i: 'kappa')
    serial = np.min(indices.serial_margin, axis=1) / limits.min_serial_margin
    parallel = indices.parallel_margin / limits.min_parallel_margin
    use_parallel = parallel < serial
    margins = _verdict(names[3], t, 1.0 - np.minimum(serial, parallel),
                       np.where(use_parallel, indices.parallel_margin, np.min(indices.serial_margin, axis=1)),
                       np.where(use_parallel, limits.min_parallel_margin, limits.min_serial_margin), '',
                       lambda i: 'parallel margin |det A|/L^3' if use_parallel[i] else
                       'serial margin |eta|/L', lambda i: True)
    return [workspace, psi, kappa, margins]


def following_errors(run: RunData) -> tuple[np.ndarray, FloatArray] | None:
    """Stamps (ns) and commanded - measured actuator positions (N, 3), m.

    The command (joint_command, else joint_reference) is interpolated at every joint_states
    stamp from the first command sample on (held at its last sample after the stream ends).
    """
    command = run.streams.get('joint_command') or run.streams.get('joint_reference')
    measured = run.measured
    if command is None or measured is None or len(command) == 0 or len(measured.times) == 0:
        return None
    inside = measured.times >= command.times[0]
    times = measured.times[inside]
    commanded = np.stack([np.interp(times, command.times, command.positions[:, i]) for i in range(3)],
                         axis=1)
    return times, commanded - measured.positions[inside]


def contour_errors(run: RunData) -> tuple[np.ndarray, np.ndarray] | None:
    """Stamps (ns) and distances (m) of the measured tool point from the reference path.

    The distance is to the path segments either side of the nearest reference sample within
    +-_CONTOUR_WINDOW samples of the time-aligned one (the measured point lags the reference
    by a few samples at most), so it is never larger than the tool-point following error. Raises KinematicsError when FK
    of the measured actuators fails.
    """
    reference = run.streams.get('cartesian_reference')
    found = measured_path(run)
    if reference is None or found is None or len(reference) < 2:
        return None
    times, points = found
    inside = (times >= reference.times[0]) & (times <= reference.times[-1])
    times, points = times[inside], points[inside]
    distances = np.empty(len(times))
    offsets = np.arange(-_CONTOUR_WINDOW, _CONTOUR_WINDOW + 1)
    last = len(reference) - 1
    for begin in range(0, len(times), _CONTOUR_BLOCK):
        block = slice(begin, begin + _CONTOUR_BLOCK)
        aligned = np.searchsorted(reference.times, times[block])
        window = np.clip(aligned[:, np.newaxis] + offsets, 0, last)
        gaps = np.sum((reference.positions[window] - points[block][:, np.newaxis, :]) ** 2, axis=2)
        nearest = window[np.arange(len(window)), np.argmin(gaps, axis=1)]
        # the closest point of the path lies on a segment next to the nearest sample
        before, after = np.maximum(nearest - 1, 0), np.minimum(nearest + 1, last)
        distances[block] = np.minimum(
            segment_distance(points[block], reference.positions[before], reference.positions[nearest]),
            segment_distance(points[block], reference.positions[nearest], reference.positions[after]))
    return times, distances


def _tracking_checks(run: RunData) -> list[CheckResult]:
    checks = []
    following = following_errors(run)
    if following is None:
        checks.append(CheckResult('following error', None, 'needs joint_command and joint_states'))
    else:
        times, error = following
        error = np.abs(error)
        axis = np.argmax(error, axis=1)
        worst = error[np.arange(len(times)), axis]
        limit = run.settings.check.max_following_error
        checks.append(_verdict('following error', run.seconds(times), worst - limit, worst * 1e3,
                               limit * 1e3, 'mm', lambda i: JOINT_NAMES[axis[i]]))
    try:
        contour = contour_errors(run)
    except KinematicsError as error:
        checks.append(CheckResult('contour error', False, f'FK of joint_states failed: {error}'))
        return checks
    if contour is None:
        checks.append(CheckResult('contour error', None, 'needs cartesian_reference and joint_states'))
    else:
        times, distances = contour
        limit = run.settings.check.max_contour_error
        checks.append(_verdict('contour error', run.seconds(times), distances - limit, distances * 1e3,
                               limit * 1e3, 'mm', lambda i: 'tool point'))
    return checks


def motion_segments(stream: Stream, rest_speed: float) -> list[tuple[int, int]]:
    """Rest-to-rest motions of a stream as (first, last) sample indices, both at rest or a gap."""
    speed = np.max(np.abs(stream.velocities), axis=1)
    moving = speed > rest_speed
    if not moving.any():
        return []
    edges = np.diff(np.concatenate([[0], moving.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(max(0, int(a) - 1), min(len(stream) - 1, int(b) + 1)) for a, b in zip(starts, stops)]


def programmed_polyline(paths: list[tuple[int, FloatArray]], start_ns: int, start: FloatArray,
                        end: FloatArray) -> FloatArray:
    """The polyline a rest-to-rest motion was programmed to follow.

    ``paths``: the Paths recorded, (time sent ns, points). A motion that ends at a vertex of the
    last Path sent before it began follows that path up to that vertex: from the vertex it
    starts at when it starts at one (a stop inside the path: an exact stop, or a corner the
    path engine stops at), else from where it started. Any other motion (a setpoint) is the
    straight line from start to end.
    """
    before = [points for log_time, points in paths if log_time <= start_ns and len(points)]
    if before:
        path = before[-1]
        ends = np.flatnonzero(np.linalg.norm(path - end, axis=1) < 1e-6)
        if ends.size:
            last = int(ends[-1])
            starts = np.flatnonzero(np.linalg.norm(path[:last] - start, axis=1) < 1e-6)
            if starts.size:
                return path[int(starts[-1]):last + 1]
            return np.vstack([start, path[:last + 1]])
    return np.stack([start, end])


def _straightness_check(run: RunData) -> CheckResult:
    stream = run.streams.get('cartesian_reference')
    if stream is None or len(stream) == 0:
        return CheckResult('straightness', None, 'no cartesian_reference')
    limit = run.settings.check.max_straightness_error
    path_tolerance = run.settings.trajectory.junction_tolerance
    worst, worst_time, broken, checked, redirected, first_broken = 0.0, 0.0, 0, 0, 0, None
    jobs = job_intervals(run)       # a program's motions are checked against the program
    for first, last in motion_segments(stream, run.settings.check.rest_speed):
        span = stream.times[first:last + 1]
        if any(start <= span[-1] and span[0] <= end for start, end in jobs):
            continue
        if np.any((stream.replaced_at > span[0]) & (stream.replaced_at < span[-1])):
            redirected += 1        # redirected while moving: not meant to be straight
            continue
        points = stream.positions[first:last + 1]
        polyline = programmed_polyline(run.paths, int(span[0]), points[0], points[-1])
        starts, ends = polyline[:-1], polyline[1:]
        deviation = np.min(segment_distance(points[:, np.newaxis, :], starts, ends), axis=1)
        allowed = limit if len(polyline) == 2 else max(limit, path_tolerance)
        deviation = deviation * (limit / allowed)     # in units of the straight-line limit
        checked += 1
        index = int(np.argmax(deviation))
        if deviation[index] > limit:
            broken += 1
            if first_broken is None:
                first_broken = float(run.seconds(span[index]))
        if deviation[index] >= worst:
            worst, worst_time = float(deviation[index]), float(run.seconds(span[index]))
    note = f'{checked} rest-to-rest motions' + (f', {redirected} redirected ones skipped' if redirected else '')
    allowance = (f'{limit * 1e3:.3g} mm from a setpoint line, {max(limit, path_tolerance) * 1e3:.3g} mm '
                 'from a programmed path')
    if checked == 0:
        return CheckResult('straightness', None, f'no rest-to-rest motion ({note})')
    if broken:
        return CheckResult('straightness', False,
                           f'{worst / limit * 100:.4g} % of the allowed deviation at t={worst_time:.3f} s '
                           f'({allowance}); {broken} of {note}',
                           worst / limit * 100, 100.0, '%', first_broken, broken)
    return CheckResult('straightness', True, f'worst {worst / limit * 100:.4g} % of the allowed '
                       f'deviation ({allowance}) over {note}', worst / limit * 100, 100.0, '%',
                       worst_time, 0)


def _timing_checks(run: RunData) -> list[CheckResult]:
    check = run.settings.check
    checks = []
    measured = run.measured
    if measured is None or len(measured.times) < 2:
        checks += [CheckResult('joint_states gaps', None, 'fewer than two joint_states'),
                   CheckResult('joint_states rate', None, 'fewer than two joint_states')]
    else:
        gaps = np.diff(measured.times) * 1e-9
        checks.append(_verdict('joint_states gaps', run.seconds(measured.times[1:]), gaps - check.max_gap,
                               gaps * 1e3, check.max_gap * 1e3, 'ms', lambda i: 'gap'))
        span = (measured.times[-1] - measured.times[0]) * 1e-9
        rate = (len(measured.times) - 1) / span if span > 0 else 0.0
        minimum = check.min_joint_state_rate
        checks.append(CheckResult('joint_states rate', bool(rate >= minimum),
                                  f'{rate:.1f} Hz over {span:.3f} s ({"at least" if rate >= minimum else "below"} '
                                  f'{minimum:g} Hz)', rate, minimum, 'Hz'))
    for name, stream in run.streams.items():
        if len(stream.chunk_log_times) == 0:
            continue
        # Judged on the publisher's send time: a chunk sent after its first sample time is late
        # for every subscriber. The recorder's receive time is its own (a process at normal
        # priority, 3-7 ms behind the real-time chain on a busy machine); whether the driver got
        # a chunk in time is its own count of late samples (_driver_late_samples_check).
        lateness = (stream.chunk_publish_times - stream.chunk_starts) * 1e-9
        checks.append(_verdict(f'late chunks ({name})', run.seconds(stream.chunk_publish_times),
                               lateness - check.late_chunk_tolerance, lateness * 1e3,
                               check.late_chunk_tolerance * 1e3, 'ms',
                               lambda i: 'sent after the first sample time'))
        checks.append(_continuity_check(run, name, stream))
    checks.append(_driver_late_samples_check(run))
    checks.append(_latency_check(run))
    return checks


def _driver_late_samples_check(run: RunData) -> CheckResult:
    """The driver's count of command samples that arrived after their time (driver_status
    ``late_samples``, cumulative since the driver started): none may be added during the run."""
    counts = [(t, int(status.values['late_samples'])) for t, name, status in run.statuses
              if name == 'driver_status' and status.values.get('late_samples', '').isdigit()]
    if len(counts) < 2:
        return CheckResult('driver late samples', None, 'fewer than two driver_status messages')
    first = counts[0][1]
    late = [(t, count) for t, count in counts if count > first]
    if late:
        t, _ = late[0]
        added = counts[-1][1] - first
        return CheckResult('driver late samples', False, f'{added} command samples arrived at the '
                           f'driver after their time, first counted at t={run.seconds(t):.3f} s',
                           float(added), 0.0, '', float(run.seconds(t)), added)
    return CheckResult('driver late samples', True, f'none in {len(counts)} driver_status messages',
                       0.0, 0.0, '')


def _continuity_check(run: RunData, name: str, stream: Stream) -> CheckResult:
    """A gap in a stream while the last sample before it is not at rest: the stream was lost."""
    title = f'stream continuity ({name})'
    if len(stream) < 2:
        return CheckResult(title, None, 'fewer than two samples')
    dt = np.diff(stream.times)
    period = float(np.median(dt))
    moving = np.max(np.abs(stream.velocities[:-1]), axis=1) > run.settings.check.rest_speed
    lost = (dt > _CONTIGUOUS * period) & moving
    if lost.any():
        index = int(np.argmax(lost))
        return CheckResult(title, False, f'{int(lost.sum())} gaps mid-motion, first at '
                           f't={run.seconds(stream.times[index]):.3f} s ({dt[index] * 1e-6:.1f} ms with speed '
                           f'{np.max(np.abs(stream.velocities[index])):.4g} m/s)', dt[index] * 1e-6,
                           _CONTIGUOUS * period * 1e-6, 'ms', float(run.seconds(stream.times[index])),
                           int(lost.sum()))
    return CheckResult(title, True, f'contiguous while moving ({len(stream)} samples, period '
                       f'{period * 1e-6:.3f} ms)')


def _latency_check(run: RunData) -> CheckResult:
    """Setpoint or path arrival -> first moving commanded sample after it (before the next target)."""
    path = commanded_path(run)
    targets = np.sort(np.concatenate([run.setpoint_log_times,
                                      np.array([t for t, _ in run.paths], dtype=np.int64)]))
    if path is None or targets.size == 0:
        return CheckResult('setpoint latency', None, 'needs setpoints or paths and a commanded path')
    stream = run.streams.get('cartesian_reference') or run.streams.get('joint_command')
    moving_times = stream.times[np.max(np.abs(stream.velocities), axis=1) > run.settings.check.rest_speed]
    if moving_times.size == 0:
        return CheckResult('setpoint latency', None, 'no commanded motion')
    following = np.searchsorted(moving_times, targets)
    valid = following < moving_times.size
    next_target = np.append(targets[1:], np.iinfo(np.int64).max)
    starts = moving_times[np.minimum(following, moving_times.size - 1)]
    valid &= starts < next_target
    latency = (starts - targets)[valid] * 1e-9
    without = int((~valid).sum())
    limit = run.settings.check.max_latency
    result = _verdict('setpoint latency', run.seconds(targets[valid]), latency - limit, latency * 1e3,
                      limit * 1e3, 'ms', lambda i: 'target to motion')
    if without:
        result.detail += f'; {without} targets without a following motion'
    return result


def _fault_check(run: RunData) -> CheckResult:
    faults = [(t, status) for t, _, status in run.statuses if status.level >= 2]
    if not run.statuses:
        return CheckResult('faults', None, 'no status messages')
    if faults:
        t, status = faults[0]
        reason = status.values.get('reason', status.message)
        return CheckResult('faults', False, f'{len(faults)} ERROR statuses, first at '
                           f't={run.seconds(t):.3f} s from {status.name}: {reason}',
                           float(len(faults)), 0.0, '', float(run.seconds(t)), len(faults))
    return CheckResult('faults', True, f'no ERROR status in {len(run.statuses)} status messages')


def events(run: RunData) -> list[Event]:
    """Status changes (per status name) and speed_scale changes, in time order."""
    found: list[Event] = []
    previous: dict[str, tuple] = {}
    for t, _, status in run.statuses:
        key = (status.level, status.message, status.values.get('state', ''), status.values.get('reason', ''))
        if previous.get(status.name) != key:
            previous[status.name] = key
            found.append(Event(float(run.seconds(t)), status.name, _LEVEL_NAMES.get(status.level, str(status.level)),
                               status.message, key[2], key[3]))
    times, values = run.speed_scale
    last = math.nan
    for t, value in zip(times, values):
        if not value == last:
            found.append(Event(float(run.seconds(t)), 'speed_scale', 'WARN' if value < 1.0 else 'OK',
                               f'speed scale {value:.3g}'))
            last = value
    return sorted(found, key=lambda event: event.time)


def check_run(run: RunData) -> CheckReport:
    """Every check of the module docstring, in that order."""
    checks = [CheckResult('bag complete', not run.truncated, run.truncation or 'summary and footer present')]
    if run.decode_errors:
        topic, t, error = run.decode_errors[0]
        checks.append(CheckResult('messages decode', False, f'{len(run.decode_errors)} malformed messages, '
                                  f'first on {topic} at t={run.seconds(t):.3f} s: {error}',
                                  when=float(run.seconds(t)), violations=len(run.decode_errors)))
    else:
        checks.append(CheckResult('messages decode', True, 'every message of the suite topics decodes'))
    checks += _command_checks(run)
    checks += _feed_checks(run)
    checks += _guard_checks(run, 'commanded', commanded_path)
    checks += _guard_checks(run, 'measured', measured_path)
    checks += _tracking_checks(run)
    checks.append(_straightness_check(run))
    checks += _timing_checks(run)
    checks += program_checks(run)
    checks.append(_fault_check(run))
    return CheckReport(run, checks, events(run))
