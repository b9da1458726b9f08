"""Joint-space test moves built with the pure core: Ruckig rest-to-rest moves cut into chunks."""
from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from orthoglide_ros.core.chunk import TrajectoryChunk

MS = 1_000_000


def plan_move(start: np.ndarray, target: np.ndarray, stamp_ns: int, velocity: float = 0.3,
              acceleration: float = 5.0, jerk: float = 500.0, period_ns: int = MS,
              hold_s: float = 0.0) -> TrajectoryChunk:
    """A synchronised rest-to-rest move sampled every ``period_ns`` from ``stamp_ns``.

    The last sample is exactly at rest at ``target``; ``hold_s`` adds samples at rest after it.
    """
    generator = Ruckig(3)
    request = InputParameter(3)
    request.current_position = list(map(float, start))
    request.target_position = list(map(float, target))
    request.max_velocity = [velocity] * 3
    request.max_acceleration = [acceleration] * 3
    request.max_jerk = [jerk] * 3
    trajectory = Trajectory(3)
    if generator.calculate(request, trajectory) != Result.Working:
        raise ValueError('Ruckig could not plan the move')
    count = int(np.ceil((trajectory.duration + hold_s) * 1e9 / period_ns)) + 1
    times = np.arange(count) * period_ns * 1e-9
    table = np.array([np.concatenate(trajectory.at_time(min(t, trajectory.duration)))
                      for t in times])
    table[-1] = np.concatenate([target, np.zeros(6)])
    table[times >= trajectory.duration, 3:] = 0.0
    return TrajectoryChunk(stamp_ns, times, table[:, 0:3], table[:, 3:6], table[:, 6:9])


def split(chunk: TrajectoryChunk, samples_per_chunk: int) -> list[TrajectoryChunk]:
    """Cut a chunk into contiguous chunks of at most ``samples_per_chunk`` samples."""
    pieces = []
    for first in range(0, len(chunk), samples_per_chunk):
        part = slice(first, first + samples_per_chunk)
        offset = chunk.time_from_start[first]
        pieces.append(TrajectoryChunk(int(chunk.times_ns[first]),
                                      chunk.time_from_start[part] - offset,
                                      chunk.positions[part], chunk.velocities[part],
                                      chunk.accelerations[part]))
    return pieces
