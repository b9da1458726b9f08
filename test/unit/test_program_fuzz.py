"""Fuzzing the interpreter: random text and mutated CAM-style programs either interpret or raise
ProgramError with a line of the text; nothing else escapes and nothing runs unbounded: the
interpreter's output stays linear in the text (at most two motions per block, G28's), and
what the check evaluates of each motion is in closed form (an arc's turns are bounded by
arcs.MAX_TURNS). No deadline: a timed assertion would fail on a busy machine, not on slow
code."""
from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, given, settings, strategies as st

from orthoglide_ros.core.errors import ProgramError
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.settings import InterpreterSettings

SETTINGS = InterpreterSettings.from_settings(load_settings())
PROGRAMS = [path.read_text() for path in sorted((Path(__file__).parent / 'programs').iterdir())]
GCODE_ALPHABET = 'GMXYZIJKRFPNSTHO#[]()%;/.-+ 0123456789\t\nabcxyz=E'


def interpret_or_refuse(text: str) -> None:
    try:
        program = interpret(text, 'fuzz.ngc', SETTINGS)
    except ProgramError as error:
        assert error.file == 'fuzz.ngc'
        assert 0 < error.line <= text.count('\n') + 1, (error.line, text)
        assert str(error).startswith(f'fuzz.ngc:{error.line}: ') and error.reason
        return
    assert len(program.motions) <= 2 * (text.count('\n') + 1), len(program.motions)
    for motion in program.motions:       # what the check evaluates must be computable
        motion.length
        if hasattr(motion, 'bounds'):
            motion.bounds()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=400))
def test_random_text(text: str) -> None:
    interpret_or_refuse(text)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(alphabet=GCODE_ALPHABET, max_size=300))
def test_random_gcode_like_text(text: str) -> None:
    interpret_or_refuse(text)


_MUTATION = st.tuples(st.sampled_from(['delete', 'insert', 'replace', 'duplicate', 'swap']),
                      st.integers(min_value=0), st.text(alphabet=GCODE_ALPHABET, min_size=1,
                                                         max_size=6))


def mutate(text: str, mutations: list[tuple[str, int, str]]) -> str:
    for kind, where, fragment in mutations:
        if kind in ('duplicate', 'swap'):
            lines = text.splitlines()
            if len(lines) < 2:
                continue
            index = where % (len(lines) - 1)
            if kind == 'duplicate':
                lines.insert(index, lines[index])
            else:
                lines[index], lines[index + 1] = lines[index + 1], lines[index]
            text = '\n'.join(lines)
            continue
        position = where % (len(text) + 1)
        if kind == 'delete':
            text = text[:position] + text[position + len(fragment):]
        elif kind == 'insert':
            text = text[:position] + fragment + text[position:]
        else:
            text = text[:position] + fragment + text[position + len(fragment):]
    return text


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(PROGRAMS), st.lists(_MUTATION, min_size=1, max_size=8))
def test_mutated_real_programs(program: str, mutations: list) -> None:
    interpret_or_refuse(mutate(program, mutations))
