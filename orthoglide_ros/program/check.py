"""The whole-program check (pure): may this program run on this machine, and how long does it take?

Before any motion, every point of the toolpath is judged by the guard's halt-band rules
(:func:`orthoglide_ros.safety.rules.check_positions`: the workspace cube, psi, kappa, the
serial and parallel singularity margins), lines at the guard's segment step and arcs at that
step plus their true extrema (so an arc bulging out of the cube between samples is caught).
The programmed feeds are compared with the machine's largest feed. The cycle time is not a
length / F guess: the trajectory planner itself (:class:`orthoglide_ros.motion.planner.Planner`)
plans the same command sequence the job runner executes (:mod:`orthoglide_ros.program.sequence`)
offline, chunk by chunk as the trajectory node samples it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import Settings
from orthoglide_ros.motion.planner import Planner, PlannerSettings
from orthoglide_ros.program.sequence import PathRun, SequenceSettings, sequence
from orthoglide_ros.program.toolpath import (
    ArcMove, Dwell, Motion, Program, ProgramStop, Source,
)
from orthoglide_ros.safety.rules import GuardLimits, check_positions

_BATCH_POINTS = 50_000      # points judged per call of the guard rules (bounds memory)

Progress = Callable[[float], None]


@dataclass(frozen=True)
class Failure:
    """The first machine check a valid program fails: the line, the rule and where (m)."""

    source: Source
    rule: str
    reason: str
    point: FloatArray | None

    def __str__(self) -> str:
        return f'{self.source}: {self.reason}'


@dataclass(frozen=True)
class CheckReport:
    """What the check found; ``failure`` None means runnable. Lengths m, times s, feeds m/s."""

    program: Program
    failure: Failure | None
    extent_min: FloatArray
    extent_max: FloatArray
    feed_length: float
    rapid_length: float
    max_feed: float                    # highest programmed feed, m/s (0 without feed moves)
    cycle_time: float | None           # planner estimate (None when a check failed first)
    nominal_feed_time: float           # feed length / F summed: what the machine cannot beat
    dwell_time: float
    stops: int                         # M0/M1 (the time waiting for the operator is not counted)
    commands: int
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return self.failure is None


@dataclass(frozen=True)
class ProgramCheckSettings:
    """What the check needs besides the program: machine, guard rules, planner, sequence."""

    machine: MachineDescription
    guard: GuardLimits
    planner: PlannerSettings
    sequence: SequenceSettings
    chunk_samples: int                 # samples per planner call (as the trajectory node)

    @classmethod
    def from_settings(cls, machine: MachineDescription, settings: Settings) -> 'ProgramCheckSettings':
        trajectory = settings.trajectory
        planner = PlannerSettings.from_settings(trajectory)
        return cls(machine=machine, guard=GuardLimits.from_settings(machine, settings.guard),
                   planner=replace(planner, feed_override=1.0, rapid_override=1.0,
                                   exact_stop=False),
                   sequence=SequenceSettings.from_settings(settings),
                   chunk_samples=max(1, round(trajectory.chunk_duration
                                              / trajectory.sample_period)))


def check_program(program: Program, settings: ProgramCheckSettings, start: FloatArray | None = None,
                  progress: Progress | None = None) -> CheckReport:
    """Judge ``program`` (already interpreted); ``start`` is where the tool is before it (m,
    default the first motion's start). ``progress`` is called with the fraction done."""
    motions = program.motions
    low, high = _extent(motions)
    feeds = [motion.feed for motion in motions if not motion.rapid]
    report = CheckReport(
        program=program, failure=None, extent_min=low, extent_max=high,
        feed_length=sum(motion.length for motion in motions if not motion.rapid),
        rapid_length=sum(motion.length for motion in motions if motion.rapid),
        max_feed=max(feeds, default=0.0), cycle_time=None,
        nominal_feed_time=sum(motion.length / motion.feed for motion in motions
                              if not motion.rapid),
        dwell_time=sum(step.seconds for step in program.steps if isinstance(step, Dwell)),
        stops=sum(isinstance(step, ProgramStop) for step in program.steps),
        commands=0, warnings=_warnings(program))
    failure = _feed_failure(motions, settings.machine) or _geometry_failure(motions, settings)
    if failure is not None:
        return replace(report, failure=failure)
    commands = sequence(program, settings.sequence)
    if not motions:
        return replace(report, cycle_time=report.dwell_time)
    time, failure = estimate_time(commands, settings, start, progress)
    return replace(report, cycle_time=None if failure else time, failure=failure,
                   commands=len(commands))


def _extent(motions: tuple[Motion, ...]) -> tuple[FloatArray, FloatArray]:
    """The axis-aligned extent of every motion (rapids included, arcs by their extrema), m."""
    if not motions:
        return np.full(3, math.nan), np.full(3, math.nan)
    lows, highs = zip(*(_bounds(motion) for motion in motions))
    return np.min(lows, axis=0), np.max(highs, axis=0)


def _bounds(motion: Motion) -> tuple[FloatArray, FloatArray]:
    if isinstance(motion, ArcMove):
        return motion.bounds()
    return np.minimum(motion.start, motion.end), np.maximum(motion.start, motion.end)


def _warnings(program: Program) -> tuple[str, ...]:
    """Each notice message once, with its first line and how often it occurs."""
    counts: dict[str, list] = {}
    for notice in program.notices:
        counts.setdefault(notice.message, [notice.source, 0])[1] += 1
    return tuple(f'{source}: {message}' + (f' ({count} times)' if count > 1 else '')
                 for message, (source, count) in counts.items())


def _feed_failure(motions: tuple[Motion, ...], machine: MachineDescription) -> Failure | None:
    for motion in motions:
        if not motion.rapid and motion.feed > machine.max_feed_velocity * (1.0 + 1e-9):
            return Failure(motion.source, 'feed',
                           f'feed {motion.feed * 60e3:.6g} mm/min ({motion.feed:.4g} m/s) is above '
                           f'the machine\'s largest feed {machine.max_feed_velocity:.4g} m/s '
                           '(limits.max_feed_velocity)', None)
    return None


def _samples(motion: Motion, step: float) -> FloatArray:
    """Points of a motion at most ``step`` apart, ends included; an arc's extrema too."""
    count = max(2, math.ceil(motion.length / step) + 1)
    fractions = np.linspace(0.0, 1.0, count)
    if isinstance(motion, ArcMove):
        return motion.at(np.concatenate([fractions, motion.extreme_fractions()]))
    return motion.start + fractions[:, np.newaxis] * (motion.end - motion.start)


def _geometry_failure(motions: tuple[Motion, ...], settings: ProgramCheckSettings) -> Failure | None:
    """The first motion with a point the guard rules refuse, judged in batches.

    The exact extents go first (cheap, and they bound the work: nothing after the first motion
    that leaves the cube is sampled, however large it is).
    """
    cube = settings.machine.workspace
    tolerance = settings.guard.cube_tolerance
    last = len(motions)
    for index, motion in enumerate(motions):
        low, high = _bounds(motion)
        if not (cube.contains(low, tolerance) and cube.contains(high, tolerance)):
            last = index + 1
            break
    batch: list[Motion] = []
    points: list[FloatArray] = []
    total = 0
    for motion in motions[:last]:
        samples = _samples(motion, settings.guard.segment_check_step)
        batch.append(motion)
        points.append(samples)
        total += len(samples)
        if total >= _BATCH_POINTS or motion is motions[last - 1]:
            failure = _judge(batch, points, settings)
            if failure is not None:
                return failure
            batch, points, total = [], [], 0
    return None


def _judge(motions: list[Motion], points: list[FloatArray], settings: ProgramCheckSettings
           ) -> Failure | None:
    verdict = check_positions(settings.machine, settings.guard, np.concatenate(points))
    if verdict.ok:
        return None
    owner = int(np.searchsorted(np.cumsum([len(p) for p in points]), verdict.index, side='right'))
    where = np.concatenate(points)[verdict.index]
    return Failure(motions[owner].source, verdict.rule or 'guard', verdict.reason, where)


def estimate_time(commands: tuple, settings: ProgramCheckSettings, start: FloatArray | None = None,
                  progress: Progress | None = None) -> tuple[float, Failure | None]:
    """Cycle time, s: the planner plans and samples every PathRun as the trajectory node does
    (``chunk_samples`` per call), dwells add their time; M0/M1 add none. A run the planner
    refuses is the failure (at the run's first line), with the time up to it."""
    runs = [command for command in commands if isinstance(command, PathRun)]
    origin = runs[0].start if start is None and runs else start
    planner = Planner(settings.machine, settings.guard, settings.planner)
    planner.reset(np.zeros(3) if origin is None else origin)
    total = sum(len(run.points) for run in runs) or 1
    done = 0
    samples = 0
    dwell = 0.0
    for command in commands:
        if isinstance(command, Dwell):
            dwell += command.seconds
        if not isinstance(command, PathRun):
            continue
        try:
            samples += _run_samples(planner, command, settings)
        except PlanningError as error:
            return (samples * settings.planner.sample_period + dwell,
                    Failure(command.sources[0], 'planner', f'the planner refuses the motion: '
                            f'{error}', command.start))
        done += len(command.points)
        if progress is not None:
            progress(done / total)
    return samples * settings.planner.sample_period + dwell, None


def _run_samples(planner: Planner, run: PathRun, settings: ProgramCheckSettings) -> int:
    """Samples from the run's first to its last (at rest), as the planner produces them."""
    first = planner.next_index
    planner.follow(run.points, first, speeds=run.speeds, rapid=run.rapid, tolerance=run.tolerance)
    while planner.sample(settings.chunk_samples) is not None:
        pass
    last = planner.next_index - 1
    planner.advance(last)
    return last - first
