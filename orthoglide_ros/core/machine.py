"""The machine description: config/orthoglide.yaml, validated where it is loaded.

One loader serves every node and tool. Values come from the shipped file, then from a user's
file (which may give only some keys), then from explicit overrides; every value is checked
against the schema in :mod:`orthoglide_ros.core.params`, and an error names the key and the file.
Derived quantities (the workspace cube, the actuator ranges) are computed once, here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.paths import default_config_path
from orthoglide_ros.core.workspace import WorkspaceDesign, design_workspace

JOINT_NAMES: tuple[str, str, str] = ('actuator_x', 'actuator_y', 'actuator_z')


def read_parameter_file(path: Path | str, node_name: str | None = None) -> dict[str, Any]:
    """Flat {dotted name: value} from a ROS parameter file.

    Takes the ``/**`` section and, when ``node_name`` is given, that node's section on top.
    Raises ConfigError for a missing or unparsable file or a file without ``ros__parameters``.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as error:
        raise ConfigError(f'{path}: cannot read ({error.strerror})') from None
    except yaml.YAMLError as error:
        raise ConfigError(f'{path}: not valid YAML ({str(error).splitlines()[0]})') from None
    if not isinstance(document, dict):
        raise ConfigError(f'{path}: expected a ROS parameter file (/**: ros__parameters: ...)')
    flat: dict[str, Any] = {}
    for section in ('/**', node_name):
        if section is None or section not in document:
            continue
        body = document[section]
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters'), dict):
            raise ConfigError(f'{path}: section {section!r} has no ros__parameters map')
        flat.update(params.flatten(body['ros__parameters']))
    if not flat:
        raise ConfigError(f'{path}: no /** section with ros__parameters')
    return flat


def load_parameters(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None,
                    node_name: str | None = None) -> dict[str, params.ParameterValue]:
    """All parameter values: shipped defaults, then ``path``, then ``overrides``, validated."""
    shipped = default_config_path()
    values = read_parameter_file(shipped, node_name)
    source = str(shipped)
    if path is not None:
        user = read_parameter_file(path, node_name)
        unknown = sorted(set(user) - set(params.SPECS))
        if unknown:
            raise ConfigError(f'{path}: unknown key {unknown[0]!r}')
        values.update(user)
        source = str(path)
    if overrides:
        values.update(overrides)
    return params.validate_values(values, params.ALL, source)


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
    parameters: dict[str, params.ParameterValue] = field(default_factory=dict, repr=False,
                                                          compare=False)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> 'MachineDescription':
        """Build from validated values (dotted names); checks the cross-key constraints."""
        missing = [spec.name for spec in params.MACHINE if spec.name not in values]
        if missing:
            raise ConfigError(f'machine description: missing key {missing[0]!r}')
        checked = params.validate_values({spec.name: values[spec.name] for spec in params.MACHINE},
                                         params.MACHINE, 'machine description')
        if not checked['machine.psi_min'] < 1.0 < checked['machine.psi_max']:
            raise ConfigError('machine.psi_min must be below 1 and machine.psi_max above 1 '
                              '(the isotropic point has psi = 1)')
        return cls(
            leg_length=checked['machine.leg_length'],
            psi_min=checked['machine.psi_min'],
            psi_max=checked['machine.psi_max'],
            frame_id=checked['machine.frame_id'],
            max_actuator_velocity=np.array(checked['limits.max_actuator_velocity']),
            max_actuator_acceleration=np.array(checked['limits.max_actuator_acceleration']),
            max_actuator_jerk=np.array(checked['limits.max_actuator_jerk']),
            max_feed_velocity=checked['limits.max_feed_velocity'],
            max_feed_acceleration=checked['limits.max_feed_acceleration'],
            max_feed_jerk=checked['limits.max_feed_jerk'],
            parameters=dict(values),
        )

    @cached_property
    def workspace(self) -> WorkspaceDesign:
        """The workspace cube for this L and these psi bounds, computed once."""
        return design_workspace(self.leg_length, self.psi_min, self.psi_max)


def load_machine(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None
                 ) -> MachineDescription:
    """The machine description from the shipped config, a user's file and overrides."""
    return MachineDescription.from_parameters(load_parameters(path, overrides))
