"""Re-planning from the reference state: new paths, brakings, re-timing along the pieces (pure).

A re-plan starts from the reference state (p, v, a) at a sample index (docs/planning.md,
"Re-plans, and what stays straight" and "Hold, resume, stop, speed factor"): along the line when
that state is collinear with the new direction (still exactly straight), along the same path
pieces when on a path (only the speed changes), otherwise a 3-DoF Ruckig move (continuous, not
straight, checked by the guard rules on every sample). A refused re-plan leaves the plan as it
was.
"""
from __future__ import annotations

import math
from collections import deque
from functools import partial
from typing import Callable

import numpy as np

from orthoglide_ros.core.chunk import AT_REST
from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.motion.builder import COLLINEAR, MoveBuilder
from orthoglide_ros.motion.lookahead import Line, PathPiece
from orthoglide_ros.motion.moves import Move, States
from orthoglide_ros.motion.pathqueue import MIN_SEGMENT, PathQueue
from orthoglide_ros.motion.pathtimer import PathTimer
from orthoglide_ros.motion.timeline import Timeline

_JUNCTION_TRIES = 3           # later junctions a path re-plan may take effect at instead

# Where a change of a path move may take effect: (sample, lead (see Move), the moves kept before
# it, the pieces from there, sigma_dot, sigma_ddot).
Attempt = tuple[int, float, list[Move], list[PathPiece], float, float]


class Replanner:
    """Changes the plan of ``timeline`` and ``queue`` from a sample on."""

    def __init__(self, timeline: Timeline, queue: PathQueue, timer: PathTimer,
                 builder: MoveBuilder, speed_factor: Callable[[], float]) -> None:
        self._timeline = timeline
        self._queue = queue
        self._timer = timer
        self._builder = builder
        self._speed_factor = speed_factor
        self._free_cap = math.inf       # speed cap of the target of the last 3-DoF move, m/s

    # --- new targets --------------------------------------------------------------------------
    def replan(self, start: int, targets: list[FloatArray], caps: list[float]) -> None:
        """From the reference state at ``start`` through ``targets`` (a new path, the segments
        capped at ``caps``).

        Straight along the first segment when the state is collinear with it (or at rest),
        else a 3-DoF move to the first target at rest; refused (PlanningError), the current
        motion and its path go on unchanged.
        """
        self._free_cap = math.inf
        self._replan(start, targets, caps)

    def _replan(self, start: int, targets: list[FloatArray], caps: list[float]) -> None:
        state = self._timeline.state_at(start)
        reached = len(targets)
        targets = _drop_reached(state.p[0], targets)
        caps = caps[reached - len(targets):]
        at_rest = (np.linalg.norm(state.v) <= AT_REST and np.linalg.norm(state.a) <= AT_REST)
        if not targets and at_rest:
            self.finish_at(start, state.p[0])
            return
        kept = self._queue.snapshot()
        try:
            if not targets:
                # Moving with nothing left to reach (a target equal to where it is): brake.
                self._queue.drop()
                move = self._builder.free_move(start, state, None, self._speed_factor())
            else:
                move = self._move_from_state(start, state, targets, caps)
        except PlanningError:
            # Refused: the current motion and its path go on.
            self._queue.restore(kept)
            raise
        self._timeline.replace([move], start, restart=True)

    def _move_from_state(self, start: int, state: States, targets: list[FloatArray],
                         caps: list[float]) -> Move:
        """The first move of a new path: along its first segment when the state allows it,
        else a 3-DoF move to its first target at rest (the path goes on from there)."""
        queue = self._queue
        origin, velocity, acceleration = state.p[0], state.v[0], state.a[0]
        queue.drop()
        queue.set_queue(targets, caps)
        first, cap = queue.next_chord(origin)
        displacement = first - origin
        direction = displacement / float(np.linalg.norm(displacement))
        speed, accel = float(velocity @ direction), float(acceleration @ direction)
        scale = 1.0 + np.linalg.norm(velocity) + np.linalg.norm(acceleration)
        perpendicular = (np.linalg.norm(velocity - speed * direction)
                         + np.linalg.norm(acceleration - accel * direction))
        if perpendicular > COLLINEAR * scale:
            move = self._builder.free_move(start, state, first, self._speed_factor(), cap=cap)
            self._free_cap = cap
            queue.open = queue.opening(first)
            return move
        queue.open = (origin, first, 0.5 * float(np.linalg.norm(displacement)), cap)
        queue.entry = (speed, accel)
        try:
            return self._timer.commit_piece(start, 0.0)[0]
        except PlanningError:
            if speed == 0.0 and accel == 0.0:
                raise
        # No junction speed fits from this state: straight to the first vertex, stopping there.
        queue.set_queue(targets, caps)
        first, cap = queue.next_chord(origin)
        piece = PathPiece(Line(origin, direction, float(np.linalg.norm(first - origin))), first, True,
                          cap=cap)
        move = self._builder.line_move(start, origin, first, speed, accel, self._speed_factor(),
                                       piece=piece)
        queue.ahead.clear()
        queue.open = queue.opening(first)
        queue.entry = (0.0, 0.0)
        return move

    def finish_at(self, start: int, position: FloatArray) -> None:
        """At rest at ``start`` with nothing to do: no path, the stream ends with a sample there
        (see :meth:`Timeline.finish_at`)."""
        self._queue.drop()
        self._timeline.finish_at(start, position)

    def pending_targets(self, index: int) -> tuple[list[FloatArray], list[float]]:
        """Vertices not reached at ``index`` and their speed caps: the current move's target,
        later moves', the pieces not yet timed, the segment being cut, the queue (each once,
        with the lowest cap it came with)."""
        def cap_of(move: Move) -> float:
            return move.piece.cap if move.piece is not None else self._free_cap
        moves = self._timeline.moves
        started = [move for move in moves if move.start <= index]
        later = [(move.target, cap_of(move)) for move in moves if move.start > index]
        current = [(started[-1].target, cap_of(started[-1]))] if started else []
        targets: list[FloatArray] = []
        caps: list[float] = []
        for target, cap in current + later + self._queue.vertices():
            if not targets or np.linalg.norm(target - targets[-1]) >= MIN_SEGMENT:
                targets.append(target)
                caps.append(cap)
            else:
                caps[-1] = min(caps[-1], cap)
        return targets, caps

    # --- what is left, at a new speed ---------------------------------------------------------
    def replan_remaining(self, start: int, patient: bool = False) -> None:
        """Re-plan what is left from ``start``: along the same path pieces when on a path
        (``patient``: see :meth:`_replan_path`)."""
        active = self._timeline.active_move(start)
        if active is not None and active.piece is not None:
            self._replan_path(start, active, patient)
        elif self._queue.ahead:
            # Held at rest on a path (the braking over, or a hold at rest): on along the pieces
            # from rest.
            self._queue.entry = (0.0, 0.0)
            self._timeline.replace([self._timer.commit_piece(start, 0.0)[0]], start, restart=True)
        else:
            self._replan(start, *self.pending_targets(start))

    def _replan_path(self, start: int, active: Move, patient: bool = False) -> None:
        """Re-time the path pieces left from ``start`` (on ``active``, a path move) from the
        state there: the geometry stays, only the speed along it changes.

        The speed and acceleration inside a piece are given. The change takes effect at the
        first of ``start`` and the next junctions (:meth:`_attempts`; all of the planned moves
        when ``patient``, e.g. a resume during the braking of a hold, else _JUNCTION_TRIES)
        from which the look-ahead's junction speed can be honoured; failing that, at the first
        where a profile fits at all (from the next junctions first: the planned profile
        through the active piece is known to fit). Refused if none fits.
        """
        if not self._pieces_from(start, active)[0] and not self._queue.has_vertices:
            self.finish_at(start, self._timeline.state_at(start).p[0])
            return
        junctions = len(self._timeline.moves) if patient else _JUNCTION_TRIES
        attempts = self._attempts(start, active, junctions)
        lenient = attempts[1:_JUNCTION_TRIES + 1] + attempts[:1]
        _first_that_fits([partial(self._retime, *attempt, strict=True) for attempt in attempts]
                         + [partial(self._retime, *attempt) for attempt in lenient])

    def _pieces_from(self, start: int, active: Move) -> tuple[list[PathPiece], float, float]:
        """The path pieces left from ``start`` on the path move ``active`` (the rest of its
        piece, the later moves' pieces, the pieces ahead), and sigma_dot, sigma_ddot there."""
        dt = self._timeline.dt
        tau = min(max((start - active.start) * dt + active.lead, 0.0), active.duration)
        sigma, speed, accel = active.path_state(tau)
        return self._pieces_after(active, [active.piece.cut(sigma)]), speed, accel

    def _pieces_after(self, move: Move, first: list[PathPiece]) -> list[PathPiece]:
        """``first``, then the pieces of the moves after ``move`` and the pieces ahead."""
        moves = self._timeline.moves
        # By identity: Move's dataclass equality compares arrays (ambiguous truth value).
        later = moves[next(i for i, kept in enumerate(moves) if kept is move) + 1:]
        pieces = first + [kept.piece.cut(kept.curve_from) for kept in later if kept.piece is not None]
        ahead = list(self._queue.ahead)
        if ahead and pieces and ahead[0].geometry is pieces[-1].geometry:
            ahead = ahead[1:]       # the rest of a piece a braking stopped inside
        return [piece for piece in pieces + ahead if piece.length >= MIN_SEGMENT]

    def _attempts(self, start: int, active: Move, junctions: int) -> list[Attempt]:
        """Where a change of the path move ``active`` may take effect: at ``start`` inside it,
        or at the ends of it and of the next path moves (at most ``junctions``), where the
        acceleration is zero."""
        pieces, speed, accel = self._pieces_from(start, active)
        attempts: list[Attempt] = [(start, 0.0, [], pieces, speed, accel)]
        moves = list(self._timeline.moves)
        first = next(i for i, move in enumerate(moves) if move is active)
        for index in range(first, min(first + junctions, len(moves))):
            move = moves[index]
            pieces = self._pieces_after(move, []) if move.piece is not None else []
            if not pieces:
                break
            speed = move.path_state(move.duration)[1]
            attempts.append((move.end, move.overrun if speed > 0.0 else 0.0, moves[:index + 1],
                             pieces, speed, 0.0))
        return attempts

    def _retime(self, start: int, lead: float, before: list[Move], pieces: list[PathPiece],
                speed: float, accel: float, strict: bool = False) -> None:
        """The moves become ``before`` and the first of ``pieces`` timed from (sigma_dot,
        sigma_ddot) = (``speed``, ``accel``) at ``lead`` s before sample ``start``; the rest of
        the pieces are ahead. Refused (PlanningError): the path and the moves as they were
        (``strict``: also when the piece cannot slow down to the look-ahead's speed)."""
        kept = self._queue.snapshot()
        self._queue.ahead = deque(pieces)
        self._queue.entry = (speed, accel)
        try:
            move, _ = self._timer.commit_piece(start, lead, strict=strict)
        except PlanningError:
            # Refused: the pieces ahead as they were (also the segments the look-ahead cut).
            self._queue.restore(kept)
            raise
        # With no move kept before it, the stream starts again at ``start``: later than the
        # next sample when the stream had ended at rest (see :meth:`Timeline.start_index`).
        self._timeline.replace(before + [move], start, restart=not before)

    # --- brakings -----------------------------------------------------------------------------
    def brake(self, start: int, keep_queue: bool) -> None:
        """Replace the plan from ``start`` on with a jerk-limited stop on the path."""
        timeline, queue = self._timeline, self._queue
        state = timeline.state_at(start)
        targets, caps = self.pending_targets(start)
        velocity, acceleration = state.v[0], state.a[0]
        speed = float(np.linalg.norm(velocity))
        active = timeline.active_move(start)
        on_path = active is not None and active.piece is not None
        if speed <= AT_REST and np.linalg.norm(acceleration) <= AT_REST:
            # At rest: on a path, the rest of it stays as pieces (the blend the tool is on).
            pieces = self._pieces_from(start, active)[0] if on_path and keep_queue else []
            if pieces:
                (queue_targets, queue_caps), opened = queue.queued(), queue.open
            else:
                queue_targets, queue_caps, opened = targets, caps, None
            self.finish_at(start, state.p[0])
            queue.ahead = deque(pieces)
            queue.set_queue(queue_targets if keep_queue else [], queue_caps if keep_queue else [])
            queue.open = opened
            return
        if on_path:
            try:
                self._path_brake(start, active, keep_queue)
                return
            except PlanningError:
                pass
        queue.ahead.clear()
        queue.open = None
        factor = self._speed_factor()
        try:
            move = self._builder.line_brake(start, state, targets[0], factor)
        except PlanningError:
            move = None
        if move is None:
            try:
                move = self._builder.free_move(start, state, None, factor)
            except PlanningError:
                # Fall back to the verified plan: stop at the end of the moves already started.
                timeline.replace([m for m in timeline.moves if m.start <= start], start)
                queue.set_queue(targets[1:] if keep_queue else [], caps[1:] if keep_queue else [])
                return
        timeline.replace([move], start, restart=True)
        queue.set_queue(targets if keep_queue else [], caps if keep_queue else [])

    def _path_brake(self, start: int, active: Move, keep_queue: bool) -> None:
        """Stop as soon as the limits allow along the path pieces from ``start`` (on
        ``active``): exactly on the path. The pieces after the stop are kept for a resume
        (the rest of the piece it stops in first). When the rest of the active piece leaves
        no braking (its acceleration cannot come to zero in it), the braking begins at one of
        the next junctions (:meth:`_attempts`)."""
        _first_that_fits([partial(self._brake_along, *attempt, keep_queue=keep_queue)
                          for attempt in self._attempts(start, active, _JUNCTION_TRIES)])

    def _brake_along(self, start: int, lead: float, before: list[Move], pieces: list[PathPiece],
                     speed: float, accel: float, keep_queue: bool) -> None:
        """The moves become ``before`` and a braking along ``pieces`` from (sigma_dot,
        sigma_ddot) = (``speed``, ``accel``) at ``lead`` s before sample ``start``."""
        moves: list[Move] = []
        index = start
        for count, piece in enumerate(pieces):
            limits = self._queue.piece_limits(piece, speed, full_speed=True)
            move, speed, stops = self._builder.piece_move(index, lead, piece, limits, speed,
                                                          accel, 0.0, brake=True)
            moves.append(move)
            accel = 0.0
            if stops or speed == 0.0:
                break
            index, lead = move.end, move.overrun
        else:
            raise PlanningError('the path ends before the motion can stop')
        self._timeline.replace(before + moves, start)
        stopped = pieces[count]
        rest = [stopped.cut(moves[-1].path_state(moves[-1].duration)[0])] + pieces[count + 1:]
        self._queue.ahead = deque(piece for piece in rest if piece.length >= MIN_SEGMENT)
        if not keep_queue:
            self._queue.drop()
        self._queue.entry = (0.0, 0.0)


def _first_that_fits(changes: list[Callable[[], None]]) -> None:
    """Run ``changes`` in order until one does not raise PlanningError (each leaves the plan as
    it was when it does); the last refusal if none fits."""
    refusal = PlanningError('nothing left to re-plan')
    for change in changes:
        try:
            change()
            return
        except PlanningError as error:
            refusal = error
    raise refusal


def _drop_reached(position: FloatArray, targets: list[FloatArray]) -> list[FloatArray]:
    """``targets`` without the leading ones within MIN_SEGMENT of ``position``."""
    while targets and np.linalg.norm(targets[0] - position) < MIN_SEGMENT:
        targets = targets[1:]
    return targets
