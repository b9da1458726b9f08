"""The program.* parameters as the interpreter uses them: arrays, SI units, machine frame."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.settings import Settings

WORK_OFFSET_CODES = tuple(range(54, 60))


@dataclass(frozen=True)
class InterpreterSettings:
    """Work offsets G54..G59 (shape (6, 3), m), the G28 position (m), the path tolerance (m)."""

    work_offsets: FloatArray
    g28_position: FloatArray
    path_tolerance: float

    @classmethod
    def from_settings(cls, settings: Settings) -> 'InterpreterSettings':
        program = settings.program
        return cls(work_offsets=np.array([getattr(program, f'g{code}') for code in WORK_OFFSET_CODES],
                                         dtype=np.float64),
                   g28_position=np.array(program.g28_position, dtype=np.float64),
                   path_tolerance=program.path_tolerance)

    def with_offset(self, origin: FloatArray) -> 'InterpreterSettings':
        """These settings with G54's origin at ``origin`` (m): the check's and runner's --offset."""
        offsets = self.work_offsets.copy()
        offsets[0] = np.asarray(origin, dtype=np.float64)
        return replace(self, work_offsets=offsets)
