"""The chord-piece path queue: vertices, merged chords, pieces cut ahead, their limits (pure).

A path is a queue of vertices. Nearly collinear vertices are merged into one chord; each corner
is passed along a blend of the junction tolerance (:mod:`orthoglide_ros.motion.lookahead`), and
the straight parts and blends become :class:`~orthoglide_ros.motion.lookahead.PathPiece` s, cut
lazily just ahead of the timing and never more than a bounded window (docs/planning.md, "Paths:
look-ahead, corners, exact stop" and "Cost per call").
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from itertools import islice
from typing import Callable

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.motion.lookahead import (
    Blend, Line, PathPiece, blend_half_length, speed_change_distance,
)
from orthoglide_ros.motion.moves import LIMIT_POINTS, cap_velocity, limits_from_frames
from orthoglide_ros.motion.types import CartesianLimits
from orthoglide_ros.motion.verify import Verifier

MIN_SEGMENT = 1e-9            # m, shorter segments are dropped
_MERGE_LOOKAHEAD = 1000       # most queued vertices merged into one chord
_WINDOW_PIECES = 400          # most path pieces the look-ahead plans over
CUT_PER_CALL = 12             # most pieces cut per planner call (beyond the two a commit needs)
_CHORD_CHECK_POINTS = 17      # points where a merged chord is checked with the guard rules
_CUT_BATCH = 4                # segments cut between two checks of the window (limits batched)

# The segment being cut into pieces: where its straight part starts, its end vertex, the room it
# leaves for the blend at that vertex (m), its speed cap (m/s).
OpenSegment = tuple[FloatArray, FloatArray, float, float]
# What a refused re-plan puts back (:meth:`PathQueue.snapshot`).
Snapshot = tuple[list[FloatArray], list[float], list[PathPiece], OpenSegment | None,
                 tuple[float, float]]


class PathQueue:
    """The path not yet timed: queued vertices with their speed caps, the open segment, the
    pieces cut ahead, and the entry state (sigma_dot, sigma_ddot) of the first piece ahead.

    ``speed_factor`` gives the current factor (feed or rapid override x speed scale), at which
    the limits of the pieces are computed and cached.
    """

    def __init__(self, verifier: Verifier, speed_factor: Callable[[], float],
                 tolerance: float, exact_stop: bool) -> None:
        self._verifier = verifier
        self._speed_factor = speed_factor
        self.tolerance = tolerance      # m, of the path being followed
        self.exact_stop = exact_stop    # no merging, no blends: a stop at every vertex
        self._queue: deque[FloatArray] = deque()     # path vertices not yet cut into pieces
        # The speed cap of the segment ending at each queued vertex (m/s at a speed factor of
        # 1; inf: none), kept in step with the queue.
        self._caps: deque[float] = deque()
        self.ahead: deque[PathPiece] = deque()       # path pieces not yet timed
        self.open: OpenSegment | None = None         # None when the path is all cut
        # sigma_dot, sigma_ddot at the start of the first piece ahead (the end of the last move)
        self.entry = (0.0, 0.0)
        self.cut_budget = CUT_PER_CALL  # pieces this call may still cut (reset per call)
        self._merge_hint = 0            # vertices the last chord took in
        # While a batch of segments is cut: the vertices taken off the queue and the merged
        # chords whose guard check is deferred to the end of the batch (else None).
        self._popped: list[tuple[FloatArray, float]] | None = None
        self._chords: list[tuple[FloatArray, FloatArray]] | None = None

    # --- state --------------------------------------------------------------------------------
    @property
    def pending(self) -> bool:
        """Is part of a path still to be timed (pieces, a segment being cut, vertices)?"""
        return bool(self.ahead) or self.open is not None or bool(self._queue)

    @property
    def has_vertices(self) -> bool:
        """Are there vertices or a segment not yet cut into pieces?"""
        return bool(self._queue) or self.open is not None

    @property
    def target(self) -> FloatArray | None:
        """Where the path not yet timed ends (m), or None."""
        if self._queue:
            return self._queue[-1].copy()
        if self.open is not None:
            return self.open[1].copy()
        if self.ahead:
            return self.ahead[-1].target.copy()
        return None

    def vertices(self) -> list[tuple[FloatArray, float]]:
        """(target, cap) of the pieces ahead, the open segment and the queue, in order."""
        ahead = [(piece.target, piece.cap) for piece in self.ahead]
        cutting = [(self.open[1], self.open[3])] if self.open is not None else []
        return ahead + cutting + list(zip(self._queue, self._caps))

    def set_queue(self, targets: list[FloatArray], caps: list[float]) -> None:
        """The queue becomes ``targets`` with their speed caps."""
        self._queue, self._caps = deque(targets), deque(caps)

    def queued(self) -> tuple[list[FloatArray], list[float]]:
        """The queued vertices and their caps (copies of the lists)."""
        return list(self._queue), list(self._caps)

    def drop(self) -> None:
        """No path: nothing queued, open or ahead, the entry at rest."""
        self._queue.clear()
        self._caps.clear()
        self.ahead.clear()
        self.open = None
        self.entry = (0.0, 0.0)

    def snapshot(self) -> Snapshot:
        """What a refused re-plan puts back: the queue and its caps, the pieces ahead, the open
        segment and the entry state."""
        return list(self._queue), list(self._caps), list(self.ahead), self.open, self.entry

    def restore(self, kept: Snapshot) -> None:
        queue, caps, ahead, self.open, self.entry = kept
        self.set_queue(queue, caps)
        self.ahead = deque(ahead)

    # --- chords -------------------------------------------------------------------------------
    def next_chord(self, origin: FloatArray) -> tuple[FloatArray, float] | None:
        """Pop the next target and its speed cap, merging following vertices that stay within
        half the junction tolerance of the chord (and keep moving forward along it); a merged
        chord keeps the lowest cap of the segments it replaces."""
        while self._queue and np.linalg.norm(self._queue[0] - origin) < MIN_SEGMENT:
            self._pop_vertex()
        if not self._queue:
            return None
        end, cap = self._pop_vertex()
        merged = 0 if self.exact_stop else self._mergeable(origin, end)
        if not merged:
            return end, cap
        passed = [(end, cap)] + [self._pop_vertex() for _ in range(merged - 1)]
        last = self._pop_vertex()
        chord = (last[0], min(cap for _, cap in passed + [last]))
        if self._chords is not None:
            self._chords.append((origin, last[0]))      # checked with its batch
            return chord
        if not self._verifier.guard_verdict(origin + np.linspace(
                0, 1, _CHORD_CHECK_POINTS)[:, np.newaxis] * (last[0] - origin)).ok:
            # The chord would cut outside the allowed region: take the programmed vertex instead.
            self._requeue(passed[1:] + [last])
            return passed[0]
        return chord

    def opening(self, vertex: FloatArray) -> OpenSegment | None:
        """The segment from ``vertex`` (at rest there) to the next chord, or None at the end."""
        chord = self.next_chord(vertex)
        if chord is None:
            return None
        following, cap = chord
        return vertex, following, 0.5 * float(np.linalg.norm(following - vertex)), cap

    def _mergeable(self, origin: FloatArray, end: FloatArray) -> int:
        """How many queued vertices after ``end`` the chord from ``origin`` may take in: the
        first m for which the chord origin -> queue[m - 1] keeps every vertex before it (from
        ``end`` on) within half the junction tolerance and moving forward along it, all the
        earlier chords passing too (candidates checked in growing blocks, vectorised)."""
        half_tolerance = 0.5 * self.tolerance
        limit = min(len(self._queue), _MERGE_LOOKAHEAD)
        points = [end]
        # The first block: a little more than the previous chord took in (dense paths repeat).
        taken, block = 0, self._merge_hint + 4
        while taken < limit:
            count = min(block, limit - taken)
            points.extend(islice(self._queue, len(points) - 1, taken + count))
            relative = np.array(points) - origin           # vertices from end on, from origin
            candidates = relative[taken + 1:]              # (count, 3) chord ends
            before = relative[:taken + count]              # (n, 3) vertices a chord passes
            lengths = np.linalg.norm(candidates, axis=1)
            safe = np.where(lengths > 0.0, lengths, 1.0)
            along = (candidates / safe[:, np.newaxis]) @ before.T          # (count, n)
            # Candidate k (W index taken + 1 + k) passes the vertices j <= taken + k.
            last = taken + np.arange(count)
            relevant = np.arange(len(before))[np.newaxis, :] <= last[:, np.newaxis]
            steps = np.diff(along, axis=1)
            forward = ((along[:, 0] > 0.0)
                       & np.all(~relevant[:, 1:] | (steps > 0.0), axis=1)
                       & (lengths > along[np.arange(count), last]))
            fraction = np.clip(along / safe[:, np.newaxis], 0.0, 1.0)
            offsets = before[np.newaxis, :, :] - fraction[:, :, np.newaxis] * candidates[:, np.newaxis, :]
            distance = np.where(relevant, np.linalg.norm(offsets, axis=2), 0.0)
            ok = (lengths >= MIN_SEGMENT) & forward & (np.max(distance, axis=1) <= half_tolerance)
            if not ok.all():
                taken += int(np.argmin(ok))
                break
            taken += count
            block *= 2
        self._merge_hint = taken
        return taken

    def _pop_vertex(self) -> tuple[FloatArray, float]:
        """The next queued vertex and its speed cap."""
        vertex = (self._queue.popleft(), self._caps.popleft())
        if self._popped is not None:
            self._popped.append(vertex)
        return vertex

    def _requeue(self, vertices: list[tuple[FloatArray, float]]) -> None:
        """Put popped (vertex, cap) pairs back at the front of the queue, in order."""
        for vertex, cap in reversed(vertices):
            self._queue.appendleft(vertex)
            self._caps.appendleft(cap)

    # --- cutting pieces -----------------------------------------------------------------------
    def fill_window(self) -> None:
        """Cut segments until the pieces after the first are long enough to stop in from the
        highest speed among them (or the path is all cut, or the window is full, or this call
        has cut its share: the backward pass then simply plans to stop sooner)."""
        while self.open is not None and len(self.ahead) < _WINDOW_PIECES:
            if len(self.ahead) >= 2 and (self.cut_budget <= 0 or self._window_is_long()):
                return
            count = len(self.ahead)
            self._cut_batch()
            added = [self.ahead[index] for index in range(count, len(self.ahead))]
            self.batch_limits(added)
            self.cut_budget -= len(added)

    def _cut_segment(self) -> None:
        """Cut the open segment into pieces: its straight part and the blend at its end vertex
        (or a stop there), and open the next segment."""
        begin, vertex, room, cap = self.open
        incoming = vertex - begin
        length = float(np.linalg.norm(incoming))
        direction = incoming / length
        chord = self.next_chord(vertex)
        if chord is None:
            self.ahead.append(PathPiece(Line(begin, direction, length), vertex, True, cap=cap))
            self.open = None
            return
        following, out_cap = chord
        outgoing = following - vertex
        out_length = float(np.linalg.norm(outgoing))
        out_direction = outgoing / out_length
        half = 0.0 if self.exact_stop else blend_half_length(
            direction, out_direction, 0.5 * self.tolerance, room,
            0.5 * out_length)
        if half == 0.0:
            self.ahead.append(PathPiece(Line(begin, direction, length), vertex, True, cap=cap))
            self.open = (vertex, following, 0.5 * out_length, out_cap)
            return
        straight = length - half
        if straight >= MIN_SEGMENT:
            self.ahead.append(PathPiece(Line(begin, direction, straight), vertex, False, cap=cap))
        # The blend lies on both segments: the lower cap.
        self.ahead.append(PathPiece(Blend(vertex - half * direction, direction,
                                          out_direction - direction, half), following, False,
                                    cap=min(cap, out_cap)))
        self.open = (vertex + half * out_direction, following, 0.5 * out_length, out_cap)

    def _cut_batch(self) -> None:
        """Cut up to _CUT_BATCH segments, the merged chords checked with the guard rules in one
        call; if one fails, the batch is undone and cut again checking each chord at once (the
        failing chord then falls back to the programmed vertex, as :meth:`next_chord` does)."""
        count, opened, hint = len(self.ahead), self.open, self._merge_hint
        self._popped, self._chords = [], []
        try:
            for _ in range(_CUT_BATCH):
                if self.open is None:
                    break
                self._cut_segment()
            popped, chords = self._popped, self._chords
        finally:
            self._popped = self._chords = None
        if not chords:
            return
        fractions = np.linspace(0.0, 1.0, _CHORD_CHECK_POINTS)[np.newaxis, :, np.newaxis]
        origins, ends = np.array([c[0] for c in chords]), np.array([c[1] for c in chords])
        points = origins[:, np.newaxis, :] + fractions * (ends - origins)[:, np.newaxis, :]
        if self._verifier.guard_verdict(points.reshape(-1, 3)).ok:
            return
        while len(self.ahead) > count:
            self.ahead.pop()
        self._requeue(popped)
        self.open, self._merge_hint = opened, hint
        for _ in range(_CUT_BATCH):
            if self.open is None:
                break
            self._cut_segment()

    def _window_is_long(self) -> bool:
        """Are the pieces after the first long enough to stop in from the fastest of them?"""
        pieces = iter(self.ahead)
        next(pieces)
        velocity, acceleration, jerk, room = 0.0, math.inf, math.inf, 0.0
        for piece in pieces:
            limit = self.piece_limits(piece)
            velocity = max(velocity, limit.velocity)
            acceleration = min(acceleration, limit.acceleration)
            jerk = min(jerk, limit.jerk)
            room += piece.length
        return room >= speed_change_distance(
            velocity, 0.0, CartesianLimits(velocity, acceleration, jerk)) / 0.9

    # --- limits of the pieces -----------------------------------------------------------------
    def piece_limits(self, piece: PathPiece, speed_floor: float = 0.0,
                     full_speed: bool = False) -> CartesianLimits:
        """Limits on sigma along what is left of ``piece`` at the current speed factor (or at
        1 with ``full_speed``): derived at full speed, then the velocity slowed by the factor
        (as for a single move)."""
        factor = self._speed_factor()
        factor = max(factor, 1.0) if full_speed else factor
        cached = piece.limits.get(factor)
        # A floor within the velocity limit changes nothing (the centripetal reserve is the
        # velocity limit's, and both shrink together while the jerk budget is short).
        if cached is not None and speed_floor <= cached.velocity:
            return cached
        limits = self._limits_of([piece], factor, [speed_floor])[0]
        if speed_floor == 0.0:
            piece.limits[factor] = limits
        return limits

    def batch_limits(self, pieces: list[PathPiece]) -> None:
        """The limits of ``pieces`` at the current speed factor, computed in one batch."""
        factor = self._speed_factor()
        missing = [piece for piece in pieces if factor not in piece.limits]
        if missing:
            for piece, limits in zip(missing, self._limits_of(missing, factor, [0.0] * len(missing))):
                piece.limits[factor] = limits

    def _limits_of(self, pieces: list[PathPiece], factor: float, floors: list[float]
                   ) -> list[CartesianLimits]:
        """Limits on sigma along what is left of each piece (see :meth:`piece_limits`): the
        frames of all pieces at LIMIT_POINTS each, built and evaluated in one go."""
        machine = self._verifier.machine
        full = max(factor, 1.0)
        count = len(pieces)
        fraction = np.linspace(0.0, 1.0, LIMIT_POINTS)
        blend = np.array([piece.is_blend for piece in pieces])
        begin = np.array([piece.begin for piece in pieces])
        span = np.array([piece.geometry.length for piece in pieces])
        start = np.array([piece.geometry.start for piece in pieces])
        direction = np.array([piece.geometry.direction for piece in pieces])
        turn = np.array([piece.geometry.turn if piece.is_blend else np.zeros(3) for piece in pieces])
        # sigma from begin to the end of each piece; x = sigma / span on a blend (lookahead.Blend).
        sigma = begin[:, np.newaxis] + fraction[np.newaxis, :] * (span - begin)[:, np.newaxis]
        x = np.where(blend[:, np.newaxis], np.clip(sigma / span[:, np.newaxis], 0.0, 1.0), 0.0)
        first_half, rest = x < 0.5, 1.0 - x
        integral = np.where(first_half, 2.0 * x ** 3 / 3.0, x - 0.5 + 2.0 * rest ** 3 / 3.0)
        w = np.where(first_half, 2.0 * x ** 2, 1.0 - 2.0 * rest ** 2)
        slope = np.where(first_half, 4.0 * x, 4.0 * rest) / span[:, np.newaxis]
        bend = np.where(first_half, 4.0, -4.0) / span[:, np.newaxis] ** 2
        along = np.where(blend[:, np.newaxis], x * span[:, np.newaxis], sigma)
        on_blend = blend[:, np.newaxis, np.newaxis]
        points = (start[:, np.newaxis, :] + along[:, :, np.newaxis] * direction[:, np.newaxis, :]
                  + np.where(on_blend, (integral * span[:, np.newaxis])[:, :, np.newaxis]
                             * turn[:, np.newaxis, :], 0.0))
        tangents = direction[:, np.newaxis, :] + w[:, :, np.newaxis] * turn[:, np.newaxis, :]
        bends = np.where(on_blend, slope[:, :, np.newaxis] * turn[:, np.newaxis, :], 0.0)
        twists = np.where(on_blend, bend[:, :, np.newaxis] * turn[:, np.newaxis, :], 0.0)
        frames = tuple(values.reshape(-1, 3) for values in (points, tangents, bends, twists))
        offsets = np.arange(count, dtype=np.intp) * LIMIT_POINTS
        limits = limits_from_frames(machine, frames, offsets, full, floors)
        if factor < 1.0:
            limits = [replace(limit, velocity=limit.velocity * factor) for limit in limits]
        return [replace(limit, velocity=min(limit.velocity, cap_velocity(machine, piece.cap, factor)))
                if math.isfinite(piece.cap) else limit for limit, piece in zip(limits, pieces)]
