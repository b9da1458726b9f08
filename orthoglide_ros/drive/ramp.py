"""The quick-stop ramp (pure): every axis ramps down together at the quick-stop deceleration;
an axis heading for a soft limit stops exactly at it."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.drive.buffer import Reference


@dataclass(frozen=True)
class StopRamp:
    """A ramp to rest from (position, velocity) at ``start_ns``: constant deceleration per axis.

    All axes stop together after the time the fastest needs at the quick-stop deceleration d;
    an axis that would pass a soft limit on the way stops exactly at it instead (it needs at
    most d when the ramp starts where the governor allowed the previous reference).
    """

    start_ns: int
    position: FloatArray
    velocity: FloatArray
    duration: FloatArray     # s, per axis

    @classmethod
    def plan(cls, start_ns: int, start: Reference, deceleration: float,
             soft_min: FloatArray | None = None, soft_max: FloatArray | None = None,
             limit_axis: int | None = None) -> 'StopRamp':
        """Plan from ``start``; with soft limits, no axis passes one; ``limit_axis`` (the one
        the governor caught) uses all its room, so that it stops exactly at its limit."""
        speed = np.abs(start.velocity)
        duration = np.full(3, float(np.max(speed)) / deceleration)
        if soft_min is not None and soft_max is not None:
            room = np.where(start.velocity > 0.0, soft_max - start.position,
                            start.position - soft_min)
            moving = speed > 0.0
            to_limit = np.where(moving, 2.0 * np.maximum(room, 0.0) / np.where(moving, speed, 1.0),
                                np.inf)
            if limit_axis is not None and moving[limit_axis]:
                duration = np.maximum(duration, to_limit[limit_axis])
            duration = np.minimum(duration, to_limit)
        return cls(start_ns, start.position, start.velocity, duration)

    def at(self, time_ns: int) -> Reference:
        since_start = (time_ns - self.start_ns) * 1e-9
        ramps = self.duration > 0.0
        deceleration = np.where(ramps, self.velocity / np.where(ramps, self.duration, 1.0), 0.0)
        elapsed = np.clip(since_start, 0.0, self.duration)
        return Reference(self.position + self.velocity * elapsed - 0.5 * deceleration * elapsed ** 2,
                         np.where(ramps, self.velocity - deceleration * elapsed, 0.0),
                         np.where(since_start < self.duration, -deceleration, 0.0))

    def done(self, time_ns: int) -> bool:
        return bool((time_ns - self.start_ns) * 1e-9 >= np.max(self.duration))
