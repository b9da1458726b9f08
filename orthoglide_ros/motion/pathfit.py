"""A dense polyline as a smooth curve within a path tolerance: runs of uniform cubic B-splines.

The programmed vertices P_0..P_n are split into runs at exact stops (the ends, corners too sharp
for the tolerance). Inside a run the curve is the uniform cubic B-spline of control points

    Q_i = P_i - k (P_(i-1) - 2 P_i + P_(i+1)),   k = 5/48,

with the run's ends reflected (P_(-1) = 2 P_0 - P_1): the spline of the vertices themselves
passes (P_(i-1) + 4 P_i + P_(i+1)) / 6, i.e. d2 / 6 inside the vertex (d2 the second difference);
the shift by k d2 brings that to d2 / 16, half of a circle's sagitta d2 / 8, so that on a
uniformly chorded curve the spline runs between the vertices and the chord middles, about
d2 / 16 from each (0.006 mm for 1 mm chords on a 10 mm radius). At a run's ends the curve
starts exactly at the vertex (tangent Q_1 - Q_0, near the chord), with zero curvature. A single chord is exactly
straight.

A dense run is first thinned to evenly spaced points on its polyline (:func:`_thinned`), within
half the tolerance of it, so that rounding noise in the programmed points or chords of uneven
length do not reach the curve's derivatives; the vertices are then those points.

Every span is checked against its own chord at 9 points (distance, and the speed along the
chord dp/du . chord / |chord|^2 within [1/2, 2]: moving forward, neither crawling nor rushing); a
span that fails makes both of its vertices exact stops and the runs are fitted again, so
the returned curve is within the tolerance of the polyline by construction (a straight span
between two stops deviates by 0). The curve parameter u counts vertices: u = i at the point
that stands for P_i (exactly P_i at a stop), over all runs together.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.geometry import Polyline, row_dots, row_norms
from orthoglide_ros.core.kinematics import FloatArray

_SHIFT = 5.0 / 48.0          # k above
_DUPLICATE = 1e-9            # m: vertices closer than this to the previous one are dropped
_MAX_TURN = np.radians(60.0)  # a sharper corner is an exact stop whatever the tolerance
_CHECKS = np.linspace(0.0, 1.0, 9)
_SPAN_BLOCK = 2048             # spans checked at once (their arrays: ~0.5 MB each)
_THIN_SHARE = 0.5              # of the tolerance: a programmed point from a thinned run's chord
_THIN_LONGEST = 2e-3           # m: the longest chord of a thinned run
_THIN_FACTOR = 2.0             # a run is thinned to chords at least this times its median chord
_THIN_SHRINK = 0.7             # the next spacing tried when one leaves a point too far
_THIN_PROBE = 16               # a spacing is first tried on every this many programmed points


@dataclass(frozen=True)
class FittedPath:
    """The curve p(u), u in [0, n]: the vertices, the control points and the exact stops.

    vertices: (n + 1, 3) m, the points the curve is fitted to: the programmed points
        (duplicates dropped), or, in a thinned run, points on the programmed polyline at even
        spacing (:func:`fit_path`).
    stops: sorted vertex indices where the tool stops (0 and n included); runs lie between.
    control: (n + 1 + 2 r, 3) m, each run's control points with its two reflected ends, run
        after run (r runs).
    offset: (r,) index into ``control`` of each run's first reflected point.
    arc: (n + 1,) m, where each vertex lies along the programmed polyline (its length from
        the first point).
    programmed: (m + 1, 3) m, the programmed points, duplicates dropped.
    programmed_arc: (m + 1,) m, each programmed point's length along the programmed polyline.
    turn: (m - 1,) the cosine of the angle the programmed chords turn by at each programmed
        point between the ends.
    """

    vertices: FloatArray
    stops: np.ndarray
    control: FloatArray
    offset: np.ndarray
    arc: FloatArray
    programmed: FloatArray
    programmed_arc: FloatArray
    turn: FloatArray

    def programmed_chord_caps(self, caps: FloatArray) -> FloatArray:
        """The speed cap of each chord of ``vertices`` (n,) from ``caps`` (m,) of the
        programmed chords: the lowest of the programmed chords it runs along."""
        along = self.programmed_arc
        last = len(caps) - 1
        first = np.clip(np.searchsorted(along, self.arc[:-1], side='right') - 1, 0, last)
        final = np.clip(np.searchsorted(along, self.arc[1:], side='left') - 1, 0, last)
        lowest = np.minimum.reduceat(caps, first) if len(first) else np.zeros(0)
        return np.minimum(np.minimum(lowest, caps[first]), caps[final])

    def programmed_after(self, u: float) -> int:
        """The index in ``programmed`` of the first programmed point beyond the curve's place
        at vertex parameter ``u`` (by length along the polyline)."""
        at = float(np.interp(u, np.arange(len(self.arc)), self.arc))
        return min(int(np.searchsorted(self.programmed_arc, at, side='right')),
                   len(self.programmed) - 1)

    @property
    def end(self) -> float:
        """The last value of the parameter u (the number of chords)."""
        return float(len(self.vertices) - 1)

    @cached_property
    def scale(self) -> FloatArray:
        """Each run's mean chord length, m: the run's w = its u times this."""
        lengths = Polyline(self.vertices).along
        return np.diff(lengths[self.stops]) / np.diff(self.stops)

    @cached_property
    def stop_w(self) -> FloatArray:
        """The parameter w (about the arc length, m) at each stop."""
        return np.concatenate([[0.0], np.cumsum(np.diff(self.stops) * self.scale)])

    def at(self, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """p and its derivatives in w, which runs like u scaled by each run's mean chord length
        (so about the arc length, m, and comparable across runs; smooth inside a run, and at a
        stop the tool is at rest anyway)."""
        u, run = self._vertex_parameter(w)
        p, d1, d2, d3 = self.evaluate(u)
        k = (1.0 / self.scale[run])[:, None]
        return p, d1 * k, d2 * k ** 2, d3 * k ** 3

    def w_of(self, u: FloatArray) -> FloatArray:
        """w at vertex parameters u (the inverse of :meth:`chord_of`)."""
        u = np.asarray(u, dtype=np.float64)
        run = np.clip(np.searchsorted(self.stops, u, side='right') - 1, 0, len(self.scale) - 1)
        return self.stop_w[run] + (u - self.stops[run]) * self.scale[run]

    def span_thirds(self) -> FloatArray:
        """|d3p/dw3| on each span (constant on a cubic span: the third difference of its
        four control points), m^-2: (n,)."""
        spans = np.arange(len(self.vertices) - 1)
        run = np.searchsorted(self.stops, spans, side='right') - 1
        third = np.diff(self.control, n=3, axis=0)[self.offset[run] + spans - self.stops[run]]
        return np.sqrt(np.einsum('ij,ij->i', third, third)) / self.scale[run] ** 3

    def chord_of(self, w: FloatArray) -> FloatArray:
        """The vertex parameter u at each w: u in [i, i + 1] lies on the span of chord i."""
        return self._vertex_parameter(w)[0]

    def _vertex_parameter(self, w: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """u at each w, and the run each lies in."""
        origin, scale = self.stop_w, self.scale
        w = np.clip(np.asarray(w, dtype=np.float64), 0.0, origin[-1])
        run = np.clip(np.searchsorted(origin, w, side='right') - 1, 0, len(scale) - 1)
        u = self.stops[run] + (w - origin[run]) / scale[run]
        return np.minimum(u, self.stops[run + 1]), run

    def evaluate(self, u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """p(u) m and dp/du, d2p/du2, d3p/du3 (m per unit of u), each (N, 3)."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, self.end)
        run = np.clip(np.searchsorted(self.stops, u, side='right') - 1, 0, len(self.offset) - 1)
        span = np.minimum(np.floor(u), self.stops[run + 1] - 1)
        t = u - span
        base = (self.offset[run] + span - self.stops[run]).astype(np.int64)
        q0, q1, q2, q3 = (self.control.take(base + k, axis=0) for k in range(4))

        def mix(w0: FloatArray, w1: FloatArray, w2: FloatArray, w3: FloatArray) -> FloatArray:
            # the basis weights (N,) are products, not powers (np.power: a third of the time)
            return w0[:, None] * q0 + w1[:, None] * q1 + w2[:, None] * q2 + w3[:, None] * q3
        t2 = t * t
        t3 = t2 * t
        s = 1.0 - t
        p = mix(s * s * s / 6.0, (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
                (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0, t3 / 6.0)
        d1 = mix(-0.5 * s * s, 1.5 * t2 - 2.0 * t, -1.5 * t2 + t + 0.5, 0.5 * t2)
        d2 = mix(s, 3.0 * t - 2.0, 1.0 - 3.0 * t, t)
        d3 = np.broadcast_to(-q0 + 3.0 * q1 - 3.0 * q2 + q3, p.shape)
        return p, d1, d2, d3

    def span_controls(self) -> FloatArray:
        """The four control points of every span, (n, 4, 3): span i (chord i) is the piece
        u in [i, i + 1]."""
        spans = np.arange(len(self.vertices) - 1)
        run = np.searchsorted(self.stops, spans, side='right') - 1
        base = self.offset[run] + spans - self.stops[run]
        return self.control[base[:, None] + np.arange(4)]

    def farthest_parameters(self, spans: np.ndarray) -> FloatArray:
        """u of the points of ``spans`` (chord indices) where a coordinate of the curve can be
        largest or smallest: each span's two ends and the points inside it where a coordinate's
        dp/du vanishes (dp/du is a quadratic in t, its roots in closed form). Over these the
        curve's axis-aligned extent is exact."""
        spans = np.asarray(spans, dtype=np.int64)
        q = self.span_controls()[spans]                       # (k, 4, 3)
        # 2 dp/du = a t^2 + b t + c per coordinate (the derivative of the basis in evaluate()).
        a = -q[:, 0] + 3.0 * q[:, 1] - 3.0 * q[:, 2] + q[:, 3]
        b = 2.0 * (q[:, 0] - 2.0 * q[:, 1] + q[:, 2])
        c = q[:, 2] - q[:, 0]
        with np.errstate(divide='ignore', invalid='ignore'):
            root = np.sqrt(b * b - 4.0 * a * c)               # NaN: no real root
            half = -0.5 * (b + np.copysign(root, b))          # the stable pair of roots
            roots = np.stack([half / a, c / half, -c / b], axis=-1)   # the last: a = 0
        inside = np.isfinite(roots) & (roots > 0.0) & (roots < 1.0)
        span_of = np.broadcast_to(spans[:, None, None], roots.shape)
        return np.concatenate([spans, spans + 1.0, span_of[inside] + roots[inside]])


def _thinned(run: FloatArray, along: FloatArray, allowed: float
             ) -> tuple[FloatArray, FloatArray, float]:
    """A dense run on fewer, evenly spaced points of its polyline: (points, their lengths
    along it, the largest distance of a programmed point from the new polyline's point at the
    same length along it).

    The fit follows its vertices, so rounding noise in them (1 um on chords of 0.08 mm: a
    program's three decimals in mm) or chords of uneven length give the curve a third
    derivative far above the true one's. The spacing is the longest, up to _THIN_LONGEST, that
    keeps every programmed point within ``allowed`` m of the new polyline's point at its
    length along the old one (tried from the longest, _THIN_SHRINK shorter each time); a run
    that this would not thin to chords at least _THIN_FACTOR times its median chord stays as
    programmed (deviation 0). Every point of a new chord then lies within that deviation of
    the programmed polyline's point at the same length: between two programmed points their
    difference is linear in the length, so its norm is largest at one of them (or at the
    chord's ends, which lie on the polyline)."""
    total = float(along[-1] - along[0])
    median = float(np.median(np.diff(along)))
    offset = along - along[0]           # each programmed point's length from the run's start
    probe = slice(None, None, _THIN_PROBE)
    spacing = min(_THIN_LONGEST, total)
    while spacing >= _THIN_FACTOR * median and len(run) > 3:
        count = int(math.ceil(total / spacing))
        at = np.linspace(along[0], along[-1], count + 1)
        points = np.stack([np.interp(at, along, run[:, k]) for k in range(3)], axis=1)
        points[0], points[-1] = run[0], run[-1]
        # A spacing that leaves one of every _THIN_PROBE-th points too far leaves the run too
        # far: tried on those first, the spacings that fail cost a sixteenth.
        if _deviation(run[probe], offset[probe], points, count / total) <= allowed:
            deviation = _deviation(run, offset, points, count / total)
            if deviation <= allowed:
                return points, at, deviation
        spacing *= _THIN_SHRINK
    return run, along, 0.0


def _deviation(run: FloatArray, along: FloatArray, points: FloatArray, scale: float) -> float:
    """The largest distance (m) of the programmed points ``run``, at lengths ``along`` from
    the first, from the evenly spaced polyline ``points`` (``scale`` chords per m) at the same
    length along it."""
    # Each programmed point's place on the new polyline, by coordinate (on (N, 3) arrays the
    # same takes seven times as long).
    place = along * scale
    chord = np.clip(place.astype(np.int64), 0, len(points) - 2)
    fraction = place - chord
    steps = np.diff(points, axis=0)
    return math.sqrt(float(np.max(sum(
        (run[:, k] - points[:, k].take(chord) - fraction * steps[:, k].take(chord)) ** 2
        for k in range(3)))))


def distinct_vertices(line: Polyline) -> np.ndarray:
    """The mask of the vertices the fit keeps: each one within _DUPLICATE of the one before it
    is dropped."""
    return np.concatenate([[True], line.lengths > _DUPLICATE])


def distinct_caps(line: Polyline, caps: FloatArray) -> FloatArray:
    """``caps`` (N - 1,) of the chords of ``line`` on the chords between the vertices the fit
    keeps (:func:`distinct_vertices`): each the cap of the chord that ends at its vertex."""
    return np.asarray(caps, dtype=np.float64)[np.flatnonzero(distinct_vertices(line))[1:] - 1]


def _controls(vertices: FloatArray, stops: np.ndarray) -> tuple[FloatArray, np.ndarray]:
    """Each run's control points with its reflected ends, concatenated; and where each starts."""
    parts, offsets, at = [], [], 0
    for a, b in zip(stops[:-1], stops[1:]):
        run = vertices[a:b + 1]
        padded = np.vstack([2 * run[0] - run[1], run, 2 * run[-1] - run[-2]])
        q = run - _SHIFT * (padded[:-2] - 2 * run + padded[2:])
        parts.append(np.vstack([2 * q[0] - q[1], q, 2 * q[-1] - q[-2]]))
        offsets.append(at)
        at += len(run) + 2
    return np.vstack(parts), np.array(offsets, dtype=np.int64)


# The uniform cubic B-spline basis at the check points t of a span: p = P q, dp/du = D q.
_P = np.stack([(1 - _CHECKS) ** 3, 3 * _CHECKS ** 3 - 6 * _CHECKS ** 2 + 4,
               -3 * _CHECKS ** 3 + 3 * _CHECKS ** 2 + 3 * _CHECKS + 1, _CHECKS ** 3], axis=1) / 6
_D = np.stack([-(1 - _CHECKS) ** 2, 3 * _CHECKS ** 2 - 4 * _CHECKS,
               -3 * _CHECKS ** 2 + 2 * _CHECKS + 1, _CHECKS ** 2], axis=1) / 2


def _failing_spans(path: FittedPath, tolerance: float) -> np.ndarray:
    """Chords whose span leaves the tolerance of the chord or moves unevenly along it.

    Every span at the check points at once, as (check, coordinate, span) arrays: one matrix
    product each for p and dp/du, over blocks of _SPAN_BLOCK spans whose arrays stay in the
    cache (100,000 chords: ~40 ms; in one block ~85 ms). The verdict does not depend on it."""
    controls = path.span_controls()
    failing = []
    for first in range(0, len(controls), _SPAN_BLOCK):
        block = controls[first:first + _SPAN_BLOCK]
        count = len(block)
        q = block.transpose(1, 2, 0).reshape(4, 3 * count)
        p = (_P @ q).reshape(_CHECKS.size, 3, count)
        d1 = (_D @ q).reshape(_CHECKS.size, 3, count)
        start = path.vertices[first:first + count]
        chord = (path.vertices[first + 1:first + count + 1] - start).T
        length2 = np.sum(chord * chord, axis=0)
        p -= start.T                        # from the chord's start
        t = np.clip(np.sum(p * chord, axis=1) / length2, 0.0, 1.0)
        off = p - t[:, None, :] * chord
        distance2 = np.sum(off * off, axis=1)
        # The parameter speed |dp/du| stays within a factor 2 of the chord length (uneven
        # chords make a uniform spline crawl or rush, which the grid of the feed cannot follow).
        rate = np.sum(d1 * chord, axis=1) / length2
        bad = (distance2 > tolerance ** 2) | (rate < 0.5) | (rate > 2.0)
        failing.append(np.nonzero(bad.any(axis=0))[0] + first)
    return np.concatenate(failing)


def fit_path(points: FloatArray | Polyline, tolerance: float, exact_stop: bool = False,
             caps: FloatArray | None = None) -> FittedPath:
    """The smooth curve through ``points`` (N, 3), m, within ``tolerance`` m of the polyline.

    ``exact_stop`` stops at every vertex (each chord exactly straight, G61). Otherwise each run
    between the programmed stops is thinned where it is dense (:func:`_thinned`, its points
    within _THIN_SHARE of the tolerance of the new chords) and the spans are checked against
    the new chords within what is left of the tolerance. ``caps`` (N - 1,) m/s, the speed cap
    of each chord (a program's F): a run is thinned only between points where the cap changes
    (kept as vertices), so a new chord runs along chords of one cap and keeps it (a thinned
    chord across a change would take the lowest cap it runs along, slowing the tool on up to
    2 mm before and after a slow chord).
    """
    if not tolerance > 0.0:
        raise PlanningError(f'path tolerance must be positive, got {tolerance}')
    given = Polyline.of(points)
    distinct = distinct_vertices(given)
    line = given if distinct.all() else Polyline(given.points[distinct])
    if len(line) < 2:
        raise PlanningError('a path needs at least two distinct points')
    programmed, chords, lengths, along = line.points, line.chords, line.lengths, line.along
    turn = row_dots(chords[:-1], chords[1:]) / (lengths[:-1] * lengths[1:])
    count = len(programmed) - 1
    stop = np.zeros(count + 1, dtype=bool)
    stop[[0, -1]] = True
    if exact_stop:
        stop[:] = True
    else:
        second = row_norms(chords[1:] - chords[:-1])
        stop[1:-1] = (turn < np.cos(_MAX_TURN)) | (second / 16.0 > 0.8 * tolerance)
    kept = stop.copy()          # the points every thinned stretch ends at
    if caps is not None:
        chord_caps = distinct_caps(given, caps)
        kept[1:-1] |= chord_caps[1:] != chord_caps[:-1]
    # Each stretch between kept points, thinned where dense; the stops stay stops.
    ends = np.nonzero(kept)[0]
    parts, arcs, at_end, deviation = [programmed[:1]], [along[:1]], [0], 0.0
    for a, b in zip(ends[:-1], ends[1:]):
        run, at, off = _thinned(programmed[a:b + 1], along[a:b + 1], _THIN_SHARE * tolerance)
        parts.append(run[1:])
        arcs.append(at[1:])
        at_end.append(at_end[-1] + len(run) - 1)
        deviation = max(deviation, off)
    vertices, arc = np.vstack(parts), np.concatenate(arcs)
    stop, was = np.zeros(len(vertices), dtype=bool), stop
    stop[np.array(at_end)[was[ends]]] = True
    while True:
        stops = np.nonzero(stop)[0]
        control, offset = _controls(vertices, stops)
        path = FittedPath(vertices, stops, control, offset, arc, programmed, along, turn)
        bad = _failing_spans(path, tolerance - deviation)
        if bad.size == 0:
            return path
        if np.all(stop[bad]) and np.all(stop[bad + 1]):
            raise PlanningError('a straight chord between two stops failed the tolerance check')
        stop[bad] = True
        stop[bad + 1] = True
