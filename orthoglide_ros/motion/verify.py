"""Verification of planned motion: actuator limits on every sample, the guard rules (pure).

Every move the planner emits passes through here (docs/planning.md, "What is guaranteed"): its
samples are evaluated through the exact IK derivatives
(:func:`~orthoglide_ros.core.kinematics.actuator_derivatives`) and, where the motion may leave the
programmed geometry, checked with the guard rules (:mod:`orthoglide_ros.safety.rules`). A move
beyond a limit is time-scaled (V/c, A/c^2, J/c^3 divides rho_dot by c, rho_ddot by c^2 and
rho_dddot by c^3) and planned again.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from orthoglide_ros.core.errors import KinematicsError, PlanningError
from orthoglide_ros.core.geometry import Polyline
from orthoglide_ros.core.kinematics import FloatArray, actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.motion.moves import Move, States
from orthoglide_ros.motion.types import CartesianLimits
from orthoglide_ros.safety.rules import GuardLimits, Verdict, check_positions

SCALE_ATTEMPTS = 8            # time-scaling re-plans before a move is given up
SCALE_MARGIN = 1.001          # extra time scaling on each re-plan
_SPEED_UP_MIN = 1.01          # a move is sped up only when that gains at least 1 %


class Verifier:
    """The machine's limits and the guard's thresholds, and the checks against them.

    One instance is shared by the parts of the planner; :meth:`configure` swaps the limits for
    the moves planned from then on.
    """

    def __init__(self, machine: MachineDescription, guard: GuardLimits,
                 jerk_tolerance: float) -> None:
        self.machine = machine
        self.guard = guard
        self.jerk_tolerance = jerk_tolerance

    def configure(self, machine: MachineDescription, guard: GuardLimits,
                  jerk_tolerance: float) -> None:
        self.machine, self.guard, self.jerk_tolerance = machine, guard, jerk_tolerance

    def guard_verdict(self, points: FloatArray) -> Verdict:
        """The guard rules on positions (N, 3), m."""
        return check_positions(self.machine, self.guard, points)

    def time_scale_needed(self, states: States) -> float:
        """The time scaling c that brings the worst sample exactly to its limit (<= 1: within);
        the jerk limit counts with its tolerance.

        Raises PlanningError when a sample has no inverse kinematics.
        """
        return float(np.max(self.time_scales(states)))

    def time_scales(self, states: States) -> np.ndarray:
        """:meth:`time_scale_needed` of each sample."""
        try:
            _, rho_v, rho_a, rho_j = actuator_derivatives(states.p, states.v, states.a, states.j,
                                                          self.machine.leg_length)
        except KinematicsError as error:
            raise PlanningError(f'the motion leaves the reachable space: {error}') from None
        machine = self.machine
        velocity = np.max(np.abs(rho_v) / machine.max_actuator_velocity, axis=1)
        acceleration = np.max(np.abs(rho_a) / machine.max_actuator_acceleration, axis=1)
        jerk = np.max(np.abs(rho_j) / machine.max_actuator_jerk, axis=1) / (
            1.0 + self.jerk_tolerance)
        return np.maximum(np.maximum(velocity, np.sqrt(acceleration)), np.cbrt(jerk))

    def verified(self, build: Callable[[CartesianLimits], Move], limits: CartesianLimits,
                 guard: bool, caps: CartesianLimits | None = None) -> Move:
        """Plan, sample on the grid, check in actuator space; time-scale and re-plan if needed.

        ``guard``: the samples are checked with the guard rules too. With ``caps`` (the
        Cartesian feed caps), a move that keeps clear of the actuator limits is also sped up
        towards them (up to the caps), so that the conservative derivation of
        :func:`~orthoglide_ros.motion.moves.line_limits` does not cost time. Returns the fastest
        move that passed.
        """
        passed: Move | None = None
        for _ in range(SCALE_ATTEMPTS):
            move = build(limits)
            states = move.states(np.arange(move.start, move.end + 1))
            factor = self.time_scale_needed(states)
            if factor > 1.0:
                if passed is not None:
                    break
                limits = limits.time_scaled(factor * SCALE_MARGIN)
                continue
            if guard:
                verdict = self.guard_verdict(states.p)
                if not verdict.ok:
                    if passed is not None:
                        break
                    raise PlanningError(f'the motion from the current state would leave the '
                                        f'allowed region: {verdict.reason}')
            passed = move
            if caps is None or factor > 1.0 / _SPEED_UP_MIN:
                break
            faster = limits.time_scaled(factor * SCALE_MARGIN).capped(caps)
            if faster.velocity <= limits.velocity * _SPEED_UP_MIN and \
                    faster.acceleration <= limits.acceleration * _SPEED_UP_MIN:
                break
            limits = faster
        if passed is None:
            raise PlanningError('no trajectory within the actuator limits from the current state')
        return passed

    def validate_polyline(self, line: Polyline) -> None:
        """Guard rules on every programmed segment in one call; PlanningError naming the first
        point or segment refused.

        The workspace cube at every vertex (it is convex: exact for the segments); the other
        rules at the guard's step along the polyline: every vertex of a chord at least a step
        long and the points a step apart inside it, and on a run of shorter chords one point per
        step of its length (a dense path of 0.04 mm chords: 1 in 24 of its vertices, the guard's
        own spacing on a segment; all 100,000 took ~65 ms)."""
        points = line.points
        if not np.all(np.isfinite(points)):
            index = int(np.argwhere(~np.isfinite(points))[0][0])
            raise PlanningError(f'point {index - 1} is NaN or Inf')
        step = self.guard.segment_check_step
        lengths = line.lengths
        long = lengths >= step
        # Per chord: the points a step apart inside it (a long chord's), and whether its end
        # is checked: the end of a long chord, the start of one, the last point, and on runs
        # of shorter chords the first point in each step of length along the polyline.
        inner = np.where(long, np.ceil(lengths / step).astype(np.int64) - 1, 0)
        bins = np.floor(line.along / step)
        end = long | np.concatenate([long[1:], [True]]) | (bins[1:] != bins[:-1])
        count = inner + end
        owner = np.repeat(np.arange(len(lengths)), count)
        position = np.arange(len(owner)) - (np.cumsum(count) - count)[owner]
        fractions = np.where(position < inner[owner], (position + 1) / (inner[owner] + 1), 1.0)
        # The first point too (each chord's start is the previous one's end).
        owner = np.concatenate([[0], owner])
        fractions = np.concatenate([[0.0], fractions])
        outside = ~self.machine.workspace.contains(points, self.guard.cube_tolerance)
        dense = points[owner] + fractions[:, np.newaxis] * (points[owner + 1] - points[owner])
        verdict = self.guard_verdict(dense)
        if outside.any():
            # The first vertex outside the cube, unless a rule fails on an earlier segment.
            index = int(np.argmax(outside))
            segment = max(index - 1, 0)
            if verdict.ok or verdict.index is None or owner[verdict.index] >= segment:
                verdict = self.guard_verdict(points[index:index + 1])
                where = 'target' if len(lengths) == 1 else f'segment {segment}'
                raise PlanningError(f'{where} refused: {verdict.reason}')
        if not verdict.ok:
            where = 'target' if len(lengths) == 1 else (
                f'segment {int(owner[verdict.index])}' if verdict.index is not None else 'path')
            raise PlanningError(f'{where} refused: {verdict.reason}')
