"""Cartesian chunks to actuator chunks, and measured actuators to the tool state (pure).

The kinematics node's whole computation: every sample of a cartesian_reference chunk is mapped
with the exact closed forms, vectorised over the chunk (eq. 4b differentiated exactly, see
:func:`orthoglide_ros.core.kinematics.actuator_derivatives`); a joint_states measurement is mapped
back through the forward kinematics and the Jacobian J = A^-1 B (eq. 4a).
"""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.kinematics import (
    FloatArray, actuator_derivatives, forward_kinematics, inverse_jacobian,
)


def joint_chunk(cartesian: TrajectoryChunk, leg_length: float) -> TrajectoryChunk:
    """The actuator chunk of a tool-point chunk, same stamps: rho (m), rho_dot = J^-1 p_dot (m/s),
    rho_ddot = J^-1 p_ddot + d(J^-1)/dt p_dot (m/s^2).

    Raises KinematicsError (``sample`` = the first sample a leg cannot reach) when a sample has
    no IK solution.
    """
    positions, velocities, accelerations, _ = actuator_derivatives(
        cartesian.positions, cartesian.velocities, cartesian.accelerations,
        np.zeros_like(cartesian.positions), leg_length)
    return TrajectoryChunk(stamp_ns=cartesian.stamp_ns, time_from_start=cartesian.time_from_start,
                           positions=positions, velocities=velocities, accelerations=accelerations)


def tool_state(actuators: FloatArray, actuator_velocities: FloatArray, leg_length: float
               ) -> tuple[FloatArray, FloatArray]:
    """Tool point p = FK(rho) (m) and its velocity p_dot = J rho_dot (m/s), solved from
    J^-1 p_dot = rho_dot rather than inverting J^-1. Raises KinematicsError without FK solution.
    """
    position = forward_kinematics(actuators, leg_length)
    velocity = np.linalg.solve(inverse_jacobian(position, leg_length), actuator_velocities)
    return position, velocity
