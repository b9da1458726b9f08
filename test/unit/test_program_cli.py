"""``orthoglide program check`` through the installed console script: exit codes 0, 1, 2,
the first offending line, --offset, --json and one-line refusals without a traceback."""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from test_cli import ORTHOGLIDE, assert_bad_input, run

REPOSITORY = Path(__file__).resolve().parents[2]
SHIPPED = REPOSITORY / 'programs' / 'face_and_bore.ngc'


def write(tmp_path: Path, text: str, name: str = 'part.ngc') -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_the_shipped_program_is_runnable() -> None:
    result = run('program', 'check', str(SHIPPED), '--json')
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data['runnable'] and data['failure'] is None
    assert data['cycle_time'] > data['nominal_feed_time'] > 0
    assert data['extent_min'] == pytest.approx([-0.02, -0.015, -0.003], abs=1e-9)
    assert data['extent_max'] == pytest.approx([0.02, 0.015, 0.015], abs=1e-9)
    assert any('M6' in warning for warning in data['warnings'])
    text = run('program', 'check', str(SHIPPED))
    assert text.returncode == 0 and 'runnable' in text.stdout and 'cycle time' in text.stdout


def test_offset_moves_the_program_and_can_push_it_out(tmp_path: Path) -> None:
    path = write(tmp_path, 'G0 X0 Y0 Z0\nG1 X10 F600\n')
    moved = json.loads(run('program', 'check', path, '--offset', '0.05', '0', '0', '--json').stdout)
    assert moved['extent_max'][0] == pytest.approx(0.06)
    result = run('program', 'check', path, '--offset', '0.09', '0', '0')
    assert result.returncode == 1
    assert f'{path}:2:' in result.stdout and 'outside the workspace cube' in result.stdout
    assert 'where' in result.stdout


def test_a_machine_check_failure_exits_1_with_line_and_point(tmp_path: Path) -> None:
    path = write(tmp_path, 'G1 X10 F600\nG1 X10 Y20 F200000\nG1 X500\n')
    result = run('program', 'check', path, '--json')
    assert result.returncode == 1
    failure = json.loads(result.stdout)['failure']
    assert failure['line'] == 2 and failure['rule'] == 'feed' and 'F200000' in failure['block']


@pytest.mark.parametrize('text, reason', [
    ('G1 X1 F600\nG41 D1\n', ':2: cutter radius compensation (G41/G42) is not supported'),
    ('G0 X10\nG2 X0 Y10 I-10 J1\n', ':2: Radius to end of arc differs from radius to start'),
    ('G1 X#1\n', ':1: X word: parameters (#) are not supported'),
])
def test_a_refused_program_exits_2_with_one_line(tmp_path: Path, text: str, reason: str) -> None:
    assert_bad_input(run('program', 'check', write(tmp_path, text)), reason)


def test_unreadable_files_exit_2(tmp_path: Path) -> None:
    assert_bad_input(run('program', 'check', str(tmp_path / 'missing.ngc')), 'cannot read')
    binary = tmp_path / 'binary.ngc'
    binary.write_bytes(b'G0 X1\n\xff\xfe\x00\n')
    assert_bad_input(run('program', 'check', str(binary)), 'binary.ngc:2: not a text file')
    assert_bad_input(run('program', 'check', str(SHIPPED), '--offset', 'nan', '0', '0'),
                     'not a finite number')


def test_a_progress_bar_on_a_terminal_only(tmp_path: Path) -> None:
    """A check long enough to show the bar (over 0.5 s of planning): 20 turns of a 10 mm
    circle in 0.2 mm G1 segments at F3000, about 25 s of motion."""
    angles = np.linspace(0.0, 40.0 * np.pi, 6284)
    lines = ['G21 G90 G64 P0.01', 'G0 X10 Y0 Z0', 'G1 F3000'] + [
        f'X{10 * np.cos(t):.4f} Y{10 * np.sin(t):.4f}' for t in angles[1:]] + ['M2']
    demo = write(tmp_path, '\n'.join(lines) + '\n', 'circles.ngc')
    parent, child = os.openpty()
    try:
        result = subprocess.run([ORTHOGLIDE, 'program', 'check', demo], stdout=subprocess.PIPE,
                                stderr=child, text=True, timeout=300)
        os.close(child)
        child = -1
        shown = b''
        while True:
            try:
                data = os.read(parent, 4096)
            except OSError:       # the terminal closed: everything is read
                break
            if not data:
                break
            shown += data
    finally:
        os.close(parent)
        if child >= 0:
            os.close(child)
    assert result.returncode == 0 and 'runnable' in result.stdout
    assert b'planning [' in shown and b'100.0 %' in shown
    piped = run('program', 'check', demo)
    assert piped.returncode == 0 and piped.stderr == ''
