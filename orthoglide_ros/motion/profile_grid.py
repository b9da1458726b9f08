"""A Ruckig trajectory evaluated at many times at once (numpy, pure).

``Trajectory.at_time`` is one call from Python per time: sampling a move on the 1 kHz grid that
way costs ~6 us a sample, and a motion from rest waits for its whole move to be sampled and
verified before its first chunk goes out. The trajectory is a few polynomial phases per degree
of freedom (Ruckig's ``Profile``: an optional two-phase brake pre-trajectory, then seven
constant-jerk phases ``t`` starting from the states ``p, v, a`` with jerk ``j``, then the
final state (the eighth ``p, v, a``) held with constant acceleration), so every time is
integrated from the start of its phase in one vectorised step, as ``at_time`` does for one.
"""
from __future__ import annotations

import numpy as np
from ruckig import Trajectory

from orthoglide_ros.core.kinematics import FloatArray


def _integrate(dt: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray, j: FloatArray
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(position, velocity, acceleration) after ``dt`` s of constant jerk ``j`` (Ruckig's
    ``integrate``, same operation order)."""
    return (p + dt * (v + dt * (a / 2.0 + dt * j / 6.0)),
            v + dt * (a + dt * j / 2.0),
            a + dt * j)


def _dof_states(profile: object, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One degree of freedom's (p, v, a) at ``times`` (s from the trajectory's start, >= 0)."""
    brake = profile.brake                                              # type: ignore[attr-defined]
    position = np.empty_like(times)
    velocity = np.empty_like(times)
    acceleration = np.empty_like(times)
    braking = times < brake.duration
    if np.any(braking):
        t0 = brake.t[0]
        second = times[braking] >= t0
        dt = np.where(second, times[braking] - t0, times[braking])
        pick = second.astype(np.intp)
        (position[braking], velocity[braking], acceleration[braking]) = _integrate(
            dt, *(np.asarray(x)[pick] for x in (brake.p, brake.v, brake.a, brake.j)))
    after = ~braking
    local = times[after] - brake.duration
    ends = np.cumsum(profile.t)                                        # type: ignore[attr-defined]
    phase = np.searchsorted(ends, local, side='right')                 # 7: past the end
    starts = np.concatenate(([0.0], ends))
    p, v, a = (np.asarray(x) for x in (profile.p, profile.v, profile.a))  # type: ignore[attr-defined]
    j = np.append(profile.j, 0.0)                                      # type: ignore[attr-defined]
    (position[after], velocity[after], acceleration[after]) = _integrate(
        local - starts[phase], p[phase], v[phase], a[phase], j[phase])
    return position, velocity, acceleration


def profile_states(trajectory: Trajectory, times: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(positions, velocities, accelerations), each (len(times), dof), of a single-section
    Ruckig ``trajectory`` at ``times`` (s, >= 0): ``at_time`` for each time, vectorised.

    Raises ValueError for what it does not evaluate (intermediate sections, an acceleration
    pre-trajectory), which the planner's Ruckig calls never produce.
    """
    sections = trajectory.profiles
    if len(sections) != 1:
        raise ValueError(f'{len(sections)} sections: only single-section trajectories')
    times = np.asarray(times, dtype=np.float64)
    out = [np.empty((len(times), len(sections[0]))) for _ in range(3)]
    for dof, profile in enumerate(sections[0]):
        if profile.accel.duration > 0.0:
            raise ValueError('an acceleration pre-trajectory is not evaluated here')
        for column, values in zip(out, _dof_states(profile, times)):
            column[:, dof] = values
    return out[0], out[1], out[2]
