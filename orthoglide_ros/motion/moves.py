"""One Ruckig move on the sample grid, and the Cartesian limits of a straight segment (pure).

A straight segment A -> B is a 1-DoF Ruckig trajectory sigma(t) along its unit direction u,
p = A + sigma u: exactly straight. Its Cartesian limits (V, A, J) come from the exact IK
derivatives along the line (seed eq. 4b): with g = d rho / ds, h = d^2 rho / ds^2 and
k = d^3 rho / ds^3 along the line (maxima of |.| over points of the segment, per actuator),
rho_dot = g sigma_dot, rho_ddot = g sigma_ddot + h sigma_dot^2 and
rho_dddot = g sigma_dddot + 3 h sigma_dot sigma_ddot + k sigma_dot^3, so that
G V <= v_max, G A + H V^2 <= a_max and G J + 3 H V A + K V^3 <= j_max bound every actuator.
These are sufficient, not exact; the planner (:mod:`orthoglide_ros.motion.verify`) checks every
sample and time-scales the move to the tightest one. Moves re-planned from a moving state that is
not collinear with the new direction are 3-DoF Ruckig trajectories instead (basis = identity).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Protocol, Sequence

import numpy as np
from ruckig import (ControlInterface, InputParameter, Result, Ruckig, RuckigError, Synchronization,
                    Trajectory)

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import FloatArray, actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.motion.lookahead import PathPiece
from orthoglide_ros.motion.profile_grid import profile_states
from orthoglide_ros.motion.types import CartesianLimits


LIMIT_POINTS = 33            # points along a segment where the IK derivatives are sampled
_CENTRIPETAL_SHARE = 0.5      # at most this share of a_max goes to h sigma_dot^2
_JERK_SHARE = 0.5             # the jerk left for sigma_dddot must be at least this share of G J
_CURVE_JERK_SHARE = 0.25      # the same on a curved piece (a blend), where speed matters more
_CURVE_MIN_ACCELERATION_SHARE = 0.1  # sigma_ddot on a curve is cut down to this share first
_JERK_STEP = 1e-7             # s, forward difference of the piecewise-linear acceleration


@dataclass(frozen=True)
class States:
    """Sampled positions, velocities, accelerations and jerks, each (N, 3)."""

    p: FloatArray
    v: FloatArray
    a: FloatArray
    j: FloatArray

    def __add__(self, other: 'States') -> 'States':
        return States(self.p + other.p, self.v + other.v, self.a + other.a, self.j + other.j)


def _safe_ratio(numerator: FloatArray, denominator: FloatArray) -> FloatArray:
    """numerator / denominator with +inf where the denominator is 0 (no constraint)."""
    out = np.full(np.broadcast(numerator, denominator).shape, np.inf)
    np.divide(numerator, denominator, out=out, where=denominator > 0.0)
    return out


class Curve(Protocol):
    """A piece of path parametrised by sigma in [0, length] (m)."""

    @property
    def length(self) -> float: ...

    def frames(self, sigma: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """q(sigma) and its first three derivatives along sigma, each (N, 3)."""


def line_limits(machine: MachineDescription, start: FloatArray, end: FloatArray,
                speed_factor: float, speed_floor: float = 0.0) -> CartesianLimits:
    """Cartesian limits for the straight segment start -> end under the actuator limits.

    ``speed_factor`` (feed override x speed scale) scales the velocity: below 1 it slows the
    move; above 1 it only raises the Cartesian feed cap, never past the actuator bound.
    ``speed_floor`` (m/s) is a speed the move may already have (a re-plan from a moving state):
    the centripetal budget is reserved for it as well.
    """
    displacement = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    direction = displacement / float(np.linalg.norm(displacement))
    points = start + np.linspace(0.0, 1.0, LIMIT_POINTS)[:, np.newaxis] * displacement
    units = np.broadcast_to(direction, points.shape)
    zeros = np.zeros_like(points)
    return path_limits(machine, (points, units, zeros, zeros), speed_factor, speed_floor)


def path_limits(machine: MachineDescription,
                frames: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
                speed_factor: float, speed_floor: float = 0.0) -> CartesianLimits:
    """Limits (V, A, J) on the path parameter sigma from sampled frames (q and its first three
    derivatives along sigma).

    With g, h, k = d rho / d sigma, d^2 rho / d sigma^2, d^3 rho / d sigma^3 (exact IK
    derivatives at unit sigma_dot), G V <= v_max, G A + H V^2 <= a_max and
    G J + 3 H V A + K V^3 <= j_max bound every actuator; the Cartesian feed caps are bounded the
    same way with |dq/dsigma| <= 1 and the largest norms of the second and third derivatives
    (zero on a line).
    """
    return batch_path_limits(machine, [frames], speed_factor, [speed_floor])[0]


def batch_path_limits(machine: MachineDescription,
                      frames: Sequence[tuple[FloatArray, FloatArray, FloatArray, FloatArray]],
                      speed_factor: float, speed_floors: Sequence[float]) -> list[CartesianLimits]:
    """:func:`path_limits` of many pieces at once (one IK evaluation over all their points,
    the budget split vectorised over the pieces): the same values as one at a time."""
    sizes = [len(f[0]) for f in frames]
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
    points, tangents, bends, twists = (frames[0][i] if len(frames) == 1 else
                                       np.concatenate([f[i] for f in frames]) for i in range(4))
    return limits_from_frames(machine, (points, tangents, bends, twists), offsets,
                               speed_factor, speed_floors)


def limits_from_frames(machine: MachineDescription,
                        frames: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
                        offsets: np.ndarray, speed_factor: float,
                        speed_floors: Sequence[float]) -> list[CartesianLimits]:
    """:func:`batch_path_limits` from the frames of all pieces in one array each (piece i's
    rows from ``offsets[i]``)."""
    points, tangents, bends, twists = frames
    _, g, h, k = actuator_derivatives(points, tangents, bends, twists, machine.leg_length)
    count = len(offsets)

    def per_piece_max(values: FloatArray) -> FloatArray:
        return np.maximum.reduceat(np.abs(values), offsets, axis=0)
    big_g, big_h, big_k = per_piece_max(g), per_piece_max(h), per_piece_max(k)
    bend = per_piece_max(np.linalg.norm(bends, axis=1))
    twist = per_piece_max(np.linalg.norm(twists, axis=1))
    v_max, a_max, j_max = (np.asarray(machine.max_actuator_velocity, dtype=np.float64),
                           np.asarray(machine.max_actuator_acceleration, dtype=np.float64),
                           np.asarray(machine.max_actuator_jerk, dtype=np.float64))
    a_cap, j_cap = machine.max_feed_acceleration, machine.max_feed_jerk
    v_actuators = np.min(_safe_ratio(v_max, big_g), axis=1)
    velocity = np.minimum(v_actuators, speed_factor * np.minimum(v_actuators,
                                                                 machine.max_feed_velocity))
    velocity = np.minimum(velocity, np.min(np.sqrt(_safe_ratio(_CENTRIPETAL_SHARE * a_max, big_h)),
                                           axis=1))
    curved = bend > 0.0
    velocity = np.where(curved, np.minimum(velocity, np.sqrt(_safe_ratio(
        np.full(count, _CENTRIPETAL_SHARE * a_cap), bend))), velocity)
    free_jerk = np.minimum(j_cap, np.min(_safe_ratio(j_max, big_g), axis=1))
    # On a curve the speed matters more than speed changes: sigma_ddot gives way first.
    jerk_share = np.where(curved, _CURVE_JERK_SHARE, _JERK_SHARE)
    acceleration_share = np.ones(count)
    floor = np.asarray(speed_floors, dtype=np.float64).copy()
    out_v, out_a, out_j = np.zeros(count), np.zeros(count), np.zeros(count)
    pending = np.ones(count, dtype=bool)
    while pending.any():
        reserved = np.maximum(velocity, floor)[:, np.newaxis]
        acceleration = acceleration_share * np.minimum(
            a_cap - bend * reserved[:, 0] ** 2,
            np.min(_safe_ratio(a_max - big_h * reserved ** 2, big_g), axis=1))
        jerk = np.minimum(
            j_cap - 3.0 * bend * reserved[:, 0] * acceleration - twist * reserved[:, 0] ** 3,
            np.min(_safe_ratio(j_max - 3.0 * big_h * reserved * acceleration[:, np.newaxis]
                               - big_k * reserved ** 3, big_g), axis=1))
        ok = pending & (jerk >= jerk_share * free_jerk) & (acceleration > 0.0)
        out_v[ok], out_a[ok], out_j[ok] = velocity[ok], acceleration[ok], jerk[ok]
        pending &= ~ok
        # Too little jerk left for the path itself: on a curve sigma_ddot gives way first,
        # then speed and acceleration are traded for it.
        soften = pending & curved & (acceleration_share > _CURVE_MIN_ACCELERATION_SHARE)
        acceleration_share[soften] *= 0.7
        slow = pending & ~soften
        velocity[slow] *= 0.9
        floor[slow] *= 0.9
    return [CartesianLimits(float(v), float(a), float(j)) for v, a, j in zip(out_v, out_a, out_j)]


@dataclass(frozen=True)
class Move:
    """One Ruckig trajectory placed on the sample grid.

    The move begins ``lead`` seconds (0 <= lead < sample period) before sample ``start``: its
    local time at sample n is tau = (n - start) * dt + lead, so that the pieces of a path join
    at their exact end times, between samples. Position is origin + basis @ x(tau), with x the
    Ruckig state (1 DoF along a line, basis = u as a 3x1 column; or 3 DoF, basis = identity);
    on a curved path piece (``curve``, a 1-DoF x), it is curve(curve_from + x) instead.
    ``target`` is the queued point this move heads for (re-queued when the move is re-planned);
    ``piece`` is the path piece it runs on, if any (:mod:`orthoglide_ros.motion.lookahead`).
    """

    start: int
    origin: FloatArray
    basis: FloatArray
    trajectory: Trajectory
    target: FloatArray
    limits: CartesianLimits
    sample_period: float
    lead: float = 0.0
    piece: PathPiece | None = None
    curve: Curve | None = None
    curve_from: float = 0.0

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    @cached_property
    def end(self) -> int:
        """First sample index at which the move is over (at its final state)."""
        return self.start + max(0, int(math.ceil((self.duration - self.lead) / self.sample_period
                                                 - 1e-6)))

    @property
    def overrun(self) -> float:
        """Time from the move's end to its sample ``end``, s (what the next piece leads by)."""
        return min(max((self.end - self.start) * self.sample_period + self.lead - self.duration,
                       0.0), self.sample_period * (1.0 - 1e-9))

    @cached_property
    def final(self) -> FloatArray:
        return self.at(self.duration)[0]

    @cached_property
    def displacement(self) -> FloatArray:
        """final - origin."""
        return self.final - self.origin

    def at(self, tau: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Absolute position, velocity and acceleration at local time ``tau`` (s)."""
        states = self._mapped(*(np.atleast_2d(np.asarray(x, dtype=np.float64))
                                for x in self.trajectory.at_time(tau)),
                              np.zeros((1, self.basis.shape[1])))
        return states.p[0], states.v[0], states.a[0]

    def path_state(self, tau: float) -> tuple[float, float, float]:
        """(sigma from the piece's geometry start, sigma_dot, sigma_ddot) of a 1-DoF move."""
        position, velocity, acceleration = (float(np.asarray(x)[0]) for x in self.trajectory.at_time(tau))
        return self.curve_from + position, velocity, acceleration

    def states(self, indices: np.ndarray) -> States:
        """Absolute position and derivatives at sample ``indices`` (before start: at origin).

        Read from :attr:`grid_states` (evaluated once per move: the verification and every
        chunk that samples the move share it)."""
        indices = np.asarray(indices)
        grid = self.grid_states
        rows = np.clip(indices - self.start, 0, len(grid.p) - 1)
        picked = [x[rows] for x in (grid.p, grid.v, grid.a, grid.j)]
        before = indices < self.start
        if np.any(before):
            rest = self._mapped(*(np.zeros((1, self.basis.shape[1])) for _ in range(4)))
            for value, at_rest in zip(picked, (rest.p, rest.v, rest.a, rest.j)):
                value[before] = at_rest[0]
        return States(*picked)

    @cached_property
    def grid_states(self) -> States:
        """The states at samples start .. end (the last one: the final state, at rest)."""
        return self._mapped(*self._grid_ruckig)

    @cached_property
    def travel(self) -> tuple[float, float]:
        """The least and greatest Ruckig position of a 1-DoF move (m): over Ruckig's position
        extrema and every sample (the extrema alone miss some profiles that pass the target
        and come back)."""
        extrema = self.trajectory.position_extrema[0]
        samples = self._grid_ruckig[0][:, 0]
        return min(extrema.min, float(samples.min())), max(extrema.max, float(samples.max()))

    @cached_property
    def _grid_ruckig(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The Ruckig state and jerk at samples start .. end (:meth:`_evaluate`)."""
        return self._evaluate(np.arange(self.start, self.end + 1))

    def _evaluate(self, indices: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The Ruckig state and jerk at sample ``indices`` (before start: at 0), each (N, dof).

        All at once (:func:`profile_states`); the jerk is the forward difference of the
        piecewise-linear acceleration over _JERK_STEP."""
        taus = np.maximum((indices - self.start) * self.sample_period + self.lead, 0.0)
        x, xd, xdd = profile_states(self.trajectory, taus)
        xddd = (profile_states(self.trajectory, taus + _JERK_STEP)[2] - xdd) / _JERK_STEP
        waiting = indices < self.start
        ended = indices >= self.end       # after the move: exactly its final state, not moving
        for values in (x, xd, xdd, xddd):
            values[waiting | ended] = 0.0
        x[ended & ~waiting] = self.trajectory.at_time(self.duration)[0]
        return x, xd, xdd, xddd

    def _mapped(self, x: FloatArray, xd: FloatArray, xdd: FloatArray, xddd: FloatArray) -> States:
        """Ruckig states (N, dof) to absolute Cartesian states."""
        if self.curve is None:
            basis_t = self.basis.T
            return States(self.origin + x @ basis_t, xd @ basis_t, xdd @ basis_t, xddd @ basis_t)
        q, q1, q2, q3 = self.curve.frames(self.curve_from + x[:, 0])
        speed, accel, jerk = xd[:, :1], xdd[:, :1], xddd[:, :1]
        return States(q, q1 * speed, q2 * speed ** 2 + q1 * accel,
                      q3 * speed ** 3 + 3.0 * q2 * speed * accel + q1 * jerk)

    def placed(self, start: int) -> 'Move':
        return replace(self, start=start)


def cap_velocity(machine: MachineDescription, cap: float, factor: float) -> float:
    """The speed a programmed speed ``cap`` (m/s) allows at speed ``factor``: cap x factor,
    never past the feed limit ``max_feed_velocity`` (inf without a cap)."""
    return min(cap * factor, machine.max_feed_velocity) if math.isfinite(cap) else math.inf


def ruckig_trajectory(dofs: int, current: Sequence[FloatArray], limits: CartesianLimits,
                      target: FloatArray | None, target_velocity: float = 0.0) -> Trajectory:
    """Offline Ruckig calculation; ``target`` None brakes to rest (velocity interface).

    ``target_velocity`` (m/s, same on every DoF) is the velocity at the target position.
    """
    parameters = InputParameter(dofs)
    parameters.current_position, parameters.current_velocity, parameters.current_acceleration = (
        [float(x) for x in values] for values in current)
    parameters.max_velocity = [limits.velocity] * dofs
    parameters.max_acceleration = [limits.acceleration] * dofs
    parameters.max_jerk = [limits.jerk] * dofs
    parameters.synchronization = Synchronization.Phase
    if target is None:
        parameters.control_interface = ControlInterface.Velocity
        parameters.target_velocity = [0.0] * dofs
    else:
        parameters.target_position = [float(x) for x in target]
        parameters.target_velocity = [target_velocity] * dofs
    trajectory = Trajectory(dofs)
    try:
        result = Ruckig(dofs).calculate(parameters, trajectory)
    except (RuntimeError, RuckigError) as error:
        raise PlanningError(f'Ruckig rejected the input: {str(error).splitlines()[0]}') from None
    if result not in (Result.Working, Result.Finished):
        raise PlanningError(f'Ruckig found no trajectory ({result.name})')
    return trajectory
