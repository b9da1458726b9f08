"""Typed settings: generated from the schema, loaded and changed through it, and every read of a
setting in the code base checked against it (a misspelt name fails here, not at run time)."""
from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.core.settings import (
    GROUPS, DriverSettings, FaultInjectionSettings, GuardSettings, Settings, Undeclared,
    changed_values, load_parameters, load_settings, settings_from_values, to_values, with_values,
)

ROOT = Path(__file__).resolve().parents[2]
SCANNED = [ROOT / 'orthoglide_ros', ROOT / 'bench', ROOT / 'test']
# Calls that return the root Settings, and the position of the Settings in a returned tuple.
SETTINGS_CALLS = {'load_settings': None, 'settings_from_values': None, 'with_values': None,
                  'run_settings': None, 'settings_from_args': None, 'declare_settings': None,
                  'declare_machine': 1}


def _classes() -> dict[str, type]:
    """Every generated settings class by name."""
    found: dict[str, type] = {}

    def walk(cls: type) -> None:
        found[cls.__name__] = cls
        for field in dataclasses.fields(cls):
            if dataclasses.is_dataclass(field.type):
                walk(field.type)
    walk(Settings)
    return found


CLASSES = _classes()
OTHER = object()     # a value known not to be settings
MAYBE = object()     # called ``settings`` and nothing else known: settings if a group is read


def _fields(cls: type) -> dict[str, type | None]:
    return {field.name: field.type if dataclasses.is_dataclass(field.type) else None
            for field in dataclasses.fields(cls)}


class _Reads:
    """Resolves which expressions of a module are settings objects and checks their attributes.

    An expression is a settings object when it is a parameter annotated with a settings class,
    a name or ``self`` attribute assigned one, a call that returns one (SETTINGS_CALLS), an
    attribute of one, or, when nothing else says what it is, an attribute or name called
    ``settings`` from which a group is read (``run.settings.check``).
    """

    def __init__(self, tree: ast.Module, source: str) -> None:
        self.source = source
        self.errors: list[str] = []
        self.reads = 0
        self._self: dict[str, object] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                self._self = {}
                for method in node.body:
                    if isinstance(method, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        self._collect(method, self._scope(method), self_only=True)
                for method in node.body:
                    if isinstance(method, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        self._check(method, self._scope(method))
                self._self = {}
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                self._check(node, self._scope(node))
        module_scope: dict[str, object] = {}
        self._collect(tree, module_scope, self_only=False, shallow=True)
        for node in tree.body:
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                self._check_node(node, module_scope)

    def _scope(self, function: ast.FunctionDef | ast.AsyncFunctionDef) -> dict[str, object]:
        scope: dict[str, object] = {}
        arguments = function.args
        for argument in arguments.posonlyargs + arguments.args + arguments.kwonlyargs:
            if argument.annotation is not None:
                name = ast.unparse(argument.annotation).strip('\'"').split('.')[-1]
                scope[argument.arg] = CLASSES.get(name, OTHER)
        self._collect(function, scope, self_only=False)
        return scope

    def _collect(self, node: ast.AST, scope: dict[str, object], self_only: bool,
                 shallow: bool = False) -> None:
        """Types of the names (or ``self`` attributes) assigned in ``node``."""
        statements = node.body if shallow else ast.walk(node)
        for statement in statements:
            if isinstance(statement, ast.Assign):
                for target in statement.targets:
                    self._bind(target, statement.value, scope, self_only)
            elif isinstance(statement, ast.AnnAssign) and statement.value is not None:
                self._bind(statement.target, statement.value, scope, self_only)

    def _bind(self, target: ast.AST, value: ast.AST, scope: dict[str, object],
              self_only: bool) -> None:
        if isinstance(target, ast.Tuple):
            if isinstance(value, ast.Tuple) and len(value.elts) == len(target.elts):
                for element, item in zip(target.elts, value.elts):
                    self._bind(element, item, scope, self_only)
                return
            position = SETTINGS_CALLS.get(self._call_name(value), -1)
            for index, element in enumerate(target.elts):
                self._store(element, Settings if index == position else OTHER, scope, self_only)
            return
        self._store(target, self._type(value, scope), scope, self_only)

    def _store(self, target: ast.AST, kind: object, scope: dict[str, object],
               self_only: bool) -> None:
        if isinstance(target, ast.Name) and not self_only:
            scope.setdefault(target.id, OTHER if kind is None else kind)
        elif (isinstance(target, ast.Attribute) and isinstance(target.value, ast.Name)
              and target.value.id == 'self' and kind is not None):
            if self._self.get(target.attr) in (None, OTHER):
                self._self[target.attr] = kind

    @staticmethod
    def _call_name(node: ast.AST) -> str:
        if isinstance(node, ast.Call):
            function = node.func
            return function.attr if isinstance(function, ast.Attribute) else getattr(function, 'id', '')
        return ''

    def _type(self, node: ast.AST, scope: dict[str, object]) -> object:
        """A settings class, OTHER, or None (unknown)."""
        if isinstance(node, ast.Name):
            known = scope.get(node.id)
            return MAYBE if known is None and node.id == 'settings' else known
        if isinstance(node, ast.Attribute):
            if isinstance(node.value, ast.Name) and node.value.id == 'self':
                known = self._self.get(node.attr)
                return MAYBE if known is None and node.attr in ('settings', '_settings') else known
            base = self._type(node.value, scope)
            if base is MAYBE:
                return _fields(Settings).get(node.attr) or OTHER
            if isinstance(base, type):
                return _fields(base).get(node.attr) or OTHER
            return MAYBE if node.attr == 'settings' else None
        if isinstance(node, ast.Call):
            name = self._call_name(node)
            if name in SETTINGS_CALLS and SETTINGS_CALLS[name] is None:
                return Settings
            if name == 'replace' and node.args:
                return self._type(node.args[0], scope)
        return None

    def _check(self, function: ast.AST, scope: dict[str, object]) -> None:
        for statement in function.body:
            self._check_node(statement, scope)

    def _check_node(self, node: ast.AST, scope: dict[str, object]) -> None:
        for child in ast.walk(node):
            if isinstance(child, ast.Attribute) and not isinstance(child.ctx, ast.Store):
                base = self._type(child.value, scope)
                if base is MAYBE and child.attr in GROUPS:
                    self.reads += 1
                elif isinstance(base, type):
                    self.reads += 1
                    if child.attr not in _fields(base):
                        self.errors.append(f'{self.source}:{child.lineno}: {base.__name__} has no '
                                           f'{child.attr!r} ({ast.unparse(child)})')


def _scan(source: str, name: str = '<snippet>') -> _Reads:
    return _Reads(ast.parse(source), name)


def test_every_setting_read_in_the_code_base_is_in_the_schema() -> None:
    errors, reads = [], 0
    for folder in SCANNED:
        for path in sorted(folder.rglob('*.py')):
            result = _scan(path.read_text(), str(path.relative_to(ROOT)))
            errors += result.errors
            reads += result.reads
    assert not errors, '\n'.join(errors)
    assert reads > 150, f'only {reads} settings reads found: the scan lost track of them'


@pytest.mark.parametrize('source', [
    'def f(guard: GuardSettings) -> float:\n    return guard.slow_kapa\n',
    'def f(s: Settings) -> float:\n    return s.gaurd.slow_kappa\n',
    'x = load_settings().trajectory.lead_tme\n',
    'def f(run):\n    return run.settings.check.rest_sped\n',
    'class N:\n    def __init__(self):\n        self._machine, self._settings = declare_machine(self)\n'
    '    def f(self):\n        return self._settings.driver.servo_perod\n',
    'class N:\n    def __init__(self):\n        m, settings = declare_machine(self)\n'
    '        self._recorder = settings.recorder\n    def f(self):\n        return self._recorder.nicenes\n',
    'def f():\n    driver = load_settings().driver\n    return driver.fault_injection.force_scal\n',
])
def test_the_scan_finds_a_misspelt_setting(source: str) -> None:
    result = _scan(source)
    assert len(result.errors) == 1, result.errors


def test_the_scan_passes_the_right_names() -> None:
    source = ('def f(guard: GuardSettings, s: Settings) -> float:\n'
              '    return guard.slow_kappa + s.driver.fault_injection.force_scale\n')
    result = _scan(source)
    assert result.errors == [] and result.reads == 4


def test_one_field_per_spec_with_the_spec_type() -> None:
    settings = load_settings()
    types = {params.Kind.BOOL: bool, params.Kind.INTEGER: int, params.Kind.DOUBLE: float,
             params.Kind.STRING: str, params.Kind.DOUBLE_ARRAY: tuple,
             params.Kind.STRING_ARRAY: tuple}
    for spec in params.ALL:
        value = settings
        for part in spec.name.split('.'):
            value = getattr(value, part)
        assert isinstance(value, types[spec.kind]), spec.name
    assert set(GROUPS) == {spec.name.split('.')[0] for spec in params.ALL}
    assert DriverSettings.__dataclass_fields__['fault_injection'].type is FaultInjectionSettings
    assert 'slow_kappa: ' in GuardSettings.__doc__


def test_settings_are_frozen_and_round_trip_to_flat_values() -> None:
    settings = load_settings()
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.guard.slow_kappa = 2.0
    assert to_values(settings) == load_parameters()
    assert settings_from_values(to_values(settings)) == settings


def test_a_partial_map_leaves_the_other_groups_undeclared() -> None:
    values = {name: value for name, value in load_parameters().items()
              if name.split('.')[0] in ('machine', 'limits', 'guard')}
    settings = settings_from_values(values, 'node guard')
    assert settings.guard.slow_kappa == load_settings().guard.slow_kappa
    assert isinstance(settings.driver, Undeclared)
    with pytest.raises(ConfigError, match='driver.servo_period: the driver parameters are not declared'):
        settings.driver.servo_period
    with pytest.raises(ConfigError, match="missing key 'guard.slow_kappa'"):
        settings_from_values({k: v for k, v in values.items() if k != 'guard.slow_kappa'})


def test_changes_are_validated_and_reported() -> None:
    settings = load_settings()
    changed = with_values(settings, {'trajectory.feed_override': 0.5})
    assert changed.trajectory.feed_override == 0.5 and settings.trajectory.feed_override != 0.5
    assert changed_values(settings, changed) == {'trajectory.feed_override': 0.5}
    with pytest.raises(ConfigError, match='trajectory.feed_override'):
        with_values(settings, {'trajectory.feed_override': 3.0})
    with pytest.raises(ConfigError, match="unknown key 'trajectory.feed_overide'"):
        with_values(settings, {'trajectory.feed_overide': 0.5})
    with pytest.raises(ConfigError, match="unknown key 'guard.slow_kapa'"):
        load_settings(overrides={'guard.slow_kapa': 2.0})
