"""The machine description: the shipped file, the schema, and every kind of invalid value."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from orthoglide_ros.core import params
from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_parameters, read_parameter_file
from orthoglide_ros.core.paths import default_config_path

SHIPPED = default_config_path()


def write_config(tmp_path: Path, body: str) -> Path:
    path = tmp_path / 'machine.yaml'
    path.write_text('/**:\n  ros__parameters:\n' + body)
    return path


def test_the_shipped_file_matches_the_schema_exactly() -> None:
    values = read_parameter_file(SHIPPED)
    assert set(values) == set(params.SPECS)
    params.validate_values(values)


def test_every_spec_has_a_description_and_a_unique_dotted_name() -> None:
    assert len(params.SPECS) == len(params.ALL)
    for spec in params.ALL:
        assert spec.description and spec.describe().startswith(spec.description)
        assert '.' in spec.name and '' not in spec.name.split('.')


def test_defaults() -> None:
    machine = load_machine()
    assert machine.leg_length == pytest.approx(0.31025)
    assert (machine.psi_min, machine.psi_max) == pytest.approx((1 / 3, 3.0))
    assert machine.frame_id == 'orthoglide_base'
    assert np.all(machine.max_actuator_velocity > 0)
    assert machine.workspace.side == pytest.approx(0.24404, abs=1e-5)


def test_a_partial_user_file_overrides_only_its_keys(tmp_path: Path) -> None:
    path = write_config(tmp_path, '    machine:\n      leg_length: 0.5\n')
    machine = load_machine(path)
    assert machine.leg_length == 0.5
    assert machine.psi_max == 3.0


@pytest.mark.parametrize('body, key', [
    ('    machine:\n      leg_length: 0.0\n', 'machine.leg_length'),
    ('    machine:\n      leg_length: -0.3\n', 'machine.leg_length'),
    ('    machine:\n      leg_length: .nan\n', 'machine.leg_length'),
    ('    machine:\n      leg_length: "long"\n', 'machine.leg_length'),
    ('    machine:\n      psi_min: 2.0\n      psi_max: 0.5\n', 'machine.psi_m'),
    ('    limits:\n      max_actuator_velocity: [1.0, 0.0, 1.0]\n', 'limits.max_actuator_velocity'),
    ('    limits:\n      max_actuator_jerk: [1.0, 1.0]\n', 'limits.max_actuator_jerk'),
    ('    limits:\n      max_feed_velocity: -1.0\n', 'limits.max_feed_velocity'),
    ('    limits:\n      max_feed_acceleration: .inf\n', 'limits.max_feed_acceleration'),
    ('    machine:\n      leg_lenght: 0.3\n', 'machine.leg_lenght'),
    ('    guard:\n      slow_kappa: 0.5\n', 'guard.slow_kappa'),
])
def test_invalid_values_are_rejected_naming_the_key(tmp_path: Path, body: str, key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace('.', r'\.')):
        load_machine(write_config(tmp_path, body))


def test_psi_bounds_must_bracket_the_isotropic_point() -> None:
    with pytest.raises(ConfigError, match='psi'):
        load_machine(overrides={'machine.psi_min': 1.0, 'machine.psi_max': 3.0})


@pytest.mark.parametrize('text, message', [
    ('machine: [unclosed', 'not valid YAML'),
    ('- a list\n', 'expected a ROS parameter file'),
    ('other_node:\n  ros__parameters:\n    x: 1\n', 'no /\\*\\* section'),
    ('/**:\n  parameters: {}\n', 'no ros__parameters'),
])
def test_malformed_files_are_rejected(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_parameters(path)


def test_a_missing_file_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='cannot read'):
        load_parameters(tmp_path / 'absent.yaml')


def test_the_installed_package_is_in_the_venv_ament_index(tmp_path: Path) -> None:
    """Under pip, ament_index_python finds share/orthoglide_ros with nothing sourced."""
    env = {k: v for k, v in os.environ.items() if k != 'AMENT_PREFIX_PATH'}
    script = ('from orthoglide_ros.core.paths import ensure_ament_prefix_path, default_config_path\n'
              'ensure_ament_prefix_path()\n'
              'from ament_index_python.packages import get_package_share_directory\n'
              'print(get_package_share_directory("orthoglide_ros"))\n'
              'print(default_config_path())\n')
    # Run outside the clone, so that the installed package (not the source tree) is imported.
    result = subprocess.run([sys.executable, '-c', script], cwd=tmp_path, env=env,
                            capture_output=True, text=True, check=True)
    share, config = result.stdout.split()
    assert Path(share) == Path(sys.prefix) / 'share' / 'orthoglide_ros'
    assert Path(config).is_file() and Path(config).parent.parent == Path(share)
    assert (Path(share) / 'package.xml').is_file()
    assert yaml.safe_load(Path(config).read_text()) == yaml.safe_load(SHIPPED.read_text())
