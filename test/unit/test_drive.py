"""The drive without ROS: states, homing, command buffer, limits, watchdog and faults."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from orthoglide_ros.drive.servo import InjectedFaults
from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.drive.buffer import CommandBuffer, Reference, hermite
from orthoglide_ros.drive.config import DriveConfig
from orthoglide_ros.drive.drive import Drive, DriveState
from orthoglide_ros.drive.ramp import QUICK_STOP_SHARE, StopRamp
from orthoglide_ros.core.errors import ConfigError, DriveRefusal
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_parameters, load_settings
from support.moves import MS, plan_move, split

MACHINE = load_machine()
L = MACHINE.leg_length
HOME = np.full(3, L)
T0 = 1_000 * 1_000_000_000      # an arbitrary clock origin, ns


def make_drive(**overrides: Any) -> Drive:
    settings = load_settings(overrides={f'driver.{key}': value for key, value in overrides.items()})
    drive = Drive.from_settings(MACHINE, settings.driver)
    drive.advance(T0)
    return drive


def run_for(drive: Drive, seconds: float, wake_ns: int = MS) -> list:
    """Advance the clock in ``wake_ns`` wake-ups; all published joint samples."""
    samples = []
    end = drive.time_ns + int(seconds * 1e9)
    now = drive.time_ns
    while now < end:
        now = min(now + wake_ns, end)
        samples += drive.advance(now)
    return samples


def operational(**overrides: Any) -> Drive:
    """A drive in operation at the isotropic point (homing not required)."""
    drive = make_drive(require_homing=False, **overrides)
    assert drive.enable(True) == 'operation enabled'
    return drive


def stream(drive: Drive, chunk: TrajectoryChunk, samples_per_chunk: int = 20,
           lead_s: float = 0.1) -> list:
    """Submit ``chunk`` piece by piece, each ``lead_s`` ahead of the clock, then let it finish."""
    samples = []
    for piece in split(chunk, samples_per_chunk):
        ahead = piece.stamp_ns - int(lead_s * 1e9)
        if ahead > drive.time_ns:
            samples += drive.advance(ahead)
        drive.submit(piece)
    samples += drive.advance(chunk.end_ns + 300 * MS)
    return samples


def positions(samples: list) -> np.ndarray:
    return np.array([s.position for s in samples])


def velocities(samples: list) -> np.ndarray:
    return np.array([s.velocity for s in samples])


# --- states and requests ----------------------------------------------------------------------
def test_motion_is_refused_until_homed() -> None:
    drive = make_drive()
    assert drive.state is DriveState.DISABLED
    with pytest.raises(DriveRefusal, match='not in operation'):
        drive.submit(plan_move(HOME, HOME, drive.time_ns + 100 * MS))
    assert 'not homed' in drive.enable(True)
    assert drive.state is DriveState.ENABLED
    with pytest.raises(DriveRefusal, match='not homed'):
        drive.submit(plan_move(HOME, HOME, drive.time_ns + 100 * MS))
    assert drive.refused_commands == 2
    assert 'not homed' in drive.status_values()['reason']


def test_homing_sets_the_reference_and_rests_at_the_isotropic_point() -> None:
    error = np.array([0.002, -0.0015, 0.0007])
    # Axis z starts above its home switch: it seeks downward to the switch edge.
    offset = np.array([-0.02, 0.01, MACHINE.workspace.actuator_max - L + 0.001])
    drive = make_drive(homing_speed=0.2, initial_encoder_error=error.tolist(),
                       initial_position_offset=offset.tolist())
    assert np.allclose(drive.axes.read_encoder(), HOME + offset + error, atol=1e-6)
    drive.enable(True)
    with pytest.raises(DriveRefusal, match='no fault to reset'):
        drive.reset()
    assert drive.home() == 'homing started'
    samples = run_for(drive, 6.0)
    assert drive.state is DriveState.OPERATION and drive.homed
    resolution = drive.axes.parameters.encoder_resolution
    assert np.all(np.abs(drive.axes.encoder_offset) <= resolution)   # the error is gone
    assert np.allclose(drive.axes.position, HOME, atol=5e-6)
    assert np.allclose(positions(samples[-10:]), HOME, atol=5e-6)
    travel = positions(samples)
    assert travel[:, 0].max() > MACHINE.workspace.actuator_max - 1e-3     # x went to its switch
    assert np.abs(velocities(samples)).max() < 0.2 * 1.1                 # at the homing speed
    assert np.abs(drive.peak_following_error).max() < 0.5e-3
    assert not drive.fault_reason


def test_quick_stop_ramps_down_then_waits_for_enable() -> None:
    drive = operational()
    start = drive.time_ns + 100 * MS
    move = plan_move(HOME, HOME + np.array([0.08, -0.08, 0.04]), start, velocity=1.0,
                     acceleration=15.0)
    drive.submit(move)
    run_for(drive, 0.18)
    moving = np.abs(drive.reference.velocity).max()
    assert moving > 0.8
    assert 'quick stop' in drive.quick_stop()
    stop_requested_ns = drive.time_ns
    stopped_at = None
    for _ in range(200):
        drive.advance(drive.time_ns + MS)
        if stopped_at is None and np.all(drive.reference.velocity == 0.0):
            stopped_at = drive.time_ns
    # jerk-limited at the actuator jerk, braking at QUICK_STOP_SHARE x 25 m/s^2 at most: no
    # longer than from the move's acceleration to that deceleration and down to rest
    braking = QUICK_STOP_SHARE * 25.0
    jerk = float(MACHINE.max_actuator_jerk[0])
    longest = moving / braking + 2.0 * braking / jerk + 15.0 / jerk
    assert moving / braking < (stopped_at - stop_requested_ns) * 1e-9 <= longest + 1e-3
    assert drive.state is DriveState.ENABLED
    assert np.all(np.abs(drive.axes.velocity) < 1e-3)
    with pytest.raises(DriveRefusal, match='not in operation'):
        drive.submit(plan_move(drive.reference.position, HOME, drive.time_ns + 100 * MS))
    assert drive.enable(True) == 'operation enabled'
    assert drive.state is DriveState.OPERATION


def test_disable_while_moving_stops_first() -> None:
    drive = operational()
    drive.submit(plan_move(HOME, HOME + 0.05, drive.time_ns + 10 * MS, velocity=0.5))
    run_for(drive, 0.1)
    assert drive.enable(False) == 'stopping, then disabling'
    assert drive.state is DriveState.QUICK_STOP
    run_for(drive, 0.2)
    assert drive.state is DriveState.DISABLED
    assert drive.enable(False) == 'already disabled'


def test_exclusive_control_refuses_a_second_publisher() -> None:
    drive = operational()
    with pytest.raises(DriveRefusal, match='2 publishers'):
        drive.submit(plan_move(HOME, HOME + 0.01, drive.time_ns + 100 * MS), publishers=2)
    run_for(drive, 0.5)
    assert np.allclose(drive.axes.position, HOME, atol=2e-6)    # nothing moved
    assert drive.refused_commands == 1


# --- following the command --------------------------------------------------------------------
def test_a_streamed_move_is_followed_at_its_stamps() -> None:
    drive = operational()
    target = HOME + np.array([0.05, -0.06, 0.02])
    move = plan_move(HOME, target, drive.time_ns + 150 * MS, velocity=0.8, acceleration=10.0)
    samples = stream(drive, move)
    assert drive.late_samples == 0 and drive.missing_steps == 0
    assert drive.state is DriveState.OPERATION
    stamps = np.array([s.stamp_ns for s in samples])
    measured = positions(samples)
    # The axes follow the samples at their times, lagging less than the MIN_FERROR.
    at = np.isin(move.times_ns, stamps)
    indices = np.searchsorted(stamps, move.times_ns[at])
    assert np.abs(measured[indices] - move.positions[at]).max() < 0.2e-3
    assert np.allclose(measured[stamps < move.stamp_ns], HOME, atol=2e-6)
    assert measured[-1] == pytest.approx(target, abs=3e-6)
    assert np.all(np.diff(stamps) == 2 * MS)          # 500 Hz in simulated time


def test_samples_between_servo_steps_are_interpolated() -> None:
    """Samples every 4 ms: the reference in between matches a finely sampled move."""
    drive = operational()
    start = drive.time_ns + 20 * MS
    fine = plan_move(HOME, HOME + 0.03, start, velocity=0.5, acceleration=8.0)
    coarse = plan_move(HOME, HOME + 0.03, start, velocity=0.5, acceleration=8.0, period_ns=4 * MS)
    drive.submit(coarse)
    errors = []
    for time_ns, position in zip(fine.times_ns, fine.positions):
        drive.advance(int(time_ns))
        errors.append(np.abs(drive.reference.position - position).max())
    assert max(errors) < 1e-6


def test_hermite_reproduces_a_cubic() -> None:
    def cubic(t: float) -> Reference:
        return Reference(np.full(3, 1 + 2 * t - t ** 2 + 3 * t ** 3), np.full(3, 2 - 2 * t + 9 * t ** 2),
                         np.full(3, -2 + 18 * t))
    middle = hermite(0, cubic(0.0), 10 * MS, cubic(0.01), 3 * MS)
    assert middle.position == pytest.approx(cubic(0.003).position, abs=1e-12)
    assert middle.velocity == pytest.approx(cubic(0.003).velocity, abs=1e-9)
    assert middle.acceleration == pytest.approx(cubic(0.003).acceleration, abs=1e-9)


def test_a_chunk_replaces_buffered_samples_from_its_start() -> None:
    buffer = CommandBuffer(MACHINE.max_actuator_jerk)
    buffer.reset(0, Reference.rest(HOME))
    first = plan_move(HOME, HOME + 0.02, 10 * MS)
    buffer.submit(first, 0)
    replacement = plan_move(first.positions[30], first.positions[30], int(first.times_ns[30]))
    assert buffer.submit(replacement, 0) == 0
    assert len(buffer) == 30 + len(replacement)
    assert buffer.end_ns == replacement.end_ns
    # A chunk starting in the past: its past samples are late and dropped.
    assert buffer.submit(plan_move(HOME, HOME, 0, hold_s=0.01), 5 * MS) == 6
    assert buffer.end_ns == 10 * MS


def test_late_samples_are_counted_and_skipped() -> None:
    drive = operational()
    move = plan_move(HOME, HOME + 0.02, drive.time_ns - 5 * MS, velocity=0.2)
    drive.submit(move)
    assert drive.late_samples == 6         # stamps up to and including the current step
    run_for(drive, 0.4)
    assert drive.axes.position == pytest.approx(HOME + 0.02, abs=3e-6)
    assert drive.state is DriveState.OPERATION


def test_a_wake_up_pattern_does_not_change_the_simulation() -> None:
    """Simulated every 1 ms whether woken every 1 ms or in 50 ms stalls."""
    results = []
    for wake in (MS, 7 * MS, 50 * MS):
        drive = operational()
        drive.submit(plan_move(HOME, HOME - 0.03, T0 + 20 * MS, velocity=0.6))
        samples = run_for(drive, 0.4, wake_ns=wake)
        results.append(positions(samples))
    assert np.array_equal(results[0], results[1]) and np.array_equal(results[0], results[2])


# --- limits, watchdog and faults --------------------------------------------------------------
def test_a_lost_stream_stops_on_the_quick_stop_ramp_and_faults() -> None:
    drive = operational(watchdog_timeout=0.05)
    move = plan_move(HOME, HOME + np.array([0.08, 0.0, -0.08]), drive.time_ns + 20 * MS,
                     velocity=0.6, acceleration=10.0)
    cut = move.times_ns < move.stamp_ns + 120 * MS          # the stream ends mid-motion
    drive.submit(TrajectoryChunk(move.stamp_ns, move.time_from_start[cut], move.positions[cut],
                                 move.velocities[cut], move.accelerations[cut]))
    last_ns, last_velocity = int(move.times_ns[cut][-1]), move.velocities[cut][-1]
    assert np.abs(last_velocity).max() > 0.5
    references = []
    while drive.time_ns < last_ns + 200 * MS:
        drive.advance(drive.time_ns + MS)
        references.append((drive.time_ns, drive.state, drive.reference))
    assert drive.state is DriveState.FAULT
    assert 'command stream lost' in drive.fault_reason
    assert drive.missing_steps == pytest.approx(50, abs=1)            # the watchdog's 50 ms
    stopping = [(t, r) for t, s, r in references if s is DriveState.QUICK_STOP]
    assert (stopping[0][0] - last_ns) == pytest.approx(51 * MS, abs=MS)
    # The braking: jerk-limited at the actuator jerk, at most QUICK_STOP_SHARE x 25 m/s^2.
    accelerations = np.array([r.acceleration for _, r in stopping])
    assert np.abs(accelerations).max() == pytest.approx(QUICK_STOP_SHARE * 25.0, rel=1e-6)
    jerks = np.abs(np.diff(accelerations, axis=0)) / 1e-3
    assert jerks.max() <= MACHINE.max_actuator_jerk.max() * (1.0 + 1e-6)
    with pytest.raises(DriveRefusal, match='reset'):
        drive.enable(True)
    assert drive.reset() == 'fault cleared: the drive is disabled'
    assert drive.enable(True) == 'operation enabled'


def measured_deceleration(samples: list) -> float:
    """The largest deceleration on published joint states (velocity difference over 2 ms,
    along each axis's motion), m/s^2: as a client measures it on joint_states."""
    v = velocities(samples)
    dv = np.diff(v, axis=0) / 2e-3
    return float(np.max(-dv * np.sign(v[:-1]), initial=0.0))


@pytest.mark.parametrize('seed', range(3))
def test_the_last_resort_stop_keeps_the_measured_deceleration_within_its_limit(seed: int) -> None:
    # A stream lost at a random moment of a random move (the guard killed), and ~/quick_stop:
    # jerk-limited, so the servo does not overshoot the quick-stop deceleration (it did by 30 %
    # with the constant ramp: 31-35 m/s^2 against 25).
    rng = np.random.default_rng(seed)
    for _ in range(6):
        drive = operational(watchdog_timeout=0.02)
        direction = rng.uniform(-1.0, 1.0, 3)
        move = plan_move(HOME, HOME + direction / np.abs(direction).max() * 0.06,
                         drive.time_ns + 20 * MS, velocity=float(rng.uniform(0.2, 1.2)),
                         acceleration=17.0)
        cut = move.times_ns < move.stamp_ns + int(rng.uniform(20, 100)) * MS
        quick_stop = rng.uniform() < 0.3
        if quick_stop:
            drive.submit(move)
            samples = run_for(drive, float(rng.uniform(0.02, 0.1)))
            drive.quick_stop()
        else:
            drive.submit(TrajectoryChunk(move.stamp_ns, move.time_from_start[cut], move.positions[cut],
                                         move.velocities[cut], move.accelerations[cut]))
            samples = []
        samples += run_for(drive, 0.4)
        assert drive.state is (DriveState.ENABLED if quick_stop else DriveState.FAULT)
        assert measured_deceleration(samples) <= drive.config.quick_stop_deceleration


def test_near_a_soft_limit_the_stop_ramps_at_a_constant_deceleration_to_stop_at_it() -> None:
    # 12 mm of room at 0.9 m/s: a constant 25 m/s^2 needs 16 mm, too much: it stops at the limit
    # on the constant ramp; the jerk-limited braking (26 mm) would pass it.
    start = Reference(np.array([0.394, 0.3, 0.3]), np.array([0.9, 0.2, 0.0]), np.zeros(3))
    ramp = StopRamp.plan(0, start, 25.0, np.full(3, 0.07), np.full(3, 0.406),
                         jerk=MACHINE.max_actuator_jerk)
    assert ramp.smooth is None
    assert ramp.at(1_000_000_000).position[0] == pytest.approx(0.406)
    away = StopRamp.plan(0, replace_velocity(start, np.array([-0.9, 0.2, 0.0])), 25.0,
                         np.full(3, 0.07), np.full(3, 0.406), jerk=MACHINE.max_actuator_jerk)
    assert away.smooth is not None and np.all(away.at(1_000_000_000).velocity == 0.0)


def replace_velocity(reference: Reference, velocity: np.ndarray) -> Reference:
    return Reference(reference.position, velocity, reference.acceleration)


def test_a_command_past_a_soft_limit_stops_at_the_limit_and_faults() -> None:
    drive = operational()
    soft_max = drive.config.soft_max[0]
    target = HOME + np.array([soft_max - L + 0.02, 0.0, 0.0])       # 20 mm past the soft limit
    drive.submit(plan_move(HOME, target, drive.time_ns + 20 * MS, velocity=0.8, acceleration=10.0))
    samples = run_for(drive, 1.0)
    assert drive.state is DriveState.FAULT
    assert 'soft limit of actuator_x' in drive.fault_reason
    x = positions(samples)[:, 0]
    assert x.max() <= soft_max + 1e-9                    # never past it
    assert x[-1] == pytest.approx(soft_max, abs=0.2e-3)  # stopped at it
    speed = velocities(samples)[:, 0]
    decelerations = -np.diff(speed) / 2e-3
    assert decelerations.max() < 25.0 * 1.5              # a ramp, not a crash


def test_a_lost_stream_heading_for_a_soft_limit_never_passes_it() -> None:
    drive = operational(watchdog_timeout=1.0)
    soft_max = drive.config.soft_max[2]
    move = plan_move(HOME, HOME + np.array([0.0, 0.0, 0.09]), drive.time_ns + 20 * MS,
                     velocity=0.5, acceleration=10.0)
    cut = move.times_ns < move.stamp_ns + 100 * MS
    drive.submit(TrajectoryChunk(move.stamp_ns, move.time_from_start[cut], move.positions[cut],
                                 move.velocities[cut], move.accelerations[cut]))
    samples = run_for(drive, 1.0)
    assert drive.state is DriveState.FAULT and 'soft limit of actuator_z' in drive.fault_reason
    assert positions(samples)[:, 2].max() <= soft_max + 1e-9
    assert positions(samples)[-1, 2] == pytest.approx(soft_max, abs=0.2e-3)


def test_a_stuck_axis_trips_the_following_error() -> None:
    drive = operational()
    drive.set_faults(InjectedFaults(stuck=np.array([False, True, False])))
    drive.submit(plan_move(HOME, HOME + 0.02, drive.time_ns + 10 * MS, velocity=0.3))
    run_for(drive, 0.5)
    assert drive.state is DriveState.FAULT
    assert drive.fault_reason.startswith('following error of actuator_y')
    assert drive.axes.position[1] == L


def test_the_following_error_limit_grows_with_speed() -> None:
    config = make_drive().config
    limits = config.following_error_limit(np.array([0.0, 0.6, -1.2]))
    assert limits == pytest.approx([0.0005, 0.0025, 0.005])


def test_a_saturated_force_faults_after_the_timeout() -> None:
    drive = operational(max_following_error=0.1, min_following_error=0.1)
    drive.set_faults(InjectedFaults(force_scale=0.02))      # 12 N: barely above the friction
    drive.submit(plan_move(HOME, HOME + 0.05, drive.time_ns + 10 * MS, velocity=1.0))
    run_for(drive, 1.0)
    assert drive.state is DriveState.FAULT
    assert 'saturated for more than 0.2 s' in drive.fault_reason


def test_the_hard_limit_switch_faults_the_drive() -> None:
    # Encoders reading 20 mm short and no homing: the soft limit no longer protects the axis.
    drive = operational(initial_encoder_error=[-0.02, 0.0, 0.0])
    reading = drive.axes.read_encoder()
    target = reading + np.array([drive.config.soft_max[0] - 0.001 - reading[0], 0.0, 0.0])
    drive.submit(plan_move(reading, target, drive.time_ns + 10 * MS, velocity=0.5))
    run_for(drive, 1.0)
    assert drive.state is DriveState.FAULT
    assert drive.fault_reason == 'hard limit switch of actuator_x reached'
    assert drive.axes.position[0] > drive.config.hard_max[0]


def test_a_clock_jump_restarts_the_servo_grid() -> None:
    drive = operational()
    drive.advance(drive.time_ns + 10 * 1_000_000_000)
    assert drive.time_jumps == 1
    assert drive.state is DriveState.OPERATION                  # at rest: nothing to stop


def test_a_stall_of_a_loaded_machine_is_simulated_not_taken_for_a_jump() -> None:
    drive = operational()
    start = drive.time_ns
    drive.advance(start + 1_500_000_000)                        # 1.2 s stalls were seen at load 17
    assert drive.time_jumps == 0
    assert drive.time_ns >= start + 1_499_000_000


def test_stop_ramp_stops_exactly_at_a_limit() -> None:
    start = Reference(np.array([0.39, 0.3, 0.3]), np.array([1.0, -0.5, 0.0]), np.zeros(3))
    ramp = StopRamp.plan(0, start, 25.0, np.full(3, 0.07), np.full(3, 0.41))
    end = ramp.at(1_000_000_000)
    assert end.position[0] == pytest.approx(0.41)           # 20 mm of room, needed 20 mm
    assert np.all(end.velocity == 0.0) and np.all(end.acceleration == 0.0)
    assert end.position[1] == pytest.approx(0.3 - 0.5 * 0.04 / 2)   # stops with the fastest


def test_invalid_drive_parameters_are_refused() -> None:
    settings = load_settings(overrides={'driver.quick_stop_deceleration': 10.0})
    with pytest.raises(ConfigError, match='quick_stop_deceleration'):
        DriveConfig.from_settings(MACHINE, settings.driver)
    settings = load_settings(overrides={'driver.min_following_error': 0.01})
    with pytest.raises(ConfigError, match='min_following_error'):
        DriveConfig.from_settings(MACHINE, settings.driver)
    with pytest.raises(ConfigError, match='publish_rate'):
        load_parameters(overrides={'driver.publish_rate': 0.0})
