"""Jerk-limited Cartesian motion with Ruckig that never exceeds the actuators' limits (pure).

Method (docs/planning.md):

- Each straight segment is a 1-DoF Ruckig move along its line with Cartesian limits derived from
  the exact IK derivatives along it (:mod:`orthoglide_ros.motion.moves`, seed eq. 4b).
- Every move is then sampled on the output grid and checked in actuator space
  (:mod:`orthoglide_ros.motion.verify`): a move beyond a limit is time-scaled and planned again,
  and one that keeps clear of the limits is sped up the same way. Nothing is emitted that has
  not passed this check and the guard rules (:mod:`orthoglide_ros.safety.rules`).
- A path is a queue of vertices (:mod:`orthoglide_ros.motion.pathqueue`): nearly collinear
  vertices merged into chords, each corner passed along a blend of the junction tolerance, and
  every piece (straight or blend) a 1-DoF Ruckig profile of its path parameter between
  junction speeds chosen by a look-ahead (:mod:`orthoglide_ros.motion.lookahead`,
  :mod:`orthoglide_ros.motion.pathtimer`): the tool never goes faster than it can stop at the
  end of what is planned. ``exact_stop`` stops at every vertex instead.
- A re-plan (new target, hold, resume, stop, speed factor) starts from the reference state at an
  index on the sample grid (:mod:`orthoglide_ros.motion.replan`): along the line when that state
  is collinear with the new direction, along the same pieces on a path, otherwise 3-DoF Ruckig
  from (p, v, a) (continuous, but not straight; checked by the guard rules on every sample).

The parts, each owning its own state (Klipper's toolhead.py Move / MoveQueue / ToolHead shape):
:class:`~orthoglide_ros.motion.timeline.Timeline` (the planned moves, sampling),
:class:`~orthoglide_ros.motion.pathqueue.PathQueue` (the path not yet timed),
:class:`~orthoglide_ros.motion.pathtimer.PathTimer` (pieces onto the timeline),
:class:`~orthoglide_ros.motion.replan.Replanner` (changes from a moving state),
:class:`~orthoglide_ros.motion.feedmove.FeedRunner` (dense contours on the path engine),
:class:`~orthoglide_ros.motion.builder.MoveBuilder` and
:class:`~orthoglide_ros.motion.verify.Verifier` (single verified moves). :class:`Planner` holds
the commands and the speed factors.

Times are integer sample indices n on an absolute grid: sample n is executed at
n * sample_period (ns since the clock's epoch).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable

import numpy as np

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.geometry import Polyline
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import TrajectorySettings
from orthoglide_ros.motion.builder import MIN_SPEED_FACTOR, MoveBuilder
from orthoglide_ros.motion.feedmove import FeedRunner
from orthoglide_ros.motion.pathqueue import CUT_PER_CALL, PathQueue
from orthoglide_ros.motion.pathtimer import PathTimer
from orthoglide_ros.motion.replan import Replanner
from orthoglide_ros.motion.timeline import Timeline
from orthoglide_ros.motion.verify import Verifier
from orthoglide_ros.safety.rules import GuardLimits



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
    path_engine: bool = True      # dense contours from rest go to the path engine

    @classmethod
    def from_settings(cls, trajectory: TrajectorySettings) -> 'PlannerSettings':
        return cls(sample_period=trajectory.sample_period,
                   replan_window=trajectory.lead_time,
                   exact_stop=trajectory.exact_stop,
                   junction_tolerance=trajectory.junction_tolerance,
                   max_path_segments=trajectory.max_path_segments,
                   jerk_tolerance=trajectory.jerk_tolerance,
                   feed_override=trajectory.feed_override,
                   rapid_override=trajectory.rapid_override,
                   path_engine=trajectory.path_engine)

    @property
    def period_ns(self) -> int:
        return int(round(self.sample_period * 1e9))

    @property
    def window_samples(self) -> int:
        """The re-plan window in samples."""
        return int(round(self.replan_window / (self.period_ns * 1e-9)))


class Planner:
    """The reference trajectory of the tool: a chain of moves, a queue of targets, sampling.

    Not thread-safe; the node calls it from one executor thread. Commands take ``at``, the
    earliest sample index at which a change may take effect (the node passes now + its re-plan
    delay); a change replaces samples already produced from that index on (at most the
    re-plan window back).
    """

    def __init__(self, machine: MachineDescription, guard: GuardLimits,
                 settings: PlannerSettings) -> None:
        self._settings = settings
        self._verifier = Verifier(machine, guard, settings.jerk_tolerance)
        self._timeline = Timeline(settings.period_ns, settings.window_samples)
        self._queue = PathQueue(self._verifier, lambda: self.speed_factor,
                                settings.junction_tolerance, settings.exact_stop)
        self._builder = builder = MoveBuilder(self._verifier, self._timeline.dt)
        self._timer = PathTimer(self._timeline, self._queue, builder, self._verifier,
                                lambda: self.speed_factor)
        self._replanner = Replanner(self._timeline, self._queue, self._timer, builder,
                                    lambda: self.speed_factor)
        self._holding = False
        self._hold_by_user = False      # held by hold() rather than by a speed factor of 0
        self._feed_override = settings.feed_override
        self._rapid_override = settings.rapid_override
        self._rapid = False             # the motion is a rapid: the rapid override scales it
        self._speed_scale = 1.0
        self._feeds = FeedRunner(self._timeline, self._queue, builder, self._replanner,
                                 self._timer, self._verifier, lambda: self.speed_factor)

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
        self._verifier.configure(machine, guard, settings.jerk_tolerance)
        self._timeline.window = settings.window_samples
        self._queue.exact_stop = settings.exact_stop
        self._settings = replace(settings, feed_override=self._feed_override,
                                 rapid_override=self._rapid_override)

    def reset(self, position: FloatArray) -> None:
        """Re-initialise the reference at rest at a measured ``position`` (m).

        Only once the stream has ended at rest (idle, or held at rest): a held motion and the
        rest of its path are dropped, since they continue from a reference the machine is not at.
        """
        if self._timeline.moves and not self._timeline.ended:
            raise PlanningError('cannot re-synchronise while moving')
        position = np.asarray(position, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise PlanningError(f're-synchronisation position must be 3 finite values, got {position}')
        self._timeline.position = position.copy()
        self._drop_motion()

    # --- what the node reports ----------------------------------------------------------------
    @property
    def ready(self) -> bool:
        return self._timeline.position is not None

    @property
    def state(self) -> str:
        if self._holding:
            return 'holding'
        return 'moving' if self._timeline.moves or self._feeds.after is not None else 'idle'

    @property
    def next_index(self) -> int:
        return self._timeline.next_index

    @property
    def position(self) -> FloatArray | None:
        """Reference position at rest when idle (m); None before the first reset."""
        position = self._timeline.position
        return None if position is None else position.copy()

    @property
    def fault(self) -> str | None:
        """Why a queued path was abandoned (cleared by a new path)."""
        return self._timer.fault

    @property
    def engine_paths(self) -> int:
        """How many paths the path engine has taken since the planner was made (the others
        went to the chord pieces: docs/planning.md, "Which engine takes a path")."""
        return self._feeds.started

    @property
    def engine_handovers(self) -> tuple[int, str]:
        """How many paths the path engine has handed to the chord pieces since the planner was
        made (a window it could not plan within the limits: the feed stopped on its curve and
        the chord pieces went on from there), and the latest reason."""
        return self._feeds.handovers, self._feeds.handover_reason

    @property
    def engine_replans(self) -> int:
        """How many windows the path engine could not plan and planned again from the first
        sample not sent (the motion went on along the curve), since the planner was made."""
        return self._feeds.replans

    def abandon(self) -> None:
        """Drop the motion and the rest of its path at once, without a stop of its own.

        For when the machine is being stopped by someone else and nothing sent from here will
        be executed (the guard has halted: it sends its own stop and refuses every chunk until
        reset). The reference keeps its last rest position until :meth:`reset` gives the
        measured one.
        """
        self._timeline.abandon()
        self._drop_motion()

    @property
    def rest_position(self) -> FloatArray | None:
        """Where the stream produced so far rests (m): idle, or held or done at rest; else None
        (also while a hand-over from the path engine is pending: the motion is not over)."""
        return None if self._feeds.after is not None else self._timeline.rest_position()

    @property
    def target(self) -> FloatArray | None:
        """Where the queued motion ends (m), or None when there is nothing to do."""
        target = self._queue.target
        if target is not None:
            return target
        return self._timeline.moves[-1].target.copy() if self._timeline.moves else None

    @property
    def speed_factor(self) -> float:
        """The override of the motion (rapid or feed) times the guard's speed scale."""
        override = self._rapid_override if self._rapid else self._feed_override
        return override * self._speed_scale

    def position_at(self, index: int) -> FloatArray:
        """The reference position at sample ``index`` (m): where the planned motion is then (the
        rest position when idle). For progress along a path, not for control."""
        return self._timeline.state_at(index).p[0].copy()

    def remaining_time(self, now: int) -> float:
        """Time from sample ``now`` until the planned moves end, s (queued segments not counted)."""
        return self._timeline.remaining_time(now)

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
        if self._timeline.position is None:
            raise PlanningError('no measured state yet (waiting for the measured tool point)')
        targets = np.asarray(points if isinstance(points, np.ndarray) else list(points),
                             dtype=np.float64)
        if targets.size == 0:
            raise PlanningError('the path is empty')
        if targets.ndim != 2 or targets.shape[1] != 3:
            raise PlanningError(f'points must have 3 coordinates, got shape {targets.shape}')
        if len(targets) > self._settings.max_path_segments:
            raise PlanningError(f'the path has {len(targets)} segments, more than '
                                f'max_path_segments = {self._settings.max_path_segments}')
        caps = (np.full(len(targets), math.inf) if speeds is None else np.asarray(
            speeds if isinstance(speeds, np.ndarray) else list(speeds), dtype=np.float64))
        if caps.shape != (len(targets),):
            raise PlanningError(f'{caps.size} speeds for {len(targets)} points')
        if not np.all(caps > 0.0):       # (NaN too)
            raise PlanningError('every speed cap must be > 0 (inf for none)')
        if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0.0):
            raise PlanningError(f'the path tolerance must be > 0, got {tolerance}')
        start = self._timeline.start_index(at)
        origin = self._timeline.state_at(start).p[0]
        line = Polyline(np.vstack([origin, targets]))
        self._verifier.validate_polyline(line)
        kept = self._rapid
        self._rapid = rapid
        if self.speed_factor <= MIN_SPEED_FACTOR:
            self._rapid = kept
            raise PlanningError(f'the speed factor ({"rapid" if rapid else "feed"} override x '
                                f'speed scale) is 0')
        self._queue.cut_budget = CUT_PER_CALL
        kept_tolerance = self._queue.tolerance
        self._queue.tolerance = self._settings.junction_tolerance if tolerance is None else tolerance
        try:
            feed = None
            if self._settings.path_engine and not self._settings.exact_stop:
                feed = self._feeds.start(start, line, caps,
                                         self._settings.replan_window,
                                         self._settings.jerk_tolerance)
            if feed is None:
                self._replanner.replan(start, list(targets), caps.tolist())
            else:
                self._queue.drop()
                self._timeline.replace([feed], feed.changed_at, restart=True)
            self._feeds.drop()
        except PlanningError:
            self._rapid, self._queue.tolerance = kept, kept_tolerance
            raise
        self._holding = self._hold_by_user = False
        self._timer.fault = None

    def hold(self, at: int) -> None:
        """Decelerate to rest on the path (jerk-limited); the queue is kept for resume()."""
        if not self._timeline.moves and not self._holding:
            raise PlanningError('not moving')
        self._hold_by_user = True
        self._enter_hold(at)

    def resume(self, at: int) -> None:
        """Continue a held motion from where it is (a speed factor of 0 keeps holding it)."""
        if not self._holding:
            raise PlanningError('not holding')
        self._hold_by_user = False
        if self.speed_factor > MIN_SPEED_FACTOR:
            self._leave_hold(at)

    def stop(self, at: int) -> None:
        """Decelerate to rest and drop the queue."""
        if self._timeline.moves:
            self._brake(self._timeline.start_index(at), keep_queue=False)
        self._queue.drop()
        self._holding = self._hold_by_user = False
        self._feeds.drop()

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
        timeline = self._timeline
        if self._feeds.after is not None and not self._holding and (timeline.ended
                                                                   or not timeline.moves):
            self._feeds.hand_over()
        if not timeline.moves or timeline.ended:
            return None
        self._queue.cut_budget = CUT_PER_CALL
        feed = self._feeds.current(self._holding)
        if feed is not None:
            if not self._feeds.prepare(feed, timeline.next_index + count - 1):
                self._holding = self._hold_by_user = False
        elif not self._holding:
            self._timer.extend(timeline.next_index + count - 1)
        return timeline.sample(count, chain_ends=self._holding or not self._queue.pending)

    def advance(self, now: int) -> None:
        """The clock is at sample ``now``: once the last sample sent is due, the motion is over.

        Until then the motion can still be re-planned, held or stopped (its samples may still be
        replaced), and the state stays 'moving'.
        """
        self._timeline.advance(now)

    # --- internals ----------------------------------------------------------------------------
    def _drop_motion(self) -> None:
        """No moves, no path, not held: idle at the timeline's position."""
        self._timeline.clear()
        self._queue.drop()
        self._holding = self._hold_by_user = False
        self._feeds.drop()

    def _enter_hold(self, at: int) -> None:
        if not self._holding:
            self._brake(self._timeline.start_index(at), keep_queue=True)
            self._holding = True

    def _leave_hold(self, at: int) -> None:
        start = self._timeline.start_index(at)
        feed = self._feeds.current(self._holding)
        self._holding = False
        if self._feeds.after is not None:
            return          # on to rest, then the chord pieces take over (sample())
        try:
            if feed is not None:
                self._feeds.resume(feed, start)
            else:
                self._replanner.replan_remaining(start, patient=True)
        except PlanningError:
            self._holding = True    # refused: still held, the braking as planned
            raise

    def _brake(self, start: int, keep_queue: bool) -> None:
        """Stop on the path as soon as the limits allow from ``start`` (a hold keeps the rest of
        the path for a resume, a stop drops it)."""
        feed = self._feeds.current(self._holding)
        if feed is None:
            self._replanner.brake(start, keep_queue=keep_queue)
        else:
            self._feeds.brake(feed, start, keep_queue)

    def _set_factors(self, feed_override: float, rapid_override: float, speed_scale: float,
                     at: int) -> None:
        """A new speed factor: hold at 0, resume from a 0 hold, else re-plan what is left."""
        before = self.speed_factor
        kept = (self._feed_override, self._rapid_override, self._speed_scale)
        self._feed_override, self._rapid_override, self._speed_scale = (
            feed_override, rapid_override, speed_scale)
        after = self.speed_factor
        try:
            if after <= MIN_SPEED_FACTOR:
                if self._timeline.moves or self._holding:
                    self._enter_hold(at)
            elif self._holding:
                if not self._hold_by_user:
                    self._leave_hold(at)
            elif self._timeline.moves and abs(after - before) > 1e-3 * before:
                start = self._timeline.start_index(at)
                feed = self._feeds.current(self._holding)
                if feed is None:
                    self._replanner.replan_remaining(start)
                else:
                    self._feeds.set_speed(feed, start, after)
        except PlanningError:
            # Refused: the motion goes on as planned, at the factors it was planned with.
            self._feed_override, self._rapid_override, self._speed_scale = kept
            raise
