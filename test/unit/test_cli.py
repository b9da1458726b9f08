"""The installed ``orthoglide`` console script: outputs, --json keys and exit codes."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from orthoglide_ros.core.kinematics import inverse_kinematics

ORTHOGLIDE = str(Path(sys.executable).parent / 'orthoglide')
L = 0.31025


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([ORTHOGLIDE, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def run_json(*args: str) -> dict:
    result = run(*args, '--json')
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def assert_bad_input(result: subprocess.CompletedProcess, reason: str) -> None:
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert reason in result.stderr


def test_ik_and_fk_round_trip() -> None:
    rho = run_json('ik', '0.05', '-0.02', '0.01')['rho']
    assert rho == pytest.approx(inverse_kinematics([0.05, -0.02, 0.01], L).tolist(), abs=1e-12)
    assert run_json('fk', *map(str, rho))['p'] == pytest.approx([0.05, -0.02, 0.01], abs=1e-9)
    text = run('ik', '0', '0', '0')
    assert text.returncode == 0 and text.stdout.split() == ['0.310250000'] * 3


def test_analyze_keys() -> None:
    data = run_json('analyze', '0', '0', '0')
    assert set(data) == {'p', 'rho', 'psi', 'kappa', 'eta', 'serial_margin', 'parallel_margin',
                         'in_cube', 'psi_in_bounds'}
    assert data['kappa'] == pytest.approx(1.0) and data['in_cube'] and data['psi_in_bounds']
    outside = run_json('analyze', '0.12', '0.12', '0.12')
    assert not outside['in_cube'] and not outside['psi_in_bounds']


def test_workspace_json_and_plots(tmp_path: Path) -> None:
    data = run_json('workspace', '--plot', str(tmp_path))
    assert data['side'] == pytest.approx(0.24404, abs=1e-5)
    assert len(data['corners']) == 8
    assert data['actuator_min'] < L < data['actuator_max']
    assert data['diagonal_points']['high']['bound'] == 'psi_max'
    assert sorted(Path(p).name for p in data['plots']) == [
        'workspace_diagonal.png', 'workspace_kappa.png', 'workspace_psi_max.png',
        'workspace_psi_min.png']
    for plot in data['plots']:
        assert Path(plot).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_overrides_change_the_machine() -> None:
    assert run_json('workspace', '--psi-bounds', '0.5', '2')['side'] == pytest.approx(0.2, abs=1e-3)
    assert run_json('workspace', '--L', '0.62050')['side'] == pytest.approx(2 * 0.24404, abs=1e-4)


def test_config_file(tmp_path: Path) -> None:
    config = tmp_path / 'big.yaml'
    config.write_text('/**:\n  ros__parameters:\n    machine:\n      leg_length: 1.0\n')
    assert run_json('ik', '0', '0', '0', '--config', str(config))['rho'] == pytest.approx([1, 1, 1])
    config.write_text('/**:\n  ros__parameters:\n    machine:\n      leg_length: -1.0\n')
    assert_bad_input(run('ik', '0', '0', '0', '--config', str(config)), 'machine.leg_length')


@pytest.mark.parametrize('args, reason', [
    (('ik', '0', '0', '0.5'), 'out of reach'),
    (('ik', 'nan', '0', '0'), 'not a finite number'),
    (('ik', 'x', '0', '0'), 'not a number'),
    (('ik', '0', '0'), 'required: Z'),
    (('fk', '1', '1', '1'), 'no real solution'),
    (('fk', '-0.1', '0.3', '0.3'), 'positive'),
    (('workspace', '--psi-bounds', '3', '0.3'), 'machine.psi_m'),
    (('workspace', '--L', '0'), 'machine.leg_length'),
    (('workspace', '--config', '/nonexistent.yaml'), 'cannot read'),
    (('nosuchcommand',), 'invalid choice'),
])
def test_bad_input_exits_2_with_one_line(args: tuple[str, ...], reason: str) -> None:
    assert_bad_input(run(*args), reason)


@pytest.mark.parametrize('command', [(), ('ik',), ('fk',), ('analyze',), ('workspace',)])
def test_help_everywhere(command: tuple[str, ...]) -> None:
    result = run(*command, '--help')
    assert result.returncode == 0 and 'usage: orthoglide' in result.stdout
