"""Time-stamped chunks of trajectory samples: the unit every reference stream carries.

A chunk holds N samples of a 3-vector signal with its first two derivatives: the tool point in
Cartesian space (cartesian_reference) or the three actuators (joint_reference, joint_command).
``stamp_ns`` is the time its first sample is meant to be executed; ``time_from_start`` the
offset of each sample from it (s). Consumers act on these times, never on arrival time.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthoglide_ros.core.errors import MessageError
from orthoglide_ros.core.kinematics import FloatArray


@dataclass(frozen=True)
class TrajectoryChunk:
    """N samples: times (N,) s from ``stamp_ns``; positions, velocities, accelerations (N, 3)."""

    stamp_ns: int
    time_from_start: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray

    def __post_init__(self) -> None:
        count = self.time_from_start.shape
        if len(count) != 1 or count[0] == 0:
            raise MessageError('a chunk needs at least one sample')
        for name in ('positions', 'velocities', 'accelerations'):
            if getattr(self, name).shape != (count[0], 3):
                raise MessageError(f'{name} must have shape ({count[0]}, 3), '
                                   f'got {getattr(self, name).shape}')
        for name in ('time_from_start', 'positions', 'velocities', 'accelerations'):
            if not np.all(np.isfinite(getattr(self, name))):
                raise MessageError(f'{name} contains NaN or Inf '
                                   f'(sample {int(np.argwhere(~np.isfinite(getattr(self, name)))[0][0])})')
        if count[0] > 1 and not np.all(np.diff(self.time_from_start) > 0.0):
            raise MessageError('sample times are not strictly increasing '
                               f'(sample {int(np.argmax(np.diff(self.time_from_start) <= 0.0)) + 1})')

    def __len__(self) -> int:
        return int(self.time_from_start.shape[0])

    @property
    def times_ns(self) -> np.ndarray:
        """Absolute time of every sample, ns (int64)."""
        return self.stamp_ns + np.round(self.time_from_start * 1e9).astype(np.int64)

    @property
    def end_ns(self) -> int:
        """Absolute time of the last sample, ns."""
        return int(self.times_ns[-1])
