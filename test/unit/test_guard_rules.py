"""Pure tests (no DDS) of the guard rules, the stop trajectory, the guard monitor, the
kinematics node's mapping and the marker geometry."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from orthoglide_ros.core.chunk import TrajectoryChunk, at_rest
from orthoglide_ros.core.errors import ConfigError, KinematicsError
from orthoglide_ros.safety.rules import (
    ActuatorLimits, GuardLimits, check_actuator_samples, check_positions, slow_down_margin,
    speed_scale,
)
from orthoglide_ros.safety.monitor import GuardMonitor, GuardState, MonitorSettings
from orthoglide_ros.mapping.joint_space import joint_chunk, tool_state
from orthoglide_ros.core.kinematics import (
    conditioning, forward_kinematics, inverse_jacobian, inverse_kinematics,
)
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.mapping.machine_geometry import machine_geometry
from orthoglide_ros.safety.stopping import stop_trajectory
from support.streams import PERIOD, PERIOD_NS, cartesian_walk, joint_walk, rest_chunk

LOADED = load_settings()
MACHINE = MachineDescription.from_settings(LOADED)
LIMITS = GuardLimits.from_settings(MACHINE, LOADED.guard)
ACTUATOR_LIMITS = ActuatorLimits.from_settings(MACHINE, LOADED.guard)
SETTINGS = MonitorSettings.from_settings(LOADED.guard)
L = MACHINE.leg_length
DIAGONAL = np.ones(3) / math.sqrt(3.0)
# Only the singularity rules: psi, kappa and the cube relaxed so that they do not trip first.
SINGULARITY_ONLY = dataclasses.replace(LIMITS, halt_psi_min=1e-9, halt_psi_max=1e9,
                                       halt_kappa=1e9, cube_tolerance=1.0)
# Actuator range relaxed, for points far outside the workspace.
ANY_ACTUATOR_POSITION = dataclasses.replace(ACTUATOR_LIMITS, position_min=0.0, position_max=1.0)


def check_tool_points(points: np.ndarray, limits: GuardLimits = LIMITS,
                      actuator_limits: ActuatorLimits = ACTUATOR_LIMITS):
    """The guard's verdict on actuator samples at rest at the given tool points."""
    rho = inverse_kinematics(points, L)
    return check_actuator_samples(MACHINE, limits, actuator_limits, rho, np.zeros_like(rho),
                                  np.zeros_like(rho))


def monitor() -> GuardMonitor:
    return GuardMonitor(MACHINE, LIMITS, ACTUATOR_LIMITS, SETTINGS)


# --- rules at known points -------------------------------------------------------------------
def test_isotropic_point_is_ok_with_unit_indices_and_full_speed() -> None:
    check = check_tool_points(np.zeros((1, 3)))
    assert check.verdict.ok and check.verdict.rule is None
    assert check.verdict.worst_psi_max == pytest.approx(1.0)
    assert check.verdict.worst_psi_min == pytest.approx(1.0)
    assert check.verdict.worst_kappa == pytest.approx(1.0)
    assert np.allclose(check.points, 0.0, atol=1e-12)
    margin = slow_down_margin(LIMITS, check.indices)
    assert margin.tolist() == [1.0]
    assert speed_scale(margin, 0.5, SETTINGS.min_speed_scale) == (1.0, None)


def test_psi_max_bound_on_the_diagonal_is_where_the_halt_band_starts() -> None:
    corner = MACHINE.workspace.cube_max     # the cube ends where psi_max reaches 3 (seed §3.3)
    inside, outside = (corner - 1e-4) * np.ones(3), (corner + 1e-3) * np.ones(3)
    assert check_tool_points(inside[np.newaxis]).verdict.ok
    verdict = check_tool_points(np.stack([inside, outside])).verdict
    assert not verdict.ok and verdict.index == 1
    assert verdict.rule in ('workspace', 'psi_max')
    # Without the cube rule, psi_max itself trips just beyond the corner.
    no_cube = dataclasses.replace(LIMITS, cube_tolerance=1.0)
    verdict = check_tool_points(outside[np.newaxis], no_cube, ANY_ACTUATOR_POSITION).verdict
    assert verdict.rule == 'psi_max' and verdict.worst_psi_max > MACHINE.psi_max


def test_psi_min_bound_trips_on_a_point_far_off_axis() -> None:
    no_cube = dataclasses.replace(LIMITS, cube_tolerance=1.0, halt_psi_max=1e3, halt_kappa=1e9)
    point = np.array([[0.0, 0.28, 0.0]])        # psi_min 0.306 < 1/3
    verdict = check_tool_points(point, no_cube, ANY_ACTUATOR_POSITION).verdict
    assert verdict.rule == 'psi_min' and verdict.worst_psi_min < MACHINE.psi_min


def test_slow_down_band_margin_falls_toward_the_bound() -> None:
    ts = np.linspace(0.0, MACHINE.workspace.cube_max - 1e-4, 200)
    check = check_tool_points(ts[:, np.newaxis] * np.ones(3))
    assert check.verdict.ok
    margin = slow_down_margin(LIMITS, check.indices)
    in_band = check.indices.psi_max > LIMITS.slow_psi_max
    assert np.all(margin[~in_band] == 1.0)
    assert in_band.any() and np.all(np.diff(margin[in_band]) < 0.0)
    assert margin[-1] < 0.01      # almost no band left at the corner


def test_direction_test_slows_approach_but_not_retreat() -> None:
    ts = np.linspace(0.075, 0.09, 20)          # inside the slow-down band, toward the corner
    check = check_tool_points(ts[:, np.newaxis] * np.ones(3))
    margin = slow_down_margin(LIMITS, check.indices)
    scale, index = speed_scale(margin, None, 0.1)
    assert index == len(ts) - 1 and scale == pytest.approx(margin[-1])
    assert 0.1 < scale < 1.0
    assert speed_scale(margin[::-1], None, 0.1) == (1.0, None)        # moving away
    assert speed_scale(margin[-1:], margin[-1], 0.1) == (1.0, None)   # at rest
    # The previous chunk's margin makes a single sample an approach.
    assert speed_scale(margin[-1:], margin[-2], 0.1)[0] == pytest.approx(margin[-1])
    assert speed_scale(np.array([0.0]), 0.05, 0.1) == (0.1, 0)         # floor


def test_serial_singularity_distance() -> None:
    point = np.array([[0.0, 0.305, 0.0]])      # legs 1 and 3 nearly perpendicular to their axes
    verdict = check_tool_points(point, SINGULARITY_ONLY, ANY_ACTUATOR_POSITION).verdict
    assert verdict.rule == 'serial_singularity'
    assert np.min(conditioning(point, L).serial_margin) < LIMITS.min_serial_margin


def test_parallel_singularity_distance() -> None:
    point = np.full((1, 3), 0.1267)            # det A ~ 6e-4 L^3 on the diagonal
    verdict = check_tool_points(point, SINGULARITY_ONLY, ANY_ACTUATOR_POSITION).verdict
    assert verdict.rule == 'parallel_singularity'
    assert conditioning(point, L).parallel_margin[0] < LIMITS.min_parallel_margin


def test_actuator_range_velocity_and_acceleration_limits_name_axis_and_sample() -> None:
    rho = np.full((4, 3), L)
    velocities, accelerations = np.zeros((4, 3)), np.zeros((4, 3))
    velocities[2, 1] = -1.01 * ACTUATOR_LIMITS.velocity[1]
    accelerations[1, 2] = 1.01 * ACTUATOR_LIMITS.acceleration[2]
    verdict = check_actuator_samples(MACHINE, LIMITS, ACTUATOR_LIMITS, rho, velocities,
                                     accelerations).verdict
    assert (verdict.rule, verdict.index) == ('actuator_acceleration', 1)
    assert 'actuator 3' in verdict.reason
    accelerations[:] = 0.0
    verdict = check_actuator_samples(MACHINE, LIMITS, ACTUATOR_LIMITS, rho, velocities,
                                     accelerations).verdict
    assert (verdict.rule, verdict.index) == ('actuator_velocity', 2) and 'actuator 2' in verdict.reason
    # Exactly at the machine's limit passes (the tolerance is slack above it).
    velocities[2, 1] = -MACHINE.max_actuator_velocity[1]
    assert check_actuator_samples(MACHINE, LIMITS, ACTUATOR_LIMITS, rho, velocities,
                                  accelerations).verdict.ok
    rho[3, 0] = ACTUATOR_LIMITS.position_max + 1e-4
    verdict = check_actuator_samples(MACHINE, LIMITS, ACTUATOR_LIMITS, rho, np.zeros((4, 3)),
                                     np.zeros((4, 3))).verdict
    assert (verdict.rule, verdict.index) == ('actuator_position', 3) and 'actuator 1' in verdict.reason


def test_actuator_positions_without_forward_kinematics_name_the_sample() -> None:
    rho = np.array([[L, L, L], [L, L, L], [0.01, 0.01, 2.0]])
    verdict = check_actuator_samples(MACHINE, LIMITS, ACTUATOR_LIMITS, rho, np.zeros((3, 3)),
                                     np.zeros((3, 3))).verdict
    assert (verdict.rule, verdict.index) == ('reach', 2)


def test_check_positions_keeps_its_contract_for_the_trajectory_node() -> None:
    assert check_positions(MACHINE, LIMITS, np.zeros((2, 3))).ok
    verdict = check_positions(MACHINE, LIMITS, np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]]))
    assert (verdict.rule, verdict.index) == ('reach', 1)     # the sample is named now
    outside = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, MACHINE.workspace.cube_max + 0.01]])
    verdict = check_positions(MACHINE, LIMITS, outside)
    assert (verdict.rule, verdict.index) == ('workspace', 1) and verdict.worst_kappa > 1.0


def test_slow_band_outside_the_halt_band_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match='slow_psi_max'):
        dataclasses.replace(LIMITS, slow_psi_max=3.5)
    with pytest.raises(ConfigError, match='slow_kappa'):
        dataclasses.replace(LIMITS, slow_kappa=8.0)


# --- the stop trajectory ---------------------------------------------------------------------
@pytest.mark.parametrize('seed', range(20))
def test_stop_trajectory_respects_actuator_limits_and_ends_at_rest(seed: int) -> None:
    rng = np.random.default_rng(seed)
    v_max, a_max, j_max = (MACHINE.max_actuator_velocity, MACHINE.max_actuator_acceleration,
                           MACHINE.max_actuator_jerk)
    position = inverse_kinematics(rng.uniform(-0.05, 0.05, 3), L)
    while True:   # a state a jerk-limited motion within the limits can be in: brakeable in time
        velocity = rng.uniform(-1.0, 1.0, 3) * v_max
        acceleration = rng.uniform(-1.0, 1.0, 3) * a_max
        if np.all(np.abs(velocity + acceleration * np.abs(acceleration) / (2 * j_max)) <= v_max):
            break
    state_ns = 5_000_000_000
    stop = stop_trajectory(MACHINE, position, velocity, acceleration, state_ns, PERIOD)
    assert stop.stamp_ns == state_ns + PERIOD_NS
    assert np.all(np.diff(stop.times_ns) == PERIOD_NS)
    assert at_rest(stop.velocities[-1], stop.accelerations[-1])
    assert np.all(np.abs(stop.velocities) <= v_max * (1 + 1e-9))
    assert np.all(np.abs(stop.accelerations) <= a_max * (1 + 1e-9))
    # Jerk between samples (the last one snaps the ~1e-15 residue to exact zero).
    jerk = np.abs(np.diff(np.vstack([acceleration, stop.accelerations]), axis=0)) / PERIOD
    assert np.all(jerk <= j_max * (1 + 1e-6))
    # Continuous with the state it starts from: one period of that motion, to second order.
    expected = position + velocity * PERIOD + 0.5 * acceleration * PERIOD ** 2
    assert np.allclose(stop.positions[0], expected, atol=j_max.max() * PERIOD ** 3)
    # Time-optimal: no longer than the slowest axis needs at full deceleration plus a jerk ramp.
    bound = np.max((np.abs(velocity) + acceleration ** 2 / (2 * j_max)) / a_max
                   + (np.abs(acceleration) + 2 * a_max) / j_max)
    assert len(stop) * PERIOD <= bound + 2 * PERIOD


def test_stop_from_rest_is_one_rest_sample() -> None:
    stop = stop_trajectory(MACHINE, np.full(3, L), np.zeros(3), np.zeros(3), 0, PERIOD)
    assert len(stop) == 1 and np.allclose(stop.positions[0], L)


# --- the monitor: stream decisions -----------------------------------------------------------
def diagonal_stream(mon: GuardMonitor, speed: float, chunks: int, chunk_size: int = 10,
                    lead_ns: int = 100_000_000):
    """Feed a diagonal walk chunk by chunk, each arriving lead_ns before it is due; yields
    (chunk, arrival_ns, decision) until the monitor halts."""
    for k in range(chunks):
        due_ns = lead_ns + k * chunk_size * PERIOD_NS
        chunk = joint_walk(np.zeros(3), speed * DIAGONAL, due_ns, chunk_size, L,
                           first_index=k * chunk_size)
        arrival_ns = due_ns - lead_ns
        decision = mon.on_chunk(chunk, arrival_ns)
        yield chunk, arrival_ns, decision
        if mon.halted:
            return


def test_passing_chunks_are_forwarded_unchanged_with_full_speed() -> None:
    mon = monitor()
    for chunk, _, decision in diagonal_stream(mon, 0.1, 5):
        assert decision.forward is chunk and decision.stop is None and decision.speed_scale == 1.0
    assert mon.status.state is GuardState.OK and mon.status.forwarded == 5


def test_walk_toward_a_bound_is_slowed_then_halted_with_a_verified_stop() -> None:
    mon = monitor()
    history = list(diagonal_stream(mon, 0.3, 400))
    scales = [decision.speed_scale for _, _, decision in history[:-1]]
    assert scales[0] == 1.0 and min(scales) < 0.5
    slowing = [scale for scale in scales if scale < 1.0]
    assert slowing == sorted(slowing, reverse=True)          # falls with the margin left
    last_forwarded = history[-2][0]
    halted_chunk, arrival_ns, decision = history[-1]
    assert mon.halted and decision.forward is None and decision.speed_scale == 0.0
    assert mon.status.rule in ('stopping', 'workspace', 'psi_max', 'actuator_position')
    stop = decision.stop
    assert stop.stamp_ns == last_forwarded.end_ns + PERIOD_NS
    assert mon.status.stop_lead == pytest.approx((stop.stamp_ns - arrival_ns) * 1e-9)
    # The stop leaves the last forwarded state continuously and rests inside every limit.
    assert np.allclose(stop.positions[0], last_forwarded.positions[-1]
                       + last_forwarded.velocities[-1] * PERIOD, atol=1e-6)
    assert at_rest(stop.velocities[-1], stop.accelerations[-1])
    assert check_actuator_samples(MACHINE, LIMITS, ACTUATOR_LIMITS, stop.positions,
                                  stop.velocities, stop.accelerations).verdict.ok
    # Latched: a valid chunk is not forwarded; reset only once the stop has run out.
    later = rest_chunk(np.zeros(3), stop.end_ns + PERIOD_NS, 1, L)
    assert mon.on_chunk(later, arrival_ns).forward is None and mon.halted
    ok, message = mon.reset(stop.end_ns - PERIOD_NS)
    assert not ok and 'still stopping' in message
    ok, message = mon.reset(stop.end_ns)
    assert ok and mon.status.state is GuardState.OK and mon.status.speed_scale == 1.0
    # After the reset a motion back toward the centre passes at full speed (moving away).
    tool = forward_kinematics(stop.positions[-1], L)
    back = joint_walk(tool, -0.1 * DIAGONAL, stop.end_ns + 50 * PERIOD_NS, 10, L)
    decision = mon.on_chunk(back, stop.end_ns + 10 * PERIOD_NS)
    assert decision.forward is back and decision.speed_scale == 1.0


def test_a_halt_at_rest_sends_no_stop_and_resets_at_once() -> None:
    mon = monitor()
    outside = rest_chunk(np.full(3, MACHINE.workspace.cube_max + 0.002), 10 * PERIOD_NS, 3, L)
    decision = mon.on_chunk(outside, 0)
    assert mon.halted and decision.stop is None and decision.forward is None
    assert mon.status.sample == 0 and mon.status.rule in ('workspace', 'psi_max')
    tripped = mon.status.rule
    assert mon.reset(0) == (True, f'reset after {tripped}') and not mon.halted


def test_stale_and_non_monotonic_chunks_are_refused() -> None:
    mon = monitor()
    now_ns = 1_000_000_000
    stale = rest_chunk(np.zeros(3), now_ns - 2 * SETTINGS.stale_tolerance_ns, 2, L)
    mon.on_chunk(stale, now_ns)
    assert mon.halted and mon.status.rule == 'stale'
    mon.reset(now_ns)
    moving = joint_walk(np.zeros(3), 0.1 * DIAGONAL, now_ns + 10 * PERIOD_NS, 10, L)
    assert mon.on_chunk(moving, now_ns).forward is moving
    # 15 ms later samples up to now + 15 ms have been executed: a chunk starting before is refused.
    later_ns = now_ns + 15 * PERIOD_NS
    rewrite = joint_walk(np.zeros(3), 0.1 * DIAGONAL, now_ns + 12 * PERIOD_NS, 10, L)
    decision = mon.on_chunk(rewrite, later_ns)
    assert mon.status.rule == 'non_monotonic' and decision.forward is None
    assert decision.stop is not None and decision.stop.stamp_ns == moving.end_ns + PERIOD_NS


def test_a_chunk_replacing_buffered_samples_is_accepted() -> None:
    mon = monitor()
    first = joint_walk(np.zeros(3), 0.1 * DIAGONAL, 100 * PERIOD_NS, 50, L)
    assert mon.on_chunk(first, 0).forward is first
    # A re-plan from sample 20 on (still in the future at 10 ms) replaces the rest.
    replan = joint_walk(np.zeros(3), 0.05 * DIAGONAL, 120 * PERIOD_NS, 10, L, first_index=20)
    assert mon.on_chunk(replan, 10 * PERIOD_NS).forward is replan
    # The watchdog's stop now starts after the re-plan's last sample, not the old chunk's.
    decision = mon.on_tick(10 * PERIOD_NS + SETTINGS.watchdog_timeout_ns + 1)
    assert mon.status.rule == 'watchdog' and decision.stop.stamp_ns == replan.end_ns + PERIOD_NS


def test_watchdog_stops_mid_motion_only_after_the_timeout() -> None:
    mon = monitor()
    moving = joint_walk(np.zeros(3), 0.2 * DIAGONAL, 100 * PERIOD_NS, 10, L)
    mon.on_chunk(moving, 0)
    assert mon.on_tick(SETTINGS.watchdog_timeout_ns).stop is None and not mon.halted
    decision = mon.on_tick(SETTINGS.watchdog_timeout_ns + 1)
    assert mon.halted and mon.status.rule == 'watchdog'
    assert decision.stop.stamp_ns == moving.end_ns + PERIOD_NS
    assert mon.status.refused == 0          # no chunk was refused


def test_watchdog_waits_while_forwarded_samples_last_longer_than_the_timeout() -> None:
    """A stalled producer (or guard) with samples still buffered far ahead is not a halt: the
    stop would start after them anyway. It fires once they end within the timeout."""
    mon = monitor()
    timeout_ns = SETTINGS.watchdog_timeout_ns
    far_ahead = joint_walk(np.zeros(3), 0.2 * DIAGONAL, 3 * timeout_ns, 10, L)
    mon.on_chunk(far_ahead, 0)
    assert mon.on_tick(2 * timeout_ns).stop is None and not mon.halted
    decision = mon.on_tick(far_ahead.end_ns - timeout_ns + 1)
    assert mon.halted and mon.status.rule == 'watchdog'
    assert decision.stop.stamp_ns == far_ahead.end_ns + PERIOD_NS


def test_watchdog_stays_quiet_when_the_stream_ended_at_rest() -> None:
    mon = monitor()
    mon.on_chunk(rest_chunk(np.zeros(3), 100 * PERIOD_NS, 5, L), 0)
    assert mon.on_tick(10 * SETTINGS.watchdog_timeout_ns).stop is None and not mon.halted


def test_malformed_message_halts_and_names_the_reason() -> None:
    mon = monitor()
    moving = joint_walk(np.zeros(3), 0.2 * DIAGONAL, 100 * PERIOD_NS, 10, L)
    mon.on_chunk(moving, 0)
    decision = mon.refuse('joint names must be actuator_x, actuator_y, actuator_z', PERIOD_NS)
    assert mon.status.rule == 'malformed' and 'joint names' in mon.status.reason
    assert decision.stop is not None and mon.status.refused == 1


# --- the kinematics node's mapping -----------------------------------------------------------
def test_joint_chunk_matches_finite_differences_of_the_ik() -> None:
    times = np.arange(400) * PERIOD
    omega = 2 * math.pi * 2.0
    positions = 0.03 * np.stack([np.sin(omega * times), np.cos(omega * times), np.sin(2 * omega * times)], 1)
    velocities = 0.03 * np.stack([omega * np.cos(omega * times), -omega * np.sin(omega * times),
                                  2 * omega * np.cos(2 * omega * times)], 1)
    accelerations = 0.03 * np.stack([-omega ** 2 * np.sin(omega * times),
                                     -omega ** 2 * np.cos(omega * times),
                                     -4 * omega ** 2 * np.sin(2 * omega * times)], 1)
    cartesian = TrajectoryChunk(7, times, positions, velocities, accelerations)
    joints = joint_chunk(cartesian, L)
    assert joints.stamp_ns == 7 and np.array_equal(joints.time_from_start, times)
    assert np.allclose(joints.positions, inverse_kinematics(positions, L), atol=1e-15)
    assert np.allclose(joints.velocities, np.einsum('nij,nj->ni', inverse_jacobian(positions, L),
                                                    velocities), atol=1e-12)
    numeric = np.gradient(joints.velocities, PERIOD, axis=0)
    assert np.allclose(joints.accelerations[5:-5], numeric[5:-5], atol=1e-3 * np.abs(numeric).max())


def test_joint_chunk_names_the_unreachable_sample() -> None:
    cartesian = cartesian_walk(np.zeros(3), np.array([0.0, 300.0, 0.0]), 0, 5)   # 0.3 m per ms
    with pytest.raises(KinematicsError) as error:
        joint_chunk(cartesian, L)
    assert error.value.sample == 2        # y = 0.6 m > L


def test_tool_state_inverts_the_mapping() -> None:
    point, velocity = np.array([0.02, -0.05, 0.04]), np.array([0.1, 0.2, -0.3])
    joints = joint_chunk(cartesian_walk(point, velocity, 0, 1), L)
    position, tool_velocity = tool_state(joints.positions[0], joints.velocities[0], L)
    assert np.allclose(position, point, atol=1e-12) and np.allclose(tool_velocity, velocity, atol=1e-12)


def test_machine_geometry_legs_have_length_l_and_join_the_platform() -> None:
    point = np.array([0.03, -0.02, 0.05])
    geometry = machine_geometry(MACHINE, inverse_kinematics(point, L))
    assert np.allclose(geometry.platform, point, atol=1e-12)
    assert np.allclose(np.linalg.norm(geometry.legs[:, 1] - geometry.legs[:, 0], axis=1), L)
    assert np.allclose(geometry.sliders, np.diag(inverse_kinematics(point, L)))
    side = MACHINE.workspace.side
    assert geometry.cube_edges.shape == (12, 2, 3)
    assert np.allclose(np.linalg.norm(geometry.cube_edges[:, 1] - geometry.cube_edges[:, 0], axis=1), side)


def test_checking_in_blocks_gives_the_verdict_of_one_batch(monkeypatch) -> None:
    """check_positions takes many points a block at a time: the first failure's index and
    reason (also an unreachable point's) and the worst indices are those of one batch."""
    import orthoglide_ros.safety.rules as rules
    rng = np.random.default_rng(5)
    low, high = MACHINE.workspace.cube_min, MACHINE.workspace.cube_max
    batches = []
    for trial in range(40):
        points = rng.uniform(0.8 * low, 0.8 * high, (int(rng.integers(1, 60)), 3))
        if trial % 3 == 1:
            points[rng.integers(len(points))] = 1.1 * high           # outside the cube
        if trial % 4 == 0:
            points[rng.integers(len(points))] = [0.4, 0.4, 0.4]     # out of reach
        batches.append(points)
    whole = [check_positions(MACHINE, LIMITS, points) for points in batches]
    monkeypatch.setattr(rules, '_BLOCK', 7)
    blocked = [check_positions(MACHINE, LIMITS, points) for points in batches]
    assert blocked == whole
    assert {verdict.rule for verdict in whole} >= {None, 'reach', 'workspace'}
    assert any(verdict.rule == 'workspace' and verdict.index >= 7 for verdict in whole)
    assert any(verdict.rule == 'reach' and verdict.index >= 7 for verdict in whole)
