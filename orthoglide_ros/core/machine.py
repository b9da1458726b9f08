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
from typing import Any, Mapping, Sequence


from orthoglide_ros.core.errors import ConfigError, MessageError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.settings import Settings, build_from, load_settings
from orthoglide_ros.core.workspace import WorkspaceDesign, design_workspace

JOINT_NAMES: tuple[str, str, str] = ('actuator_x', 'actuator_y', 'actuator_z')


def joint_order(names: Sequence[str]) -> list[int]:
    """Index of actuator_x, _y, _z in ``names``: any order is accepted, nothing else
    (MessageError). Every message and recorded stream with joint names goes through here."""
    if sorted(names) != sorted(JOINT_NAMES):
        raise MessageError(f'joint names must be {", ".join(JOINT_NAMES)}, got {list(names)}')
    return [list(names).index(name) for name in JOINT_NAMES]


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
        if not settings.machine.psi_min < 1.0 < settings.machine.psi_max:
            raise ConfigError('machine.psi_min must be below 1 and machine.psi_max above 1 '
                              '(the isotropic point has psi = 1)')
        return build_from(cls, settings.machine, settings.limits)

    @cached_property
    def workspace(self) -> WorkspaceDesign:
        """The workspace cube for this L and these psi bounds, computed once."""
        return design_workspace(self.leg_length, self.psi_min, self.psi_max)


def load_machine(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None
                 ) -> MachineDescription:
    """The machine description from the shipped config, a user's file and overrides."""
    return MachineDescription.from_settings(load_settings(path, overrides))
