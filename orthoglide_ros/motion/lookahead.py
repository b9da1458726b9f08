"""Path geometry with corner blends, and the look-ahead speed passes over it (pure).

A path (a queue of vertices) becomes a chain of pieces, each traversed by one 1-DoF Ruckig
profile sigma(t) of its parameter sigma (m):

- a :class:`Line` piece, p = start + sigma u: exactly straight;
- a :class:`Blend` piece at a vertex with incoming direction u and outgoing u' (du = u' - u),
  of half-length h: its tangent q'(sigma) = u + w(x) du with x = sigma / (2 h) in [0, 1] and
  w the piecewise-quadratic smoothstep (w = 2x^2, then 1 - 2(1 - x)^2). It starts h before the
  vertex on the incoming segment and ends h after it on the outgoing one; w' = 0 at both ends,
  so the curvature is continuous with the straight pieces, and |w''| = 4 is the smallest peak
  any such blend can have (it sets the jerk of the turn). The blend's largest distance from
  the vertex is 2h * (integral of w over the half blend = 1/12) * |du|, which
  :func:`blend_half_length` keeps within the blend tolerance.

Consecutive pieces join at a common speed (the junction speed) with zero path acceleration,
so position, velocity and acceleration are continuous. :func:`boundary_speeds` is the
look-ahead: a backward pass so that the tool can stop at the end of the known pieces, and a
forward pass from the current speed; :func:`speed_change_distance` is what a jerk-limited
change of speed needs along a piece.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence, Union

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.motion.types import CartesianLimits

BLEND_DEVIATION_FACTOR = 1.0 / 12.0   # integral of w over the half blend
_SMOOTHSTEP_SLOPE = 4.0               # |w''| of the piecewise-quadratic smoothstep
_SHARPEST_BLEND = 1.0 - 1e-3          # |du| / 2 = sin(theta / 2) above this: stop (reversal)
_MIN_BLEND = 1e-7                     # m, shorter half-lengths are not worth a blend
_DISTANCE_MARGIN = 0.98               # speed changes use at most this share of a piece


@dataclass(frozen=True)
class Line:
    """A straight piece start -> start + length * direction (m, unit vector)."""

    start: FloatArray
    direction: FloatArray
    length: float

    @property
    def end(self) -> FloatArray:
        return self.start + self.length * self.direction

    def frames(self, sigma: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """q(sigma) and its first three derivatives along sigma, each (N, 3)."""
        sigma = np.asarray(sigma, dtype=np.float64)
        zero = np.zeros((sigma.size, 3))
        return (self.start + np.multiply.outer(sigma, self.direction),
                np.broadcast_to(self.direction, zero.shape).copy(), zero, zero.copy())


@dataclass(frozen=True)
class Blend:
    """The turn at a vertex: from ``start`` (h before the vertex) along ``direction`` (unit),
    turning by ``turn`` (u' - u) over 2 * ``half_length`` of sigma (m)."""

    start: FloatArray
    direction: FloatArray
    turn: FloatArray
    half_length: float

    @property
    def length(self) -> float:
        return 2.0 * self.half_length

    @property
    def end(self) -> FloatArray:
        return self.start + self.half_length * (2.0 * self.direction + self.turn)

    @property
    def vertex(self) -> FloatArray:
        return self.start + self.half_length * self.direction

    def frames(self, sigma: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """q(sigma), q' = u + w du, q'' = w' du / 2h, q''' = w'' du / (2h)^2, each (N, 3)."""
        span = self.length
        x = np.clip(np.asarray(sigma, dtype=np.float64) / span, 0.0, 1.0)
        first_half = x < 0.5
        rest = 1.0 - x
        integral = np.where(first_half, 2.0 * x ** 3 / 3.0, x - 0.5 + 2.0 * rest ** 3 / 3.0)
        w = np.where(first_half, 2.0 * x ** 2, 1.0 - 2.0 * rest ** 2)
        slope = np.where(first_half, 4.0 * x, 4.0 * rest)
        bend = np.where(first_half, _SMOOTHSTEP_SLOPE, -_SMOOTHSTEP_SLOPE)
        q = (self.start + np.multiply.outer(x * span, self.direction)
             + np.multiply.outer(integral * span, self.turn))
        return (q, self.direction + np.multiply.outer(w, self.turn),
                np.multiply.outer(slope / span, self.turn),
                np.multiply.outer(bend / span ** 2, self.turn))


Geometry = Union[Line, Blend]


@dataclass(frozen=True)
class PathPiece:
    """One piece of a path from sigma = ``begin`` to the end of its geometry.

    ``target`` is the programmed vertex the tool heads for on it (what a re-plan re-queues);
    ``stops`` means the tool must be at rest at its end (exact stop, a reversal, the path's
    end). ``cap`` (m/s) is the programmed speed along it at a speed factor of 1 (a feed; inf
    when none): the factor scales it. ``limits`` caches the Cartesian limits along sigma per
    speed factor.
    """

    geometry: Geometry
    target: FloatArray
    stops: bool
    begin: float = 0.0
    cap: float = math.inf
    limits: dict[float, CartesianLimits] = field(default_factory=dict, compare=False, repr=False)
    # Backward-pass speed at the end of the piece per speed factor (see :class:`BackwardPass`).
    ends: dict[float, float] = field(default_factory=dict, compare=False, repr=False)

    @property
    def length(self) -> float:
        """What is left of the piece from ``begin``, m."""
        return self.geometry.length - self.begin

    @property
    def is_blend(self) -> bool:
        return isinstance(self.geometry, Blend)

    def point(self, sigma: float) -> FloatArray:
        return self.geometry.frames(np.array([sigma]))[0][0]

    def cut(self, begin: float) -> 'PathPiece':
        """The same piece from sigma = ``begin`` on (limits are recomputed for the rest)."""
        return PathPiece(self.geometry, self.target, self.stops, begin, self.cap)


def blend_half_length(incoming: FloatArray, outgoing: FloatArray, tolerance: float,
                      room_in: float, room_out: float) -> float:
    """Half-length h of the blend between unit directions ``incoming`` and ``outgoing``, m.

    The largest that keeps the blend within ``tolerance`` of the vertex and uses at most
    ``room_in`` of the incoming and ``room_out`` of the outgoing segment; 0 for no blend
    (collinear, a reversal, or too short to be worth it).
    """
    turn = float(np.linalg.norm(outgoing - incoming))
    if turn <= 0.0 or turn >= 2.0 * _SHARPEST_BLEND:
        return 0.0
    half = min(tolerance / (2.0 * BLEND_DEVIATION_FACTOR * turn), room_in, room_out)
    return half if half >= _MIN_BLEND else 0.0


def speed_change_distance(v0: float, v1: float, limits: CartesianLimits) -> float:
    """Distance (m) a jerk-limited change from speed v0 to v1 needs, starting and ending with
    zero acceleration: the acceleration profile is symmetric, so the mean speed is the mean of
    v0 and v1."""
    change = abs(v1 - v0)
    acceleration, jerk = limits.acceleration, limits.jerk
    if change * jerk >= acceleration ** 2:
        duration = change / acceleration + acceleration / jerk
    else:
        duration = 2.0 * math.sqrt(change / jerk)
    return duration * 0.5 * (v0 + v1)


def reachable_speed(v0: float, length: float, limits: CartesianLimits) -> float:
    """The highest speed reachable from v0 (or that can brake to v0) within ``length``, m/s.

    Solves speed_change_distance(v0, v, limits) = length * margin for v >= v0 in closed form.
    """
    distance = length * _DISTANCE_MARGIN
    if distance <= 0.0:
        return v0
    acceleration, jerk = limits.acceleration, limits.jerk
    # Short change (no constant-acceleration phase): change = J x^2 with J x^3 + 2 v0 x = d.
    x = _positive_cubic_root(jerk, 2.0 * v0, -distance)
    change = jerk * x * x
    if change * jerk > acceleration ** 2:
        # change^2 / 2A + change (v0 / A + A / 2J) + A v0 / J - d = 0
        a2, a1 = 0.5 / acceleration, v0 / acceleration + 0.5 * acceleration / jerk
        a0 = acceleration * v0 / jerk - distance
        change = (-a1 + math.sqrt(max(a1 * a1 - 4.0 * a2 * a0, 0.0))) / (2.0 * a2)
    return v0 + max(change, 0.0)


def _positive_cubic_root(a: float, c: float, d: float) -> float:
    """The positive root of a x^3 + c x + d = 0 with a > 0, c >= 0, d < 0 (Cardano)."""
    p, q = c / a, d / a
    root = math.sqrt(q * q / 4.0 + p ** 3 / 27.0)
    return math.copysign(abs(-q / 2.0 + root) ** (1.0 / 3.0), -q / 2.0 + root) + \
        math.copysign(abs(-q / 2.0 - root) ** (1.0 / 3.0), -q / 2.0 - root)


def lowest_speed(v0: float, length: float, limits: CartesianLimits) -> float:
    """The lowest speed (>= 0) the tool can brake to from v0 within ``length``, m/s."""
    if speed_change_distance(v0, 0.0, limits) <= length * _DISTANCE_MARGIN:
        return 0.0
    low, high = 0.0, v0
    for _ in range(40):
        middle = 0.5 * (low + high)
        if speed_change_distance(v0, middle, limits) <= length * _DISTANCE_MARGIN:
            high = middle
        else:
            low = middle
    return high


def exit_speed_range(speed: float, accel: float, length: float, limits: CartesianLimits
                     ) -> tuple[float, float] | None:
    """The lowest and highest speeds (m/s) at which a piece of ``length`` (m) entered at
    (``speed``, ``accel``) (m/s, m/s^2) can be left with zero acceleration; None when the
    acceleration cannot even come to zero within it.

    With t = |accel| / J, the acceleration comes to zero at the full jerk after
    speed t + accel t^2 / 3 of the piece, at the speed speed + accel t / 2: a change down from a
    positive or up from a negative acceleration (:func:`speed_change_distance`) starts from
    there. A change down from a negative or up from a positive acceleration continues one that
    began t earlier with zero acceleration, at speed - accel t / 2, (speed - accel t / 2) t +
    accel t^2 / 6 before the piece: exact from there while |accel| is within the acceleration
    limit (beyond it, the bound from the settled speed, conservative).
    """
    duration = abs(accel) / limits.jerk
    settled = speed + 0.5 * accel * duration
    room = length - (speed * duration + accel * duration ** 2 / 3.0)
    if room < 0.0 or (room == 0.0 and accel != 0.0):
        return None
    lowest, highest = lowest_speed(settled, room, limits), reachable_speed(settled, room, limits)
    if 0.0 < abs(accel) <= limits.acceleration:
        began = speed - 0.5 * accel * duration
        history = length + began * duration + accel * duration ** 2 / 6.0
        if accel < 0.0:
            lowest = min(lowest, lowest_speed(began, history, limits))
        else:
            highest = max(highest, reachable_speed(began, history, limits))
    return lowest, highest


def boundary_speeds(entry: float, pieces: list[PathPiece], limits: list[CartesianLimits]
                    ) -> list[float]:
    """Speeds at the ends of ``pieces`` (m/s): the end of the last one is a stop.

    Backward pass: each junction at most what lets the tool stop at the end of the known
    pieces; forward pass: at most what can be reached from ``entry``. A junction is capped by
    the velocity limits of the two pieces it joins, 0 after a piece that ``stops``.
    """
    count = len(pieces)
    speeds = [0.0] * count
    for index in range(count - 2, -1, -1):
        cap = 0.0 if pieces[index].stops else min(limits[index].velocity, limits[index + 1].velocity)
        speeds[index] = min(cap, reachable_speed(speeds[index + 1], pieces[index + 1].length,
                                                 limits[index + 1]))
    previous = entry
    for index in range(count):
        speeds[index] = min(speeds[index], reachable_speed(previous, pieces[index].length,
                                                           limits[index]))
        previous = speeds[index]
    return speeds


def first_junction_speed(entry: float, pieces: Sequence[PathPiece], first: CartesianLimits,
                         limits_of: Callable[[PathPiece], CartesianLimits], factor: float) -> float:
    """``boundary_speeds(entry, pieces, limits)[0]``, with the backward pass kept on the pieces.

    ``first`` is the limits of ``pieces[0]`` (they may differ from its stored limits: a speed
    floor), ``limits_of`` those of any later piece at the speed factor ``factor``. The
    backward speed at the end of each later piece (``PathPiece.ends[factor]``, the end of the
    last piece a stop) is recomputed from the end of the pieces only until it equals the value
    stored by the previous call: the recurrence then gives the same speeds further back
    (pieces are only ever appended at the end of a path's window, and a cut piece is a new
    object), so a call costs the pieces added since the last one plus the few whose speed
    they raise, not the whole window. Pieces without a stored speed at the front (cut again
    by a re-plan) are computed from the first stored one after them.
    """
    count = len(pieces)
    if count == 1:
        return 0.0
    following = 0.0
    after = limits_of(pieces[count - 1])
    for index in range(count - 2, 0, -1):
        piece = pieces[index]
        limits = limits_of(piece)
        cap = 0.0 if piece.stops else min(limits.velocity, after.velocity)
        speed = min(cap, reachable_speed(following, pieces[index + 1].length, after))
        if piece.ends.get(factor) == speed:
            break
        piece.ends[factor] = speed
        following, after = speed, limits
    if count > 2:
        if factor not in pieces[1].ends:
            # Fresh pieces at the front (cut again by a re-plan or a braking): computed from
            # the first piece after them that has its speed (or from the window's end).
            top = 1
            while top + 1 < count - 1 and factor not in pieces[top + 1].ends:
                top += 1
            following = 0.0 if top + 1 == count - 1 else pieces[top + 1].ends[factor]
            after = limits_of(pieces[top + 1])
            for index in range(top, 0, -1):
                piece = pieces[index]
                limits = limits_of(piece)
                cap = 0.0 if piece.stops else min(limits.velocity, after.velocity)
                piece.ends[factor] = following = min(
                    cap, reachable_speed(following, pieces[index + 1].length, after))
                after = limits
        following = pieces[1].ends[factor]
    second = limits_of(pieces[1])
    cap = 0.0 if pieces[0].stops else min(first.velocity, second.velocity)
    speed = min(cap, reachable_speed(following, pieces[1].length, second))
    return min(speed, reachable_speed(entry, pieces[0].length, first))
