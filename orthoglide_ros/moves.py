"""One Ruckig move on the sample grid, and the Cartesian limits of a straight segment (pure).

A straight segment A -> B is a 1-DoF Ruckig trajectory sigma(t) along its unit direction u,
p = A + sigma u: exactly straight. Its Cartesian limits (V, A, J) come from the exact IK
derivatives along the line (seed eq. 4b): with g = d rho / ds, h = d^2 rho / ds^2 and
k = d^3 rho / ds^3 along the line (maxima of |.| over points of the segment, per actuator),
rho_dot = g sigma_dot, rho_ddot = g sigma_ddot + h sigma_dot^2 and
rho_dddot = g sigma_dddot + 3 h sigma_dot sigma_ddot + k sigma_dot^3, so that
G V <= v_max, G A + H V^2 <= a_max and G J + 3 H V A + K V^3 <= j_max bound every actuator.
These are sufficient, not exact; :mod:`orthoglide_ros.planner` checks every sample and
time-scales the move to the tightest one. Moves re-planned from a moving state that is not
collinear with the new direction are 3-DoF Ruckig trajectories instead (basis = identity).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Sequence

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization, Trajectory

from .errors import PlanningError
from .kinematics import FloatArray, actuator_derivatives
from .machine import MachineDescription

_LIMIT_POINTS = 33            # points along a segment where the IK derivatives are sampled
_CENTRIPETAL_SHARE = 0.5      # at most this share of a_max goes to h sigma_dot^2
_JERK_SHARE = 0.5             # the jerk left for sigma_dddot must be at least this share of G J
_JERK_STEP = 1e-7             # s, forward difference of the piecewise-linear acceleration


@dataclass(frozen=True)
class CartesianLimits:
    """Limits Ruckig plans with along a line (or per axis for a 3-DoF move): m/s, m/s^2, m/s^3."""

    velocity: float
    acceleration: float
    jerk: float

    def capped(self, caps: 'CartesianLimits') -> 'CartesianLimits':
        return CartesianLimits(min(self.velocity, caps.velocity),
                               min(self.acceleration, caps.acceleration), min(self.jerk, caps.jerk))

    def time_scaled(self, factor: float) -> 'CartesianLimits':
        """The limits of the same motion run ``factor`` times slower."""
        return CartesianLimits(self.velocity / factor, self.acceleration / factor ** 2,
                               self.jerk / factor ** 3)


@dataclass(frozen=True)
class States:
    """Sampled positions, velocities, accelerations and jerks, each (N, 3)."""

    p: FloatArray
    v: FloatArray
    a: FloatArray
    j: FloatArray

    def __add__(self, other: 'States') -> 'States':
        return States(self.p + other.p, self.v + other.v, self.a + other.a, self.j + other.j)


def _per_actuator_max(values: FloatArray) -> FloatArray:
    return np.max(np.abs(values), axis=0)


def _safe_ratio(numerator: FloatArray, denominator: FloatArray) -> FloatArray:
    """numerator / denominator with +inf where the denominator is 0 (no constraint)."""
    out = np.full(np.broadcast(numerator, denominator).shape, np.inf)
    np.divide(numerator, denominator, out=out, where=denominator > 0.0)
    return out


def line_limits(machine: MachineDescription, start: FloatArray, end: FloatArray,
                speed_factor: float, speed_floor: float = 0.0) -> CartesianLimits:
    """Cartesian limits for the straight segment start -> end under the actuator limits.

    ``speed_factor`` (feed override x speed scale) scales the velocity: below 1 it slows the
    move; above 1 it only raises the Cartesian feed cap, never past the actuator bound.
    ``speed_floor`` (m/s) is a speed the move may already have (a re-plan from a moving state):
    the centripetal budget is reserved for it as well.
    """
    displacement = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    length = float(np.linalg.norm(displacement))
    direction = displacement / length
    points = start + np.linspace(0.0, 1.0, _LIMIT_POINTS)[:, np.newaxis] * displacement
    units = np.broadcast_to(direction, points.shape)
    zeros = np.zeros_like(points)
    _, g, h, k = actuator_derivatives(points, units, zeros, zeros, machine.leg_length)
    big_g, big_h, big_k = _per_actuator_max(g), _per_actuator_max(h), _per_actuator_max(k)
    v_max, a_max, j_max = (machine.max_actuator_velocity, machine.max_actuator_acceleration,
                           machine.max_actuator_jerk)
    v_actuators = float(np.min(_safe_ratio(v_max, big_g)))
    velocity = min(v_actuators, speed_factor * min(v_actuators, machine.max_feed_velocity))
    velocity = min(velocity, float(np.min(np.sqrt(_safe_ratio(_CENTRIPETAL_SHARE * a_max, big_h)))))
    free_jerk = min(machine.max_feed_jerk, float(np.min(_safe_ratio(j_max, big_g))))
    while True:
        reserved = max(velocity, speed_floor)
        acceleration = min(machine.max_feed_acceleration, float(np.min(
            _safe_ratio(a_max - big_h * reserved ** 2, big_g))))
        jerk = min(machine.max_feed_jerk, float(np.min(_safe_ratio(
            j_max - 3.0 * big_h * reserved * acceleration - big_k * reserved ** 3, big_g))))
        if jerk >= _JERK_SHARE * free_jerk and acceleration > 0.0:
            return CartesianLimits(velocity, acceleration, jerk)
        # Too little jerk left for the path itself: trade speed and acceleration for it.
        velocity *= 0.9
        speed_floor *= 0.9


@dataclass(frozen=True)
class Move:
    """One Ruckig trajectory placed on the sample grid.

    Position at local time tau = (n - start) * dt is origin + basis @ x(tau), with x the Ruckig
    state (1 DoF along a line, basis = u as a 3x1 column; or 3 DoF, basis = identity).
    ``target`` is the queued point this move heads for (re-queued when the move is re-planned).
    """

    start: int
    origin: FloatArray
    basis: FloatArray
    trajectory: Trajectory
    target: FloatArray
    limits: CartesianLimits
    sample_period: float

    @property
    def is_line(self) -> bool:
        return self.basis.shape[1] == 1

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    @cached_property
    def end(self) -> int:
        """First sample index at which the move is over (at its final state)."""
        return self.start + int(math.ceil(self.duration / self.sample_period - 1e-6))

    @cached_property
    def final(self) -> FloatArray:
        position, _, _ = self.trajectory.at_time(self.duration)
        return self.origin + self.basis @ np.asarray(position)

    def states(self, indices: np.ndarray) -> States:
        """Absolute position and derivatives at sample ``indices`` (before start: at origin)."""
        count = len(indices)
        dof = self.basis.shape[1]
        x, xd, xdd, xddd = (np.zeros((count, dof)) for _ in range(4))
        taus = (indices - self.start) * self.sample_period
        end = self.end
        final, _, _ = self.trajectory.at_time(self.duration)
        for row, (index, tau) in enumerate(zip(indices, taus)):
            if tau < 0.0:
                continue
            if index >= end:     # the sample at rest: exactly the final state
                x[row] = final
                continue
            position, velocity, acceleration = self.trajectory.at_time(tau)
            ahead = self.trajectory.at_time(tau + _JERK_STEP)[2]
            x[row], xd[row], xdd[row] = position, velocity, acceleration
            xddd[row] = (np.asarray(ahead) - acceleration) / _JERK_STEP
        basis_t = self.basis.T
        return States(self.origin + x @ basis_t, xd @ basis_t, xdd @ basis_t, xddd @ basis_t)

    def placed(self, start: int) -> 'Move':
        return replace(self, start=start)


def ruckig_trajectory(dofs: int, current: Sequence[FloatArray], limits: CartesianLimits,
            target: FloatArray | None) -> Trajectory:
    """Offline Ruckig calculation; ``target`` None brakes to rest (velocity interface)."""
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
    trajectory = Trajectory(dofs)
    try:
        result = Ruckig(dofs).calculate(parameters, trajectory)
    except RuntimeError as error:
        raise PlanningError(f'Ruckig rejected the input: {str(error).splitlines()[0]}') from None
    if result not in (Result.Working, Result.Finished):
        raise PlanningError(f'Ruckig found no trajectory ({result.name})')
    return trajectory


def distance_to_segment(points: FloatArray, start: FloatArray, end: FloatArray) -> FloatArray:
    """Distance of each point (N, 3) to the segment start-end, m."""
    span = end - start
    length2 = float(span @ span)
    fraction = np.clip((points - start) @ span / length2, 0.0, 1.0) if length2 > 0 else 0.0
    closest = start + np.multiply.outer(fraction, span)
    return np.linalg.norm(points - closest, axis=-1)
