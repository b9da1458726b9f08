"""Timing the path pieces onto the timeline, just ahead of the sampling (pure).

Each piece ahead becomes a 1-DoF Ruckig profile of its path parameter from the speed the last
move left it at to the junction speed the look-ahead allows
(:func:`~orthoglide_ros.motion.lookahead.first_junction_speed`). The pieces one call times are
planned first and verified together; a piece that cannot be made to pass ends the path with a
verified braking (the planner's ``fault``). docs/planning.md, "Paths: look-ahead, corners, exact
stop".
"""
from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.motion.builder import OVERSHOOT, MoveBuilder
from orthoglide_ros.motion.lookahead import exit_speed_range, first_junction_speed
from orthoglide_ros.motion.moves import Move, States
from orthoglide_ros.motion.pathqueue import PathQueue
from orthoglide_ros.motion.timeline import Timeline
from orthoglide_ros.motion.verify import Verifier


class PathTimer:
    """Commits the pieces of ``queue`` to ``timeline`` as verified moves."""

    def __init__(self, timeline: Timeline, queue: PathQueue, builder: MoveBuilder,
                 verifier: Verifier, speed_factor: Callable[[], float]) -> None:
        self._timeline = timeline
        self._queue = queue
        self._builder = builder
        self._verifier = verifier
        self._speed_factor = speed_factor
        self.fault: str | None = None   # why a queued path was abandoned (cleared by a command)

    def commit_piece(self, start: int, lead: float, defer: bool = False, strict: bool = False
                     ) -> tuple[Move, bool]:
        """Time the first piece ahead from the queue's entry state to the junction speed that
        the look-ahead allows; it begins ``lead`` s before sample ``start``.

        ``defer``: a piece that :meth:`MoveBuilder.piece_move` would plan is planned as its
        first attempt and not verified. ``strict``: refused (PlanningError) when the piece
        cannot slow down to the look-ahead's speed (its lowest exit speed is taken otherwise).
        Returns (move, whether its verification is deferred)."""
        queue = self._queue
        queue.fill_window()
        pieces = queue.ahead
        factor = self._speed_factor()
        if factor not in pieces[-1].limits:
            queue.batch_limits(list(pieces))    # a new speed factor: all at once
        speed, accel = queue.entry
        limits = [queue.piece_limits(pieces[0], speed)]
        if speed > limits[0].velocity:
            # Faster than the speed factor now allows: slow down with the full-speed budget.
            limits[0] = queue.piece_limits(pieces[0], speed, full_speed=True)
        piece = pieces[0]
        # A speed above what the look-ahead wants now (a lower speed factor) comes down as
        # quickly as the piece allows.
        wanted = first_junction_speed(speed, pieces, limits[0], queue.piece_limits, factor)
        # From inside a piece (a re-plan) the acceleration must first come to zero.
        span = exit_speed_range(speed, accel, piece.length, limits[0])
        exit_speed = wanted
        if span is not None:
            exit_speed = min(exit_speed, span[1])
            if len(pieces) > 1 and not piece.stops:
                exit_speed = max(exit_speed, span[0])
        deferred = False
        if exit_speed == 0.0 and not piece.is_blend:
            move = self._builder.line_move(start, piece.point(piece.begin), piece.geometry.end,
                                           speed, accel, factor, lead, piece)
        elif span is None:
            raise PlanningError('the acceleration cannot come to zero within the path piece')
        elif defer:
            move = self._builder.piece_profile(start, lead, piece, replace(
                limits[0], velocity=max(limits[0].velocity, exit_speed)), speed, accel, exit_speed)
            deferred = True
        else:
            move, exit_speed, _ = self._builder.piece_move(start, lead, piece, limits[0], speed,
                                                           accel, exit_speed)
        if strict and exit_speed > wanted:
            raise PlanningError('the path piece cannot slow down to the look-ahead speed')
        queue.ahead.popleft()
        queue.entry = (exit_speed, 0.0)
        return move, deferred

    def extend(self, until: int) -> None:
        """Time path pieces until the planned moves reach past ``until``.

        The pieces of one call are planned first and verified together (one actuator and one
        guard evaluation over all their samples); from the first that does not pass, they are
        planned again one at a time, each verified before the next (as
        :meth:`MoveBuilder.piece_move`).
        """
        timeline, queue = self._timeline, self._queue
        careful = False     # the next piece is verified on its own (a batch failed at it)
        while True:
            pending: list[tuple[int, tuple[float, float]]] = []
            error: PlanningError | None = None
            while queue.pending:
                last = timeline.moves[-1]
                if last.end > until + 1:
                    break
                start, lead = self._after(last)
                entry_before = queue.entry
                try:
                    move, deferred = self.commit_piece(start, lead, defer=not careful)
                except PlanningError as caught:
                    error = caught
                    break
                careful = False
                timeline.append(move)
                if deferred:
                    pending.append((len(timeline.moves) - 1, entry_before))
            if pending and not self._verify_deferred(pending):
                careful = True
                continue
            if error is not None:
                self._abandon_path(error)
            return

    def _after(self, last: Move) -> tuple[int, float]:
        """Where the next piece begins after ``last``: its end sample and lead when the path
        moves on, else (at rest) not before the next sample to produce."""
        if self._queue.entry[0] > 0.0:
            return last.end, last.overrun
        return max(last.end, self._timeline.next_index), 0.0

    def _abandon_path(self, error: PlanningError) -> None:
        """What is planned is verified; end the motion there (braking if moving), say why."""
        last = self._timeline.moves[-1]
        moving = self._queue.entry[0] > 0.0
        start, lead = self._after(last)
        self.fault = f'path abandoned after {last.final}: {error}'
        self._queue.drop()
        if moving:
            position, velocity, acceleration = last.at(last.duration)
            state = States(*(x[np.newaxis, :] for x in (position, velocity, acceleration)),
                           np.zeros((1, 3)))
            self._timeline.append(self._builder.free_move(start, state, None,
                                                          self._speed_factor(), lead))

    def _verify_deferred(self, pending: list[tuple[int, tuple[float, float]]]) -> bool:
        """Check the moves planned without verification (their index in the moves, the entry
        state before each) on every sample; on the first that fails, put it and the later ones
        back (pieces ahead, entry state) and return False."""
        timeline = self._timeline
        moves = [timeline.moves[index] for index, _ in pending]
        grids = [move.grid_states for move in moves]
        sizes = np.array([len(grid.p) for grid in grids])
        owner = np.repeat(np.arange(len(moves)), sizes)
        states = States(*(np.concatenate([getattr(grid, name) for grid in grids])
                          for name in ('p', 'v', 'a', 'j')))
        bad = len(moves)
        for number, move in enumerate(moves):
            low, high = move.travel
            if low < -OVERSHOOT or high > move.piece.length + OVERSHOOT:
                bad = number
                break
        try:
            over = np.flatnonzero(self._verifier.time_scales(states) > 1.0)
            if over.size:
                bad = min(bad, int(owner[over[0]]))
            verdict = self._verifier.guard_verdict(states.p)
            if not verdict.ok:
                bad = min(bad, int(owner[verdict.index]) if verdict.index is not None else 0)
        except PlanningError:
            bad = 0
        if bad == len(moves):
            return True
        first, entry_before = pending[bad]
        for index, _ in reversed(pending[bad:]):
            self._queue.ahead.appendleft(timeline.moves[index].piece)
        timeline.truncate(first)
        self._queue.entry = entry_before
        return False
