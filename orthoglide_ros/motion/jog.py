"""Continuous jog (pure): jerk-limited Cartesian velocity control inside the workspace cube.

A jog is a stream of samples on the grid n * period that follows a wanted tool velocity (m/s,
``orthoglide_base``), as a CNC pendant or MoveIt Servo does: Ruckig's velocity interface, one
independent degree of freedom per Cartesian axis (``Synchronization.No``), stepped one sample
at a time, so a new command applies from the next sample produced. It starts with a sample at
rest and, once told to stop (or blocked), ends with a sample at rest.

Limits. Per axis |v| <= V, |a| <= A, |j| <= J (:func:`jog_limits`), chosen so that every
actuator stays within its limits anywhere in the cube: with rho = IK(p) (seed eq. 4b),
rho_dot = J^-1 p_dot, whose norm is at most 1 / psi_min times |p_dot| (the velocity
amplification factors psi of seed §3.3 are the singular values of J and the cube is designed
with psi >= psi_min), and the curvature terms of rho_ddot and rho_dddot are bounded with the
smallest leg root s over the cube. Every chunk is also checked through the exact IK
derivatives (:func:`orthoglide_ros.core.kinematics.actuator_derivatives`).

Faces. After each step the braking of every axis that could reach a face is computed with
Ruckig (the same time-optimal braking the velocity interface would run, to v = a = 0) and its
farthest position compared with the face less ``FACE_MARGIN``: an axis whose braking from the
next state would pass its face brakes from the current one instead. Since the current state's
braking was checked one step earlier, the tool stops at most at the face and never crosses it;
commands into a face the tool rests against are dropped (:meth:`Jog.blocked`). The cube's
faces also bound psi (the cube is designed from psi_min, psi_max: seed §3.3), so the psi
bounds are never crossed either.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ruckig import (ControlInterface, InputParameter, OutputParameter, Result, Ruckig,
                    Synchronization, Trajectory)

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import FloatArray, actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription

FACE_MARGIN = 1e-5        # m: the tool stops at least this far inside a face of the cube
_AT_REST = 1e-9           # m/s, m/s^2: below this an axis is at rest
_SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class JogLimits:
    """Per Cartesian axis: speed (m/s), acceleration (m/s^2), jerk (m/s^3)."""

    velocity: float
    acceleration: float
    jerk: float


def jog_limits(machine: MachineDescription, speed: float) -> JogLimits:
    """Per-axis Cartesian limits under which every actuator stays within its limits in the cube.

    |p_dot| <= sqrt(3) V, so |rho_dot_i| <= sqrt(3) V / psi_min. Along leg i (w: the two
    coordinates across axis i, s = sqrt(L^2 - |w|^2), docs of actuator_derivatives), the terms
    of rho_ddot beyond J^-1 p_ddot are bounded by |w_dot|^2 L^2 / s^3 and those of rho_dddot
    beyond J^-1 p_dddot by 3 |w_dot||w_ddot| / s + 3 |w||w_dot| (|w_dot|^2 + |w||w_ddot|) / s^3
    + 3 |w|^3 |w_dot|^3 / s^5, with |w_dot| <= sqrt(2) V, |w_ddot| <= sqrt(2) A and |w|, s at
    their worst over the cube. The Cartesian feed caps apply too.
    """
    cube = machine.workspace
    length = machine.leg_length
    gain = _SQRT3 / machine.psi_min                      # |rho^(k) linear part| <= gain * limit
    w = math.sqrt(2.0) * max(abs(cube.cube_min), abs(cube.cube_max))
    s = math.sqrt(length ** 2 - w ** 2)
    v_max = float(min(np.min(machine.max_actuator_velocity) / gain, machine.max_feed_velocity,
                      speed))
    wv = math.sqrt(2.0) * v_max
    curvature = wv ** 2 * length ** 2 / s ** 3
    a_max = float(min((np.min(machine.max_actuator_acceleration) - curvature) / gain,
                      machine.max_feed_acceleration))
    wa = math.sqrt(2.0) * a_max
    cross = (3.0 * wv * wa / s + 3.0 * w * wv * (wv ** 2 + w * wa) / s ** 3
             + 3.0 * w ** 3 * wv ** 3 / s ** 5)
    j_max = float(min((np.min(machine.max_actuator_jerk) - cross) / gain, machine.max_feed_jerk))
    if a_max <= 0.0 or j_max <= 0.0:
        raise PlanningError(f'no jog at {speed:g} m/s fits the actuator limits')
    return JogLimits(v_max, a_max, j_max)


class Jog:
    """One jog stream from rest at ``position`` (m), its first sample at index ``start``.

    Not thread-safe. :meth:`command` sets the wanted velocity for the samples produced from
    then on; :meth:`sample` produces them; once the wanted velocity is zero (or every axis is
    blocked by a face) and the tool is at rest, the last sample is at rest and the jog is over.
    """

    def __init__(self, machine: MachineDescription, limits: JogLimits, position: FloatArray,
                 start: int, period_ns: int) -> None:
        self._machine = machine
        self._limits = limits
        self._period_ns = period_ns
        self._dt = period_ns * 1e-9
        cube = machine.workspace
        self._low = cube.cube_min + FACE_MARGIN
        self._high = cube.cube_max - FACE_MARGIN
        self._otg = Ruckig(3, self._dt)
        self._input = self._velocity_input(3)
        self._input.current_position = [float(x) for x in position]
        self._input.current_velocity = [0.0] * 3
        self._input.current_acceleration = [0.0] * 3
        self._input.target_velocity = [0.0] * 3
        self._output = OutputParameter(3)
        self._wanted = np.zeros(3)
        self._next = start
        self._started = False   # the first sample (at rest at the start) has been produced
        self._ended = False     # the last sample (at rest) has been produced
        self._brake_otg = Ruckig(1)
        self._brake_input = self._velocity_input(1)
        self._brake = Trajectory(1)

    def _velocity_input(self, dofs: int) -> InputParameter:
        limits = self._limits
        parameters = InputParameter(dofs)
        parameters.control_interface = ControlInterface.Velocity
        parameters.synchronization = Synchronization.No
        parameters.max_velocity = [limits.velocity] * dofs
        parameters.max_acceleration = [limits.acceleration] * dofs
        parameters.max_jerk = [limits.jerk] * dofs
        parameters.target_velocity = [0.0] * dofs
        parameters.target_acceleration = [0.0] * dofs
        return parameters

    # --- state --------------------------------------------------------------------------------
    @property
    def next_index(self) -> int:
        return self._next

    @property
    def ended(self) -> bool:
        return self._ended

    @property
    def position(self) -> FloatArray:
        return np.array(self._input.current_position)

    @property
    def wanted(self) -> FloatArray:
        """The wanted velocity (m/s) after clipping, before the faces."""
        return self._wanted.copy()

    # --- commands -----------------------------------------------------------------------------
    def clipped(self, velocity: FloatArray) -> FloatArray:
        """``velocity`` with each axis clipped to the jog speed."""
        return np.clip(np.asarray(velocity, dtype=np.float64), -self._limits.velocity,
                       self._limits.velocity)

    def blocked(self, velocity: FloatArray, position: FloatArray | None = None) -> FloatArray:
        """``velocity`` (clipped) without the axes that point into a face the tool at
        ``position`` (default: the jog's) cannot move closer to."""
        p = self.position if position is None else np.asarray(position, dtype=np.float64)
        v = self.clipped(velocity)
        reach = self._limits.velocity * self._dt     # less room than a step at full speed
        into = ((v > 0.0) & (p >= self._high - reach)) | ((v < 0.0) & (p <= self._low + reach))
        return np.where(into, 0.0, v)

    def command(self, velocity: FloatArray) -> None:
        """Follow ``velocity`` (m/s, clipped to the jog speed) from the next sample on."""
        velocity = np.asarray(velocity, dtype=np.float64)
        if velocity.shape != (3,) or not np.all(np.isfinite(velocity)):
            raise PlanningError(f'a jog velocity must be 3 finite values, got {velocity}')
        self._wanted = self.clipped(velocity)

    # --- sampling -----------------------------------------------------------------------------
    def sample(self, count: int) -> TrajectoryChunk | None:
        """The next ``count`` samples (fewer when the jog ends at rest); None once it has."""
        if self._ended:
            return None
        first = self._next
        positions, velocities, accelerations = [], [], []
        if not self._started:
            self._started = True
            positions.append(list(self._input.current_position))
            velocities.append([0.0] * 3)
            accelerations.append([0.0] * 3)
        while len(positions) < count and not self._ended:
            self._step()
            state = self._input
            positions.append(list(state.current_position))
            velocities.append(list(state.current_velocity))
            accelerations.append(list(state.current_acceleration))
            self._ended = self._at_rest() and not np.any(self.blocked(self._wanted))
        self._next = first + len(positions)
        chunk = TrajectoryChunk(stamp_ns=first * self._period_ns,
                                time_from_start=np.arange(len(positions)) * self._dt,
                                positions=np.array(positions), velocities=np.array(velocities),
                                accelerations=np.array(accelerations))
        self._check(chunk)
        return chunk

    def _step(self) -> None:
        """One sample towards the wanted velocity; axes whose braking from the next state
        would pass a face brake from this one."""
        state, target = self._input, self.blocked(self._wanted)
        for _ in range(2):
            state.target_velocity = [float(x) for x in target]
            result = self._otg.update(state, self._output)
            if result not in (Result.Working, Result.Finished):
                raise PlanningError(f'jog: Ruckig failed ({result})')
            out = self._output
            passing = [axis for axis in range(3) if target[axis] != 0.0 and self._passes_face(
                out.new_position[axis], out.new_velocity[axis], out.new_acceleration[axis])]
            if not passing:
                break
            target[passing] = 0.0
        self._output.pass_to_input(state)
        if self._at_rest():     # exactly at rest (Ruckig's last step may leave 1e-17)
            state.current_velocity = [0.0] * 3
            state.current_acceleration = [0.0] * 3

    def _passes_face(self, p: float, v: float, a: float) -> bool:
        """Would the time-optimal braking from (p, v, a) to v = a = 0 pass a face?"""
        limits = self._limits
        # Quick bound: the speed can still grow by a^2 / 2J; at most that speed for the time
        # to take away the acceleration and brake from it.
        speed = abs(v) + a * a / (2.0 * limits.jerk)
        time = (abs(a) + 2.0 * limits.acceleration) / limits.jerk + speed / limits.acceleration
        if self._low + speed * time < p < self._high - speed * time:
            return False
        brake = self._brake_input
        brake.current_position, brake.current_velocity, brake.current_acceleration = [p], [v], [a]
        self._brake_otg.calculate(brake, self._brake)
        extrema = self._brake.position_extrema[0]
        return extrema.max > self._high or extrema.min < self._low

    def _at_rest(self) -> bool:
        state = self._input
        return (max(map(abs, state.current_velocity)) < _AT_REST
                and max(map(abs, state.current_acceleration)) < _AT_REST)

    def _check(self, chunk: TrajectoryChunk) -> None:
        """Every sample inside the cube and within the actuator velocity and acceleration
        limits through the exact IK derivatives; a failure is a bug of the limits above."""
        p, v, a = chunk.positions, chunk.velocities, chunk.accelerations
        inside = (p >= self._low - FACE_MARGIN) & (p <= self._high + FACE_MARGIN)
        _, rho_dot, rho_ddot, _ = actuator_derivatives(p, v, a, np.zeros_like(a),
                                                       self._machine.leg_length)
        machine = self._machine
        if (not inside.all() or np.any(np.abs(rho_dot) > machine.max_actuator_velocity)
                or np.any(np.abs(rho_ddot) > machine.max_actuator_acceleration)):
            raise PlanningError('jog: a sample left the cube or the actuator limits')
