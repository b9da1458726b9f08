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


LAUNCHERS = [[ORTHOGLIDE], [sys.executable, '-m', 'orthoglide_ros.cli']]


@pytest.mark.parametrize('index, text', list(enumerate(['-1e-3', '-.5e-2', '-1E-2', '-0.01', '-1.e-2', '-2E+0'])))
def test_negative_numbers_in_any_notation_are_values(index: int, text: str) -> None:
    """Each notation float() reads is a value, in each position of ik and analyze (console
    script and ``python -m``), not taken for an unknown option."""
    launcher, command, position = LAUNCHERS[index % 2], ('ik', 'analyze')[index // 3], index % 3
    coordinates = ['0', '0', '0']
    coordinates[position] = text
    result = subprocess.run([*launcher, command, *coordinates, '--json'], capture_output=True,
                            text=True, timeout=60)
    if float(text) < -1.0:      # -2 m is out of reach: refused by the kinematics, not argparse
        assert_bad_input(result, 'out of reach')
        return
    assert result.returncode == 0, (text, result.stderr)
    data = json.loads(result.stdout)
    expected = [0.0, 0.0, 0.0]
    expected[position] = float(text)
    rho = inverse_kinematics(expected, L).tolist()
    assert data['rho'] == pytest.approx(rho, abs=1e-12)
    if command == 'analyze':
        assert data['p'] == expected


@pytest.mark.parametrize('args, reason', [
    (('fk', '-1E+2', '0.3', '0.3'), 'positive'),
    (('fk', '0.3', '-1e-3', '0.3'), 'positive'),
    (('fk', '0.3', '0.3', '-.5'), 'positive'),
    (('ik', '-inf', '0', '0'), 'not a finite number'),
    (('analyze', '0', '-Infinity', '0'), 'not a finite number'),
    (('ik', '0', '0', '-nan'), 'not a finite number'),
    (('workspace', '--L', '-1e-3'), 'machine.leg_length'),
    (('replay', 'bags/demo.mcap', '--rate', '-1e-3'), 'positive'),
])
def test_negative_numbers_reach_their_check(args: tuple[str, ...], reason: str) -> None:
    assert_bad_input(run(*args), reason)


def test_ik_of_the_brief_example() -> None:
    """``orthoglide ik -1e-3 0 0`` as typed: the point 1 mm along -x."""
    result = run('ik', '-1e-3', '0', '0')
    assert result.returncode == 0, result.stderr
    assert [float(v) for v in result.stdout.split()] == pytest.approx(
        inverse_kinematics([-1e-3, 0, 0], L).tolist(), abs=1e-9)


def test_fk_outside_the_stroke_warns() -> None:
    """Actuator positions outside [actuator_min, actuator_max]: the point, and a warning."""
    workspace = run_json('workspace')
    stroke = [workspace['actuator_min'], workspace['actuator_max']]
    data = run_json('fk', '0.01', '0.01', '0.01')
    assert data['in_stroke'] is False and data['stroke'] == stroke
    assert 'rho_1 = 10.000 mm' in data['warning'] and 'stroke' in data['warning']
    text = run('fk', '0.01', '0.01', '0.01')
    assert text.returncode == 0 and len(text.stdout.split()) == 3
    assert text.stderr.count('\n') == 1 and 'orthoglide fk: warning: rho_1 = 10.000 mm, rho_2' in text.stderr
    inside = run_json('fk', '0.36', '0.31', '0.31')
    assert inside['in_stroke'] is True and inside['warning'] == ''
    assert run('fk', '0.36', '0.31', '0.31').stderr == ''
    edge = run_json('ik', repr(workspace['cube_max']), '0', '0')['rho']   # rho_1 = actuator_max
    assert edge[0] == stroke[1] and run_json('fk', *map(repr, edge))['in_stroke'] is True
    only_one = run_json('fk', repr(stroke[1] + 1e-6), '0.31', '0.31')
    assert only_one['in_stroke'] is False and 'rho_2' not in only_one['warning']


def test_ik_says_when_its_result_leaves_the_stroke() -> None:
    data = run_json('ik', '0.2', '0', '0')     # outside the cube: rho_1 = 0.2 + L
    assert data['in_stroke'] is False and data['warning'].startswith('rho_1 = 510.250 mm outside')
    assert run_json('ik', '0', '0', '0')['in_stroke'] is True


@pytest.mark.parametrize('command', [(), ('ik',), ('fk',), ('analyze',), ('workspace',), ('bag',),
                                     ('bag', 'recover'), ('replay',)])
def test_help_everywhere(command: tuple[str, ...]) -> None:
    result = run(*command, '--help')
    assert result.returncode == 0 and 'usage: orthoglide' in result.stdout
