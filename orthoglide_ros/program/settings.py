"""The program.* parameters the interpreter uses, typed (SI units, machine frame)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from orthoglide_ros.core.kinematics import FloatArray

WORK_OFFSET_CODES = tuple(range(54, 60))


@dataclass(frozen=True)
class ProgramSettings:
    """Work offsets G54..G59 (shape (6, 3), m), the G28 position (m), the path tolerance (m)."""

    work_offsets: FloatArray
    g28_position: FloatArray
    path_tolerance: float

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'ProgramSettings':
        return cls(work_offsets=np.array([values[f'program.g{code}'] for code in WORK_OFFSET_CODES],
                                         dtype=np.float64),
                   g28_position=np.array(values['program.g28_position'], dtype=np.float64),
                   path_tolerance=values['program.path_tolerance'])

    def with_offset(self, origin: FloatArray) -> 'ProgramSettings':
        """These settings with G54's origin at ``origin`` (m): the check's and runner's --offset."""
        offsets = self.work_offsets.copy()
        offsets[0] = np.asarray(origin, dtype=np.float64)
        return replace(self, work_offsets=offsets)
