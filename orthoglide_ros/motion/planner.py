"""Jerk-limited Cartesian motion with Ruckig that never exceeds the actuators' limits (pure).

Method (docs/planning.md):

- Each straight segment is a 1-DoF Ruckig move along its line with Cartesian limits derived from
  the exact IK derivatives along it (:mod:`orthoglide_ros.motion.moves`, seed eq. 4b).
- Every move is then sampled on the output grid and checked in actuator space through
  :func:`~orthoglide_ros.core.kinematics.actuator_derivatives`; when a sample exceeds a limit the
  move is time-scaled (V/c, A/c^2, J/c^3, which divides rho_dot by c, rho_ddot by c^2 and
  rho_dddot by c^3) and planned again, and a move that keeps clear of the limits is sped up the
  same way. Nothing is emitted that has not passed this check and the guard rules
  (:mod:`orthoglide_ros.safety.rules`).
- A path is a queue of vertices. Nearly collinear vertices are merged into one chord; each
  corner is passed along a blend curve of the junction tolerance, and every piece (straight or
  blend) is a 1-DoF Ruckig profile of its path parameter between junction speeds chosen by a
  look-ahead over the queue (:mod:`orthoglide_ros.motion.lookahead`): the tool never goes faster than
  it can stop at the end of what is planned. ``exact_stop`` stops at every vertex instead.
  Holds, stops and speed changes on a path re-plan the speed along the same pieces.
- The cost of a call is bounded (docs/planning.md, "Cost per call"): a call cuts at most a few
  pieces ahead (the look-ahead then plans to stop sooner), the backward pass is kept on the
  pieces and recomputed from the window's end only until it repeats, and the pieces a call
  times, like the chords a cut batch merges, are checked together in one evaluation.
- A re-plan (new target, hold, resume, stop, speed factor) starts from the reference state at an
  index on the sample grid: 1-DoF along the line when that state is collinear with the new
  direction (still exactly straight), otherwise 3-DoF Ruckig from (p, v, a) (continuous, but not
  straight; checked by the guard rules on every sample).

Times are integer sample indices n on an absolute grid: sample n is executed at
n * sample_period (ns since the clock's epoch).
"""
from __future__ import annotations

import math
from collections import deque
from functools import partial
from itertools import islice
from dataclasses import dataclass, replace
from typing import Callable, Iterable

import numpy as np

from orthoglide_ros.core.chunk import AT_REST as _AT_REST, TrajectoryChunk
from orthoglide_ros.core.errors import KinematicsError, PlanningError
from orthoglide_ros.safety.rules import GuardLimits, check_positions
from orthoglide_ros.core.kinematics import FloatArray, actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import TrajectorySettings
from orthoglide_ros.motion.lookahead import (
    Blend, Line, PathPiece, blend_half_length, exit_speed_range, first_junction_speed,
    speed_change_distance,
)
from orthoglide_ros.motion.moves import (
    LIMIT_POINTS, Move, States, limits_from_frames, line_limits, ruckig_trajectory,
)
from orthoglide_ros.motion.types import CartesianLimits

_SCALE_ATTEMPTS = 8           # time-scaling re-plans before a move is given up
_SCALE_MARGIN = 1.001         # extra time scaling on each re-plan
_SPEED_UP_MIN = 1.01          # a move is sped up only when that gains at least 1 %
# Most time scaling of a path piece's limits: its entry state is fixed, so beyond this the
# profiles only grow longer (a braking from a high acceleration: tens of seconds, each
# evaluated on every sample) without fitting better.
_MAX_PIECE_SLOWING = 4.0
_MERGE_LOOKAHEAD = 1000       # most queued vertices merged into one chord
_MIN_SEGMENT = 1e-9           # m, shorter segments are dropped
_MIN_SPEED_FACTOR = 1e-3      # at or below this the motion holds (speed scale 0)
_WINDOW_PIECES = 400          # most path pieces the look-ahead plans over
_CUT_PER_CALL = 12            # most pieces cut per planner call (beyond the two a commit needs)
_CHORD_CHECK_POINTS = 17      # points where a merged chord is checked with the guard rules
_CUT_BATCH = 4                # segments cut between two checks of the window (limits batched)
_OVERSHOOT = 1e-9             # m a piece's profile may pass its end (rounding)
_COLLINEAR = 1e-9             # relative perpendicular part of v, a for a line re-plan
_JUNCTION_TRIES = 3           # later junctions a path re-plan may take effect at instead


@dataclass(frozen=True)
class PlannerSettings:
    """The trajectory.* parameters the planner uses (SI units)."""

    sample_period: float          # s between samples
    replan_window: float          # s: a re-plan may replace at most this much already sampled
    exact_stop: bool              # stop at every corner instead of blending
    junction_tolerance: float     # m: largest distance from the programmed polyline
    max_path_segments: int
    jerk_tolerance: float         # allowed relative excess of actuator jerk on a sample
    feed_override: float          # initial feed override, [0, 2]
    rapid_override: float = 1.0   # initial rapid override, [0, 1]

    @classmethod
    def from_settings(cls, trajectory: TrajectorySettings) -> 'PlannerSettings':
        return cls(sample_period=trajectory.sample_period,
                   replan_window=trajectory.lead_time,
                   exact_stop=trajectory.exact_stop,
                   junction_tolerance=trajectory.junction_tolerance,
                   max_path_segments=trajectory.max_path_segments,
                   jerk_tolerance=trajectory.jerk_tolerance,
                   feed_override=trajectory.feed_override,
                   rapid_override=trajectory.rapid_override)

    @property
    def period_ns(self) -> int:
        return int(round(self.sample_period * 1e9))


class Planner:
    """The reference trajectory of the tool: a chain of moves, a queue of targets, sampling.

    Not thread-safe; the node calls it from one executor thread. Commands take ``at``, the
    earliest sample index at which a change may take effect (the node passes now + its re-plan
    delay); a change replaces samples already produced from that index on (at most the
    re-plan window back).
    """

    def __init__(self, machine: MachineDescription, guard: GuardLimits,
                 settings: PlannerSettings) -> None:
        self._machine = machine
        self._guard = guard
        self._settings = settings
        self._dt = settings.period_ns * 1e-9
        self._position: FloatArray | None = None   # reference position while idle
        self._moves: list[Move] = []
        self._queue: deque[FloatArray] = deque()     # path vertices not yet cut into pieces
        # The speed cap of the segment ending at each queued vertex (m/s at a speed factor of
        # 1; inf: none), kept in step with the queue.
        self._caps: deque[float] = deque()
        self._ahead: deque[PathPiece] = deque()       # path pieces not yet timed
        # The segment being cut into pieces: (where its straight part starts, its end vertex,
        # the room it leaves for the blend at that vertex, m, its speed cap, m/s); None when the
        # path is all cut.
        self._open: tuple[FloatArray, FloatArray, float, float] | None = None
        self._exit = (0.0, 0.0)         # sigma_dot, sigma_ddot at the end of the last move
        self._holding = False
        self._hold_by_user = False      # held by hold() rather than by a speed factor of 0
        self._next = 0                               # next sample index to produce
        self._cut_budget = _CUT_PER_CALL  # pieces this call may still cut (reset per call)
        self._merge_hint = 0            # vertices the last chord took in
        # While a batch of segments is cut: the vertices taken off the queue and the merged
        # chords whose guard check is deferred to the end of the batch (else None).
        self._popped: list[tuple[FloatArray, float]] | None = None
        self._chords: list[tuple[FloatArray, FloatArray]] | None = None
        self._feed_override = settings.feed_override
        self._rapid_override = settings.rapid_override
        self._rapid = False             # the motion is a rapid: the rapid override scales it
        self._free_cap = math.inf       # speed cap of the target of the last 3-DoF move, m/s
        self._tolerance = settings.junction_tolerance   # m, of the path being followed
        self._speed_scale = 1.0
        self._ended = False             # the last sample (at rest) of the moves has been produced
        self.fault: str | None = None   # why a queued path was abandoned (cleared by a command)

    # --- configuration ------------------------------------------------------------------------
    @property
    def settings(self) -> PlannerSettings:
        return self._settings

    def configure(self, machine: MachineDescription, guard: GuardLimits,
                  settings: PlannerSettings) -> None:
        """New limits, guard thresholds and settings for the moves planned from now on.

        The sample period cannot change; new overrides are applied with
        :meth:`set_feed_override` and :meth:`set_rapid_override`, not here.
        """
        if settings.period_ns != self._settings.period_ns:
            raise PlanningError('the sample period cannot change while the planner runs')
        self._machine = machine
        self._guard = guard
        self._settings = replace(settings, feed_override=self._feed_override,
                                 rapid_override=self._rapid_override)

    def reset(self, position: FloatArray) -> None:
        """Re-initialise the reference at rest at a measured ``position`` (m).

        Only once the stream has ended at rest (idle, or held at rest): a held motion and the
        rest of its path are dropped, since they continue from a reference the machine is not at.
        """
        if self._moves and not self._ended:
            raise PlanningError('cannot re-synchronise while moving')
        position = np.asarray(position, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise PlanningError(f're-synchronisation position must be 3 finite values, got {position}')
        self._position = position.copy()
        self._drop_motion()

    # --- what the node reports ----------------------------------------------------------------
    @property
    def ready(self) -> bool:
        return self._position is not None

    @property
    def state(self) -> str:
        if self._holding:
            return 'holding'
        return 'moving' if self._moves else 'idle'

    @property
    def next_index(self) -> int:
        return self._next

    @property
    def position(self) -> FloatArray | None:
        """Reference position at rest when idle (m); None before the first reset."""
        return None if self._position is None else self._position.copy()

    def abandon(self) -> None:
        """Drop the motion and the rest of its path at once, without a stop of its own.

        For when the machine is being stopped by someone else and nothing sent from here will
        be executed (the guard has halted: it sends its own stop and refuses every chunk until
        reset). The reference keeps its last rest position until :meth:`reset` gives the
        measured one.
        """
        if self._moves and self._position is not None:
            self._position = self._moves[-1].final.copy()
        self._drop_motion()

    @property
    def rest_position(self) -> FloatArray | None:
        """Where the stream produced so far rests (m): idle, or held or done at rest; else None."""
        if not self._moves:
            return self.position
        return self._moves[-1].final.copy() if self._ended else None

    @property
    def target(self) -> FloatArray | None:
        """Where the queued motion ends (m), or None when there is nothing to do."""
        if self._queue:
            return self._queue[-1].copy()
        if self._open is not None:
            return self._open[1].copy()
        if self._ahead:
            return self._ahead[-1].target.copy()
        return self._moves[-1].target.copy() if self._moves else None

    @property
    def speed_factor(self) -> float:
        """The override of the motion (rapid or feed) times the guard's speed scale."""
        override = self._rapid_override if self._rapid else self._feed_override
        return override * self._speed_scale

    def position_at(self, index: int) -> FloatArray:
        """The reference position at sample ``index`` (m): where the planned motion is then (the
        rest position when idle). For progress along a path, not for control."""
        return self._state_at(index).p[0].copy()

    def remaining_time(self, now: int) -> float:
        """Time from sample ``now`` until the planned moves end, s (queued segments not counted)."""
        return max(0, self._moves[-1].end - now) * self._dt if self._moves else 0.0

    # --- commands -----------------------------------------------------------------------------
    def move_to(self, target: FloatArray, at: int, speed: float | None = None,
                rapid: bool = False) -> None:
        """A single straight move (a re-plan if moving); raises PlanningError when refused.

        ``speed`` and ``rapid`` as in :meth:`follow`."""
        self.follow([target], at, None if speed is None else [speed], rapid)

    def follow(self, points: Iterable[FloatArray], at: int,
               speeds: Iterable[float] | None = None, rapid: bool = False,
               tolerance: float | None = None) -> None:
        """Move through ``points`` in order (a queue of straight segments).

        ``speeds[i]`` (m/s, > 0, inf for none) caps the tool's Cartesian speed on the segment
        ending at ``points[i]`` (a programmed feed): the feed override scales the caps (up to
        2), the machine's limits (the feed limit limits.max_feed_velocity, the actuators') always
        win, and a blend at a vertex keeps the lower cap of its two segments. ``rapid``: the
        motion is scaled by the rapid override instead of the feed override (a G0). Without
        either, the motion runs as fast as the machine allows times the feed override.
        ``tolerance`` (m, > 0): the junction tolerance of this path (a program's G64 P; None:
        the settings' junction_tolerance).
        """
        if self._position is None:
            raise PlanningError('no measured state yet (waiting for joint_states)')
        targets = np.asarray(list(points), dtype=np.float64)
        if targets.size == 0:
            raise PlanningError('the path is empty')
        if targets.ndim != 2 or targets.shape[1] != 3:
            raise PlanningError(f'points must have 3 coordinates, got shape {targets.shape}')
        if len(targets) > self._settings.max_path_segments:
            raise PlanningError(f'the path has {len(targets)} segments, more than '
                                f'max_path_segments = {self._settings.max_path_segments}')
        caps = [math.inf] * len(targets) if speeds is None else [float(v) for v in speeds]
        if len(caps) != len(targets):
            raise PlanningError(f'{len(caps)} speeds for {len(targets)} points')
        if not all(cap > 0.0 and not math.isnan(cap) for cap in caps):
            raise PlanningError('every speed cap must be > 0 (inf for none)')
        if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0.0):
            raise PlanningError(f'the path tolerance must be > 0, got {tolerance}')
        start = self._start_index(at)
        origin = self._state_at(start).p[0]
        self._validate_polyline(np.vstack([origin, targets]))
        kept = self._rapid
        self._rapid = rapid
        if self.speed_factor <= _MIN_SPEED_FACTOR:
            self._rapid = kept
            raise PlanningError(f'the speed factor ({"rapid" if rapid else "feed"} override x '
                                f'speed scale) is 0')
        self._cut_budget = _CUT_PER_CALL
        self._free_cap = math.inf
        kept_tolerance = self._tolerance
        self._tolerance = self._settings.junction_tolerance if tolerance is None else tolerance
        try:
            self._replan(start, list(targets), caps)
        except PlanningError:
            self._rapid, self._tolerance = kept, kept_tolerance
            raise
        self._holding = self._hold_by_user = False
        self.fault = None

    def hold(self, at: int) -> None:
        """Decelerate to rest on the path (jerk-limited); the queue is kept for resume()."""
        if not self._moves and not self._holding:
            raise PlanningError('not moving')
        self._hold_by_user = True
        self._enter_hold(at)

    def resume(self, at: int) -> None:
        """Continue a held motion from where it is (a speed factor of 0 keeps holding it)."""
        if not self._holding:
            raise PlanningError('not holding')
        self._hold_by_user = False
        if self.speed_factor > _MIN_SPEED_FACTOR:
            self._leave_hold(at)

    def stop(self, at: int) -> None:
        """Decelerate to rest and drop the queue."""
        if not self._moves:
            self._drop_path()
            self._holding = self._hold_by_user = False
            return
        self._brake(self._start_index(at), keep_queue=False)
        self._drop_path()
        self._holding = self._hold_by_user = False

    def set_feed_override(self, value: float, at: int) -> None:
        """The dynamic feed override in [0, 2]: re-plans a feed motion smoothly."""
        self._set_factors(value, self._rapid_override, self._speed_scale, at)

    def set_rapid_override(self, value: float, at: int) -> None:
        """The dynamic rapid override in [0, 1]: re-plans a rapid motion smoothly."""
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise PlanningError(f'rapid_override must be in [0, 1], got {value}')
        self._set_factors(self._feed_override, value, self._speed_scale, at)

    def set_speed_scale(self, value: float, at: int) -> None:
        """The guard's speed scale in [0, 1]: 0 holds, a larger value resumes."""
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise PlanningError(f'speed_scale must be in [0, 1], got {value}')
        self._set_factors(self._feed_override, self._rapid_override, value, at)

    # --- sampling -----------------------------------------------------------------------------
    def sample(self, count: int) -> TrajectoryChunk | None:
        """The next ``count`` samples (fewer when the motion ends with its sample at rest).

        Returns None when there is nothing to send (idle, or held at rest).
        """
        if not self._moves or self._ended:
            return None
        self._cut_budget = _CUT_PER_CALL
        until = self._next + count - 1
        self._extend(until)
        chain_ends = self._holding or not self._path_pending
        last = min(until, self._moves[-1].end) if chain_ends else until
        indices = np.arange(self._next, last + 1)
        states = self._sum_states(indices)
        chunk = TrajectoryChunk(stamp_ns=self._next * self._settings.period_ns,
                                time_from_start=(indices - self._next) * self._dt,
                                positions=states.p, velocities=states.v, accelerations=states.a)
        self._next = last + 1
        self._ended = chain_ends and last == self._moves[-1].end
        self._prune()
        return chunk

    def advance(self, now: int) -> None:
        """The clock is at sample ``now``: once the last sample sent is due, the motion is over.

        Until then the motion can still be re-planned, held or stopped (its samples may still be
        replaced), and the state stays 'moving'.
        """
        if self._ended and now >= self._next - 1:
            self._position = self._moves[-1].final
            self._moves = []
            self._ended = False

    # --- internals ----------------------------------------------------------------------------
    def _start_index(self, at: int) -> int:
        """Where a change takes effect: ``at``, but within the samples not too long produced."""
        if not self._moves or (self._ended and at >= self._moves[-1].end):
            # The stream has ended at rest (held or done) by ``at``: the change starts at ``at``,
            # never sooner, so that it gets the whole replan delay downstream (the sample after
            # the rest one could be due within milliseconds).
            return max(at, self._next)
        window = int(round(self._settings.replan_window / self._dt))
        # Not before the first move kept: earlier samples belong to a motion no longer known
        # (a hold that ended before a resume).
        start = max(min(at, self._next), self._next - window, self._moves[0].start)
        # Prefer a single active move (collinear state, straight re-plan) over a blend.
        for previous, move in zip(self._moves, self._moves[1:]):
            if move.start <= start < previous.end and previous.end <= self._next:
                start = previous.end
        return start

    def _sum_states(self, indices: np.ndarray) -> States:
        """The reference at ``indices``: chain origin plus every move's displacement."""
        total = self._moves[0].states(indices)      # fresh arrays: summed in place
        p, v, a, j = total.p, total.v, total.a, total.j
        first, last = int(indices[0]), int(indices[-1])
        for move in self._moves[1:]:
            if move.start > last:
                continue      # not begun: no displacement
            if move.end <= first:
                p += move.displacement
                continue
            states = move.states(indices)
            p += states.p - move.origin
            v += states.v
            a += states.a
            j += states.j
        return total

    def _state_at(self, index: int) -> States:
        if not self._moves:
            zero = np.zeros((1, 3))
            return States(self._position[np.newaxis, :].copy(), zero, zero, zero)
        return self._sum_states(np.array([index]))

    def _pending_targets(self, index: int) -> tuple[list[FloatArray], list[float]]:
        """Vertices not reached at ``index`` and their speed caps: the current move's target,
        later moves', the pieces not yet timed, the segment being cut, the queue (each once,
        with the lowest cap it came with)."""
        def cap_of(move: Move) -> float:
            return move.piece.cap if move.piece is not None else self._free_cap
        started = [move for move in self._moves if move.start <= index]
        later = [(move.target, cap_of(move)) for move in self._moves if move.start > index]
        current = [(started[-1].target, cap_of(started[-1]))] if started else []
        ahead = [(piece.target, piece.cap) for piece in self._ahead]
        cutting = [(self._open[1], self._open[3])] if self._open is not None else []
        targets: list[FloatArray] = []
        caps: list[float] = []
        for target, cap in current + later + ahead + cutting + list(zip(self._queue, self._caps)):
            if not targets or np.linalg.norm(target - targets[-1]) >= _MIN_SEGMENT:
                targets.append(target)
                caps.append(cap)
            else:
                caps[-1] = min(caps[-1], cap)
        return targets, caps

    def _active_move(self, index: int) -> Move | None:
        """The move the reference is on at ``index`` (the last one begun by then)."""
        started = [move for move in self._moves if move.start <= index]
        return started[-1] if started else None

    @property
    def _path_pending(self) -> bool:
        """Is part of a path still to be timed (pieces, a segment being cut, vertices)?"""
        return bool(self._ahead) or self._open is not None or bool(self._queue)

    def _drop_path(self) -> None:
        self._queue.clear()
        self._caps.clear()
        self._ahead.clear()
        self._open = None
        self._exit = (0.0, 0.0)

    def _drop_motion(self) -> None:
        """No moves, no path, not held: idle at ``self._position``."""
        self._moves = []
        self._ended = False
        self._drop_path()
        self._holding = self._hold_by_user = False

    def _prune(self) -> None:
        """Drop moves over long enough ago that no re-plan can reach back to them."""
        window = int(round(self._settings.replan_window / self._dt))
        while len(self._moves) > 1 and self._moves[0].end < self._next - window - 1:
            self._moves.pop(0)

    def _validate_polyline(self, points: FloatArray) -> None:
        """Guard rules on every programmed segment, checked at the guard's step, in one call."""
        if not np.all(np.isfinite(points)):
            index = int(np.argwhere(~np.isfinite(points))[0][0])
            raise PlanningError(f'point {index - 1} is NaN or Inf')
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        counts = np.maximum(2, np.ceil(lengths / self._guard.segment_check_step).astype(int) + 1)
        owner = np.repeat(np.arange(len(lengths)), counts)
        starts = np.cumsum(counts) - counts
        fractions = (np.arange(int(counts.sum())) - starts[owner]) / (counts[owner] - 1)
        # Each vertex once: a segment's start is the previous one's end.
        once = fractions > 0.0
        once[0] = True
        owner, fractions = owner[once], fractions[once]
        dense = points[owner] + fractions[:, np.newaxis] * (points[owner + 1] - points[owner])
        verdict = check_positions(self._machine, self._guard, dense)
        if not verdict.ok:
            where = 'target' if len(lengths) == 1 else (
                f'segment {int(owner[verdict.index])}' if verdict.index is not None else 'path')
            raise PlanningError(f'{where} refused: {verdict.reason}')

    def _enter_hold(self, at: int) -> None:
        if not self._holding:
            self._brake(self._start_index(at), keep_queue=True)
            self._holding = True

    def _leave_hold(self, at: int) -> None:
        start = self._start_index(at)
        self._holding = False
        try:
            self._replan_remaining(start, patient=True)
        except PlanningError:
            self._holding = True    # refused: still held, the braking as planned
            raise

    def _set_factors(self, feed_override: float, rapid_override: float, speed_scale: float,
                     at: int) -> None:
        """A new speed factor: hold at 0, resume from a 0 hold, else re-plan what is left."""
        before = self.speed_factor
        kept = (self._feed_override, self._rapid_override, self._speed_scale)
        self._feed_override, self._rapid_override, self._speed_scale = (
            feed_override, rapid_override, speed_scale)
        after = self.speed_factor
        try:
            if after <= _MIN_SPEED_FACTOR:
                if self._moves or self._holding:
                    self._enter_hold(at)
            elif self._holding:
                if not self._hold_by_user:
                    self._leave_hold(at)
            elif self._moves and abs(after - before) > 1e-3 * before:
                self._replan_remaining(self._start_index(at))
        except PlanningError:
            # Refused: the motion goes on as planned, at the factors it was planned with.
            self._feed_override, self._rapid_override, self._speed_scale = kept
            raise

    def _replan_remaining(self, start: int, patient: bool = False) -> None:
        """Re-plan what is left from ``start``: along the same path pieces when on a path
        (``patient``: see :meth:`_replan_path`)."""
        active = self._active_move(start)
        if active is not None and active.piece is not None:
            self._replan_path(start, active, patient)
        elif self._ahead:
            # Held at rest on a path (the braking over, or a hold at rest): on along the pieces
            # from rest.
            self._exit = (0.0, 0.0)
            self._moves = [self._commit_piece(start, 0.0)[0]]
            self._next = start
            self._ended = False
        else:
            self._replan(start, *self._pending_targets(start))

    def _pieces_from(self, start: int, active: Move) -> tuple[list[PathPiece], float, float]:
        """The path pieces left from ``start`` on the path move ``active`` (the rest of its
        piece, the later moves' pieces, the pieces ahead), and sigma_dot, sigma_ddot there."""
        tau = min(max((start - active.start) * self._dt + active.lead, 0.0), active.duration)
        sigma, speed, accel = active.path_state(tau)
        return self._pieces_after(active, [active.piece.cut(sigma)]), speed, accel

    def _pieces_after(self, move: Move, first: list[PathPiece]) -> list[PathPiece]:
        """``first``, then the pieces of the moves after ``move`` and the pieces ahead."""
        # By identity: Move's dataclass equality compares arrays (ambiguous truth value).
        later = self._moves[next(i for i, kept in enumerate(self._moves) if kept is move) + 1:]
        pieces = first + [kept.piece.cut(kept.curve_from) for kept in later if kept.piece is not None]
        ahead = list(self._ahead)
        if ahead and pieces and ahead[0].geometry is pieces[-1].geometry:
            ahead = ahead[1:]       # the rest of a piece a braking stopped inside
        return [piece for piece in pieces + ahead if piece.length >= _MIN_SEGMENT]

    def _replan(self, start: int, targets: list[FloatArray], caps: list[float]) -> None:
        """From the reference state at ``start`` through ``targets`` (a new path, the segments
        capped at ``caps``).

        Straight along the first segment when the state is collinear with it (or at rest),
        else a 3-DoF move to the first target at rest; refused (PlanningError), the current
        motion and its path go on unchanged.
        """
        state = self._state_at(start)
        reached = len(targets)
        targets = self._drop_reached(state.p[0], targets)
        caps = caps[reached - len(targets):]
        at_rest = (np.linalg.norm(state.v) <= _AT_REST and np.linalg.norm(state.a) <= _AT_REST)
        if not targets and at_rest:
            self._finish_at(start, state.p[0])
            return
        kept = self._path_snapshot()
        try:
            if not targets:
                # Moving with nothing left to reach (a target equal to where it is): brake.
                self._drop_path()
                move = self._free_move(start, state, None)
            else:
                move = self._move_from_state(start, state, targets, caps)
        except PlanningError:
            # Refused: the current motion and its path go on.
            self._restore_path(kept)
            raise
        self._moves = [move]
        self._next = start
        self._ended = False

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
        if not self._pieces_from(start, active)[0] and not self._queue and self._open is None:
            self._finish_at(start, self._state_at(start).p[0])
            return
        attempts = self._attempts(start, active, len(self._moves) if patient else _JUNCTION_TRIES)
        lenient = attempts[1:_JUNCTION_TRIES + 1] + attempts[:1]
        self._first_that_fits([partial(self._retime, *attempt, strict=True) for attempt in attempts]
                              + [partial(self._retime, *attempt) for attempt in lenient])

    @staticmethod
    def _first_that_fits(changes: list[Callable[[], None]]) -> None:
        """Run ``changes`` in order until one does not raise PlanningError (each leaves the
        plan as it was when it does); the last refusal if none fits."""
        refusal = PlanningError('nothing left to re-plan')
        for change in changes:
            try:
                change()
                return
            except PlanningError as error:
                refusal = error
        raise refusal

    def _attempts(self, start: int, active: Move, junctions: int
                  ) -> list[tuple[int, float, list[Move], list[PathPiece], float, float]]:
        """Where a change of the path move ``active`` may take effect: at ``start`` inside it,
        or at the ends of it and of the next path moves (at most ``junctions``), where the
        acceleration is zero. Each: (sample, lead (see :class:`Move`), the moves kept before
        it, the pieces from there, sigma_dot, sigma_ddot)."""
        pieces, speed, accel = self._pieces_from(start, active)
        attempts = [(start, 0.0, [], pieces, speed, accel)]
        moves = list(self._moves)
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
        kept = self._path_snapshot()
        self._ahead = deque(pieces)
        self._exit = (speed, accel)
        try:
            move, _ = self._commit_piece(start, lead, strict=strict)
        except PlanningError:
            # Refused: the pieces ahead as they were (also the segments the look-ahead cut).
            self._restore_path(kept)
            raise
        self._moves = before + [move]
        # With no move kept before it, the stream starts again at ``start``: later than the
        # next sample when the stream had ended at rest (see :meth:`_start_index`).
        self._next = min(self._next, start) if before else start
        self._ended = False

    def _path_snapshot(self) -> tuple[list[FloatArray], list[float], list[PathPiece],
                                      tuple[FloatArray, FloatArray, float, float] | None,
                                      tuple[float, float]]:
        """What a refused re-plan puts back: the queue and its caps, the pieces ahead, the open
        segment and the exit state."""
        return list(self._queue), list(self._caps), list(self._ahead), self._open, self._exit

    def _restore_path(self, kept: tuple[list[FloatArray], list[float], list[PathPiece],
                                        tuple[FloatArray, FloatArray, float, float] | None,
                                        tuple[float, float]]) -> None:
        queue, caps, ahead, self._open, self._exit = kept
        self._set_queue(queue, caps)
        self._ahead = deque(ahead)

    def _set_queue(self, targets: list[FloatArray], caps: list[float]) -> None:
        """The queue becomes ``targets`` with their speed caps."""
        self._queue, self._caps = deque(targets), deque(caps)

    def _cap_velocity(self, cap: float, factor: float) -> float:
        """The speed a cap allows at speed ``factor``, m/s: cap x factor, never past the feed
        limit (inf without a cap)."""
        return min(cap * factor, self._machine.max_feed_velocity) if math.isfinite(cap) else math.inf

    def _finish_at(self, start: int, position: FloatArray) -> None:
        """At rest at ``start`` with nothing to do: the stream ends with a sample there.

        Samples already produced after ``start`` are replaced by that one sample at rest, unless
        the motion has already ended at rest by then.
        """
        self._drop_path()
        if not self._moves:
            self._position = position.copy()
            return
        if self._ended and start >= self._moves[-1].end:
            return
        self._moves = [self._rest_move(start, position)]
        self._next = min(self._next, start)
        self._ended = False

    def _rest_move(self, start: int, position: FloatArray) -> Move:
        """A move of no duration: the reference stays at ``position`` from ``start`` on."""
        limits = CartesianLimits(1.0, 1.0, 1.0)
        trajectory = ruckig_trajectory(1, ([0.0], [0.0], [0.0]), limits, np.array([0.0]))
        return Move(start, position.copy(), np.array([[1.0], [0.0], [0.0]]), trajectory,
                    position.copy(), limits, self._dt)

    @staticmethod
    def _drop_reached(position: FloatArray, targets: list[FloatArray]) -> list[FloatArray]:
        while targets and np.linalg.norm(targets[0] - position) < _MIN_SEGMENT:
            targets = targets[1:]
        return targets

    def _move_from_state(self, start: int, state: States, targets: list[FloatArray],
                         caps: list[float]) -> Move:
        """The first move of a new path: along its first segment when the state allows it,
        else a 3-DoF move to its first target at rest (the path goes on from there)."""
        origin, velocity, acceleration = state.p[0], state.v[0], state.a[0]
        self._drop_path()
        self._set_queue(targets, caps)
        first, cap = self._next_chord(origin)
        displacement = first - origin
        direction = displacement / float(np.linalg.norm(displacement))
        speed, accel = float(velocity @ direction), float(acceleration @ direction)
        scale = 1.0 + np.linalg.norm(velocity) + np.linalg.norm(acceleration)
        perpendicular = (np.linalg.norm(velocity - speed * direction)
                         + np.linalg.norm(acceleration - accel * direction))
        if perpendicular > _COLLINEAR * scale:
            move = self._free_move(start, state, first, cap=cap)
            self._open = self._opening(first)
            return move
        self._open = (origin, first, 0.5 * float(np.linalg.norm(displacement)), cap)
        self._exit = (speed, accel)
        try:
            return self._commit_piece(start, 0.0)[0]
        except PlanningError:
            if speed == 0.0 and accel == 0.0:
                raise
        # No junction speed fits from this state: straight to the first vertex, stopping there.
        self._set_queue(targets, caps)
        first, cap = self._next_chord(origin)
        piece = PathPiece(Line(origin, direction, float(np.linalg.norm(first - origin))), first, True,
                          cap=cap)
        move = self._line_move(start, origin, first, speed, accel, piece=piece)
        self._ahead.clear()
        self._open = self._opening(first)
        self._exit = (0.0, 0.0)
        return move

    def _free_move(self, start: int, state: States, target: FloatArray | None,
                   lead: float = 0.0, cap: float = math.inf) -> Move:
        """3-DoF Ruckig from (p, v, a) to ``target`` at rest, or braking to rest when None.

        The per-axis limits are the line limits of the chord (or of the first centimetre along
        the velocity when braking), the velocity within the speed ``cap`` of the target's
        segment, divided by sqrt(3), so that the Cartesian norms stay within them; the path is
        continuous but not straight. ``lead`` places it between samples (see :class:`Move`).
        """
        origin, velocity = state.p[0], state.v[0]
        speed = float(np.linalg.norm(velocity))
        if target is not None:
            chord_end = target
        else:
            heading = velocity if speed > _AT_REST else state.a[0]
            chord_end = origin + 0.01 * heading / np.linalg.norm(heading)
        factor = max(self.speed_factor, _MIN_SPEED_FACTOR)
        line = line_limits(self._machine, origin, chord_end, factor, speed)
        if target is not None:
            self._free_cap = cap
        top_speed = min(line.velocity, self._cap_velocity(cap, factor))
        root3 = math.sqrt(3.0)
        limits = CartesianLimits(top_speed / root3, line.acceleration / root3, line.jerk / root3)
        goal = None if target is None else target - origin

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(3, (np.zeros(3), velocity, state.a[0]), scaled, goal)
            return Move(start, origin.copy(), np.eye(3), trajectory,
                        (origin if target is None else target).copy(), scaled, self._dt, lead=lead)
        return self._verified(build, limits, guard=True)

    def _verified(self, build: Callable[[CartesianLimits], Move], limits: CartesianLimits,
                  guard: bool, caps: CartesianLimits | None = None) -> Move:
        """Plan, sample on the grid, check in actuator space; time-scale and re-plan if needed.

        With ``caps`` (the Cartesian feed caps), a move that keeps clear of the actuator limits
        is also sped up towards them (up to the caps), so that the conservative derivation of
        :func:`line_limits` does not cost time. Returns the fastest move that passed.
        """
        passed: Move | None = None
        for _ in range(_SCALE_ATTEMPTS):
            move = build(limits)
            states = move.states(np.arange(move.start, move.end + 1))
            factor = self._time_scale_needed(states)
            if factor > 1.0:
                if passed is not None:
                    break
                limits = limits.time_scaled(factor * _SCALE_MARGIN)
                continue
            if guard:
                verdict = check_positions(self._machine, self._guard, states.p)
                if not verdict.ok:
                    if passed is not None:
                        break
                    raise PlanningError(f'the motion from the current state would leave the '
                                        f'allowed region: {verdict.reason}')
            passed = move
            if caps is None or factor > 1.0 / _SPEED_UP_MIN:
                break
            faster = limits.time_scaled(factor * _SCALE_MARGIN).capped(caps)
            if faster.velocity <= limits.velocity * _SPEED_UP_MIN and \
                    faster.acceleration <= limits.acceleration * _SPEED_UP_MIN:
                break
            limits = faster
        if passed is None:
            raise PlanningError('no trajectory within the actuator limits from the current state')
        return passed

    def _line_move(self, start: int, origin: FloatArray, target: FloatArray, speed: float,
                   accel: float, lead: float = 0.0, piece: PathPiece | None = None) -> Move:
        """1-DoF Ruckig along origin -> target from (0, speed, accel) to the target at rest.

        Tightened to the actuator limits at full speed first, then slowed by the speed factor
        (velocity only, so that braking stays as quick as the machine allows). ``lead`` and
        ``piece`` place it on a path (see :class:`Move`).
        """
        displacement = target - origin
        length = float(np.linalg.norm(displacement))
        direction = displacement / length
        factor = self.speed_factor
        machine = self._machine
        begin = 0.0 if piece is None else piece.begin
        cap = math.inf if piece is None else piece.cap

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), scaled, np.array([length]))
            return Move(start, origin.copy(), direction[:, np.newaxis], trajectory,
                        np.asarray(target if piece is None else piece.target, dtype=np.float64).copy(),
                        scaled, self._dt, lead=lead, piece=piece, curve_from=begin)
        at_rest = speed == 0.0 and accel == 0.0
        full = max(factor, 1.0)
        fastest_speed = min(full * machine.max_feed_velocity, self._cap_velocity(cap, full))
        caps = CartesianLimits(fastest_speed, machine.max_feed_acceleration, machine.max_feed_jerk)
        derived = line_limits(machine, origin, target, full, abs(speed))
        derived = replace(derived, velocity=min(derived.velocity, fastest_speed))
        fastest = self._verified(build, derived, guard=not at_rest, caps=caps)
        if factor >= 1.0:
            return fastest
        slowed = replace(fastest.limits, velocity=fastest.limits.velocity * factor)
        return self._verified(build, slowed, guard=not at_rest)

    def _time_scale_needed(self, states: States) -> float:
        """The time scaling c that brings the worst sample exactly to its limit (<= 1: within);
        the jerk limit counts with its tolerance.

        Raises PlanningError when a sample has no inverse kinematics.
        """
        return float(np.max(self._time_scales(states)))

    def _time_scales(self, states: States) -> np.ndarray:
        """:meth:`_time_scale_needed` of each sample."""
        try:
            _, rho_v, rho_a, rho_j = actuator_derivatives(states.p, states.v, states.a, states.j,
                                                          self._machine.leg_length)
        except KinematicsError as error:
            raise PlanningError(f'the motion leaves the reachable space: {error}') from None
        machine = self._machine
        velocity = np.max(np.abs(rho_v) / machine.max_actuator_velocity, axis=1)
        acceleration = np.max(np.abs(rho_a) / machine.max_actuator_acceleration, axis=1)
        jerk = np.max(np.abs(rho_j) / machine.max_actuator_jerk, axis=1) / (
            1.0 + self._settings.jerk_tolerance)
        return np.maximum(np.maximum(velocity, np.sqrt(acceleration)), np.cbrt(jerk))

    def _brake(self, start: int, keep_queue: bool) -> None:
        """Replace the plan from ``start`` on with a jerk-limited stop on the path."""
        state = self._state_at(start)
        targets, caps = self._pending_targets(start)
        velocity, acceleration = state.v[0], state.a[0]
        speed = float(np.linalg.norm(velocity))
        active = self._active_move(start)
        on_path = active is not None and active.piece is not None
        if speed <= _AT_REST and np.linalg.norm(acceleration) <= _AT_REST:
            # At rest: on a path, the rest of it stays as pieces (the blend the tool is on).
            pieces = self._pieces_from(start, active)[0] if on_path and keep_queue else []
            queue, queue_caps, opened = ((list(self._queue), list(self._caps), self._open)
                                         if pieces else (targets, caps, None))
            self._finish_at(start, state.p[0])
            self._ahead = deque(pieces)
            self._set_queue(queue if keep_queue else [], queue_caps if keep_queue else [])
            self._open = opened
            return
        if on_path:
            try:
                self._path_brake(start, active, keep_queue)
                return
            except PlanningError:
                pass
        self._ahead.clear()
        self._open = None
        try:
            move = self._line_brake(start, state, targets[0])
        except PlanningError:
            move = None
        if move is None:
            try:
                move = self._free_move(start, state, None)
            except PlanningError:
                # Fall back to the verified plan: stop at the end of the moves already started.
                self._moves = [m for m in self._moves if m.start <= start]
                self._set_queue(targets[1:] if keep_queue else [], caps[1:] if keep_queue else [])
                self._next = min(self._next, start)
                self._ended = False
                return
        self._moves = [move]
        self._set_queue(targets if keep_queue else [], caps if keep_queue else [])
        self._next = start
        self._ended = False

    def _line_brake(self, start: int, state: States, target: FloatArray) -> Move | None:
        """Brake along the current line, or stop at its target if that comes first; None when
        the state is not on a line."""
        origin, velocity, acceleration = state.p[0], state.v[0], state.a[0]
        speed = float(np.linalg.norm(velocity))
        direction = velocity / speed
        accel = float(acceleration @ direction)
        if np.linalg.norm(acceleration - accel * direction) > _COLLINEAR * (1.0 + abs(accel)):
            return None
        remaining = float((target - origin) @ direction)
        if remaining <= 0.0 or np.linalg.norm(target - origin - remaining * direction) > 1e-9:
            return None
        limits = line_limits(self._machine, origin, target, max(self.speed_factor, 1.0), speed)

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), scaled, None)
            if trajectory.at_time(trajectory.duration)[0][0] > remaining:
                trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), scaled, np.array([remaining]))
            return Move(start, origin.copy(), direction[:, np.newaxis], trajectory,
                        target.copy(), scaled, self._dt)
        return self._verified(build, limits, guard=True)

    # --- the path queue -----------------------------------------------------------------------
    def _extend(self, until: int) -> None:
        """Time path pieces until the planned moves reach past ``until``.

        The pieces of one call are planned first and verified together (one actuator and one
        guard evaluation over all their samples); from the first that does not pass, they are
        planned again one at a time, each verified before the next (as :meth:`_piece_move`).
        """
        careful = False     # the next piece is verified on its own (a batch failed at it)
        while True:
            pending: list[tuple[int, tuple[float, float]]] = []
            error: PlanningError | None = None
            while self._path_pending and not self._holding:
                last = self._moves[-1]
                if last.end > until + 1:
                    break
                moving = self._exit[0] > 0.0
                start, lead = (last.end, last.overrun) if moving else (max(last.end, self._next), 0.0)
                exit_before = self._exit
                try:
                    move, deferred = self._commit_piece(start, lead, defer=not careful)
                except PlanningError as caught:
                    error = caught
                    break
                careful = False
                self._moves.append(move)
                if deferred:
                    pending.append((len(self._moves) - 1, exit_before))
            if pending and not self._verify_deferred(pending):
                careful = True
                continue
            if error is not None:
                self._abandon_path(error)
            return

    def _abandon_path(self, error: PlanningError) -> None:
        """What is planned is verified; end the motion there (braking if moving), say why."""
        last = self._moves[-1]
        moving = self._exit[0] > 0.0
        start, lead = (last.end, last.overrun) if moving else (max(last.end, self._next), 0.0)
        self.fault = f'path abandoned after {last.final}: {error}'
        self._drop_path()
        if moving:
            position, velocity, acceleration = last.at(last.duration)
            state = States(*(x[np.newaxis, :] for x in (position, velocity, acceleration)),
                           np.zeros((1, 3)))
            self._moves.append(self._free_move(start, state, None, lead))

    def _verify_deferred(self, pending: list[tuple[int, tuple[float, float]]]) -> bool:
        """Check the moves planned without verification (their index in the moves, the exit
        state before each) on every sample; on the first that fails, put it and the later ones
        back (pieces ahead, exit state) and return False."""
        moves = [self._moves[index] for index, _ in pending]
        grids = [move.grid_states for move in moves]
        sizes = np.array([len(grid.p) for grid in grids])
        owner = np.repeat(np.arange(len(moves)), sizes)
        states = States(*(np.concatenate([getattr(grid, name) for grid in grids])
                          for name in ('p', 'v', 'a', 'j')))
        bad = len(moves)
        for number, move in enumerate(moves):
            low, high = move.travel
            if low < -_OVERSHOOT or high > move.piece.length + _OVERSHOOT:
                bad = number
                break
        try:
            over = np.flatnonzero(self._time_scales(states) > 1.0)
            if over.size:
                bad = min(bad, int(owner[over[0]]))
            verdict = check_positions(self._machine, self._guard, states.p)
            if not verdict.ok:
                bad = min(bad, int(owner[verdict.index]) if verdict.index is not None else 0)
        except PlanningError:
            bad = 0
        if bad == len(moves):
            return True
        first, exit_before = pending[bad]
        for index, _ in reversed(pending[bad:]):
            self._ahead.appendleft(self._moves[index].piece)
        del self._moves[first:]
        self._exit = exit_before
        return False

    def _opening(self, vertex: FloatArray) -> tuple[FloatArray, FloatArray, float, float] | None:
        """The segment from ``vertex`` (at rest there) to the next chord, or None at the end."""
        chord = self._next_chord(vertex)
        if chord is None:
            return None
        following, cap = chord
        return vertex, following, 0.5 * float(np.linalg.norm(following - vertex)), cap

    def _cut_segment(self) -> None:
        """Cut the open segment into pieces: its straight part and the blend at its end vertex
        (or a stop there), and open the next segment."""
        begin, vertex, room, cap = self._open
        incoming = vertex - begin
        length = float(np.linalg.norm(incoming))
        direction = incoming / length
        chord = self._next_chord(vertex)
        if chord is None:
            self._ahead.append(PathPiece(Line(begin, direction, length), vertex, True, cap=cap))
            self._open = None
            return
        following, out_cap = chord
        outgoing = following - vertex
        out_length = float(np.linalg.norm(outgoing))
        out_direction = outgoing / out_length
        half = 0.0 if self._settings.exact_stop else blend_half_length(
            direction, out_direction, 0.5 * self._tolerance, room,
            0.5 * out_length)
        if half == 0.0:
            self._ahead.append(PathPiece(Line(begin, direction, length), vertex, True, cap=cap))
            self._open = (vertex, following, 0.5 * out_length, out_cap)
            return
        straight = length - half
        if straight >= _MIN_SEGMENT:
            self._ahead.append(PathPiece(Line(begin, direction, straight), vertex, False, cap=cap))
        # The blend lies on both segments: the lower cap.
        self._ahead.append(PathPiece(Blend(vertex - half * direction, direction,
                                           out_direction - direction, half), following, False,
                                     cap=min(cap, out_cap)))
        self._open = (vertex + half * out_direction, following, 0.5 * out_length, out_cap)

    def _fill_window(self) -> None:
        """Cut segments until the pieces after the first are long enough to stop in from the
        highest speed among them (or the path is all cut, or the window is full, or this call
        has cut its share: the backward pass then simply plans to stop sooner)."""
        while self._open is not None and len(self._ahead) < _WINDOW_PIECES:
            if len(self._ahead) >= 2 and (self._cut_budget <= 0 or self._window_is_long()):
                return
            count = len(self._ahead)
            self._cut_batch()
            added = [self._ahead[index] for index in range(count, len(self._ahead))]
            self._batch_limits(added)
            self._cut_budget -= len(added)

    def _cut_batch(self) -> None:
        """Cut up to _CUT_BATCH segments, the merged chords checked with the guard rules in one
        call; if one fails, the batch is undone and cut again checking each chord at once (the
        failing chord then falls back to the programmed vertex, as :meth:`_next_chord` does)."""
        count, opened, hint = len(self._ahead), self._open, self._merge_hint
        self._popped, self._chords = [], []
        try:
            for _ in range(_CUT_BATCH):
                if self._open is None:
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
        if check_positions(self._machine, self._guard, points.reshape(-1, 3)).ok:
            return
        while len(self._ahead) > count:
            self._ahead.pop()
        self._requeue(popped)
        self._open, self._merge_hint = opened, hint
        for _ in range(_CUT_BATCH):
            if self._open is None:
                break
            self._cut_segment()

    def _window_is_long(self) -> bool:
        """Are the pieces after the first long enough to stop in from the fastest of them?"""
        pieces = iter(self._ahead)
        next(pieces)
        velocity, acceleration, jerk, room = 0.0, math.inf, math.inf, 0.0
        for piece in pieces:
            limit = self._piece_limits(piece)
            velocity = max(velocity, limit.velocity)
            acceleration = min(acceleration, limit.acceleration)
            jerk = min(jerk, limit.jerk)
            room += piece.length
        return room >= speed_change_distance(
            velocity, 0.0, CartesianLimits(velocity, acceleration, jerk)) / 0.9

    def _batch_limits(self, pieces: list[PathPiece]) -> None:
        """The limits of ``pieces`` at the current speed factor, computed in one batch."""
        factor = self.speed_factor
        missing = [piece for piece in pieces if factor not in piece.limits]
        if missing:
            for piece, limits in zip(missing, self._limits_of(missing, factor, [0.0] * len(missing))):
                piece.limits[factor] = limits

    def _limits_of(self, pieces: list[PathPiece], factor: float, floors: list[float]
                   ) -> list[CartesianLimits]:
        """Limits on sigma along what is left of each piece (see :meth:`_piece_limits`): the
        frames of all pieces at LIMIT_POINTS each, built and evaluated in one go."""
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
        limits = limits_from_frames(self._machine, frames, offsets, full, floors)
        if factor < 1.0:
            limits = [replace(limit, velocity=limit.velocity * factor) for limit in limits]
        return [replace(limit, velocity=min(limit.velocity, self._cap_velocity(piece.cap, factor)))
                if math.isfinite(piece.cap) else limit for limit, piece in zip(limits, pieces)]

    def _piece_limits(self, piece: PathPiece, speed_floor: float = 0.0,
                      full_speed: bool = False) -> CartesianLimits:
        """Limits on sigma along what is left of ``piece`` at the current speed factor (or at
        1 with ``full_speed``): derived at full speed, then the velocity slowed by the factor
        (as for a single move)."""
        factor = max(self.speed_factor, 1.0) if full_speed else self.speed_factor
        cached = piece.limits.get(factor)
        # A floor within the velocity limit changes nothing (the centripetal reserve is the
        # velocity limit's, and both shrink together while the jerk budget is short).
        if cached is not None and speed_floor <= cached.velocity:
            return cached
        limits = self._limits_of([piece], factor, [speed_floor])[0]
        if speed_floor == 0.0:
            piece.limits[factor] = limits
        return limits

    def _commit_piece(self, start: int, lead: float, defer: bool = False, strict: bool = False
                      ) -> tuple[Move, bool]:
        """Time the first piece ahead from the last exit speed to the junction speed that the
        look-ahead allows; it begins ``lead`` s before sample ``start``.

        ``defer``: a piece that :meth:`_piece_move` would plan is planned as its first attempt
        and not verified. ``strict``: refused (PlanningError) when the piece cannot slow down
        to the look-ahead's speed (its lowest exit speed is taken otherwise). Returns (move,
        whether its verification is deferred)."""
        self._fill_window()
        pieces = self._ahead
        if self.speed_factor not in pieces[-1].limits:
            self._batch_limits(list(pieces))    # a new speed factor: all at once
        speed, accel = self._exit
        limits = [self._piece_limits(pieces[0], speed)]
        if speed > limits[0].velocity:
            # Faster than the speed factor now allows: slow down with the full-speed budget.
            limits[0] = self._piece_limits(pieces[0], speed, full_speed=True)
        piece = pieces[0]
        # A speed above what the look-ahead wants now (a lower speed factor) comes down as
        # quickly as the piece allows.
        wanted = first_junction_speed(speed, pieces, limits[0], self._piece_limits,
                                      self.speed_factor)
        # From inside a piece (a re-plan) the acceleration must first come to zero.
        span = exit_speed_range(speed, accel, piece.length, limits[0])
        exit_speed = wanted
        if span is not None:
            exit_speed = min(exit_speed, span[1])
            if len(pieces) > 1 and not piece.stops:
                exit_speed = max(exit_speed, span[0])
        deferred = False
        if exit_speed == 0.0 and not piece.is_blend:
            move = self._line_move(start, piece.point(piece.begin), piece.geometry.end, speed,
                                   accel, lead, piece)
        elif span is None:
            raise PlanningError('the acceleration cannot come to zero within the path piece')
        elif defer:
            move = self._piece_profile(start, lead, piece, replace(
                limits[0], velocity=max(limits[0].velocity, exit_speed)), speed, accel, exit_speed)
            deferred = True
        else:
            move, exit_speed, _ = self._piece_move(start, lead, piece, limits[0], speed, accel,
                                                   exit_speed)
        if strict and exit_speed > wanted:
            raise PlanningError('the path piece cannot slow down to the look-ahead speed')
        self._ahead.popleft()
        self._exit = (exit_speed, 0.0)
        return move, deferred

    def _piece_profile(self, start: int, lead: float, piece: PathPiece, limits: CartesianLimits,
                       speed: float, accel: float, exit_speed: float) -> Move:
        """The 1-DoF profile along ``piece`` to its end at ``exit_speed`` (not verified)."""
        trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), limits,
                                       np.array([piece.length]), exit_speed)
        geometry = piece.geometry
        return Move(start, piece.point(piece.begin), geometry.direction[:, np.newaxis], trajectory,
                    piece.target.copy(), limits, self._dt, lead=lead, piece=piece,
                    curve=geometry if piece.is_blend else None, curve_from=piece.begin)

    def _piece_move(self, start: int, lead: float, piece: PathPiece, limits: CartesianLimits,
                    speed: float, accel: float, exit_speed: float, brake: bool = False
                    ) -> tuple[Move, float, bool]:
        """1-DoF Ruckig along ``piece`` from (sigma_dot, sigma_ddot) = (speed, accel) to its end
        at ``exit_speed``, verified on every sample (actuators, guard rules).

        ``brake``: stop as soon as possible instead, inside the piece if it is long enough,
        else leave it at the lowest speed it allows. A profile beyond the limits is re-planned
        with the limits time-scaled by its excess (the exit speed lowered into what they
        allow; at most _MAX_PIECE_SLOWING in all). Returns the move, its exit speed and whether
        it stops inside the piece.
        """
        length = piece.length
        geometry = piece.geometry
        origin = piece.point(piece.begin)
        basis = geometry.direction[:, np.newaxis]
        overshot = False        # a braking that passed the end: leave faster from now on
        slowed = 1.0            # time scaling of the limits so far
        for _ in range(2 * _SCALE_ATTEMPTS):
            capped = replace(limits, velocity=max(limits.velocity, exit_speed))
            trajectory = None
            stops = False
            if brake and not overshot:
                trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), capped, None)
                stops = trajectory.at_time(trajectory.duration)[0][0] <= length
                if not stops:
                    span = exit_speed_range(speed, accel, length, capped)
                    if span is None:
                        break
                    exit_speed = span[0]
                    capped = replace(limits, velocity=max(limits.velocity, exit_speed))
                    trajectory = None
            if trajectory is None:
                move = self._piece_profile(start, lead, piece, capped, speed, accel, exit_speed)
                trajectory = move.trajectory
            else:
                move = Move(start, origin, basis, trajectory, piece.target.copy(), capped,
                            self._dt, lead=lead, piece=piece,
                            curve=geometry if piece.is_blend else None, curve_from=piece.begin)
            low, high = move.travel
            states = move.states(np.arange(move.start, move.end + 1))
            factor = self._time_scale_needed(states)
            if factor <= 1.0 and low >= -_OVERSHOOT and high <= length + _OVERSHOOT:
                verdict = check_positions(self._machine, self._guard, states.p)
                if not verdict.ok:
                    raise PlanningError(f'the path would leave the allowed region: {verdict.reason}')
                return move, (0.0 if stops else exit_speed), stops
            if factor <= 1.0:
                # The profile passes the piece's end and comes back: leave it faster.
                span = exit_speed_range(speed, accel, length, limits)
                if span is None:
                    break
                exit_speed = min(1.2 * exit_speed + 1e-3, span[1])
                overshot = True
                continue
            slowed *= factor * _SCALE_MARGIN
            if slowed > _MAX_PIECE_SLOWING:
                break
            limits = limits.time_scaled(factor * _SCALE_MARGIN)
            span = exit_speed_range(speed, accel, length, limits)
            if span is None:
                break
            exit_speed = max(min(exit_speed, limits.velocity, span[1]), span[0])
        raise PlanningError('no speed profile within the actuator limits along a path piece')

    def _path_brake(self, start: int, active: Move, keep_queue: bool) -> None:
        """Stop as soon as the limits allow along the path pieces from ``start`` (on
        ``active``): exactly on the path. The pieces after the stop are kept for a resume
        (the rest of the piece it stops in first). When the rest of the active piece leaves
        no braking (its acceleration cannot come to zero in it), the braking begins at one of
        the next junctions (:meth:`_attempts`)."""
        self._first_that_fits([partial(self._brake_along, *attempt, keep_queue=keep_queue)
                               for attempt in self._attempts(start, active, _JUNCTION_TRIES)])

    def _brake_along(self, start: int, lead: float, before: list[Move], pieces: list[PathPiece],
                     speed: float, accel: float, keep_queue: bool) -> None:
        """The moves become ``before`` and a braking along ``pieces`` from (sigma_dot,
        sigma_ddot) = (``speed``, ``accel``) at ``lead`` s before sample ``start``."""
        moves: list[Move] = []
        index = start
        for count, piece in enumerate(pieces):
            limits = self._piece_limits(piece, speed, full_speed=True)
            move, speed, stops = self._piece_move(index, lead, piece, limits, speed, accel, 0.0,
                                                  brake=True)
            moves.append(move)
            accel = 0.0
            if stops or speed == 0.0:
                break
            index, lead = move.end, move.overrun
        else:
            raise PlanningError('the path ends before the motion can stop')
        self._moves = before + moves
        stopped = pieces[count]
        rest = [stopped.cut(moves[-1].path_state(moves[-1].duration)[0])] + pieces[count + 1:]
        self._ahead = deque(piece for piece in rest if piece.length >= _MIN_SEGMENT)
        if not keep_queue:
            self._drop_path()
        self._exit = (0.0, 0.0)
        self._next = min(self._next, start)
        self._ended = False

    def _mergeable(self, origin: FloatArray, end: FloatArray) -> int:
        """How many queued vertices after ``end`` the chord from ``origin`` may take in: the
        first m for which the chord origin -> queue[m - 1] keeps every vertex before it (from
        ``end`` on) within half the junction tolerance and moving forward along it, all the
        earlier chords passing too (candidates checked in growing blocks, vectorised)."""
        half_tolerance = 0.5 * self._tolerance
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
            ok = (lengths >= _MIN_SEGMENT) & forward & (np.max(distance, axis=1) <= half_tolerance)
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

    def _next_chord(self, origin: FloatArray) -> tuple[FloatArray, float] | None:
        """Pop the next target and its speed cap, merging following vertices that stay within
        half the junction tolerance of the chord (and keep moving forward along it); a merged
        chord keeps the lowest cap of the segments it replaces."""
        while self._queue and np.linalg.norm(self._queue[0] - origin) < _MIN_SEGMENT:
            self._pop_vertex()
        if not self._queue:
            return None
        end, cap = self._pop_vertex()
        merged = 0 if self._settings.exact_stop else self._mergeable(origin, end)
        if not merged:
            return end, cap
        passed = [(end, cap)] + [self._pop_vertex() for _ in range(merged - 1)]
        last = self._pop_vertex()
        chord = (last[0], min(cap for _, cap in passed + [last]))
        if self._chords is not None:
            self._chords.append((origin, last[0]))      # checked with its batch
            return chord
        if not check_positions(self._machine, self._guard, origin + np.linspace(
                0, 1, _CHORD_CHECK_POINTS)[:, np.newaxis] * (last[0] - origin)).ok:
            # The chord would cut outside the allowed region: take the programmed vertex instead.
            self._requeue(passed[1:] + [last])
            return passed[0]
        return chord
