"""The drive (pure): the CiA 402-like state machine, its limits and faults.

Its parts live beside it: the command buffer (:mod:`.buffer`), homing (:mod:`.homing`), the
quick-stop ramp (:mod:`.ramp`) and the configuration derived from the settings (:mod:`.config`).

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
- quick stop / fault reaction: every axis brakes at most at the quick-stop deceleration, all
  together (so that the tool leaves its path as little as possible), jerk-limited at the
  actuator jerk (a Ruckig braking from the reference's state, so the servo follows without a
  hammer blow); an axis whose jerk-limited braking would pass a soft limit ramps at a constant
  deceleration instead so that it stops exactly at it.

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

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.errors import DriveRefusal
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import JOINT_NAMES, MachineDescription
from orthoglide_ros.core.settings import DriverSettings
from orthoglide_ros.drive.buffer import CommandBuffer, Reference
from orthoglide_ros.drive.config import DriveConfig
from orthoglide_ros.drive.homing import Homing
from orthoglide_ros.drive.ramp import StopRamp
from orthoglide_ros.drive.servo import AxisParameters, InjectedFaults, ServoAxes, ServoSample

# A clock jump larger than this (either way) re-anchors the servo grid instead of simulating it.
# Larger than any stall of a process on a loaded 2-core machine (1.2 s seen at load 17), so that
# a late wake-up is simulated step by step rather than taken for a jump.
MAX_CATCH_UP_NS = 5_000_000_000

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
class JointSample:
    """One published joint state: the encoder's view at a servo sample time."""

    stamp_ns: int
    position: FloatArray      # m
    velocity: FloatArray      # m/s
    effort: FloatArray        # N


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
        self._buffer = CommandBuffer(config.max_jerk)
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
            return self._reference.held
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
        if self.homed and candidate is not previous:    # the same held rest cannot move outward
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
        for axis, (x, v, low, high) in enumerate(zip(
                self.axes.position.tolist(), self.axes.velocity.tolist(), c.hard_min.tolist(),
                c.hard_max.tolist())):
            if (x > high and v > 0.0) or (x < low and v < 0.0):
                self._fault(f'hard limit switch of {JOINT_NAMES[axis]} reached', time_ns)
                return
        limit = c.following_error_limit(reference.velocity)
        for axis, (error, allowed) in enumerate(zip(self._following_error.tolist(), limit.tolist())):
            if abs(error) > allowed:
                self._fault(f'following error of {JOINT_NAMES[axis]} {abs(error) * 1e3:.3f} mm '
                            f'exceeds {allowed * 1e3:.3f} mm', time_ns)
                return
        if not (sample.saturated.any() or self._saturated_for.any()):
            return       # the usual case, without the arithmetic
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
                                   limit_axis=limit_axis, jerk=self.config.max_jerk)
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
