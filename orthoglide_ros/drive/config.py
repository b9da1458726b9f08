"""The drive's timing, limits and homing, derived once from the driver settings (pure)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import DriverSettings


@dataclass(frozen=True)
class DriveConfig:
    """Timing, limits and homing of the drive, derived once from the parameters (SI, ns)."""

    servo_period_ns: int
    publish_every: int                 # servo steps between published states
    soft_min: FloatArray               # m, per axis
    soft_max: FloatArray
    hard_min: FloatArray
    hard_max: FloatArray
    home_switch: FloatArray            # m: the switch is active above this position
    home_position: FloatArray          # m: rho = L, where homing leaves the axes
    homing_speed: float                # m/s
    max_acceleration: FloatArray       # m/s^2, homing ramps (limits.max_actuator_acceleration)
    max_jerk: FloatArray               # m/s^3
    max_velocity: FloatArray           # m/s, scales the following-error limit
    quick_stop_deceleration: float     # m/s^2
    min_following_error: float         # m, the limit at rest
    max_following_error: float         # m, the limit at max_velocity
    force_saturation_timeout: float    # s
    watchdog_timeout_ns: int
    require_homing: bool

    @classmethod
    def from_settings(cls, machine: MachineDescription, driver: DriverSettings) -> 'DriveConfig':
        """Soft limits = the workspace's actuator range widened by the margin; hard beyond."""
        workspace = machine.workspace
        soft_margin = driver.soft_limit_margin
        hard_margin = driver.hard_limit_margin
        servo_period = driver.servo_period
        publish_every = round(1.0 / (driver.publish_rate * servo_period))
        if publish_every < 1:
            raise ConfigError('driver.publish_rate: must not exceed the servo rate '
                              f'{1.0 / servo_period:g} Hz')
        deceleration = driver.quick_stop_deceleration
        if deceleration < float(np.max(machine.max_actuator_acceleration)):
            raise ConfigError('driver.quick_stop_deceleration: must be at least '
                              'limits.max_actuator_acceleration, or planned stops near a soft '
                              'limit would trip the limit governor')
        if driver.min_following_error > driver.max_following_error:
            raise ConfigError('driver.min_following_error must not exceed driver.max_following_error')
        ones = np.ones(3)
        soft_min = (workspace.actuator_min - soft_margin) * ones
        soft_max = (workspace.actuator_max + soft_margin) * ones
        return cls(
            servo_period_ns=int(round(servo_period * 1e9)), publish_every=publish_every,
            soft_min=soft_min, soft_max=soft_max,
            hard_min=soft_min - hard_margin, hard_max=soft_max + hard_margin,
            home_switch=workspace.actuator_max * ones,
            home_position=machine.leg_length * ones,
            homing_speed=driver.homing_speed,
            max_acceleration=machine.max_actuator_acceleration,
            max_jerk=machine.max_actuator_jerk,
            max_velocity=machine.max_actuator_velocity,
            quick_stop_deceleration=deceleration,
            min_following_error=driver.min_following_error,
            max_following_error=driver.max_following_error,
            force_saturation_timeout=driver.force_saturation_timeout,
            watchdog_timeout_ns=int(round(driver.watchdog_timeout * 1e9)),
            require_homing=driver.require_homing,
        )

    def following_error_limit(self, reference_velocity: FloatArray) -> FloatArray:
        """max(MIN_FERROR, FERROR |v| / v_max) per axis (m), as LinuxCNC scales it."""
        return np.maximum(self.min_following_error,
                          self.max_following_error * np.abs(reference_velocity) / self.max_velocity)
