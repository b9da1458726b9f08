"""The quick stop (pure): every axis brakes to rest together, jerk-limited at the actuator jerk
and at most the quick-stop deceleration (a Ruckig braking); an axis heading for a soft limit
ramps at a constant deceleration instead and stops exactly at it."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization, Trajectory

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.drive.buffer import Reference

# The jerk-limited quick stop brakes at this share of driver.quick_stop_deceleration, so that
# the deceleration measured on joint_states stays within the parameter: the simulated servo
# overshoots its reference's acceleration by ~1 %, and a velocity difference of joint_states
# over 2 ms reads up to 1 m/s^2 more (encoder steps of 1 um per 1 ms servo period).
QUICK_STOP_SHARE = 0.9


def jerk_limited_stop(start: Reference, deceleration: float, jerk: FloatArray
                      ) -> Trajectory | None:
    """The time-optimal braking of the three axes from ``start`` to rest, all together
    (Ruckig's velocity interface, time-synchronised), at most ``deceleration`` (m/s^2) and
    ``jerk`` (m/s^3, per axis); None if Ruckig finds none."""
    parameters = InputParameter(3)
    parameters.control_interface = ControlInterface.Velocity
    parameters.synchronization = Synchronization.Time
    parameters.current_position = [float(x) for x in start.position]
    parameters.current_velocity = [float(x) for x in start.velocity]
    parameters.current_acceleration = [float(x) for x in np.clip(start.acceleration, -deceleration,
                                                                  deceleration)]
    parameters.target_velocity = [0.0] * 3
    parameters.target_acceleration = [0.0] * 3
    parameters.max_velocity = [float(np.max(np.abs(start.velocity))) + 1.0] * 3
    parameters.max_acceleration = [deceleration] * 3
    parameters.max_jerk = [float(x) for x in jerk]
    trajectory = Trajectory(3)
    if Ruckig(3).calculate(parameters, trajectory) not in (Result.Working, Result.Finished):
        return None
    return trajectory


def _stays_within(trajectory: Trajectory, low: FloatArray, high: FloatArray,
                  step: float = 1e-4) -> bool:
    """Is the trajectory within [low, high] per axis, evaluated every ``step`` s and at its
    end? (Ruckig's position_extrema were seen wrong for time-synchronised velocity profiles.)"""
    times = np.append(np.arange(0.0, trajectory.duration, step), trajectory.duration)
    positions = np.array([trajectory.at_time(float(t))[0] for t in times])
    return bool(np.all(positions >= low) and np.all(positions <= high))


@dataclass(frozen=True)
class StopRamp:
    """A braking to rest from (position, velocity, acceleration) at ``start_ns``.

    With a jerk limit: the jerk-limited braking of :func:`jerk_limited_stop` (all axes stop
    together, at most QUICK_STOP_SHARE of the quick-stop deceleration d), when it passes no
    soft limit. Else a constant deceleration per axis: all axes stop together after the time
    the fastest needs at d; an axis that would pass a soft limit on the way stops exactly at it
    instead (it needs at most d when the ramp starts where the governor allowed the previous
    reference).
    """

    start_ns: int
    position: FloatArray
    velocity: FloatArray
    duration: FloatArray     # s, per axis
    smooth: Trajectory | None = None    # the jerk-limited braking, if it is the one

    @classmethod
    def plan(cls, start_ns: int, start: Reference, deceleration: float,
             soft_min: FloatArray | None = None, soft_max: FloatArray | None = None,
             limit_axis: int | None = None, jerk: FloatArray | None = None) -> 'StopRamp':
        """Plan from ``start``; with soft limits, no axis passes one; ``limit_axis`` (the one
        the governor caught) uses all its room, so that it stops exactly at its limit; with
        ``jerk`` (m/s^3 per axis) and no ``limit_axis``, jerk-limited when that passes no soft
        limit."""
        if jerk is not None and limit_axis is None:
            smooth = jerk_limited_stop(start, QUICK_STOP_SHARE * deceleration, jerk)
            if smooth is not None and (soft_min is None or soft_max is None or _stays_within(
                    smooth, np.minimum(soft_min, start.position),
                    np.maximum(soft_max, start.position))):
                return cls(start_ns, start.position, start.velocity, np.full(3, smooth.duration),
                           smooth)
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
        if self.smooth is not None:
            if since_start >= self.smooth.duration:
                end = self.smooth.at_time(self.smooth.duration)[0]
                return Reference.rest(np.array(end))
            p, v, a = self.smooth.at_time(max(since_start, 0.0))
            return Reference(np.array(p), np.array(v), np.array(a))
        ramps = self.duration > 0.0
        deceleration = np.where(ramps, self.velocity / np.where(ramps, self.duration, 1.0), 0.0)
        elapsed = np.clip(since_start, 0.0, self.duration)
        return Reference(self.position + self.velocity * elapsed - 0.5 * deceleration * elapsed ** 2,
                         np.where(ramps, self.velocity - deceleration * elapsed, 0.0),
                         np.where(since_start < self.duration, -deceleration, 0.0))

    def done(self, time_ns: int) -> bool:
        return bool((time_ns - self.start_ns) * 1e-9 >= np.max(self.duration))
