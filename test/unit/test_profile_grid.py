"""Ruckig trajectories evaluated at many times at once (motion/profile_grid.py) against
Ruckig's own at_time, one time after another."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from orthoglide_ros.motion.profile_grid import profile_states


def _vector(dof: int, low: float, high: float) -> st.SearchStrategy[list[float]]:
    return st.lists(st.floats(low, high), min_size=dof, max_size=dof)


@st.composite
def trajectories(draw: st.DrawFn) -> Trajectory:
    """Any state to any state within random limits; the start may be beyond the velocity and
    acceleration limits (a brake pre-trajectory)."""
    dof = draw(st.integers(1, 3))
    parameters = InputParameter(dof)
    parameters.current_position = draw(_vector(dof, -0.1, 0.1))
    parameters.current_velocity = draw(_vector(dof, -0.5, 0.5))
    parameters.current_acceleration = draw(_vector(dof, -10.0, 10.0))
    parameters.target_position = draw(_vector(dof, -0.1, 0.1))
    parameters.max_velocity = draw(_vector(dof, 0.05, 0.6))
    parameters.max_acceleration = draw(_vector(dof, 1.0, 20.0))
    parameters.max_jerk = draw(_vector(dof, 100.0, 3000.0))
    trajectory = Trajectory(dof)
    try:
        result = Ruckig(dof).calculate(parameters, trajectory)
    except RuckigError:
        result = Result.Error
    assume(result in (Result.Working, Result.Finished))
    return trajectory


@settings(max_examples=300, deadline=None)
@given(trajectories(), st.lists(st.floats(0.0, 1.2), min_size=1, max_size=30))
def test_every_state_is_ruckigs_own(trajectory: Trajectory, fractions: list[float]) -> None:
    """Within the move, on its phase boundaries and after its end (held final state)."""
    boundaries = np.cumsum(trajectory.profiles[0][0].t) + trajectory.profiles[0][0].brake.duration
    times = np.concatenate([np.array(fractions) * trajectory.duration, boundaries,
                            [0.0, trajectory.duration]])
    positions, velocities, accelerations = profile_states(trajectory, times)
    for row, time in enumerate(times):
        expected = trajectory.at_time(float(time))
        for mine, theirs in zip((positions, velocities, accelerations), expected):
            # Within rounding: the grid evaluates each phase's polynomial in another order
            # than at_time (1.02e-12 m/s^2 seen on an acceleration of 0 at a phase boundary).
            np.testing.assert_allclose(mine[row], theirs, rtol=0.0, atol=1e-10)


def test_a_brake_pre_trajectory_is_evaluated() -> None:
    parameters = InputParameter(1)
    parameters.current_position, parameters.current_velocity = [0.0], [0.5]
    parameters.current_acceleration, parameters.target_position = [0.0], [0.05]
    parameters.max_velocity, parameters.max_acceleration = [0.2], [5.0]
    parameters.max_jerk = [500.0]
    trajectory = Trajectory(1)
    Ruckig(1).calculate(parameters, trajectory)
    brake = trajectory.profiles[0][0].brake
    assert brake.duration > 0.0
    times = np.linspace(0.0, brake.duration, 7)
    velocities = profile_states(trajectory, times)[1][:, 0]
    assert velocities[0] == pytest.approx(0.5)
    np.testing.assert_allclose(velocities, [trajectory.at_time(float(t))[1][0] for t in times],
                               rtol=0.0, atol=1e-12)
