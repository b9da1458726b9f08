"""The RS-274 interpreter: modes, modal lines, units, offsets, notices and refusals with their line."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from orthoglide_ros.core.errors import ProgramError
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.settings import InterpreterSettings
from orthoglide_ros.program.toolpath import ArcMove, Dwell, LinearMove, Notice, ProgramStop

PROGRAMS = Path(__file__).parent / 'programs'
SETTINGS = InterpreterSettings.from_settings(load_settings())


def run(text: str, settings: InterpreterSettings = SETTINGS, **options):
    return interpret(text, 'test.ngc', settings, **options)


def motions(text: str, **options):
    return run(text, **options).motions


def mm(*values: float) -> np.ndarray:
    return np.array(values) * 1e-3


def refused(text: str) -> ProgramError:
    with pytest.raises(ProgramError) as caught:
        run(text)
    return caught.value


# --- modes and modal continuation ---------------------------------------------------------
def test_modal_lines_continue_the_motion_mode() -> None:
    steps = motions('G1 X1 F600\nX2 Y3\nZ4\nG0 X0\nY1\nG3 X-1 Y0 I0 J-1 F300\nX0 Y-1 I1 J0\n')
    kinds = [(type(step).__name__, step.rapid) for step in steps]
    assert kinds == [('LinearMove', False)] * 3 + [('LinearMove', True)] * 2 + [('ArcMove', False)] * 2
    np.testing.assert_allclose(steps[1].end, mm(2, 3, 0))
    np.testing.assert_allclose(steps[2].end, mm(2, 3, 4))
    np.testing.assert_allclose(steps[6].end, mm(0, -1, 4))
    assert steps[0].feed == pytest.approx(0.01) and steps[6].feed == pytest.approx(0.005)


def test_start_up_modes_are_g21_g17_g90_g91_1_g94() -> None:
    # No unit, plane or distance word: mm, XY plane, absolute, incremental centres.
    arc = motions('G0 X10 Y0\nG3 X0 Y10 I-10 J0 F60\n')[1]
    assert isinstance(arc, ArcMove)
    np.testing.assert_allclose(arc.center, mm(0, 0, 0), atol=1e-15)
    np.testing.assert_allclose(arc.normal, [0, 0, 1])
    assert arc.sweep == pytest.approx(math.pi / 2)
    assert arc.feed == pytest.approx(0.001)


def test_incremental_and_absolute_distance_modes() -> None:
    steps = motions('G0 X1 Y1\nG91 G0 X1 Y-2 Z3\nX1\nG90 X0\n')
    np.testing.assert_allclose([step.end for step in steps],
                               [mm(1, 1, 0), mm(2, -1, 3), mm(3, -1, 3), mm(0, -1, 3)])


def test_inch_file_and_feed_units() -> None:
    steps = motions('G20 G0 X1\nG1 Y1 F10\n')
    np.testing.assert_allclose(steps[0].end, [0.0254, 0, 0])
    np.testing.assert_allclose(steps[1].end, [0.0254, 0.0254, 0])
    assert steps[1].feed == pytest.approx(10 * 0.0254 / 60)


def test_units_change_keeps_the_physical_feed_as_linuxcnc() -> None:
    # F600 mm/min set under G21; G20 later converts it (LinuxCNC): still 10 mm/s.
    steps = motions('G21 G1 X1 F600\nG20\nG1 X1\n')
    assert steps[1].feed == pytest.approx(0.01)
    # In one block F is read before G20 (order of execution): F10 is 10 mm/min.
    assert motions('G21\nG20 F10 G1 X1\n')[0].feed == pytest.approx(0.01 / 60)


def test_work_offsets_g53_and_the_offset_of_the_check() -> None:
    settings = SETTINGS.with_offset(mm(10, 20, 30))
    offsets = settings.work_offsets.copy()
    offsets[1] = mm(-5, 0, 0)
    settings = InterpreterSettings(offsets, SETTINGS.g28_position, SETTINGS.path_tolerance)
    steps = run('G0 X1 Y1 Z1\nG55 X1\nG53 G0 X2 Y2\nX3\nG54 G1 X0 F100\n', settings).motions
    np.testing.assert_allclose([step.end for step in steps], [
        mm(11, 21, 31), mm(-4, 21, 31), mm(2, 2, 31), mm(-2, 2, 31), mm(10, 2, 31)])


def test_g28_goes_through_the_intermediate_point_to_the_configured_position() -> None:
    home = mm(0, 0, 40)
    settings = InterpreterSettings(SETTINGS.work_offsets, home, SETTINGS.path_tolerance)
    steps = run('G0 X10 Y10 Z5\nG28 G91 Z2\nG90 G0 X1\nG28\n', settings).motions
    np.testing.assert_allclose([step.end for step in steps], [
        mm(10, 10, 5), mm(10, 10, 7), mm(10, 10, 40), mm(1, 10, 40), mm(0, 0, 40)])
    assert all(step.rapid for step in steps)


def test_dwell_stops_path_control_and_program_end() -> None:
    program = run('G1 X1 F60\nG4 P0.5\nM0\nM1\nG61 X2\nG64 P0.02 X3\nG64 X4\nM30\nG0 X100\n')
    steps = [step for step in program.steps]
    assert isinstance(steps[1], Dwell) and steps[1].seconds == 0.5
    assert isinstance(steps[2], ProgramStop) and not steps[2].optional
    assert isinstance(steps[3], ProgramStop) and steps[3].optional
    moves = program.motions
    assert moves[1].blending.exact_stop and moves[2].blending.tolerance == pytest.approx(2e-5)
    assert not moves[3].blending.exact_stop and moves[3].blending.tolerance is None
    assert program.end.line == 8 and len(moves) == 4    # nothing after the first M30


def test_comments_n_words_percent_and_block_delete() -> None:
    text = '%\nN10 G1 (move) X1 F60 ; comment\n/N20 X50\nN30 g1 x 2 y 0 . 5\n%\n'
    steps = motions(text)
    np.testing.assert_allclose([step.end for step in steps], [mm(1, 0, 0), mm(2, 0.5, 0)])
    with_switch_off = motions(text, block_delete=False)
    assert len(with_switch_off) == 3 and with_switch_off[1].source.line == 3


def test_notices_for_spindle_coolant_tool_and_preamble_codes() -> None:
    program = run('G17 G21 G90 G94 G54 G40 G49 G80\nT1 M6\nS12000 M3\nM8\nG43 H1\nM9 M5\n')
    messages = [step.message for step in program.steps if isinstance(step, Notice)]
    for word in ('G40', 'G49', 'G80', 'T1', 'M6', 'S12000', 'M3', 'M8', 'G43', 'M9', 'M5'):
        assert any(word in message for message in messages), word
    assert not program.motions


def test_inverse_time_feed_g93() -> None:
    steps = motions('G93 G1 X6 F10\nG94 G1 X0 F60\n')     # 6 mm in 1/10 min
    assert steps[0].feed == pytest.approx(0.006 / 6.0)
    assert steps[1].feed == pytest.approx(0.001)
    assert 'F word missing with inverse time G1 move' in str(refused('G93 G1 X1 F10\nX2\n'))


def test_the_sample_programs_interpret() -> None:
    for path in sorted(PROGRAMS.iterdir()):
        program = interpret(path.read_text(), path.name, SETTINGS)
        assert program.motions, path.name
    fusion = interpret((PROGRAMS / 'fusion_contour.ngc').read_text(), 'f', SETTINGS)
    assert fusion.end.line == 27 and fusion.motions[-1].rapid      # the G28 to the home point
    inch = interpret((PROGRAMS / 'cambam_inch.nc').read_text(), 'c', SETTINGS)
    arcs = [motion for motion in inch.motions if isinstance(motion, ArcMove)]
    assert len(arcs) == 5 and all(arc.radius == pytest.approx(0.25 * 0.0254) for arc in arcs)
    assert arcs[0].blending.tolerance == pytest.approx(0.0005 * 0.0254)


# --- refusals: file:line: reason ---------------------------------------------------------
@pytest.mark.parametrize('text, line, reason', [
    ('G1 X1 F60\nG2 X3 Y0\n', 2, 'R, I and J words all missing for arc'),
    ('G0 X10\nG2 X0 Y10 I-10 J0.6 F60\n', 2, 'Radius to end of arc differs from radius to start'),
    ('G2 X10 Y0 R4 F60\n', 1, 'Arc radius too small to reach end point'),
    ('G2 X0 Y0 R4 F60\n', 1, 'Current point same as end point of arc'),
    ('G2 X1 Y0 R1 I1 F60\n', 1, 'Mixed radius-ijk format for arc'),
    ('G17 G2 X1 I1 K1 F60\n', 1, 'K word given for arc in XY plane'),
    ('G41 D1\n', 1, 'cutter radius compensation (G41/G42) is not supported'),
    ('G42\n', 1, 'cutter radius compensation'),
    ('G1 X#1 F60\n', 1, 'parameters'),
    ('#1 = 5\n', 1, 'parameters (#) are not supported'),
    ('G1 X[1+2] F60\n', 1, 'expressions ([ ]) are not supported'),
    ('O100 sub\n', 1, 'O-words'),
    ('G1 X1 E5 F60\n', 1, 'Unknown word starting with E'),
    ('G1 A5 F60\n', 1, 'no A axis'),
    ('G1 X1 X2 F60\n', 1, 'Multiple X words on one line'),
    ('G0 G1 X1\n', 1, 'Two G codes used from same modal group: G0 and G1'),
    ('G20 G21\n', 1, 'Two G codes used from same modal group'),
    ('M3 M5\n', 1, 'Two M codes used from same modal group'),
    ('G0 X1\nG1 X2\n', 2, 'Cannot do G1 with zero feed rate'),
    ('G3 X1 Y1 R1\n', 1, 'Cannot make arc with zero feed rate'),
    ('X1\n', 1, 'Cannot use axis values without a g code that uses them'),
    ('G1 X1 F60\nG80\nX2\n', 3, 'Cannot use axis values without a g code that uses them'),
    ('G1 X1e400 F60\n', 1, 'Unknown word starting with E'),
    ('G1 X10000000 F60\n', 1, 'too large'),
    ('G1 X1 F-60\n', 1, 'Negative F word used'),
    ('G4\n', 1, 'Dwell time missing with G4'),
    ('G81 X1 Y1 Z-1 R1\n', 1, 'canned cycles (G81) are not supported'),
    ('G12 X1\n', 1, 'Unknown g code used: G12'),
    ('M98\n', 1, 'Unknown m code used: M98'),
    ('G1 X1 F60\nG1 X2 (unclosed\n', 2, 'Unclosed comment found'),
    ('G1 X1 F60 (a (b) c)\n', 1, 'Nested comment found'),
    ('G1 X1 I1 F60\n', 1, 'I word with no G2 or G3 to use it'),
    ('G0 X1 P2\n', 1, 'P word with no G4, G64, G2 or G3 to use it'),
    ('G91 G53 G0 X1\n', 1, 'Cannot use G53 incremental'),
    ('G53 G2 X1 Y1 R1 F60\n', 1, 'Must use G0 or G1 with G53'),
    ('G28 G1 X1 F60\n', 1, 'Cannot use two g codes that both use axis values'),
    ('G1 X. F60\n', 1, 'Bad number format'),
    ('G1 X1 F60 @\n', 1, 'Bad character used'),
    ('G1.5 X1\n', 1, 'Unknown g code used: G1.5'),
    ('G90.1 G2 X1 Y0 I0.5 F60\n', 1, 'J word missing in absolute center arc'),
    ('G2 X1 Y0 I0.5 P0.5 F60\n', 1, 'whole number of turns'),
    ('G1 X1 F60 ' + 'Y1 ' * 100 + '\n', 1, 'Command too long'),
])
def test_refusals_name_the_line_and_the_reason(text: str, line: int, reason: str) -> None:
    error = refused(text)
    assert error.line == line and error.file == 'test.ngc'
    assert reason in error.reason, error.reason
    assert str(error).startswith(f'test.ngc:{line}: ')


def test_radius_tolerance_is_grbl_and_linuxcnc_rule() -> None:
    # r = 10 mm: 0.1 % is 0.01 mm; a 0.009 mm difference passes, 0.011 mm fails.
    assert motions('G0 X10\nG3 X-10.009 Y0 I-10 J0 F60\n')[1].end_radius == pytest.approx(10.009e-3)
    assert 'differs' in refused('G0 X10\nG3 X-10.011 Y0 I-10 J0 F60\n').reason
    # r = 1 mm: below 0.005 mm always passes (0.1 % would be 0.001 mm).
    motions('G0 X1\nG3 X-1.004 Y0 I-1 J0 F60\n')
    # r = 1000 mm: 0.5 mm is the absolute ceiling even though 0.1 % would allow 1 mm.
    assert 'differs' in refused('G0 X1000\nG3 X-1000.6 Y0 I-1000 J0 F60\n').reason
