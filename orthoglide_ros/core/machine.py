"""The machine description: the kinematic and actuator values every component shares.

Built from the typed ``machine`` and ``limits`` settings (:mod:`orthoglide_ros.core.settings`,
whose loader reads the shipped config/orthoglide.yaml, a user's file and overrides, each value
checked against the schema). Derived quantities (the workspace cube, the actuator ranges) are
computed once, here.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.settings import Settings, load_settings
from orthoglide_ros.core.workspace import WorkspaceDesign, design_workspace

JOINT_NAMES: tuple[str, str, str] = ('actuator_x', 'actuator_y', 'actuator_z')


@dataclass(frozen=True)
class MachineDescription:
    """The kinematic and actuator description every component shares (SI units)."""

    leg_length: float
    psi_min: float
    psi_max: float
    frame_id: str
    max_actuator_velocity: FloatArray
    max_actuator_acceleration: FloatArray
    max_actuator_jerk: FloatArray
    max_feed_velocity: float
    max_feed_acceleration: float
    max_feed_jerk: float

    @classmethod
    def from_settings(cls, settings: Settings) -> 'MachineDescription':
        """From the ``machine`` and ``limits`` groups; checks the cross-key constraints."""
        machine, limits = settings.machine, settings.limits
        if not machine.psi_min < 1.0 < machine.psi_max:
            raise ConfigError('machine.psi_min must be below 1 and machine.psi_max above 1 '
                              '(the isotropic point has psi = 1)')
        return cls(
            leg_length=machine.leg_length,
            psi_min=machine.psi_min,
            psi_max=machine.psi_max,
            frame_id=machine.frame_id,
            max_actuator_velocity=np.array(limits.max_actuator_velocity),
            max_actuator_acceleration=np.array(limits.max_actuator_acceleration),
            max_actuator_jerk=np.array(limits.max_actuator_jerk),
            max_feed_velocity=limits.max_feed_velocity,
            max_feed_acceleration=limits.max_feed_acceleration,
            max_feed_jerk=limits.max_feed_jerk,
        )

    @cached_property
    def workspace(self) -> WorkspaceDesign:
        """The workspace cube for this L and these psi bounds, computed once."""
        return design_workspace(self.leg_length, self.psi_min, self.psi_max)


def load_machine(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None
                 ) -> MachineDescription:
    """The machine description from the shipped config, a user's file and overrides."""
    return MachineDescription.from_settings(load_settings(path, overrides))
