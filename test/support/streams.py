"""Reference streams for the tests, built with the pure core (no DDS): what the trajectory
node and the kinematics node would send."""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.mapping.joint_space import joint_chunk

PERIOD = 0.001          # s, the stream's sample period
PERIOD_NS = 1_000_000


def cartesian_walk(start: np.ndarray, velocity: np.ndarray, stamp_ns: int, count: int,
                   first_index: int = 0) -> TrajectoryChunk:
    """Samples first_index..first_index+count-1 of a constant-velocity walk from ``start`` (m, m/s)
    whose sample 0 is due at stamp_ns - first_index * PERIOD_NS."""
    steps = np.arange(first_index, first_index + count)[:, np.newaxis] * PERIOD
    return TrajectoryChunk(
        stamp_ns=stamp_ns, time_from_start=np.arange(count) * PERIOD,
        positions=np.asarray(start) + steps * np.asarray(velocity),
        velocities=np.broadcast_to(velocity, (count, 3)).astype(np.float64),
        accelerations=np.zeros((count, 3)))


def joint_walk(start: np.ndarray, velocity: np.ndarray, stamp_ns: int, count: int,
               leg_length: float, first_index: int = 0) -> TrajectoryChunk:
    """The same walk in actuator space (what joint_reference carries)."""
    return joint_chunk(cartesian_walk(start, velocity, stamp_ns, count, first_index), leg_length)


def rest_chunk(position: np.ndarray, stamp_ns: int, count: int, leg_length: float) -> TrajectoryChunk:
    """``count`` samples at rest at the tool point ``position``, in actuator space."""
    return joint_walk(position, np.zeros(3), stamp_ns, count, leg_length)
