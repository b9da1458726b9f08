"""Three simulated linear servo axes (pure): plant, servo controller and encoder, vectorised.

Each axis is a moving mass on a linear guide driven by a force-limited motor (docs/driver.md):

    m_i x_ddot_i = F_i - b_i x_dot_i - F_c,i sign(x_dot_i)                 (plant)

with viscous friction b_i and Coulomb friction F_c,i (stiction held by the Karnopp rule: an
axis at rest stays at rest while |F_i| <= F_c,i). The moving mass is the slider's own mass plus
the platform's mass reflected through the kinematics. The platform's kinetic energy is
(1/2) m_p |p_dot|^2 = (1/2) rho_dot^T (m_p J^T J) rho_dot with J = dp/drho (seed eq. 4a), so the
axes see the inertia matrix M(rho) = diag(m_slider) + m_p J^T J. The simulation keeps its
diagonal, m_i = m_slider,i + m_p (J^T J)_ii, refreshed every ``MASS_UPDATE_STEPS`` servo steps:
the coupling terms (zero at the isotropic point, where J = I) and the velocity-product terms
dM/dt rho_dot are neglected, and gravity is taken as compensated. Leg masses are lumped into the
slider and platform masses.

The controller is a cascade like a servo drive's: a P position loop with velocity
feed-forward, a PI velocity loop and acceleration feed-forward, scaled by the reflected mass
(gain scheduling over the pose, as a PKM controller does: with the mass of the isotropic point
the loop would be up to five times softer near the workspace edges):

    v_cmd = k_vff v_ref + k_p (x_ref - x_meas)
    F     = m_i (k_aff a_ref + k_v (v_cmd - v_meas) + integral k_i (v_cmd - v_meas) dt)

clipped to the motor force limit (the integral holds while saturated: anti-windup). The
encoder quantises the position to its resolution after optional Gaussian noise; the velocity
is the backward difference of two readings. Integration is semi-implicit Euler at the servo
period with the force held over the step and the viscous term implicit.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from orthoglide_ros.core.errors import ConfigError, KinematicsError
from orthoglide_ros.core.kinematics import FloatArray, forward_kinematics, jacobian
from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.core.settings import DriverSettings, FaultInjectionSettings, build_from

# The reflected mass changes with the pose; refreshing it every 10 ms is plenty at 1.2 m/s.
MASS_UPDATE_STEPS = 10
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class AxisParameters:
    """Physical and controller parameters of the three axes (SI units; arrays are per axis)."""

    servo_period: float              # s
    leg_length: float                # m, for the reflected platform mass
    slider_mass: FloatArray          # kg
    platform_mass: float             # kg
    viscous_friction: FloatArray     # N s/m
    coulomb_friction: FloatArray     # N
    force_limit: FloatArray          # N
    position_gain: float             # 1/s
    velocity_gain: float             # 1/s
    velocity_integral_gain: float    # 1/s^2
    velocity_feedforward: float      # 0..1
    acceleration_feedforward: float  # 0..1
    encoder_resolution: float        # m
    measurement_noise: float         # m, standard deviation before quantisation

    @classmethod
    def from_settings(cls, leg_length: float, driver: DriverSettings) -> 'AxisParameters':
        """From the ``driver.*`` settings of the same names."""
        return build_from(cls, driver, leg_length=leg_length)

    @property
    def nominal_mass(self) -> FloatArray:
        """The mass each axis moves at the isotropic point, where J = I (kg)."""
        return self.slider_mass + self.platform_mass


def _axis_mask(name: str) -> BoolArray:
    """True for the joint called ``name`` ('' selects none)."""
    return np.array([joint == name for joint in JOINT_NAMES])


@dataclass(frozen=True)
class InjectedFaults:
    """Faults a test can switch on (docs/driver.md): all off by default.

    stuck: the axis is mechanically jammed (does not move whatever the force).
    encoder_dropout: the axis' encoder reading freezes at its last value.
    feedback_delay_steps: the controller sees readings this many servo steps old.
    force_scale: the motors deliver this fraction of their force limit.
    """

    stuck: BoolArray = field(default_factory=lambda: np.zeros(3, dtype=bool))
    encoder_dropout: BoolArray = field(default_factory=lambda: np.zeros(3, dtype=bool))
    feedback_delay_steps: int = 0
    force_scale: float = 1.0

    @classmethod
    def from_settings(cls, faults: FaultInjectionSettings, servo_period: float) -> 'InjectedFaults':
        """From the ``driver.fault_injection.*`` settings."""
        return cls(stuck=_axis_mask(faults.stuck_axis),
                   encoder_dropout=_axis_mask(faults.encoder_dropout_axis),
                   feedback_delay_steps=int(round(faults.feedback_delay / servo_period)),
                   force_scale=faults.force_scale)


def reflected_mass(actuators: FloatArray, parameters: AxisParameters) -> FloatArray:
    """m_i = m_slider,i + m_p (J^T J)_ii at actuator positions ``actuators`` (kg, shape (3,)).

    Raises KinematicsError where the legs do not meet (outside the assembly mode).
    """
    J = jacobian(forward_kinematics(actuators, parameters.leg_length), parameters.leg_length)
    return parameters.slider_mass + parameters.platform_mass * np.einsum('ki,ki->i', J, J)


def _sign(value: float) -> int:
    """-1, 0 or 1 like numpy's sign, for a Python float."""
    return (value > 0.0) - (value < 0.0)


def quantise(values: FloatArray, resolution: float) -> FloatArray:
    """Round to the nearest encoder count (m)."""
    return np.rint(values / resolution) * resolution


@dataclass(frozen=True)
class ServoSample:
    """What one servo step produced at its sample time (arrays of shape (3,))."""

    measured_position: FloatArray   # m, the encoder reading the controller used
    measured_velocity: FloatArray   # m/s, backward difference of readings
    force: FloatArray               # N, motor force applied over the step
    saturated: BoolArray            # the controller asked for more than the force limit


class ServoAxes:
    """The three axes' state; ``step`` advances them by one servo period."""

    def __init__(self, parameters: AxisParameters, initial_position: FloatArray,
                 encoder_offset: FloatArray, faults: InjectedFaults | None = None,
                 seed: int = 0) -> None:
        if not parameters.servo_period > 0.0:
            raise ConfigError('driver.servo_period must be positive')
        self.parameters = parameters
        self.position = np.array(initial_position, dtype=np.float64)    # true slider position, m
        self.velocity = np.zeros(3)                                      # true velocity, m/s
        self.encoder_offset = np.array(encoder_offset, dtype=np.float64)  # reading - truth, m
        self._rng = np.random.default_rng(seed)
        self._integral = np.zeros(3)       # velocity-loop integral, m/s^2
        self._mass = parameters.nominal_mass
        self._steps_to_mass_update = 0
        self._mass_position: FloatArray | None = None    # the pose self._mass is for
        self.faults = InjectedFaults()
        self.set_faults(faults or InjectedFaults())
        self._previous_reading = self.read_encoder()

    def set_faults(self, faults: InjectedFaults) -> None:
        """Switch injected faults; the delay line restarts filled with the current reading."""
        self.faults = faults
        self._dropout = bool(faults.encoder_dropout.any())
        self._delay_line: deque[FloatArray] = deque(maxlen=faults.feedback_delay_steps + 1)
        self._last_reading = quantise(self.position + self.encoder_offset,
                                      self.parameters.encoder_resolution)

    @property
    def mass(self) -> FloatArray:
        """The moving mass each axis currently sees (kg)."""
        return self._mass

    def read_encoder(self) -> FloatArray:
        """The quantised reading of the current true position (with noise, dropout, delay)."""
        p = self.parameters
        raw = self.position + self.encoder_offset
        if p.measurement_noise > 0.0:
            raw = raw + self._rng.normal(0.0, p.measurement_noise, 3)
        reading = quantise(raw, p.encoder_resolution)
        if self._dropout:
            reading = np.where(self.faults.encoder_dropout, self._last_reading, reading)
        self._last_reading = reading
        self._delay_line.append(reading)
        return self._delay_line[0]

    def shift_encoder(self, correction: FloatArray) -> None:
        """Add ``correction`` to every future reading (homing sets the reference this way)."""
        self.encoder_offset = self.encoder_offset + correction
        self._previous_reading = self._previous_reading + correction
        self._last_reading = self._last_reading + correction
        self._delay_line = deque((r + correction for r in self._delay_line),
                                 maxlen=self._delay_line.maxlen)

    def reset_controller(self) -> None:
        """Clear the velocity-loop integral (on enable, so no stale force appears)."""
        self._integral = np.zeros(3)

    def step(self, position: FloatArray, velocity: FloatArray, acceleration: FloatArray,
             powered: bool) -> ServoSample:
        """One servo period: read the encoder, compute the force for the reference, move.

        The reference (m, m/s, m/s^2) is the one for this step's sample time; an unpowered drive
        applies no force (the axes coast to rest on friction). Per axis in Python floats: on
        three-element arrays each numpy call costs more than the arithmetic (docs/driver.md).
        """
        p = self.parameters
        dt = p.servo_period
        self._update_mass()
        reading = self.read_encoder()
        measured_velocity = (reading - self._previous_reading) / dt
        self._previous_reading = reading
        if powered:
            force, saturated, integral = self._control(position.tolist(), velocity.tolist(),
                                                       acceleration.tolist(), reading.tolist(),
                                                       measured_velocity.tolist())
            self._integral = np.array(integral)
        else:
            force, saturated = [0.0, 0.0, 0.0], [False, False, False]
            self._integral = np.zeros(3)
        self._integrate(force)
        return ServoSample(reading, measured_velocity, np.array(force), np.array(saturated))

    def _control(self, position: list[float], velocity: list[float], acceleration: list[float],
                 reading: list[float], measured_velocity: list[float]
                 ) -> tuple[list[float], list[bool], list[float]]:
        """The cascade's force per axis (N), whether it saturated, and the new integral."""
        p = self.parameters
        dt, k_p, k_v, k_i = p.servo_period, p.position_gain, p.velocity_gain, p.velocity_integral_gain
        k_vff, k_aff, scale = p.velocity_feedforward, p.acceleration_feedforward, self.faults.force_scale
        force, saturated, integral = [], [], []
        for axis, (mass, limit, held) in enumerate(zip(self._mass.tolist(), p.force_limit.tolist(),
                                                       self._integral.tolist())):
            velocity_error = (k_vff * velocity[axis] + k_p * (position[axis] - reading[axis])
                              - measured_velocity[axis])
            demand = mass * (k_aff * acceleration[axis] + k_v * velocity_error + held)
            limit *= scale
            over = abs(demand) > limit
            force.append(min(max(demand, -limit), limit))
            saturated.append(over)
            integral.append(held if over else held + k_i * velocity_error * dt)
        return force, saturated, integral

    def _integrate(self, force: list[float]) -> None:
        """Semi-implicit Euler over one period with Karnopp stiction (docs/driver.md)."""
        p = self.parameters
        dt = p.servo_period
        velocities, positions = [], []
        for m, b, coulomb, stuck, v, x, f in zip(
                self._mass.tolist(), p.viscous_friction.tolist(), p.coulomb_friction.tolist(),
                self.faults.stuck.tolist(), self.velocity.tolist(), self.position.tolist(), force):
            moving = v != 0.0
            direction = _sign(v) if moving else _sign(f)
            new_v = (m * v + dt * (f - coulomb * direction)) / (m + b * dt)
            # Friction stops a moving axis rather than reversing it; a resting one breaks away
            # only when the force exceeds the Coulomb friction.
            stops = _sign(new_v) != _sign(v) if moving else abs(f) <= coulomb
            if stops or stuck:
                new_v = 0.0
            velocities.append(new_v)
            positions.append(x + dt * new_v)
        self.velocity = np.array(velocities)
        self.position = np.array(positions)

    def _update_mass(self) -> None:
        if self._steps_to_mass_update > 0:
            self._steps_to_mass_update -= 1
            return
        self._steps_to_mass_update = MASS_UPDATE_STEPS - 1
        if self._mass_position is not None and np.array_equal(self.position, self._mass_position):
            return     # at rest: the same pose, the same mass
        try:
            self._mass = reflected_mass(self.position, self.parameters)
        except KinematicsError:
            pass   # outside the assembly mode (only past the hard limits): keep the last mass
        self._mass_position = self.position
