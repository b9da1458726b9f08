"""The simulated servo axes, without ROS: plant, controller, encoder and injected faults."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, Trajectory

from orthoglide_ros.drive.servo import (
    AxisParameters, InjectedFaults, ServoAxes, quantise, reflected_mass,
)
from orthoglide_ros.core.kinematics import forward_kinematics
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_settings

MACHINE = load_machine()
L = MACHINE.leg_length
PARAMETERS = AxisParameters.from_settings(L, load_settings().driver)
DT = PARAMETERS.servo_period
ISOTROPIC = np.full(3, L)


def axes(parameters: AxisParameters = PARAMETERS, start: np.ndarray = ISOTROPIC,
         faults: InjectedFaults | None = None) -> ServoAxes:
    return ServoAxes(parameters, start.copy(), np.zeros(3), faults)


def track(servo: ServoAxes, start: np.ndarray, target: np.ndarray, tail: float = 0.2
          ) -> dict[str, np.ndarray]:
    """Follow a Ruckig move at the actuator limits; per-step arrays of what happened."""
    generator, request, trajectory = Ruckig(3), InputParameter(3), Trajectory(3)
    request.current_position, request.target_position = start.tolist(), target.tolist()
    request.max_velocity = MACHINE.max_actuator_velocity.tolist()
    request.max_acceleration = MACHINE.max_actuator_acceleration.tolist()
    request.max_jerk = MACHINE.max_actuator_jerk.tolist()
    generator.calculate(request, trajectory)
    log: dict[str, list[np.ndarray]] = {'error': [], 'force': [], 'reading': [], 'speed': []}
    for k in range(int((trajectory.duration + tail) / DT)):
        p, v, a = (np.array(x) for x in trajectory.at_time(min(k * DT, trajectory.duration)))
        sample = servo.step(p, v, a, powered=True)
        log['error'].append(p - sample.measured_position)
        log['force'].append(sample.force)
        log['reading'].append(sample.measured_position)
        log['speed'].append(np.abs(v))
    return {key: np.array(values) for key, values in log.items()}


def test_step_response_settles_without_overshoot_beyond_a_few_percent() -> None:
    servo = axes()
    target = ISOTROPIC + 0.001
    errors = np.array([target - servo.step(target, np.zeros(3), np.zeros(3), True).measured_position
                       for _ in range(400)])
    assert errors[0] == pytest.approx(np.full(3, 0.001))
    assert np.all(-errors.min(axis=0) < 0.05 * 0.001)               # overshoot < 5 %
    assert np.all(np.abs(errors[150:]) <= 2 * PARAMETERS.encoder_resolution)  # settled by 150 ms
    assert np.allclose(servo.position, target, atol=2e-6)


def test_feed_forward_cuts_the_following_error_on_a_fast_move() -> None:
    start, target = ISOTROPIC, ISOTROPIC + np.array([0.09, -0.1, 0.02])
    with_ff = np.abs(track(axes(), start, target)['error']).max()
    no_ff = dataclasses.replace(PARAMETERS, velocity_feedforward=0.0, acceleration_feedforward=0.0)
    without_ff = np.abs(track(axes(no_ff), start, target)['error']).max()
    assert with_ff < 0.3e-3                       # well inside the 0.5 mm MIN_FERROR
    assert without_ff > 5e-3                      # roughly v_max / k_p
    assert without_ff / with_ff > 30.0


def test_the_force_saturates_at_the_limit_and_the_axis_lags() -> None:
    weak = dataclasses.replace(PARAMETERS, force_limit=np.full(3, 40.0))
    log = track(axes(weak), ISOTROPIC, ISOTROPIC + 0.05)
    assert np.abs(log['force']).max() == pytest.approx(40.0)
    assert np.abs(log['error']).max() > 1e-3     # 40 N cannot give 17 m/s^2 to 5.5 kg


def test_readings_are_quantised_to_the_encoder_resolution() -> None:
    resolution = 10e-6
    coarse = dataclasses.replace(PARAMETERS, encoder_resolution=resolution)
    start = ISOTROPIC + np.array([3.3e-6, -12.6e-6, 4.9e-6])
    servo = axes(coarse, start)
    reading = servo.read_encoder()
    counts = reading / resolution
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.all(np.abs(reading - start) <= resolution / 2 + 1e-12)
    assert np.allclose(quantise(np.array([0.0, 14e-6, -16e-6]), resolution), [0.0, 10e-6, -20e-6])


def test_measurement_noise_has_the_configured_spread() -> None:
    noisy = dataclasses.replace(PARAMETERS, measurement_noise=5e-6)
    servo = axes(noisy)
    readings = np.array([servo.read_encoder() for _ in range(4000)])
    assert readings.std(axis=0) == pytest.approx(np.full(3, 5e-6), rel=0.1)
    assert np.allclose(readings.mean(axis=0), ISOTROPIC, atol=1e-6)


def test_the_reflected_mass_matches_the_kinetic_energy_of_the_platform() -> None:
    """m_i = m_s + m_p |dp/drho_i|^2, with dp/drho_i by finite differences of the FK."""
    assert reflected_mass(ISOTROPIC, PARAMETERS) == pytest.approx(PARAMETERS.nominal_mass)
    rho = np.array([0.36, 0.28, 0.33])
    h = 1e-7
    columns = [(forward_kinematics(rho + h * e, L) - forward_kinematics(rho - h * e, L)) / (2 * h)
               for e in np.eye(3)]
    expected = PARAMETERS.slider_mass + PARAMETERS.platform_mass * np.array(
        [column @ column for column in columns])
    assert reflected_mass(rho, PARAMETERS) == pytest.approx(expected, rel=1e-6)
    assert not np.allclose(expected, PARAMETERS.nominal_mass, rtol=1e-3)   # it varies with the pose


def test_an_unpowered_axis_coasts_to_rest_on_friction() -> None:
    servo = axes()
    servo.velocity = np.array([0.2, 0.0, -0.1])
    for _ in range(500):
        servo.step(ISOTROPIC, np.zeros(3), np.zeros(3), powered=False)
    assert np.all(servo.velocity == 0.0)
    travelled = servo.position - ISOTROPIC
    # Coulomb alone would stop it after v^2 m / (2 F_c); viscous friction shortens that.
    coulomb_only = np.array([0.2, 0.0, 0.1]) ** 2 * PARAMETERS.nominal_mass / (
        2 * PARAMETERS.coulomb_friction)
    assert 0.0 < travelled[0] < coulomb_only[0]
    assert travelled[1] == 0.0
    assert -coulomb_only[2] < travelled[2] < 0.0


def test_stiction_holds_an_axis_below_the_coulomb_force() -> None:
    gentle = dataclasses.replace(PARAMETERS, velocity_integral_gain=0.0, position_gain=1.0,
                                 velocity_gain=1.0)
    servo = axes(gentle)
    # 1 mm of error * k_p k_v * m = 5.5e-3 N: far below the 8 N of Coulomb friction.
    for _ in range(200):
        sample = servo.step(ISOTROPIC + 0.001, np.zeros(3), np.zeros(3), True)
    assert np.all(np.abs(sample.force) < PARAMETERS.coulomb_friction)
    assert np.array_equal(servo.position, ISOTROPIC)


def test_a_stuck_axis_does_not_move() -> None:
    faults = InjectedFaults(stuck=np.array([False, True, False]))
    log = track(axes(faults=faults), ISOTROPIC, ISOTROPIC + 0.02)
    assert np.all(log['reading'][:, 1] == pytest.approx(L, abs=1e-9))
    assert log['reading'][-1, 0] == pytest.approx(L + 0.02, abs=2e-6)


def test_an_encoder_dropout_freezes_its_reading() -> None:
    faults = InjectedFaults(encoder_dropout=np.array([True, False, False]))
    servo = axes(faults=faults)
    servo.position = servo.position + 0.003
    reading = servo.read_encoder()
    assert reading[0] == pytest.approx(L)
    assert reading[1:] == pytest.approx(np.full(2, L + 0.003))


def test_a_feedback_delay_shows_old_readings() -> None:
    servo = axes(faults=InjectedFaults(feedback_delay_steps=5))
    readings = []
    for k in range(12):
        servo.position = ISOTROPIC + k * 1e-4
        readings.append(servo.read_encoder()[0])
    assert readings[5:] == pytest.approx([L + (k - 5) * 1e-4 for k in range(5, 12)], abs=1e-9)


def test_a_reduced_force_scale_caps_the_force() -> None:
    log = track(axes(faults=InjectedFaults(force_scale=0.1)), ISOTROPIC, ISOTROPIC + 0.05)
    assert np.abs(log['force']).max() == pytest.approx(0.1 * PARAMETERS.force_limit[0])


def test_injected_faults_from_settings() -> None:
    settings = load_settings(overrides={'driver.fault_injection.stuck_axis': 'actuator_z',
                                        'driver.fault_injection.feedback_delay': 0.0034})
    faults = InjectedFaults.from_settings(settings.driver.fault_injection, DT)
    assert faults.stuck.tolist() == [False, False, True]
    assert not faults.encoder_dropout.any()
    assert faults.feedback_delay_steps == 3
    assert faults.force_scale == 1.0
