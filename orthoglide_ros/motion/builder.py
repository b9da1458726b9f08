"""Verified moves: straight ones, 3-DoF re-plans and brakings, profiles along path pieces (pure).

Each builder plans one Ruckig move (:mod:`orthoglide_ros.motion.moves`) and returns it only once
it has passed the checks of :class:`~orthoglide_ros.motion.verify.Verifier` on every sample of
the grid (docs/planning.md, "A straight move" and "Re-plans, and what stays straight"). The
builders keep no state of their own: where a move goes in the plan is the caller's business.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from orthoglide_ros.core.chunk import AT_REST
from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.motion.lookahead import PathPiece, exit_speed_range
from orthoglide_ros.motion.moves import Move, States, cap_velocity, line_limits, ruckig_trajectory
from orthoglide_ros.motion.types import CartesianLimits
from orthoglide_ros.motion.verify import SCALE_ATTEMPTS, SCALE_MARGIN, Verifier

MIN_SPEED_FACTOR = 1e-3       # at or below this the motion holds (speed scale 0)
COLLINEAR = 1e-9              # relative perpendicular part of v, a for a line re-plan
OVERSHOOT = 1e-9              # m a piece's profile may pass its end (rounding)
# Most time scaling of a path piece's limits: its entry state is fixed, so beyond this the
# profiles only grow longer (a braking from a high acceleration: tens of seconds, each
# evaluated on every sample) without fitting better.
_MAX_PIECE_SLOWING = 4.0


class MoveBuilder:
    """Plans and verifies single moves on the sample grid (``dt`` s apart)."""

    def __init__(self, verifier: Verifier, dt: float) -> None:
        self._verifier = verifier
        self._dt = dt

    def line_move(self, start: int, origin: FloatArray, target: FloatArray, speed: float,
                  accel: float, factor: float, lead: float = 0.0,
                  piece: PathPiece | None = None) -> Move:
        """1-DoF Ruckig along origin -> target from (0, speed, accel) to the target at rest.

        Tightened to the actuator limits at full speed first, then slowed by the speed
        ``factor`` (velocity only, so that braking stays as quick as the machine allows).
        ``lead`` and ``piece`` place it on a path (see :class:`Move`).
        """
        displacement = target - origin
        length = float(np.linalg.norm(displacement))
        direction = displacement / length
        machine = self._verifier.machine
        begin = 0.0 if piece is None else piece.begin
        cap = math.inf if piece is None else piece.cap

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), scaled, np.array([length]))
            return Move(start, origin.copy(), direction[:, np.newaxis], trajectory,
                        np.asarray(target if piece is None else piece.target, dtype=np.float64).copy(),
                        scaled, self._dt, lead=lead, piece=piece, curve_from=begin)
        at_rest = speed == 0.0 and accel == 0.0
        full = max(factor, 1.0)
        fastest_speed = min(full * machine.max_feed_velocity, cap_velocity(machine, cap, full))
        caps = CartesianLimits(fastest_speed, machine.max_feed_acceleration, machine.max_feed_jerk)
        derived = line_limits(machine, origin, target, full, abs(speed))
        derived = replace(derived, velocity=min(derived.velocity, fastest_speed))
        fastest = self._verifier.verified(build, derived, guard=not at_rest, caps=caps)
        if factor >= 1.0:
            return fastest
        slowed = replace(fastest.limits, velocity=fastest.limits.velocity * factor)
        return self._verifier.verified(build, slowed, guard=not at_rest)

    def free_move(self, start: int, state: States, target: FloatArray | None, factor: float,
                  lead: float = 0.0, cap: float = math.inf) -> Move:
        """3-DoF Ruckig from (p, v, a) to ``target`` at rest, or braking to rest when None.

        The per-axis limits are the line limits of the chord (or of the first centimetre along
        the velocity when braking) at the speed ``factor``, the velocity within the speed
        ``cap`` of the target's segment, divided by sqrt(3), so that the Cartesian norms stay
        within them; the path is continuous but not straight. ``lead`` places it between
        samples (see :class:`Move`).
        """
        origin, velocity = state.p[0], state.v[0]
        speed = float(np.linalg.norm(velocity))
        if target is not None:
            chord_end = target
        else:
            heading = velocity if speed > AT_REST else state.a[0]
            chord_end = origin + 0.01 * heading / np.linalg.norm(heading)
        factor = max(factor, MIN_SPEED_FACTOR)
        machine = self._verifier.machine
        line = line_limits(machine, origin, chord_end, factor, speed)
        top_speed = min(line.velocity, cap_velocity(machine, cap, factor))
        root3 = math.sqrt(3.0)
        limits = CartesianLimits(top_speed / root3, line.acceleration / root3, line.jerk / root3)
        goal = None if target is None else target - origin

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(3, (np.zeros(3), velocity, state.a[0]), scaled, goal)
            return Move(start, origin.copy(), np.eye(3), trajectory,
                        (origin if target is None else target).copy(), scaled, self._dt, lead=lead)
        return self._verifier.verified(build, limits, guard=True)

    def line_brake(self, start: int, state: States, target: FloatArray, factor: float
                   ) -> Move | None:
        """Brake along the current line, or stop at its ``target`` if that comes first; None
        when the state is not on a line towards it."""
        origin, velocity, acceleration = state.p[0], state.v[0], state.a[0]
        speed = float(np.linalg.norm(velocity))
        direction = velocity / speed
        accel = float(acceleration @ direction)
        if np.linalg.norm(acceleration - accel * direction) > COLLINEAR * (1.0 + abs(accel)):
            return None
        remaining = float((target - origin) @ direction)
        if remaining <= 0.0 or np.linalg.norm(target - origin - remaining * direction) > 1e-9:
            return None
        limits = line_limits(self._verifier.machine, origin, target, max(factor, 1.0), speed)

        def build(scaled: CartesianLimits) -> Move:
            trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), scaled, None)
            if trajectory.at_time(trajectory.duration)[0][0] > remaining:
                trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), scaled, np.array([remaining]))
            return Move(start, origin.copy(), direction[:, np.newaxis], trajectory,
                        target.copy(), scaled, self._dt)
        return self._verifier.verified(build, limits, guard=True)

    def piece_profile(self, start: int, lead: float, piece: PathPiece, limits: CartesianLimits,
                      speed: float, accel: float, exit_speed: float) -> Move:
        """The 1-DoF profile along ``piece`` to its end at ``exit_speed`` (not verified)."""
        trajectory = ruckig_trajectory(1, ([0.0], [speed], [accel]), limits,
                                       np.array([piece.length]), exit_speed)
        geometry = piece.geometry
        return Move(start, piece.point(piece.begin), geometry.direction[:, np.newaxis], trajectory,
                    piece.target.copy(), limits, self._dt, lead=lead, piece=piece,
                    curve=geometry if piece.is_blend else None, curve_from=piece.begin)

    def piece_move(self, start: int, lead: float, piece: PathPiece, limits: CartesianLimits,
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
        for _ in range(2 * SCALE_ATTEMPTS):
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
                move = self.piece_profile(start, lead, piece, capped, speed, accel, exit_speed)
                trajectory = move.trajectory
            else:
                move = Move(start, origin, basis, trajectory, piece.target.copy(), capped,
                            self._dt, lead=lead, piece=piece,
                            curve=geometry if piece.is_blend else None, curve_from=piece.begin)
            low, high = move.travel
            states = move.states(np.arange(move.start, move.end + 1))
            factor = self._verifier.time_scale_needed(states)
            if factor <= 1.0 and low >= -OVERSHOOT and high <= length + OVERSHOOT:
                verdict = self._verifier.guard_verdict(states.p)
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
            slowed *= factor * SCALE_MARGIN
            if slowed > _MAX_PIECE_SLOWING:
                break
            limits = limits.time_scaled(factor * SCALE_MARGIN)
            span = exit_speed_range(speed, accel, length, limits)
            if span is None:
                break
            exit_speed = max(min(exit_speed, limits.velocity, span[1]), span[0])
        raise PlanningError('no speed profile within the actuator limits along a path piece')
