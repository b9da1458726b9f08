"""The toolpath of a part program: what the interpreter produces and the checker and runner use.

Everything is SI in the machine frame ``orthoglide_base`` (m, m/s, s): the interpreter has
already applied units (G20/G21), distance modes, work offsets (G54-G59, the program offset) and
G53, so consumers never see program units. Every step names the program line it came from.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray


@dataclass(frozen=True)
class Source:
    """Where a step comes from: file name, 1-based line number and the block's text."""

    file: str
    line: int
    text: str

    def __str__(self) -> str:
        return f'{self.file}:{self.line}'


@dataclass(frozen=True)
class Blending:
    """Path control of a motion (G61 exact stop, or G64 with a path tolerance in m)."""

    exact_stop: bool = False
    tolerance: float | None = None   # m; None = the machine's default path tolerance


@dataclass(frozen=True)
class LinearMove:
    """G0 (``feed`` None: the machine's rapid speed) or G1 at ``feed`` m/s, start to end (m)."""

    source: Source
    start: FloatArray
    end: FloatArray
    feed: float | None
    blending: Blending = field(default_factory=Blending)

    @property
    def rapid(self) -> bool:
        return self.feed is None

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    def points(self, tolerance: float) -> FloatArray:
        """The end point (a line needs no chords), shape (1, 3)."""
        del tolerance
        return self.end[np.newaxis, :]


@dataclass(frozen=True)
class ArcMove:
    """G2/G3: a circular or helical arc at ``feed`` m/s (along the helix).

    ``center`` lies in the plane of ``start``; ``normal`` is the unit normal of the plane (+Z for
    G17, +Y for G18, +X for G19); ``sweep`` is the signed angle, rad, positive counter-clockwise
    seen from the normal's tip (G3), negative for G2, and may exceed 2 pi (full turns). The
    coordinate along ``normal`` moves linearly with the angle (a helix); ``end`` is exact. When
    the end radius differs from the start radius (within the interpreter's tolerance) the
    radius changes linearly with the angle too (a spiral, as LinuxCNC does), so the path is
    continuous at ``end``.
    """

    source: Source
    start: FloatArray
    end: FloatArray
    center: FloatArray
    normal: FloatArray
    sweep: float
    feed: float
    blending: Blending = field(default_factory=Blending)

    rapid = False

    @property
    def radius(self) -> float:
        return float(np.linalg.norm(self._radial(self.start)))

    @property
    def end_radius(self) -> float:
        """Distance of ``end`` from the axis through ``center`` along ``normal``, m."""
        return float(np.linalg.norm(self._radial(self.end)))

    @property
    def rise(self) -> float:
        """Displacement along the normal from start to end, m."""
        return float(np.dot(self.end - self.start, self.normal))

    @property
    def length(self) -> float:
        return math.hypot(self.radius * abs(self.sweep), self.rise)

    def _radial(self, point: FloatArray) -> FloatArray:
        offset = point - self.center
        return offset - np.dot(offset, self.normal) * self.normal

    def at(self, fraction: np.ndarray) -> FloatArray:
        """Points at the given fractions (0..1) of the sweep, shape (n, 3); fraction 1 is ``end``."""
        fraction = np.asarray(fraction, dtype=np.float64)
        u = self._radial(self.start)
        v = np.cross(self.normal, u)
        angle = self.sweep * fraction
        growth = 1.0 + fraction * (self.end_radius / self.radius - 1.0)
        points = (self.center + np.outer(growth * np.cos(angle), u)
                  + np.outer(growth * np.sin(angle), v) + np.outer(fraction * self.rise, self.normal))
        points[fraction == 1.0] = self.end
        return points

    def extreme_fractions(self) -> FloatArray:
        """Fractions of the sweep (strictly inside it) where a coordinate is extreme.

        An in-plane coordinate c(t) = c0 + r (u_c cos t + v_c sin t) is extreme where
        tan t = v_c / u_c (every half turn); the normal coordinate is linear. A spiral's
        radius changes slowly (the interpreter's tolerance), its extrema stay near these.
        """
        if self.sweep == 0.0:
            return np.zeros(0)
        u = self._radial(self.start)
        v = np.cross(self.normal, u)
        half_turns = math.ceil(abs(self.sweep) / math.pi)
        k = np.arange(-half_turns - 2, half_turns + 3)
        angles = np.arctan2(v, u)[:, np.newaxis] + k[np.newaxis, :] * math.pi
        fractions = (angles / self.sweep).ravel()
        return np.unique(fractions[(fractions > 0.0) & (fractions < 1.0)])

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """The arc's exact axis-aligned extent (lowest, highest corner), m: its ends and its
        extrema; a spiral's by the difference of its radii more."""
        points = self.at(np.concatenate([[0.0, 1.0], self.extreme_fractions()]))
        slack = abs(self.end_radius - self.radius)
        return points.min(axis=0) - slack, points.max(axis=0) + slack

    def points(self, tolerance: float) -> FloatArray:
        """Chords within ``tolerance`` (m) of the arc, end point included, start excluded."""
        radius = max(self.radius, self.end_radius)
        if radius <= tolerance:
            step = abs(self.sweep)
        else:
            step = 2.0 * math.acos(max(-1.0, 1.0 - tolerance / radius))
        count = max(1, math.ceil(abs(self.sweep) / step))
        return self.at(np.arange(1, count + 1) / count)


@dataclass(frozen=True)
class Dwell:
    """G4 P: stay at rest for ``seconds``."""

    source: Source
    seconds: float


@dataclass(frozen=True)
class ProgramStop:
    """M0 (``optional`` False) or M1 (honoured only while the optional-stop switch is on)."""

    source: Source
    optional: bool


@dataclass(frozen=True)
class Notice:
    """A word accepted but not acted on (spindle, coolant, tool, G40, G49, G80, ...): an event."""

    source: Source
    message: str


Motion = LinearMove | ArcMove
Step = LinearMove | ArcMove | Dwell | ProgramStop | Notice


@dataclass(frozen=True)
class Program:
    """An interpreted part program: its steps in order, and where it ended (M2/M30 or EOF)."""

    file: str
    text: str
    steps: tuple[Step, ...]
    end: Source | None = None

    @property
    def motions(self) -> tuple[Motion, ...]:
        return tuple(step for step in self.steps if isinstance(step, (LinearMove, ArcMove)))

    @property
    def notices(self) -> tuple[Notice, ...]:
        return tuple(step for step in self.steps if isinstance(step, Notice))
