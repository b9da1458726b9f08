"""Typed settings generated from the parameter schema, and the loader of parameter files.

:mod:`orthoglide_ros.core.params` is the one schema. Here every spec ``group.key`` becomes the
field ``key`` of a frozen dataclass of its group, generated at import: ``guard.slow_kappa`` is
``settings.guard.slow_kappa`` (a float), ``driver.fault_injection.force_scale`` is
``settings.driver.fault_injection.force_scale``. The root :class:`Settings` holds one field per
top-level group. Field types follow the spec's kind: bool, int, float, str, and tuples for the
arrays (so a settings object is immutable and compares by value). A new parameter is therefore a
spec in params.py plus its value in config/orthoglide.yaml, nothing else; code reads it as an
attribute. No code outside this module and the schema indexes parameters by their dotted name
(the flat maps of the loaders, of a bag's metadata record and of ROS parameter events are the
only places they appear); test/unit/test_settings.py checks every ``settings.<group>.<key>``
read in the package against the schema, so a misspelt name fails in a unit test.

A node declares only some groups: the others are :class:`Undeclared`, and reading one of their
values raises ConfigError naming the group instead of returning a default the node never
declared.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable, Mapping, TypeVar

import numpy as np
import yaml

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.core.params import Kind, ParameterSpec, ParameterValue
from orthoglide_ros.core.paths import default_config_path

_FIELD_TYPES: dict[Kind, Any] = {
    Kind.BOOL: bool, Kind.INTEGER: int, Kind.DOUBLE: float, Kind.STRING: str,
    Kind.DOUBLE_ARRAY: tuple[float, ...], Kind.STRING_ARRAY: tuple[str, ...],
}
T = TypeVar('T')
_SPEC = 'spec'        # field metadata: the ParameterSpec of a value field
_GROUP = 'group'      # field metadata: the dotted path of a nested group


def _class_name(path: str) -> str:
    """'driver.fault_injection' -> 'FaultInjectionSettings'; '' (the root) -> 'Settings'."""
    last = path.rpartition('.')[2]
    return ''.join(part.capitalize() for part in last.split('_')) + 'Settings'


def _group_class(path: str, specs: list[ParameterSpec]) -> type:
    """A frozen dataclass with one field per spec directly under ``path`` and one per subgroup."""
    prefix = f'{path}.' if path else ''
    entries: dict[str, list[ParameterSpec] | ParameterSpec] = {}
    for spec in specs:
        head, dot, _ = spec.name[len(prefix):].partition('.')
        if dot:
            group = entries.setdefault(head, [])
            if not isinstance(group, list):
                raise ConfigError(f'{prefix}{head} is both a parameter and a group')
            group.append(spec)
        elif head in entries:
            raise ConfigError(f'{spec.name} is both a parameter and a group')
        else:
            entries[head] = spec
    fields = []
    lines = []
    for name, entry in entries.items():
        if isinstance(entry, list):
            child = _group_class(prefix + name, entry)
            fields.append((name, child, dataclasses.field(metadata={_GROUP: prefix + name})))
            lines.append(f'{name}: {child.__name__}')
        else:
            fields.append((name, _FIELD_TYPES[entry.kind], dataclasses.field(metadata={_SPEC: entry})))
            lines.append(f'{name}: {entry.describe()}')
    cls = dataclasses.make_dataclass(_class_name(path), fields, frozen=True)
    cls.__module__ = __name__
    what = f'The ``{path}.*`` parameters' if path else 'Every parameter group'
    cls.__doc__ = f'{what} (generated from core/params.py).\n\n' + '\n'.join(lines)
    return cls


class Undeclared:
    """A group the node does not declare: reading a value from it raises ConfigError."""

    __slots__ = ('group',)

    def __init__(self, group: str) -> None:
        object.__setattr__(self, 'group', group)

    def __getattr__(self, name: str) -> Any:
        if name.startswith('__'):
            raise AttributeError(name)
        raise ConfigError(f'{self.group}.{name}: the {self.group} parameters are not declared here')

    def __setattr__(self, name: str, value: Any) -> None:
        raise dataclasses.FrozenInstanceError(name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Undeclared) and other.group == self.group

    def __hash__(self) -> int:
        return hash(self.group)

    def __repr__(self) -> str:
        return f'Undeclared({self.group!r})'


Settings = _group_class('', list(params.ALL))

# The group classes the code annotates with (every group has one without a line here:
# Settings.__dataclass_fields__[group].type).
TrajectorySettings = Settings.__dataclass_fields__['trajectory'].type
GuardSettings = Settings.__dataclass_fields__['guard'].type
DriverSettings = Settings.__dataclass_fields__['driver'].type
FaultInjectionSettings = DriverSettings.__dataclass_fields__['fault_injection'].type

GROUPS: tuple[str, ...] = tuple(field.name for field in dataclasses.fields(Settings))


def _build(cls: type, values: Mapping[str, ParameterValue]) -> Any:
    """An instance of the group class ``cls`` from validated flat values."""
    kwargs: dict[str, Any] = {}
    for field in dataclasses.fields(cls):
        if _GROUP in field.metadata:
            kwargs[field.name] = _build(field.type, values)
        else:
            value = values[field.metadata[_SPEC].name]
            kwargs[field.name] = tuple(value) if isinstance(value, list) else value
    return cls(**kwargs)


def build_from(cls: type[T], *groups: Any, **given: Any) -> T:
    """An instance of the dataclass ``cls`` whose fields are named like settings: each field not
    in ``given`` is read from the first of ``groups`` that has it (number arrays as numpy
    arrays, for the pure core's vector maths). A field no group has is a TypeError."""
    values = dict(given)
    for field in dataclasses.fields(cls):
        if field.name in values or not field.init:
            continue
        for group in groups:
            if field.name in group.__dataclass_fields__:
                value = getattr(group, field.name)
                values[field.name] = np.array(value) if isinstance(value, tuple) else value
                break
    return cls(**values)


def group_of(name: str) -> str:
    """The top-level group of a dotted parameter name ('driver.fault_injection.x' -> 'driver')."""
    return name.partition('.')[0]


def specs_of(groups: Iterable[str]) -> tuple[ParameterSpec, ...]:
    """The specs of the top-level ``groups``, in schema order (ConfigError for an unknown one)."""
    groups = set(groups)
    unknown = sorted(groups - set(GROUPS))
    if unknown:
        raise ConfigError(f'unknown parameter group {unknown[0]!r}')
    return tuple(spec for spec in params.ALL if group_of(spec.name) in groups)


def settings_from_values(values: Mapping[str, Any], source: str = 'parameters') -> Settings:
    """Typed settings from a flat {dotted name: value} map.

    The map holds whole groups: every value of each group it touches is required and checked
    against the schema (ConfigError names the key and ``source``); the groups it does not touch
    are :class:`Undeclared`.
    """
    groups = {group_of(name) for name in values}
    checked = params.validate_values(values, specs_of(groups), source)
    return Settings(**{field.name: _build(field.type, checked) if field.name in groups
                       else Undeclared(field.name) for field in dataclasses.fields(Settings)})


def to_values(settings: Settings) -> dict[str, ParameterValue]:
    """The flat {dotted name: value} map of the declared groups (arrays as lists), e.g. for a
    bag's metadata record or a ROS parameter file."""
    flat: dict[str, ParameterValue] = {}

    def walk(group: Any) -> None:
        for field in dataclasses.fields(group):
            value = getattr(group, field.name)
            if _GROUP in field.metadata:
                walk(value)
            else:
                flat[field.metadata[_SPEC].name] = list(value) if isinstance(value, tuple) else value

    for field in dataclasses.fields(settings):
        group = getattr(settings, field.name)
        if not isinstance(group, Undeclared):
            walk(group)
    return flat


def with_values(settings: Settings, changes: Mapping[str, Any], source: str = 'parameters'
                ) -> Settings:
    """``settings`` with the dotted ``changes`` applied, each checked against its spec."""
    unknown = sorted(name for name in changes if name not in params.SPECS)
    if unknown:
        raise ConfigError(f'{source}: unknown key {unknown[0]!r}')
    undeclared = sorted(name for name in changes
                        if isinstance(getattr(settings, group_of(name)), Undeclared))
    if undeclared:
        raise ConfigError(f'{source}: {undeclared[0]!r} is not declared here')
    return settings_from_values({**to_values(settings), **changes}, source)


def changed_values(old: Settings, new: Settings) -> dict[str, ParameterValue]:
    """The dotted names and new values that differ between two settings (for logs)."""
    before = to_values(old)
    return {name: value for name, value in to_values(new).items() if before.get(name) != value}


# --- parameter files ---------------------------------------------------------------------------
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
                    node_name: str | None = None) -> dict[str, ParameterValue]:
    """All parameter values as a flat map: shipped defaults, then ``path``, then ``overrides``,
    validated (unknown keys are errors). The typed form is :func:`load_settings`."""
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


def load_settings(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None,
                  node_name: str | None = None) -> Settings:
    """Every group's typed settings: shipped defaults, then ``path``, then ``overrides``."""
    return settings_from_values(load_parameters(path, overrides, node_name),
                                str(path or default_config_path()))
