"""The parameter schema: every parameter's name, type, unit, bounds and description, once.

The values live in config/orthoglide.yaml (a ROS parameter file, ``/**: ros__parameters:``);
this module says what each value means and which values are valid. The same specs feed the
YAML loader of the command-line tools (:mod:`orthoglide_ros.machine`) and every node's
``declare_parameter`` with a descriptor (:mod:`orthoglide_ros.nodes.common`), so a name or a
bound is written down in one place only. Nested YAML maps become dotted ROS names
(``machine: {leg_length: ...}`` is ``machine.leg_length``).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from .errors import ConfigError

ParameterValue = bool | int | float | str | list[float] | list[str]


class Kind(enum.Enum):
    """ROS parameter types used here."""

    BOOL = 'bool'
    INTEGER = 'integer'
    DOUBLE = 'double'
    STRING = 'string'
    DOUBLE_ARRAY = 'double_array'
    STRING_ARRAY = 'string_array'


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its dotted name, type, bounds and meaning.

    ``minimum``/``maximum`` bound numbers and every element of a number array;
    ``above`` makes the lower bound strict (e.g. a limit must be > 0).
    """

    name: str
    kind: Kind
    description: str
    unit: str = ''
    minimum: float | None = None
    maximum: float | None = None
    above: bool = False
    length: int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    def validate(self, value: Any) -> ParameterValue:
        """Return ``value`` converted to this spec's type, or raise ConfigError naming the key."""
        if self.kind in (Kind.DOUBLE_ARRAY, Kind.STRING_ARRAY):
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f'{self.name}: expected a list, got {value!r}')
            if self.length is not None and len(value) != self.length:
                raise ConfigError(f'{self.name}: expected {self.length} values, got {len(value)}')
            scalar = Kind.DOUBLE if self.kind is Kind.DOUBLE_ARRAY else Kind.STRING
            return [self._validate_scalar(scalar, item) for item in value]
        return self._validate_scalar(self.kind, value)

    def _validate_scalar(self, kind: Kind, value: Any) -> bool | int | float | str:
        if kind is Kind.BOOL:
            if not isinstance(value, bool):
                raise ConfigError(f'{self.name}: expected true or false, got {value!r}')
            return value
        if kind is Kind.STRING:
            if not isinstance(value, str):
                raise ConfigError(f'{self.name}: expected a string, got {value!r}')
            if self.choices is not None and value not in self.choices:
                raise ConfigError(f'{self.name}: {value!r} is not one of {", ".join(self.choices)}')
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{self.name}: expected a number, got {value!r}')
        if kind is Kind.INTEGER and not isinstance(value, int):
            raise ConfigError(f'{self.name}: expected an integer, got {value!r}')
        if not math.isfinite(value):
            raise ConfigError(f'{self.name}: {value} is not a finite number')
        if self.minimum is not None:
            if self.above and not value > self.minimum:
                raise ConfigError(f'{self.name}: {value} must be greater than {self.minimum}{self._unit()}')
            if not self.above and value < self.minimum:
                raise ConfigError(f'{self.name}: {value} must be at least {self.minimum}{self._unit()}')
        if self.maximum is not None and value > self.maximum:
            raise ConfigError(f'{self.name}: {value} must be at most {self.maximum}{self._unit()}')
        return int(value) if kind is Kind.INTEGER else float(value)

    def _unit(self) -> str:
        return f' {self.unit}' if self.unit else ''

    def describe(self) -> str:
        """One line for a parameter descriptor: meaning, unit and bounds."""
        bounds = []
        if self.minimum is not None:
            bounds.append(f'{">" if self.above else ">="} {self.minimum:g}')
        if self.maximum is not None:
            bounds.append(f'<= {self.maximum:g}')
        if self.choices:
            bounds.append('one of ' + ', '.join(self.choices))
        unit = f' [{self.unit}]' if self.unit else ''
        return self.description + unit + (f' ({", ".join(bounds)})' if bounds else '')


def _actuator_limit(name: str, what: str, unit: str) -> ParameterSpec:
    return ParameterSpec(name, Kind.DOUBLE_ARRAY, f'Largest {what} of actuators 1, 2, 3',
                         unit, minimum=0.0, above=True, length=3)


def _feed_limit(name: str, what: str, unit: str) -> ParameterSpec:
    return ParameterSpec(name, Kind.DOUBLE, f'Largest Cartesian tool {what} (a cap on top of the '
                         'actuator limits)', unit, minimum=0.0, above=True)


# --- the machine description: read by every node and tool -------------------------------------
MACHINE: tuple[ParameterSpec, ...] = (
    ParameterSpec('machine.leg_length', Kind.DOUBLE, 'Length L of the parallelogram legs B_iC_i',
                  'm', minimum=0.0, above=True, read_only=True),
    ParameterSpec('machine.psi_min', Kind.DOUBLE, 'Lowest velocity amplification factor allowed '
                  'in the workspace (seed §3.3)', minimum=0.0, above=True, maximum=1.0,
                  read_only=True),
    ParameterSpec('machine.psi_max', Kind.DOUBLE, 'Highest velocity amplification factor allowed '
                  'in the workspace (seed §3.3)', minimum=1.0, read_only=True),
    ParameterSpec('machine.frame_id', Kind.STRING, 'Frame of every Cartesian message: origin at '
                  'the isotropic point, axes along the actuators', read_only=True),
    _actuator_limit('limits.max_actuator_velocity', 'slider speed', 'm/s'),
    _actuator_limit('limits.max_actuator_acceleration', 'slider acceleration', 'm/s^2'),
    _actuator_limit('limits.max_actuator_jerk', 'slider jerk', 'm/s^3'),
    _feed_limit('limits.max_feed_velocity', 'speed', 'm/s'),
    _feed_limit('limits.max_feed_acceleration', 'acceleration', 'm/s^2'),
    _feed_limit('limits.max_feed_jerk', 'jerk', 'm/s^3'),
)

# --- node groups: each node declares MACHINE plus its own group --------------------------------
TRAJECTORY: tuple[ParameterSpec, ...] = ()

KINEMATICS: tuple[ParameterSpec, ...] = (
    ParameterSpec('kinematics.marker_rate', Kind.DOUBLE, 'Rate of the machine_markers MarkerArray '
                  '(rails, sliders, legs, platform, workspace cube at the measured state)', 'Hz',
                  minimum=0.0, above=True, maximum=60.0),
)

GUARD: tuple[ParameterSpec, ...] = (
    ParameterSpec('guard.slow_psi_min', Kind.DOUBLE, 'Slow-down band: speed is scaled down where '
                  'psi_min falls below this', minimum=0.0, above=True, maximum=1.0),
    ParameterSpec('guard.slow_psi_max', Kind.DOUBLE, 'Slow-down band: speed is scaled down where '
                  'psi_max rises above this', minimum=1.0),
    ParameterSpec('guard.slow_kappa', Kind.DOUBLE, 'Slow-down band: speed is scaled down where the '
                  'condition number kappa rises above this', minimum=1.0),
    ParameterSpec('guard.halt_kappa', Kind.DOUBLE, 'Halt band: motion stops where kappa would rise '
                  'above this', minimum=1.0),
    ParameterSpec('guard.min_serial_margin', Kind.DOUBLE, 'Halt band: smallest |eta_i|/L allowed '
                  '(cosine between leg and actuator axis; 0 is the serial singularity)',
                  minimum=0.0, maximum=1.0),
    ParameterSpec('guard.min_parallel_margin', Kind.DOUBLE, 'Halt band: smallest |det A|/L^3 '
                  'allowed (0 is the parallel singularity)', minimum=0.0, maximum=1.0),
    ParameterSpec('guard.cube_tolerance', Kind.DOUBLE, 'How far a point may lie outside the '
                  'workspace cube before it is refused (numerical slack)', 'm', minimum=0.0,
                  maximum=0.01),
    ParameterSpec('guard.segment_check_step', Kind.DOUBLE, 'Spacing of the points at which a '
                  'straight segment is checked before it may run', 'm', minimum=0.0, above=True,
                  maximum=0.05),
    # --- the guard node's stream supervision (orthoglide_ros.guard_monitor) ---
    ParameterSpec('guard.position_tolerance', Kind.DOUBLE, 'Halt band: how far an actuator may '
                  'go beyond the workspace\'s actuator range [actuator_min, actuator_max]', 'm',
                  minimum=0.0, maximum=0.01),
    ParameterSpec('guard.rate_tolerance', Kind.DOUBLE, 'Halt band: relative slack on the actuator '
                  'velocity and acceleration limits (0.01 = 1 % above the limit is refused)',
                  minimum=0.0, maximum=0.5),
    ParameterSpec('guard.min_speed_scale', Kind.DOUBLE, 'Lowest speed_scale the slow-down band '
                  'publishes, so that a slowed motion creeps on into the halt band instead of '
                  'stalling', minimum=0.0, above=True, maximum=1.0),
    ParameterSpec('guard.watchdog_timeout', Kind.DOUBLE, 'Controlled stop when no reference '
                  'arrived for this long while the last forwarded sample is not at rest; keep it '
                  'well below the trajectory node\'s lead', 's', minimum=0.001, maximum=1.0),
    ParameterSpec('guard.stale_tolerance', Kind.DOUBLE, 'A chunk whose first sample is due more '
                  'than this long ago is refused as stale', 's', minimum=0.0, maximum=1.0),
    ParameterSpec('guard.stop_sample_period', Kind.DOUBLE, 'Sample period of the jerk-limited '
                  'stop trajectory', 's', minimum=0.0001, maximum=0.01),
    ParameterSpec('guard.status_period', Kind.DOUBLE, 'Longest interval between two guard_status '
                  'messages while references flow (state changes are sent at once)', 's',
                  minimum=0.01, maximum=10.0),
)

DRIVER: tuple[ParameterSpec, ...] = ()

RECORDER: tuple[ParameterSpec, ...] = ()

REPLAY: tuple[ParameterSpec, ...] = ()

ALL: tuple[ParameterSpec, ...] = MACHINE + TRAJECTORY + KINEMATICS + GUARD + DRIVER + RECORDER + REPLAY

SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in ALL}


def validate_values(values: Mapping[str, Any], specs: Iterable[ParameterSpec] = ALL,
                    source: str = 'parameters') -> dict[str, ParameterValue]:
    """Validate a flat {dotted name: value} map against ``specs``.

    Unknown keys and missing keys are errors (the message names the key and ``source``).
    """
    by_name = {spec.name: spec for spec in specs}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ConfigError(f'{source}: unknown key {unknown[0]!r}')
    missing = sorted(set(by_name) - set(values))
    if missing:
        raise ConfigError(f'{source}: missing key {missing[0]!r}')
    try:
        return {name: by_name[name].validate(value) for name, value in values.items()}
    except ConfigError as error:
        raise ConfigError(f'{source}: {error}') from None


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested YAML maps to dotted names: {'machine': {'leg_length': 1}} -> {'machine.leg_length': 1}."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat
