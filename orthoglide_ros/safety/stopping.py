"""The guard's controlled stop: a jerk-limited trajectory to rest in actuator space (pure).

From an actuator state (rho, rho_dot, rho_ddot) Ruckig (velocity interface, target velocity
and acceleration zero) brings the three sliders to rest within the machine's actuator
velocity, acceleration and jerk limits, time-optimally. Phase synchronisation keeps the stop
on the current joint-space direction of motion where the state allows it (Ruckig falls back
to time synchronisation otherwise), so the tool decelerates close to its path instead of
curving off it. The trajectory is sampled at a fixed period into a TrajectoryChunk that
continues the stream: its first sample is one period after the state it starts from.
"""
from __future__ import annotations

import math

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization, Trajectory

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.errors import StopPlanningError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription


def stop_trajectory(machine: MachineDescription, position: FloatArray, velocity: FloatArray,
                    acceleration: FloatArray, state_ns: int, sample_period: float
                    ) -> TrajectoryChunk:
    """The jerk-limited stop from the actuator state at time ``state_ns`` (ns), sampled.

    Samples lie at state_ns + k * sample_period for k = 1..K, K * sample_period >= the Ruckig
    duration, so the last sample is at rest (its velocity and acceleration are set to exact
    zeros; Ruckig ends within ~1e-15 of them). A state already at rest gives one rest sample.
    Positions in m, sample_period in s.
    """
    parameters = InputParameter(3)
    parameters.control_interface = ControlInterface.Velocity
    parameters.synchronization = Synchronization.Phase
    parameters.current_position = [float(x) for x in position]
    parameters.current_velocity = [float(x) for x in velocity]
    parameters.current_acceleration = [float(x) for x in acceleration]
    parameters.target_velocity = [0.0, 0.0, 0.0]
    parameters.target_acceleration = [0.0, 0.0, 0.0]
    parameters.max_velocity = machine.max_actuator_velocity.tolist()
    parameters.max_acceleration = machine.max_actuator_acceleration.tolist()
    parameters.max_jerk = machine.max_actuator_jerk.tolist()
    trajectory = Trajectory(3)
    result = Ruckig(3).calculate(parameters, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise StopPlanningError(f'no stop trajectory from rho={list(position)}, '
                                f'rho_dot={list(velocity)}: Ruckig says {result.name}')
    count = max(1, math.ceil(trajectory.duration / sample_period - 1e-9))
    times = sample_period * np.arange(1, count + 1)
    states = np.array([trajectory.at_time(float(t)) for t in times])   # (K, 3 kinds, 3 axes)
    velocities, accelerations = states[:, 1].copy(), states[:, 2].copy()
    velocities[-1] = accelerations[-1] = 0.0
    return TrajectoryChunk(stamp_ns=int(state_ns) + int(round(sample_period * 1e9)),
                           time_from_start=times - sample_period, positions=states[:, 0],
                           velocities=velocities, accelerations=accelerations)
