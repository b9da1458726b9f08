"""The drive (pure): CiA 402-like state machine, command buffer, homing, limits and faults.

A ``Drive`` owns the simulated axes (:mod:`orthoglide_ros.drive.servo`) and runs them on a fixed
servo grid (t_k = k * servo_period, ns) that follows whatever clock the caller passes to
``advance``: every step up to that time is simulated, however late the call. Each step takes a
reference from the current state, runs the servo step and then checks the limits:

- operation: buffered command samples interpolated at their stamps (cubic Hermite on position
  and velocity, linear in acceleration); after the last sample the axes hold it if it is at
  rest, else the reference runs on at its last velocity (counted as missing steps) until the
  watchdog ends the motion with a quick stop and a fault.
- homing: one axis after the other runs to its home switch at the homing speed, latches its
  encoder reference on the switch edge, and returns to rho = L (the isotropic point).
- quick stop / fault reaction: every axis ramps down at the quick-stop deceleration, all
  together (so that the tool leaves its path as little as possible); an axis heading for a soft
  limit ramps so that it stops at it.

Soft limits (homed only) are enforced on the reference by a governor: a reference whose
stopping point at the quick-stop deceleration lies past a soft limit, moving outward, is not
followed; the axis stops at the limit on the quick-stop ramp and the drive faults. Hard limit
switches, the following error (limit growing with speed like LinuxCNC's MIN_FERROR/FERROR) and
a force saturated for too long fault the drive. Every fault first ramps down (fault reaction),
then switches the power off.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig

from orthoglide_ros.drive.servo import AxisParameters, InjectedFaults, ServoAxes, ServoSample
from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.errors import ConfigError, OrthoglideError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import JOINT_NAMES, MachineDescription
from orthoglide_ros.core.settings import DriverSettings

# A sample is at rest when its velocity and acceleration are zero to this tolerance (m/s, m/s^2).
AT_REST = 1e-9
# A clock jump larger than this (either way) re-anchors the servo grid instead of simulating it.
# Larger than any stall of a process on a loaded 2-core machine (1.2 s seen at load 17), so that
# a late wake-up is simulated step by step rather than taken for a jump.
MAX_CATCH_UP_NS = 5_000_000_000

class DriveRefusal(OrthoglideError):
    """A request or command the drive does not accept in its state; the message says why."""


class DriveState(enum.Enum):
    """States in the manner of CiA 402 (docs/driver.md has the transition table)."""

    DISABLED = 'disabled'        # power stage off
    ENABLED = 'enabled'          # power on, holding position, commands refused
    HOMING = 'homing'
    OPERATION = 'operation'      # following joint_command
    QUICK_STOP = 'quick_stop'    # ramping down (a quick stop or a fault reaction)
    FAULT = 'fault'              # power off until ~/reset


POWERED = (DriveState.ENABLED, DriveState.HOMING, DriveState.OPERATION, DriveState.QUICK_STOP)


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


@dataclass(frozen=True)
class Reference:
    """Reference position, velocity and acceleration of the three axes (m, m/s, m/s^2)."""

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray

    @classmethod
    def rest(cls, position: FloatArray) -> 'Reference':
        return cls(np.array(position, dtype=np.float64), np.zeros(3), np.zeros(3))

    @property
    def at_rest(self) -> bool:
        return bool((np.abs(self.velocity) <= AT_REST).all()
                    and (np.abs(self.acceleration) <= AT_REST).all())

    def shifted(self, offset: FloatArray) -> 'Reference':
        return Reference(self.position + offset, self.velocity, self.acceleration)


@dataclass(frozen=True)
class JointSample:
    """One published joint state: the encoder's view at a servo sample time."""

    stamp_ns: int
    position: FloatArray      # m
    velocity: FloatArray      # m/s
    effort: FloatArray        # N


def hermite(t0_ns: int, left: Reference, t1_ns: int, right: Reference, t_ns: int) -> Reference:
    """Cubic Hermite on (position, velocity) between two samples, linear in acceleration."""
    h = (t1_ns - t0_ns) * 1e-9
    s = (t_ns - t0_ns) / (t1_ns - t0_ns)
    s2, s3 = s * s, s * s * s
    position = ((2 * s3 - 3 * s2 + 1) * left.position + (s3 - 2 * s2 + s) * h * left.velocity
                + (3 * s2 - 2 * s3) * right.position + (s3 - s2) * h * right.velocity)
    velocity = ((6 * s2 - 6 * s) * (left.position - right.position) / h
                + (3 * s2 - 4 * s + 1) * left.velocity + (3 * s2 - 2 * s) * right.velocity)
    acceleration = left.acceleration + s * (right.acceleration - left.acceleration)
    return Reference(position, velocity, acceleration)


class CommandBuffer:
    """Future command samples (absolute times in ns) and the last sample consumed."""

    def __init__(self) -> None:
        self.reset(0, Reference.rest(np.zeros(3)))

    def reset(self, time_ns: int, hold: Reference) -> None:
        """Empty the buffer; the axes hold ``hold`` (the last 'sample') from ``time_ns``."""
        self._times = np.zeros(0, dtype=np.int64)
        self._samples = np.zeros((0, 9))
        self.last_time_ns = time_ns
        self.last = hold

    def __len__(self) -> int:
        return int(self._times.shape[0])

    @property
    def end_ns(self) -> int:
        """Time of the last buffered sample (or of the last consumed one when empty)."""
        return int(self._times[-1]) if len(self) else self.last_time_ns

    def submit(self, chunk: TrajectoryChunk, now_ns: int) -> int:
        """Buffer ``chunk``: it replaces buffered samples from its first sample on.

        Samples at or before ``now_ns`` (the last simulated step) can no longer be executed:
        they are dropped and their number returned (late samples).
        """
        times = chunk.times_ns
        keep = self._times < times[0]
        table = np.hstack([chunk.positions, chunk.velocities, chunk.accelerations])
        future = times > now_ns
        self._times = np.concatenate([self._times[keep], times[future]])
        self._samples = np.concatenate([self._samples[keep], table[future]])
        return int(np.count_nonzero(~future))

    def _sample(self, index: int) -> Reference:
        row = self._samples[index]
        return Reference(row[0:3], row[3:6], row[6:9])

    def reference(self, time_ns: int, current_ns: int, current: Reference) -> tuple[Reference, bool]:
        """The reference at ``time_ns`` and whether it came from samples (False: extrapolated).

        Between samples: Hermite from the latest sample at or before ``time_ns`` (or from the
        current reference) to the first one after. Past the end: hold the last sample if it is
        at rest, else run on at its velocity. Consumed samples are dropped.
        """
        index = int(np.searchsorted(self._times, time_ns, side='left'))
        if index > 0:
            self.last_time_ns, self.last = int(self._times[index - 1]), self._sample(index - 1)
        if index < len(self):
            right_ns, right = int(self._times[index]), self._sample(index)
            if right_ns == time_ns:
                reference = right
                self.last_time_ns, self.last = right_ns, right
                index += 1
            elif index > 0:
                reference = hermite(self.last_time_ns, self.last, right_ns, right, time_ns)
            else:
                reference = hermite(current_ns, current, right_ns, right, time_ns)
            self._times, self._samples = self._times[index:], self._samples[index:]
            return reference, True
        self._times, self._samples = self._times[index:], self._samples[index:]
        if self.last.at_rest:
            return Reference.rest(self.last.position), True
        elapsed = (time_ns - self.last_time_ns) * 1e-9
        return Reference(self.last.position + self.last.velocity * elapsed, self.last.velocity,
                         np.zeros(3)), False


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


class Homing:
    """Axis after axis: seek the home switch, latch the reference on its edge, go to rho = L.

    The switch is active above ``home_switch``; an axis that starts on it seeks downward and
    latches where it releases. The highest axis goes first, so that the platform stays away
    from the workspace edges where the reflected mass soars. Motion is jerk-limited (Ruckig
    online, one step per servo period).
    """

    def __init__(self, config: DriveConfig, start: Reference, switch_active: np.ndarray) -> None:
        self._config = config
        self._generator = Ruckig(3, config.servo_period_ns * 1e-9)
        self._input = InputParameter(3)
        self._output = OutputParameter(3)
        self._input.current_position = start.position.tolist()
        self._input.current_velocity = [0.0] * 3
        self._input.current_acceleration = [0.0] * 3
        self._input.max_velocity = [config.homing_speed] * 3
        self._input.max_acceleration = config.max_acceleration.tolist()
        self._input.max_jerk = config.max_jerk.tolist()
        self._order = [int(i) for i in np.argsort(-start.position, kind='stable')]
        self._seek(switch_active)

    @property
    def done(self) -> bool:
        return not self._order

    @property
    def axis(self) -> int:
        """The axis being homed."""
        return self._order[0]

    def _seek(self, switch_active: np.ndarray) -> None:
        """Run the current axis toward the switch edge (the others hold)."""
        self._start_switch = switch_active.copy()
        direction = -1.0 if switch_active[self.axis] else 1.0
        velocity = [0.0] * 3
        velocity[self.axis] = direction * self._config.homing_speed
        self._input.control_interface = ControlInterface.Velocity
        self._input.target_velocity = velocity
        self._input.target_acceleration = [0.0] * 3
        self._returning = False

    def _go_home(self) -> None:
        self._input.control_interface = ControlInterface.Position
        target = list(self._input.current_position)
        target[self.axis] = float(self._config.home_position[self.axis])
        self._input.target_position = target
        self._input.target_velocity = [0.0] * 3
        self._input.target_acceleration = [0.0] * 3
        self._returning = True

    def latch_edge(self, switch_active: np.ndarray) -> bool:
        """True when the current axis' switch has just changed state (the edge to latch on)."""
        return (not self.done and not self._returning
                and bool(switch_active[self.axis] != self._start_switch[self.axis]))

    def latched(self, correction: FloatArray) -> None:
        """The encoder reference moved by ``correction``: shift the plan, then return home."""
        self._input.current_position = (np.array(self._input.current_position) + correction).tolist()
        self._go_home()

    def step(self, switch_active: np.ndarray) -> Reference:
        """The reference for the next servo step."""
        result = self._generator.update(self._input, self._output)
        self._output.pass_to_input(self._input)
        if self._returning and result == Result.Finished:
            self._order.pop(0)
            if not self.done:
                self._seek(switch_active)
        return Reference(np.array(self._output.new_position), np.array(self._output.new_velocity),
                         np.array(self._output.new_acceleration))


class Drive:
    """Three simulated servo axes behind a CiA 402-like drive (docs/driver.md).

    Requests (``enable``, ``home``, ``quick_stop``, ``reset``, ``submit``) act at the drive's
    current simulated time; call ``advance`` with the clock first. They return a message or
    raise DriveRefusal with the reason. ``events`` collects (is_error, message) lines to log.
    """

    def __init__(self, config: DriveConfig, axes: ServoAxes) -> None:
        self.config = config
        self.axes = axes
        self.state = DriveState.DISABLED
        self.homed = not config.require_homing
        self.fault_reason = ''
        self.last_refusal = ''
        self.late_samples = 0
        self.missing_steps = 0
        self.refused_commands = 0
        self.time_jumps = 0
        self.events: list[tuple[bool, str]] = []
        self._next_ns: int | None = None
        self._time_ns = 0                   # time of the last simulated step
        self._step_index = 0
        self._buffer = CommandBuffer()
        self._reference = Reference.rest(axes.read_encoder())
        self._last_sample: ServoSample | None = None
        self._ramp: StopRamp | None = None
        self._after_stop = DriveState.ENABLED
        self._homing: Homing | None = None
        self._saturated_for = np.zeros(3)
        self._following_error = np.zeros(3)
        self.peak_following_error = np.zeros(3)
        self.min_buffered_ns: int | None = None    # low-water mark of the command buffer

    @classmethod
    def from_settings(cls, machine: MachineDescription, driver: DriverSettings) -> 'Drive':
        """A drive at ``driver.initial_position_offset`` from rho = L, encoders off by
        ``driver.initial_encoder_error`` until homed."""
        parameters = AxisParameters.from_settings(machine.leg_length, driver)
        initial = machine.leg_length + np.array(driver.initial_position_offset)
        axes = ServoAxes(parameters, initial, np.array(driver.initial_encoder_error),
                         InjectedFaults.from_settings(driver.fault_injection, parameters.servo_period))
        return cls(DriveConfig.from_settings(machine, driver), axes)

    # --- clock -------------------------------------------------------------------------------
    @property
    def time_ns(self) -> int:
        """Time of the last simulated servo step (ns)."""
        return self._time_ns

    def advance(self, now_ns: int) -> list[JointSample]:
        """Simulate every servo step up to ``now_ns``; the joint states due in that span."""
        period = self.config.servo_period_ns
        if self._next_ns is None or abs(now_ns - self._next_ns) > MAX_CATCH_UP_NS:
            self._re_anchor(now_ns)
        samples = []
        while self._next_ns <= now_ns:
            sample = self._step(self._next_ns)
            if self._step_index % self.config.publish_every == 0:
                samples.append(JointSample(self._time_ns, sample.measured_position,
                                           sample.measured_velocity, sample.force))
            self._step_index += 1
            self._next_ns += period
        return samples

    def _re_anchor(self, now_ns: int) -> None:
        """Start the servo grid at ``now_ns`` (first call, or after a clock jump)."""
        period = self.config.servo_period_ns
        if self._next_ns is not None:
            self.time_jumps += 1
            self.events.append((True, f'clock jumped by {(now_ns - self._next_ns) * 1e-9:.3f} s: '
                                'servo grid restarted'))
            if self.state in POWERED and not self._at_rest():
                self._fault('the clock jumped during a motion', now_ns)
            self._buffer.reset(now_ns, Reference.rest(self._reference.position))
        self._next_ns = -(-now_ns // period) * period
        self._time_ns = self._next_ns - period

    # --- requests ----------------------------------------------------------------------------
    def enable(self, on: bool) -> str:
        """~/enable: power on (to operation if homed, else enabled) or off (stopping first)."""
        if on:
            if self.state is DriveState.FAULT:
                raise DriveRefusal(f'in fault ({self.fault_reason}): call ~/reset first')
            if self.state is DriveState.QUICK_STOP:
                raise DriveRefusal('a quick stop is in progress')
            if self.state is DriveState.HOMING:
                return 'homing in progress'
            if self.state is DriveState.DISABLED:
                self.axes.reset_controller()
                self._saturated_for = np.zeros(3)
                self._reference = Reference.rest(self._measured())
            if self.homed:
                self._enter_operation()
                return 'operation enabled'
            self._set_state(DriveState.ENABLED)
            return 'enabled; not homed: call ~/home before commanding motion'
        if self.state in (DriveState.DISABLED, DriveState.FAULT):
            return f'already {self.state.value}'
        if self._at_rest():
            self._set_state(DriveState.DISABLED)
            return 'disabled'
        self._start_stop(DriveState.DISABLED, self._reference)
        return 'stopping, then disabling'

    def home(self) -> str:
        """~/home: run the homing sequence (powered, at rest)."""
        if self.state not in (DriveState.ENABLED, DriveState.OPERATION):
            raise DriveRefusal(f'cannot home in state {self.state.value}: enable the drive first')
        if not self._at_rest():
            raise DriveRefusal('cannot home while moving')
        self.homed = False
        self._homing = Homing(self.config, self._reference, self._switch_active())
        self._set_state(DriveState.HOMING)
        return 'homing started'

    def quick_stop(self) -> str:
        """~/quick_stop: ramp down at the quick-stop deceleration, then hold (enabled)."""
        if self.state not in POWERED:
            raise DriveRefusal(f'nothing to stop: the drive is {self.state.value}')
        if self.state is DriveState.QUICK_STOP:
            return 'a quick stop is already in progress'
        if self.state is DriveState.HOMING:
            self.homed = not self.config.require_homing
            self._homing = None
        self._start_stop(DriveState.ENABLED, self._reference)
        return 'quick stop: call ~/enable to resume operation'

    def reset(self) -> str:
        """~/reset: clear a fault (to disabled)."""
        if self.state is not DriveState.FAULT:
            raise DriveRefusal(f'no fault to reset (state {self.state.value})')
        self.fault_reason = ''
        self._set_state(DriveState.DISABLED)
        return 'fault cleared: the drive is disabled'

    def refuse(self, reason: str) -> None:
        """Record a refused command (the caller found it malformed)."""
        self.refused_commands += 1
        self.last_refusal = reason
        self.events.append((True, f'command refused: {reason}'))

    def submit(self, chunk: TrajectoryChunk, publishers: int = 1) -> int:
        """Buffer a joint_command chunk (operation only, exclusive control); returns late count."""
        if publishers > 1:
            reason = (f'{publishers} publishers on joint_command: motion refused until only one '
                      '(the guard) remains')
        elif self.state is not DriveState.OPERATION:
            reason = f'not in operation (state {self.state.value}' + (
                ', not homed: call ~/home)' if self.state is DriveState.ENABLED and not self.homed
                else ')')
        else:
            buffered = max(0, self._buffer.end_ns - self._time_ns)
            self.min_buffered_ns = (buffered if self.min_buffered_ns is None
                                    else min(self.min_buffered_ns, buffered))
            late = self._buffer.submit(chunk, self._time_ns)
            self.late_samples += late
            return late
        self.refuse(reason)
        raise DriveRefusal(reason)

    def set_faults(self, faults: InjectedFaults) -> None:
        self.axes.set_faults(faults)

    # --- status ------------------------------------------------------------------------------
    @property
    def reference(self) -> Reference:
        """The reference of the last servo step."""
        return self._reference

    @property
    def following_error(self) -> FloatArray:
        """Reference minus encoder reading at the last step (m, per axis)."""
        return self._following_error

    def status_values(self) -> dict[str, Any]:
        """Key/values of driver_status; the peak following error restarts after each call."""
        values: dict[str, Any] = {'state': self.state.value, 'homed': self.homed,
                                  'reason': self.fault_reason or self.last_refusal}
        for name, error, peak in zip(JOINT_NAMES, self._following_error, self.peak_following_error):
            values[f'following_error.{name}'] = float(error)
            values[f'peak_following_error.{name}'] = float(peak)
        values.update(late_samples=self.late_samples, missing_steps=self.missing_steps,
                      refused_commands=self.refused_commands, time_jumps=self.time_jumps,
                      buffered=max(0, self._buffer.end_ns - self._time_ns) * 1e-9,
                      min_buffered=(float('nan') if self.min_buffered_ns is None
                                    else self.min_buffered_ns * 1e-9),
                      time=f'{self._time_ns * 1e-9:.6f}')   # epoch seconds: more digits than floats get
        self.peak_following_error = np.zeros(3)
        self.min_buffered_ns = None
        return values

    # --- the servo step ----------------------------------------------------------------------
    def _step(self, time_ns: int) -> ServoSample:
        reference = self._reference_at(time_ns)
        powered = self.state in POWERED
        sample = self.axes.step(reference.position, reference.velocity, reference.acceleration,
                                powered)
        self._time_ns = time_ns
        self._reference = reference
        self._last_sample = sample
        self._following_error = reference.position - sample.measured_position
        self.peak_following_error = np.maximum(self.peak_following_error,
                                               np.abs(self._following_error))
        if powered:
            self._monitor(time_ns, reference, sample)
        return sample

    def _reference_at(self, time_ns: int) -> Reference:
        state = self.state
        if state is DriveState.OPERATION:
            return self._operation_reference(time_ns)
        if state is DriveState.HOMING:
            return self._homing_reference()
        if state is DriveState.QUICK_STOP:
            reference = self._ramp.at(time_ns)
            if self._ramp.done(time_ns):
                self._finish_stop()
            return reference
        if state is DriveState.ENABLED:
            return Reference.rest(self._reference.position)
        return Reference.rest(self._measured())     # unpowered: track, so enabling is smooth

    def _operation_reference(self, time_ns: int) -> Reference:
        previous, previous_ns = self._reference, self._time_ns
        candidate, from_samples = self._buffer.reference(time_ns, previous_ns, previous)
        if not from_samples:
            self.missing_steps += 1
            if time_ns - self._buffer.last_time_ns > self.config.watchdog_timeout_ns:
                return self._stop_into_fault(
                    'command stream lost mid-motion: last sample '
                    f'{(time_ns - self._buffer.last_time_ns) * 1e-9:.3f} s ago was not at rest',
                    previous_ns, previous, time_ns)
        if self.homed:
            violation = self._soft_limit_violation(previous, candidate)
            if violation is not None:
                axis, bound = violation
                return self._stop_into_fault(
                    f'command would pass the soft limit of {JOINT_NAMES[axis]} at {bound:.4f} m: '
                    'stopped at the limit', previous_ns, previous, time_ns, limit_axis=axis)
        return candidate

    def _soft_limit_violation(self, previous: Reference, candidate: Reference
                              ) -> tuple[int, float] | None:
        """(axis, limit) of the first axis whose stopping point at the quick-stop deceleration
        passes a soft limit while it moves outward, or None."""
        c = self.config
        stop = candidate.position + candidate.velocity * np.abs(candidate.velocity) / (
            2.0 * c.quick_stop_deceleration)
        upward = ((candidate.position > previous.position) | (candidate.velocity > 0.0)) & (
            stop > c.soft_max)
        downward = ((candidate.position < previous.position) | (candidate.velocity < 0.0)) & (
            stop < c.soft_min)
        outward = upward | downward
        if not outward.any():
            return None
        axis = int(np.argmax(outward))
        return axis, float(c.soft_max[axis] if upward[axis] else c.soft_min[axis])

    def _homing_reference(self) -> Reference:
        switches = self._switch_active()
        homing = self._homing
        if homing.latch_edge(switches):
            axis = homing.axis
            # The switch edge is at home_switch; the encoder reading there becomes the reference.
            edge_reading = self.axes.parameters.encoder_resolution * np.round(
                (self.config.home_switch[axis] + self.axes.encoder_offset[axis])
                / self.axes.parameters.encoder_resolution)
            correction = np.zeros(3)
            correction[axis] = self.config.home_switch[axis] - edge_reading
            self.axes.shift_encoder(correction)
            self._reference = self._reference.shifted(correction)
            homing.latched(correction)
            self.events.append((False, f'{JOINT_NAMES[axis]} homed (reference moved by '
                                       f'{correction[axis] * 1e3:.3f} mm)'))
        reference = homing.step(switches)
        if homing.done:
            self.homed = True
            self._homing = None
            self._enter_operation(reference)
        return reference

    def _monitor(self, time_ns: int, reference: Reference, sample: ServoSample) -> None:
        """Faults after a step: hard limits, following error, force saturation."""
        if self.state is DriveState.QUICK_STOP and self._after_stop is DriveState.FAULT:
            return                                  # already reacting to a fault
        c = self.config
        position = self.axes.position
        beyond = ((position > c.hard_max) & (self.axes.velocity > 0.0)) | (
            (position < c.hard_min) & (self.axes.velocity < 0.0))
        if beyond.any():
            axis = int(np.argmax(beyond))
            self._fault(f'hard limit switch of {JOINT_NAMES[axis]} reached', time_ns)
            return
        limit = c.following_error_limit(reference.velocity)
        excess = np.abs(self._following_error) > limit
        if excess.any():
            axis = int(np.argmax(excess))
            self._fault(f'following error of {JOINT_NAMES[axis]} '
                        f'{abs(self._following_error[axis]) * 1e3:.3f} mm exceeds '
                        f'{limit[axis] * 1e3:.3f} mm', time_ns)
            return
        period = c.servo_period_ns * 1e-9
        self._saturated_for = np.where(sample.saturated, self._saturated_for + period, 0.0)
        if (self._saturated_for > c.force_saturation_timeout).any():
            axis = int(np.argmax(self._saturated_for))
            self._fault(f'force of {JOINT_NAMES[axis]} saturated for more than '
                        f'{c.force_saturation_timeout:g} s', time_ns)

    # --- transitions -------------------------------------------------------------------------
    def _set_state(self, state: DriveState) -> None:
        if state is not self.state:
            self.events.append((state is DriveState.FAULT, f'state {self.state.value} -> {state.value}'))
            self.state = state

    def _enter_operation(self, hold: Reference | None = None) -> None:
        hold = hold or self._reference
        self._buffer.reset(self._time_ns, Reference.rest(hold.position))
        self._set_state(DriveState.OPERATION)

    def _start_stop(self, after: DriveState, start: Reference, start_ns: int | None = None,
                    limit_axis: int | None = None) -> None:
        start_ns = self._time_ns if start_ns is None else start_ns
        limits = (self.config.soft_min, self.config.soft_max) if self.homed else (None, None)
        self._ramp = StopRamp.plan(start_ns, start, self.config.quick_stop_deceleration, *limits,
                                   limit_axis=limit_axis)
        self._after_stop = after
        self._homing = None
        self._buffer.reset(start_ns, Reference.rest(start.position))
        self._set_state(DriveState.QUICK_STOP)

    def _stop_into_fault(self, reason: str, start_ns: int, start: Reference, time_ns: int,
                         limit_axis: int | None = None) -> Reference:
        """Fault reaction from the reference: ramp down (from ``start``), then fault."""
        self._record_fault(reason)
        self._start_stop(DriveState.FAULT, start, start_ns, limit_axis)
        return self._ramp.at(time_ns)

    def _fault(self, reason: str, now_ns: int) -> None:
        """Fault reaction from the measured state (the reference is no longer trusted)."""
        self._record_fault(reason)
        sample = self._last_sample
        start = self._reference if sample is None else Reference(
            sample.measured_position, sample.measured_velocity, np.zeros(3))
        self._start_stop(DriveState.FAULT, start, now_ns)

    def _record_fault(self, reason: str) -> None:
        self.fault_reason = reason
        self.events.append((True, f'fault: {reason}'))

    def _finish_stop(self) -> None:
        after = self._after_stop
        self._ramp = None
        self._set_state(after)

    # --- helpers -----------------------------------------------------------------------------
    def _measured(self) -> FloatArray:
        return self._last_sample.measured_position if self._last_sample is not None \
            else self._reference.position

    def _switch_active(self) -> np.ndarray:
        return self.axes.position > self.config.home_switch

    def _at_rest(self) -> bool:
        return self._reference.at_rest and len(self._buffer) == 0
