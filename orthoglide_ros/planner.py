"""Jerk-limited Cartesian motion with Ruckig that never exceeds the actuators' limits (pure).

Method (docs/planning.md):

- Each straight segment is a 1-DoF Ruckig move along its line with Cartesian limits derived from
  the exact IK derivatives along it (:mod:`orthoglide_ros.moves`, seed eq. 4b).
- Every move is then sampled on the output grid and checked in actuator space through
  :func:`~orthoglide_ros.kinematics.actuator_derivatives`; when a sample exceeds a limit the
  move is time-scaled (V/c, A/c^2, J/c^3, which divides rho_dot by c, rho_ddot by c^2 and
  rho_dddot by c^3) and planned again, and a move that keeps clear of the limits is sped up the
  same way. Nothing is emitted that has not passed this check and the guard rules
  (:mod:`orthoglide_ros.guard`).
- A path is a queue of segments. Consecutive nearly collinear segments are merged into one
  chord (look-ahead over the queue); at a corner the next rest-to-rest segment starts before the
  previous one has stopped and the two are superposed (p = p_k + p_{k+1} - corner): position,
  velocity and acceleration stay continuous, and the overlap is the longest found that keeps
  the blend within the junction tolerance, the limits and the guard rules. Path segments are
  planned with half the jerk so that two superposed jerk phases stay within the limit.
  ``exact_stop`` disables the overlap (and the merging).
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
from dataclasses import dataclass, replace
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from .chunk import TrajectoryChunk
from .errors import KinematicsError, PlanningError
from .guard import GuardLimits, check_positions
from .kinematics import FloatArray, actuator_derivatives
from .machine import MachineDescription
from .moves import CartesianLimits, Move, States, distance_to_segment, line_limits, ruckig_trajectory

_SCALE_ATTEMPTS = 8           # time-scaling re-plans before a move is given up
_SCALE_MARGIN = 1.001         # extra time scaling on each re-plan
_SPEED_UP_MIN = 1.01          # a move is sped up only when that gains at least 1 %
_MERGE_LOOKAHEAD = 1000       # most queued vertices merged into one chord
_MIN_SEGMENT = 1e-9           # m, shorter segments are dropped
_MIN_SPEED_FACTOR = 1e-3      # at or below this the motion holds (speed scale 0)
_BLEND_JERK_SHARE = 0.5       # jerk share of each path segment: two superposed stay within 1
_BLEND_CANDIDATES = 9         # overlaps tried at a corner before refining by bisection
_BLEND_BISECTIONS = 6         # refinements of the overlap after the scan
_AT_REST = 1e-9               # m/s and m/s^2: below this a state is at rest
_COLLINEAR = 1e-9             # relative perpendicular part of v, a for a line re-plan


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

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'PlannerSettings':
        return cls(sample_period=values['trajectory.sample_period'],
                   replan_window=values['trajectory.lead_time'],
                   exact_stop=values['trajectory.exact_stop'],
                   junction_tolerance=values['trajectory.junction_tolerance'],
                   max_path_segments=values['trajectory.max_path_segments'],
                   jerk_tolerance=values['trajectory.jerk_tolerance'],
                   feed_override=values['trajectory.feed_override'])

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
        self._queue: deque[FloatArray] = deque()
        self._holding = False
        self._hold_by_user = False      # held by hold() rather than by a speed factor of 0
        self._next = 0                               # next sample index to produce
        self._feed_override = settings.feed_override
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

        The sample period cannot change; a new feed override is applied with
        :meth:`set_feed_override`, not here.
        """
        if settings.period_ns != self._settings.period_ns:
            raise PlanningError('the sample period cannot change while the planner runs')
        self._machine = machine
        self._guard = guard
        self._settings = replace(settings, feed_override=self._feed_override)

    def reset(self, position: FloatArray) -> None:
        """Re-initialise the reference at rest at a measured ``position`` (m).

        Only once the stream has ended at rest (idle, or held at rest): a held motion and the
        queue are dropped, since they continue from a reference the machine is not at.
        """
        if self._moves and not self._ended:
            raise PlanningError('cannot re-synchronise while moving')
        position = np.asarray(position, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise PlanningError(f're-synchronisation position must be 3 finite values, got {position}')
        self._position = position.copy()
        self._moves = []
        self._ended = False
        self._queue.clear()
        self._holding = self._hold_by_user = False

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
        """Drop the motion and the queue at once, without a stop of its own.

        For when the machine is being stopped by someone else and nothing sent from here will
        be executed (the guard has halted: it sends its own stop and refuses every chunk until
        reset). The reference keeps its last rest position until :meth:`reset` gives the
        measured one.
        """
        if self._moves and self._position is not None:
            self._position = self._moves[-1].final.copy()
        self._moves = []
        self._ended = False
        self._queue.clear()
        self._holding = self._hold_by_user = False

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
        return self._moves[-1].target.copy() if self._moves else None

    @property
    def speed_factor(self) -> float:
        return self._feed_override * self._speed_scale

    def remaining_time(self, now: int) -> float:
        """Time from sample ``now`` until the planned moves end, s (queued segments not counted)."""
        return max(0, self._moves[-1].end - now) * self._dt if self._moves else 0.0

    # --- commands -----------------------------------------------------------------------------
    def move_to(self, target: FloatArray, at: int) -> None:
        """A single straight move (a re-plan if moving); raises PlanningError when refused."""
        self.follow([target], at)

    def follow(self, points: Iterable[FloatArray], at: int) -> None:
        """Move through ``points`` in order (a queue of straight segments)."""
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
        start = self._start_index(at)
        origin = self._state_at(start).p[0]
        self._validate_polyline(np.vstack([origin, targets]))
        if self.speed_factor <= _MIN_SPEED_FACTOR:
            raise PlanningError('the speed factor (feed override x speed scale) is 0')
        self._replan(start, list(targets))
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
            self._queue.clear()
            self._holding = self._hold_by_user = False
            return
        self._brake(self._start_index(at), keep_queue=False)
        self._queue.clear()
        self._holding = self._hold_by_user = False

    def set_feed_override(self, value: float, at: int) -> None:
        """The dynamic feed override in [0, 2]: re-plans the motion smoothly."""
        self._set_factors(value, self._speed_scale, at)

    def set_speed_scale(self, value: float, at: int) -> None:
        """The guard's speed scale in [0, 1]: 0 holds, a larger value resumes."""
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise PlanningError(f'speed_scale must be in [0, 1], got {value}')
        self._set_factors(self._feed_override, value, at)

    # --- sampling -----------------------------------------------------------------------------
    def sample(self, count: int) -> TrajectoryChunk | None:
        """The next ``count`` samples (fewer when the motion ends with its sample at rest).

        Returns None when there is nothing to send (idle, or held at rest).
        """
        if not self._moves or self._ended:
            return None
        until = self._next + count - 1
        self._extend(until)
        chain_ends = self._holding or not self._queue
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
        start = max(min(at, self._next), self._next - window)
        # Prefer a single active move (collinear state, straight re-plan) over a blend.
        for previous, move in zip(self._moves, self._moves[1:]):
            if move.start <= start < previous.end and previous.end <= self._next:
                start = previous.end
        return start

    def _sum_states(self, indices: np.ndarray) -> States:
        """The reference at ``indices``: chain origin plus every move's displacement."""
        total = self._moves[0].states(indices)
        for move in self._moves[1:]:
            states = move.states(indices)
            total = total + replace(states, p=states.p - move.origin)
        return total

    def _state_at(self, index: int) -> States:
        if not self._moves:
            zero = np.zeros((1, 3))
            return States(self._position[np.newaxis, :].copy(), zero, zero, zero)
        return self._sum_states(np.array([index]))

    def _pending_targets(self, index: int) -> list[FloatArray]:
        """Targets not reached at ``index``: the current move's, later moves', the queue."""
        started = [move for move in self._moves if move.start <= index]
        later = [move.target for move in self._moves if move.start > index]
        current = [started[-1].target] if started else []
        return current + later + list(self._queue)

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
        fractions = np.concatenate([np.linspace(0.0, 1.0, count) for count in counts])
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
        targets = self._pending_targets(start)
        self._holding = False
        self._replan(start, targets)

    def _set_factors(self, feed_override: float, speed_scale: float, at: int) -> None:
        """A new speed factor: hold at 0, resume from a 0 hold, else re-plan what is left."""
        before = self.speed_factor
        self._feed_override, self._speed_scale = feed_override, speed_scale
        after = self.speed_factor
        if after <= _MIN_SPEED_FACTOR:
            if self._moves or self._holding:
                self._enter_hold(at)
        elif self._holding:
            if not self._hold_by_user:
                self._leave_hold(at)
        elif self._moves and abs(after - before) > 1e-3 * before:
            start = self._start_index(at)
            self._replan(start, self._pending_targets(start))

    def _replan(self, start: int, targets: list[FloatArray]) -> None:
        """From the reference state at ``start`` towards targets[0], then the rest queued."""
        state = self._state_at(start)
        targets = self._drop_reached(state.p[0], targets)
        at_rest = (np.linalg.norm(state.v) <= _AT_REST and np.linalg.norm(state.a) <= _AT_REST)
        if not targets and at_rest:
            self._finish_at(start, state.p[0])
            return
        # Moving with nothing left to reach (a target equal to where it is): brake to rest.
        kept = self._queue
        self._queue = deque(targets)
        try:
            move = (self._move_from_state(start, state, self._next_chord(state.p[0])) if targets
                    else self._free_move(start, state, None))
        except PlanningError:
            self._queue = kept      # refused: the current motion and its queue go on
            raise
        self._moves = [move]
        self._next = start
        self._ended = False

    def _finish_at(self, start: int, position: FloatArray) -> None:
        """At rest at ``start`` with nothing to do: the stream ends with a sample there.

        Samples already produced after ``start`` are replaced by that one sample at rest, unless
        the motion has already ended at rest by then.
        """
        self._queue.clear()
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

    def _move_from_state(self, start: int, state: States, target: FloatArray) -> Move:
        """The first move of a re-plan: straight when the state allows it, else 3-DoF."""
        origin, velocity, acceleration = state.p[0], state.v[0], state.a[0]
        displacement = target - origin
        length = float(np.linalg.norm(displacement))
        direction = displacement / length
        speed, accel = float(velocity @ direction), float(acceleration @ direction)
        scale = 1.0 + np.linalg.norm(velocity) + np.linalg.norm(acceleration)
        perpendicular = (np.linalg.norm(velocity - speed * direction)
                         + np.linalg.norm(acceleration - accel * direction))
        if perpendicular > _COLLINEAR * scale:
            return self._free_move(start, state, target)
        return self._line_move(start, origin, target, speed, accel,
                               blended=bool(self._queue) and not self._settings.exact_stop)

    def _free_move(self, start: int, state: States, target: FloatArray | None) -> Move:
        """3-DoF Ruckig from (p, v, a) to ``target`` at rest, or braking to rest when None.

        The per-axis limits are the line limits of the chord (or of the first centimetre along
        the velocity when braking) divided by sqrt(3), so that the Cartesian norms stay within
        them; the path is continuous but not straight.
        """
        origin, velocity = state.p[0], state.v[0]
        speed = float(np.linalg.norm(velocity))
        if target is not None:
            chord_end = target
        else:
            heading = velocity if speed > _AT_REST else state.a[0]
            chord_end = origin + 0.01 * heading / np.linalg.norm(heading)
        line = line_limits(self._machine, origin, chord_end, max(self.speed_factor, _MIN_SPEED_FACTOR),
                           speed)
        root3 = math.sqrt(3.0)
        limits = CartesianLimits(line.velocity / root3, line.acceleration / root3, line.jerk / root3)
        goal = None if target is None else target - origin

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(3, (np.zeros(3), velocity, state.a[0]), scaled, goal)
            return Move(start, origin.copy(), np.eye(3), trajectory,
                        (origin if target is None else target).copy(), scaled, self._dt)
        return self._verified(build, limits, guard=True)

    def _verified(self, build: Callable[[CartesianLimits], Move], limits: CartesianLimits,
                  guard: bool, caps: CartesianLimits | None = None, jerk_share: float = 1.0
                  ) -> Move:
        """Plan, sample on the grid, check in actuator space; time-scale and re-plan if needed.

        With ``caps`` (the Cartesian feed caps), a move that keeps clear of the actuator limits
        is also sped up towards them (up to the caps), so that the conservative derivation of
        :func:`line_limits` does not cost time. ``jerk_share`` keeps the actuator jerk within
        that share of its limit (a blended segment leaves the rest to its neighbour). Returns
        the fastest move that passed.
        """
        passed: Move | None = None
        for _ in range(_SCALE_ATTEMPTS):
            move = build(limits)
            states = move.states(np.arange(move.start, move.end + 1))
            factor = self._time_scale_needed(states, jerk_share)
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
                   accel: float, blended: bool = False) -> Move:
        """1-DoF Ruckig along origin -> target from (0, speed, accel) to the target at rest.

        Tightened to the actuator limits at full speed first, then slowed by the speed factor
        (velocity only, so that braking stays as quick as the machine allows). A ``blended``
        segment (one of a path that may overlap its neighbours) gets half the jerk: where two
        superposed jerk phases add up, they stay within the limit.
        """
        displacement = target - origin
        length = float(np.linalg.norm(displacement))
        direction = displacement / length
        factor = self.speed_factor
        machine = self._machine

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), scaled, np.array([length]))
            return Move(start, origin.copy(), direction[:, np.newaxis], trajectory,
                        np.asarray(target, dtype=np.float64).copy(), scaled, self._dt)
        at_rest = speed == 0.0 and accel == 0.0
        full = max(factor, 1.0)
        caps = CartesianLimits(full * machine.max_feed_velocity, machine.max_feed_acceleration,
                               machine.max_feed_jerk)
        share = _BLEND_JERK_SHARE if blended else 1.0
        derived = line_limits(machine, origin, target, full, abs(speed))
        fastest = self._verified(build, replace(derived, jerk=derived.jerk * share),
                                 guard=not at_rest, caps=replace(caps, jerk=caps.jerk * share),
                                 jerk_share=share)
        if factor >= 1.0:
            return fastest
        slowed = replace(fastest.limits, velocity=fastest.limits.velocity * factor)
        return self._verified(build, slowed, guard=not at_rest, jerk_share=share)

    def _time_scale_needed(self, states: States, jerk_share: float = 1.0) -> float:
        """The time scaling c that brings the worst sample exactly to its limit (<= 1: within);
        the jerk limit counts as ``jerk_share`` of the actuators' (with the tolerance).

        Raises PlanningError when a sample has no inverse kinematics.
        """
        try:
            _, rho_v, rho_a, rho_j = actuator_derivatives(states.p, states.v, states.a, states.j,
                                                          self._machine.leg_length)
        except KinematicsError as error:
            raise PlanningError(f'the motion leaves the reachable space: {error}') from None
        machine = self._machine
        velocity = float(np.max(np.abs(rho_v) / machine.max_actuator_velocity))
        acceleration = float(np.max(np.abs(rho_a) / machine.max_actuator_acceleration))
        jerk = float(np.max(np.abs(rho_j) / machine.max_actuator_jerk)) / (
            jerk_share * (1.0 + self._settings.jerk_tolerance))
        return max(velocity, math.sqrt(acceleration), jerk ** (1.0 / 3.0))

    def _brake(self, start: int, keep_queue: bool) -> None:
        """Replace the plan from ``start`` on with a jerk-limited stop on the path."""
        state = self._state_at(start)
        targets = self._pending_targets(start)
        velocity, acceleration = state.v[0], state.a[0]
        speed = float(np.linalg.norm(velocity))
        if speed <= _AT_REST and np.linalg.norm(acceleration) <= _AT_REST:
            self._finish_at(start, state.p[0])
            self._queue = deque(targets if keep_queue else [])
            return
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
                self._queue = deque(targets[1:] if keep_queue else [])
                self._next = min(self._next, start)
                self._ended = False
                return
        self._moves = [move]
        self._queue = deque(targets if keep_queue else [])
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
        """Plan queued segments early enough that their overlap lies ahead of ``until``."""
        while self._queue and not self._holding:
            last = self._moves[-1]
            # The next segment may start as early as half-way through this one.
            if last.end - (last.end - last.start) // 2 > until + 1:
                return
            target = self._next_chord(last.final)
            if target is None:
                return
            try:
                self._append_segment(last, target)
            except PlanningError as error:
                # The motion so far is verified and ends at rest: end it there, say why.
                self.fault = f'path abandoned at {target}: {error}'
                self._queue.clear()

    def _next_chord(self, origin: FloatArray) -> FloatArray | None:
        """Pop the next target, merging following vertices that stay within half the junction
        tolerance of the chord (and keep moving forward along it)."""
        while self._queue and np.linalg.norm(self._queue[0] - origin) < _MIN_SEGMENT:
            self._queue.popleft()
        if not self._queue:
            return None
        end = self._queue.popleft()
        passed: list[FloatArray] = []
        half_tolerance = 0.5 * self._settings.junction_tolerance
        while self._queue and len(passed) < _MERGE_LOOKAHEAD and not self._settings.exact_stop:
            candidate = self._queue[0]
            chord = candidate - origin
            length = float(np.linalg.norm(chord))
            if length < _MIN_SEGMENT:
                break
            vertices = np.array(passed + [end])
            along = (vertices - origin) @ (chord / length)
            forward = np.all(np.diff(np.concatenate([[0.0], along, [length]])) > 0.0)
            if not forward or np.max(distance_to_segment(vertices, origin, candidate)) > half_tolerance:
                break
            passed.append(end)
            end = self._queue.popleft()
        if passed and not check_positions(self._machine, self._guard,
                                          origin + np.linspace(0, 1, 17)[:, np.newaxis] * (end - origin)).ok:
            # The chord would cut outside the allowed region: take the programmed vertex instead.
            for vertex in reversed([end] + passed[1:]):
                self._queue.appendleft(vertex)
            end = passed[0]
        return end

    def _append_segment(self, last: Move, target: FloatArray) -> None:
        """Plan the rest-to-rest segment last.final -> target and place it (blend or stop)."""
        move = self._line_move(0, last.final, target, 0.0, 0.0,
                               blended=not self._settings.exact_stop)
        self._moves.append(move.placed(self._blend_start(last, move)))

    def _blend_start(self, last: Move, move: Move) -> int:
        """The earliest start index of ``move`` whose overlap with ``last`` passes every check.

        Feasibility is not monotonic in the overlap: a full overlap of the deceleration with
        the acceleration phase cancels their jerks, a partial one adds them. So candidates are
        scanned from the longest overlap down, then the first feasible one is refined by
        bisection towards the infeasible longer overlap before it.
        """
        if self._settings.exact_stop or not last.is_line:
            return max(last.end, self._next)
        # At most half of either move overlaps: beyond, a third move would be needed to stay on
        # the path's speed, and the last move's braking would no longer end on its own line.
        half = min(last.end - last.start, move.end - move.start) // 2
        earliest = max(self._next, last.start + 1, last.end - half)
        if len(self._moves) >= 2:
            earliest = max(earliest, self._moves[-2].end)
        if earliest >= last.end:
            return max(last.end, self._next)
        candidates = np.unique(np.linspace(earliest, last.end, _BLEND_CANDIDATES).astype(int))
        bad = None
        for good in candidates:
            if good == last.end or self._blend_ok(last, move, int(good)):
                break
            bad = int(good)
        good = int(good)
        for _ in range(_BLEND_BISECTIONS):
            if bad is None or good - bad <= 1:
                break
            middle = (good + bad) // 2
            if self._blend_ok(last, move, middle):
                good = middle
            else:
                bad = middle
        return good

    def _blend_ok(self, last: Move, move: Move, start: int) -> bool:
        """Do the superposed samples from ``start`` to last.end keep every limit and tolerance?"""
        placed = move.placed(start)
        indices = np.arange(start, last.end + 1)
        first, second = last.states(indices), placed.states(indices)
        total = first + replace(second, p=second.p - placed.origin)
        deviation = np.minimum(distance_to_segment(total.p, last.origin, placed.origin),
                               distance_to_segment(total.p, placed.origin, placed.target))
        if np.max(deviation) > 0.5 * self._settings.junction_tolerance:
            return False
        machine = self._machine
        cap = (max(last.limits.velocity, placed.limits.velocity), machine.max_feed_acceleration,
               machine.max_feed_jerk * (1.0 + self._settings.jerk_tolerance))
        norms = (np.linalg.norm(total.v, axis=1), np.linalg.norm(total.a, axis=1),
                 np.linalg.norm(total.j, axis=1))
        if any(np.max(norm) > limit * (1.0 + 1e-9) for norm, limit in zip(norms, cap)):
            return False
        try:
            if self._time_scale_needed(total) > 1.0:
                return False
        except PlanningError:
            return False
        return check_positions(self._machine, self._guard, total.p).ok
