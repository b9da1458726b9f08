"""Guard rules (pure): may the tool be at these points, and how close is it to a bound?

The halt band is the seed's psi bounds (§3.3), a condition-number ceiling, the distances to the
serial (eta_i, eq. 3) and parallel (det A, eq. 5-6) singularities and the workspace cube
(§3.4). The trajectory node checks every target and segment with these rules before any
motion; the guard node applies them again to every sample it forwards, in actuator space
(:func:`check_actuator_samples`: the tool point comes from the forward kinematics of the actuator
positions, and the actuator range, velocity and acceleration limits are added), and derives the
slow-down band's speed scale (:func:`slow_down_margin`, :func:`speed_scale`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from orthoglide_ros.core.errors import ConfigError, KinematicsError
from orthoglide_ros.core.kinematics import (
    Conditioning, FloatArray, conditioning, forward_kinematics,
)
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import GuardSettings


@dataclass(frozen=True)
class GuardLimits:
    """Thresholds of the slow-down and halt bands (dimensionless unless noted)."""

    halt_psi_min: float
    halt_psi_max: float
    slow_psi_min: float
    slow_psi_max: float
    slow_kappa: float
    halt_kappa: float
    min_serial_margin: float
    min_parallel_margin: float
    cube_tolerance: float       # m
    segment_check_step: float   # m

    def __post_init__(self) -> None:
        """The slow-down band must lie inside the halt band, or its scale has no room to fall."""
        if not self.halt_psi_min < self.slow_psi_min:
            raise ConfigError(f'guard.slow_psi_min ({self.slow_psi_min:g}) must be above the halt '
                              f'bound machine.psi_min ({self.halt_psi_min:g})')
        if not self.slow_psi_max < self.halt_psi_max:
            raise ConfigError(f'guard.slow_psi_max ({self.slow_psi_max:g}) must be below the halt '
                              f'bound machine.psi_max ({self.halt_psi_max:g})')
        if not self.slow_kappa < self.halt_kappa:
            raise ConfigError(f'guard.slow_kappa ({self.slow_kappa:g}) must be below '
                              f'guard.halt_kappa ({self.halt_kappa:g})')

    @classmethod
    def from_settings(cls, machine: MachineDescription, guard: GuardSettings) -> 'GuardLimits':
        """Halt psi bounds are the machine's; the rest come from the ``guard.*`` parameters."""
        return cls(
            halt_psi_min=machine.psi_min, halt_psi_max=machine.psi_max,
            slow_psi_min=guard.slow_psi_min, slow_psi_max=guard.slow_psi_max,
            slow_kappa=guard.slow_kappa, halt_kappa=guard.halt_kappa,
            min_serial_margin=guard.min_serial_margin,
            min_parallel_margin=guard.min_parallel_margin,
            cube_tolerance=guard.cube_tolerance,
            segment_check_step=guard.segment_check_step,
        )


@dataclass(frozen=True)
class Verdict:
    """Outcome of a check over N points: the first rule broken (if any) and the worst indices."""

    ok: bool
    rule: str | None            # 'reach', 'workspace', 'psi_max', 'psi_min', 'kappa',
                                # 'serial_singularity', 'parallel_singularity'
    index: int | None           # first failing point
    reason: str
    worst_psi_max: float
    worst_psi_min: float
    worst_kappa: float


_BLOCK = 16384        # points whose rules are checked at once (check_positions)

# A rule: its name, the mask of the points that break it, and the message for point i.
_Rule = tuple[str, np.ndarray, Callable[[int], str]]


def check_positions(machine: MachineDescription, limits: GuardLimits, points: FloatArray) -> Verdict:
    """Apply the halt-band rules to tool positions of shape (N, 3) (m); first failure wins.

    Many points are checked _BLOCK at a time, whose arrays stay in the cache (100,000 points:
    ~65 ms instead of ~80 ms); the verdict is the same as over all of them at once."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    nan = math.nan
    if not np.all(np.isfinite(points)):
        index = int(np.argwhere(~np.isfinite(points))[0][0])
        return Verdict(False, 'nonfinite', index, f'point {index} is NaN or Inf', nan, nan, nan)
    first_failure: Verdict | None = None
    worst = [-math.inf, math.inf, -math.inf]
    for first in range(0, max(len(points), 1), _BLOCK):      # (none: as one block)
        block = points[first:first + _BLOCK]
        try:
            indices = conditioning(block, machine.leg_length)
        except KinematicsError:
            try:            # again up to this block: the error names the point in all of them
                conditioning(points[:first + len(block)], machine.leg_length)
            except KinematicsError as error:
                return Verdict(False, 'reach', error.sample, str(error), nan, nan, nan)
            raise
        verdict = _first_failure(_tool_rules(machine, limits, block, indices), indices)
        if first_failure is None and not verdict.ok:
            first_failure = replace(verdict, index=first + verdict.index)
        worst = [max(worst[0], verdict.worst_psi_max), min(worst[1], verdict.worst_psi_min),
                 max(worst[2], verdict.worst_kappa)]
    if first_failure is None:
        return Verdict(True, None, None, 'ok', *worst)
    return replace(first_failure, worst_psi_max=worst[0], worst_psi_min=worst[1],
                   worst_kappa=worst[2])


def _tool_rules(machine: MachineDescription, limits: GuardLimits, points: FloatArray,
                indices: Conditioning) -> tuple[_Rule, ...]:
    """The Cartesian halt-band rules at ``points`` with their kinetostatic ``indices``."""
    workspace = machine.workspace
    outside = ~workspace.contains(points, limits.cube_tolerance)
    return (
        ('workspace', outside,
         lambda i: f'{_mm(points[i])} is outside the workspace cube '
                   f'[{workspace.cube_min * 1e3:.2f}, {workspace.cube_max * 1e3:.2f}] mm'),
        ('psi_max', indices.psi_max > limits.halt_psi_max,
         lambda i: f'psi_max {indices.psi_max[i]:.3f} > {limits.halt_psi_max:.3f} at {_mm(points[i])}'),
        ('psi_min', indices.psi_min < limits.halt_psi_min,
         lambda i: f'psi_min {indices.psi_min[i]:.3f} < {limits.halt_psi_min:.3f} at {_mm(points[i])}'),
        ('kappa', indices.kappa > limits.halt_kappa,
         lambda i: f'kappa {indices.kappa[i]:.3f} > {limits.halt_kappa:.3f} at {_mm(points[i])}'),
        ('serial_singularity', np.min(indices.serial_margin, axis=-1) < limits.min_serial_margin,
         lambda i: f'serial singularity margin {np.min(indices.serial_margin[i]):.3f} < '
                   f'{limits.min_serial_margin:.3f} at {_mm(points[i])}'),
        ('parallel_singularity', indices.parallel_margin < limits.min_parallel_margin,
         lambda i: f'parallel singularity margin {indices.parallel_margin[i]:.3f} < '
                   f'{limits.min_parallel_margin:.3f} at {_mm(points[i])}'),
    )


def _first_failure(rules: Sequence[_Rule], indices: Conditioning) -> Verdict:
    """The earliest point that breaks a rule (the first rule listed wins at that point)."""
    worst = (float(indices.psi_max.max()), float(indices.psi_min.min()), float(indices.kappa.max()))
    failures = [(int(np.argmax(mask)), order, rule, message)
                for order, (rule, mask, message) in enumerate(rules) if mask.any()]
    if not failures:
        return Verdict(True, None, None, 'ok', *worst)
    index, _, rule, message = min(failures, key=lambda failure: failure[:2])
    return Verdict(False, rule, index, message(index), *worst)


def _mm(point: FloatArray) -> str:
    return '(' + ', '.join(f'{value * 1e3:.2f}' for value in point) + ') mm'


@dataclass(frozen=True)
class ActuatorLimits:
    """The halt band in actuator space: the workspace's actuator range and the rate limits.

    position_min/max (m) are the IK range over the workspace cube widened by
    ``guard.position_tolerance``; velocity (m/s) and acceleration (m/s^2), per actuator, are the
    machine's limits widened by ``guard.rate_tolerance`` (relative).
    """

    position_min: float
    position_max: float
    velocity: FloatArray
    acceleration: FloatArray

    @classmethod
    def from_settings(cls, machine: MachineDescription, guard: GuardSettings) -> 'ActuatorLimits':
        slack = guard.position_tolerance
        rate = 1.0 + guard.rate_tolerance
        return cls(position_min=machine.workspace.actuator_min - slack,
                   position_max=machine.workspace.actuator_max + slack,
                   velocity=machine.max_actuator_velocity * rate,
                   acceleration=machine.max_actuator_acceleration * rate)


@dataclass(frozen=True)
class SampleCheck:
    """The verdict on N actuator samples, with the tool points and indices behind it.

    ``points`` (N, 3) m and ``indices`` are None when the forward kinematics failed.
    """

    verdict: Verdict
    points: FloatArray | None
    indices: Conditioning | None


def check_actuator_samples(machine: MachineDescription, limits: GuardLimits,
                           actuator_limits: ActuatorLimits, positions: FloatArray,
                           velocities: FloatArray, accelerations: FloatArray) -> SampleCheck:
    """Apply every halt-band rule to N actuator samples (rho, rho_dot, rho_ddot, each (N, 3)).

    The tool point of each sample is the forward kinematics of its actuator positions, so the
    Cartesian rules judge where the machine will really be. At one sample the actuator rules
    come first (range, velocity, acceleration), then those of :func:`check_positions`; the
    earliest failing sample wins.
    """
    nan = math.nan
    try:
        points = forward_kinematics(positions, machine.leg_length)
    except KinematicsError:
        index, message = _first_forward_failure(positions, machine.leg_length)
        return SampleCheck(Verdict(False, 'reach', index, f'sample {index}: {message}', nan, nan, nan),
                           None, None)
    try:
        indices = conditioning(points, machine.leg_length)
    except KinematicsError as error:
        return SampleCheck(Verdict(False, 'reach', error.sample, str(error), nan, nan, nan),
                           None, None)
    low, high = actuator_limits.position_min, actuator_limits.position_max
    outside = (positions < low) | (positions > high)
    too_fast = np.abs(velocities) > actuator_limits.velocity
    too_hard = np.abs(accelerations) > actuator_limits.acceleration
    position_bounds = f'[{low * 1e3:.3f}, {high * 1e3:.3f}] mm'
    actuator_rules: tuple[_Rule, ...] = (
        ('actuator_position', outside.any(axis=-1),
         _actuator_message(outside, lambda i, axis: f'position {positions[i, axis] * 1e3:.3f} mm '
                                                    f'is outside {position_bounds}')),
        ('actuator_velocity', too_fast.any(axis=-1),
         _actuator_message(too_fast, lambda i, axis: f'speed {abs(velocities[i, axis]):.4f} m/s > '
                                                     f'{actuator_limits.velocity[axis]:.4f} m/s')),
        ('actuator_acceleration', too_hard.any(axis=-1),
         _actuator_message(too_hard, lambda i, axis: (
             f'acceleration {abs(accelerations[i, axis]):.3f} m/s^2 > '
             f'{actuator_limits.acceleration[axis]:.3f} m/s^2'))),
    )
    rules = actuator_rules + _tool_rules(machine, limits, points, indices)
    return SampleCheck(_first_failure(rules, indices), points, indices)


def slow_down_margin(limits: GuardLimits, indices: Conditioning) -> FloatArray:
    """Fraction of the slow-down band left at each point, shape (N,): 1 outside it, 0 at the halt bound.

    Linear in each index between its slow and halt thresholds (psi_max from slow_psi_max up to
    the seed's psi_max, psi_min from slow_psi_min down to psi_min, kappa from slow_kappa up to
    halt_kappa), the smallest of the three, as MoveIt Servo scales between its thresholds.
    """
    fractions = np.stack([
        (limits.halt_psi_max - indices.psi_max) / (limits.halt_psi_max - limits.slow_psi_max),
        (indices.psi_min - limits.halt_psi_min) / (limits.slow_psi_min - limits.halt_psi_min),
        (limits.halt_kappa - indices.kappa) / (limits.halt_kappa - limits.slow_kappa),
    ])
    return np.clip(np.min(fractions, axis=0), 0.0, 1.0)


def speed_scale(margin: FloatArray, previous_margin: float | None, min_scale: float
                ) -> tuple[float, int | None]:
    """The speed scale for a chunk from its per-sample margins, and the sample that sets it.

    Direction test: only a sample whose margin is smaller than its predecessor's (the motion is
    approaching a bound) slows the motion; moving along or away from the boundary keeps 1.
    ``previous_margin`` is the margin of the sample just before the chunk (None: unknown, the
    first sample is then judged against itself). The scale is the smallest approaching margin,
    at least ``min_scale``; (1.0, None) when no sample approaches inside the band.
    """
    predecessors = np.concatenate([[margin[0] if previous_margin is None else previous_margin],
                                   margin[:-1]])
    slowing = (margin < predecessors) & (margin < 1.0)
    if not slowing.any():
        return 1.0, None
    index = int(np.argmin(np.where(slowing, margin, np.inf)))
    return max(min_scale, float(margin[index])), index


def _first_forward_failure(positions: FloatArray, leg_length: float) -> tuple[int, str]:
    """Index and reason of the first sample without forward kinematics (the error path only)."""
    for index, sample in enumerate(np.atleast_2d(positions)):
        try:
            forward_kinematics(sample, leg_length)
        except KinematicsError as error:
            return index, str(error)
    raise AssertionError('forward kinematics failed on the chunk but on none of its samples')


def _actuator_message(flagged: np.ndarray, describe: Callable[[int, int], str]
                      ) -> Callable[[int], str]:
    """Message for sample i naming its first flagged actuator (1-based), described by ``describe``."""
    def message(index: int) -> str:
        axis = int(np.argmax(flagged[index]))
        return f'actuator {axis + 1} {describe(index, axis)} (sample {index})'
    return message
