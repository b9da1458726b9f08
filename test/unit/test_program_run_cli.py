"""`orthoglide program run` refuses unreadable and invalid programs before it touches a suite
(exit 2, one line naming file:line, no traceback)."""
from __future__ import annotations

from pathlib import Path

import pytest

from orthoglide_ros.cli import main


@pytest.mark.parametrize('text, expected', [
    (None, 'missing.ngc:0: cannot read'),
    ('G21\nG1 X1 F100\nG1 X2 #1\n', 'bad.ngc:3: '),
])
def test_a_bad_program_exits_2_before_any_motion(tmp_path: Path, capsys, text: str | None,
                                                 expected: str) -> None:
    name = 'missing.ngc' if text is None else 'bad.ngc'
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    assert main(['program', 'run', str(path)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and expected in error[0] and 'Traceback' not in error[0], error
