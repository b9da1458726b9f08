"""Guard rules (pure): may the tool be at these points, and how close is it to a bound?

The halt band is the seed's psi bounds (§3.3), a condition-number ceiling, the distances to the
serial (eta_i, eq. 3) and parallel (det A, eq. 5-6) singularities and the workspace cube
(§3.4). The trajectory node checks every target and segment with these rules before any
motion; the guard node applies them again to every sample it forwards.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .errors import KinematicsError
from .kinematics import FloatArray, conditioning
from .machine import MachineDescription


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

    @classmethod
    def from_parameters(cls, machine: MachineDescription, values: Mapping[str, Any]) -> 'GuardLimits':
        """Halt psi bounds are the machine's; the rest come from the ``guard.*`` parameters."""
        return cls(
            halt_psi_min=machine.psi_min, halt_psi_max=machine.psi_max,
            slow_psi_min=values['guard.slow_psi_min'], slow_psi_max=values['guard.slow_psi_max'],
            slow_kappa=values['guard.slow_kappa'], halt_kappa=values['guard.halt_kappa'],
            min_serial_margin=values['guard.min_serial_margin'],
            min_parallel_margin=values['guard.min_parallel_margin'],
            cube_tolerance=values['guard.cube_tolerance'],
            segment_check_step=values['guard.segment_check_step'],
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


def check_positions(machine: MachineDescription, limits: GuardLimits, points: FloatArray) -> Verdict:
    """Apply the halt-band rules to tool positions of shape (N, 3) (m); first failure wins."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    nan = math.nan
    if not np.all(np.isfinite(points)):
        index = int(np.argwhere(~np.isfinite(points))[0][0])
        return Verdict(False, 'nonfinite', index, f'point {index} is NaN or Inf', nan, nan, nan)
    workspace = machine.workspace
    outside = ~workspace.contains(points, limits.cube_tolerance)
    try:
        indices = conditioning(points, machine.leg_length)
    except KinematicsError as error:
        return Verdict(False, 'reach', None, str(error), nan, nan, nan)
    rules = (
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
    worst = (float(indices.psi_max.max()), float(indices.psi_min.min()), float(indices.kappa.max()))
    failures = [(int(np.argmax(mask)), rule, message) for rule, mask, message in rules if mask.any()]
    if not failures:
        return Verdict(True, None, None, 'ok', *worst)
    index, rule, message = min(failures, key=lambda failure: failure[0])
    return Verdict(False, rule, index, message(index), *worst)


def check_segment(machine: MachineDescription, limits: GuardLimits, start: FloatArray,
                  end: FloatArray) -> Verdict:
    """Check a straight segment at points no farther apart than ``segment_check_step``."""
    start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(end))):
        return check_positions(machine, limits, np.stack([start, end]))
    count = max(2, int(math.ceil(np.linalg.norm(end - start) / limits.segment_check_step)) + 1)
    fractions = np.linspace(0.0, 1.0, count)[:, np.newaxis]
    return check_positions(machine, limits, start + fractions * (end - start))


def _mm(point: FloatArray) -> str:
    return '(' + ', '.join(f'{value * 1e3:.2f}' for value in point) + ') mm'
