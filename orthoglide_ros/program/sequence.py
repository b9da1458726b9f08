"""How a Program is cut into planner commands (pure): runs of blended moves, dwells, stops.

One :class:`PathRun` is one ``Planner.follow(points, at, speeds=...)`` call, so it starts and
ends at rest. Consecutive feed moves (G1/G2/G3) under G64 form one run, blended within the
run's path tolerance; consecutive rapids (G0) another (their override differs); under G61
every block is its own run. A new G64 P tolerance, a dwell or a program stop ends a run.
Arcs reach the planner as chords within ``chord_tolerance`` (1 um). The whole-program check
times exactly this sequence with the planner offline; the job runner executes it
(/work/coord/sequence-api.md, docs/programs.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.settings import Settings
from orthoglide_ros.program.toolpath import (
    ArcMove, Dwell, LinearMove, Motion, Program, ProgramStop, Source,
)

CHORD_TOLERANCE = 1.0e-6      # m, arcs as chords within this
_MIN_SEGMENT = 1.0e-9         # m, shorter segments are dropped (the planner drops them too)


@dataclass(frozen=True)
class SequenceSettings:
    """What the cut depends on: the rapid speed (m/s), the default path tolerance (m), the
    most points one planner call takes, the chord tolerance of arcs (m)."""

    rapid_speed: float
    path_tolerance: float
    max_points: int
    chord_tolerance: float = CHORD_TOLERANCE

    @classmethod
    def from_settings(cls, settings: Settings) -> 'SequenceSettings':
        return cls(rapid_speed=settings.limits.max_feed_velocity,
                   path_tolerance=settings.program.path_tolerance,
                   max_points=settings.trajectory.max_path_segments)


@dataclass(frozen=True)
class PathRun:
    """One planner call: from ``start`` through ``points`` (n, 3) m, at rest at both ends.

    ``speeds[i]`` (m/s) caps the segment that ends at ``points[i]`` (the programmed feed, or
    the rapid speed); ``sources[i]`` is its block. ``tolerance`` (m) is the path tolerance the
    planner blends within while the run runs.
    """

    start: FloatArray
    points: FloatArray
    speeds: FloatArray
    sources: tuple[Source, ...]
    tolerance: float
    rapid: bool
    exact_stop: bool

    @property
    def end(self) -> FloatArray:
        return self.points[-1]

    @property
    def length(self) -> float:
        """Length of the polyline, m."""
        return float(np.linalg.norm(np.diff(np.vstack([self.start, self.points]), axis=0),
                                    axis=1).sum())


Command = PathRun | Dwell | ProgramStop


def sequence(program: Program, settings: SequenceSettings) -> tuple[Command, ...]:
    """The commands that execute ``program``, in order (see the module docstring)."""
    return tuple(_commands(program, settings))


def _commands(program: Program, settings: SequenceSettings) -> Iterator[Command]:
    run: _RunBuilder | None = None
    for step in program.steps:
        if isinstance(step, (LinearMove, ArcMove)):
            tolerance = (settings.path_tolerance if step.blending.tolerance is None
                         else step.blending.tolerance)
            key = (step.rapid, tolerance)
            if run is not None and (run.key != key or run.exact_stop or step.blending.exact_stop):
                yield from run.finish(settings.max_points)
                run = None
            if run is None:
                run = _RunBuilder(step.start, key, step.blending.exact_stop)
            speed = settings.rapid_speed if step.feed is None else step.feed
            run.add(step.points(settings.chord_tolerance), speed, step.source)
        elif isinstance(step, (Dwell, ProgramStop)):
            if run is not None:
                yield from run.finish(settings.max_points)
                run = None
            yield step
    if run is not None:
        yield from run.finish(settings.max_points)


class _RunBuilder:
    """Collects the vertices of one run; dropping zero-length segments."""

    def __init__(self, start: FloatArray, key: tuple[bool, float], exact_stop: bool) -> None:
        self.start = np.asarray(start, dtype=np.float64)
        self.key = key
        self.exact_stop = exact_stop
        self._points: list[FloatArray] = []
        self._speeds: list[float] = []
        self._sources: list[Source] = []
        self._last = self.start

    def add(self, points: FloatArray, speed: float, source: Source) -> None:
        for point in points:
            if np.linalg.norm(point - self._last) < _MIN_SEGMENT:
                continue
            self._points.append(point)
            self._speeds.append(speed)
            self._sources.append(source)
            self._last = point

    def finish(self, max_points: int) -> Iterator[PathRun]:
        """The run, split every ``max_points`` vertices (a stop at each split)."""
        rapid, tolerance = self.key
        start = self.start
        for first in range(0, len(self._points), max_points):
            points = np.array(self._points[first:first + max_points])
            yield PathRun(start, points, np.array(self._speeds[first:first + max_points]),
                          tuple(self._sources[first:first + max_points]), tolerance, rapid,
                          self.exact_stop)
            start = points[-1]
