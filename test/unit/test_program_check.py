"""The whole-program check: every point against the guard rules (arcs by their true extrema),
feeds against the machine, extents, lengths and the planner's cycle time."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import load_settings, with_values
from orthoglide_ros.program.check import ProgramCheckSettings, check_program
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.settings import InterpreterSettings

PROGRAMS = Path(__file__).parent / 'programs'
LOADED = load_settings()
MACHINE = MachineDescription.from_settings(LOADED)
CUBE_MAX_MM = MACHINE.workspace.cube_max * 1e3


def check(text: str, loaded=LOADED, offset=None):
    machine = MachineDescription.from_settings(loaded)
    settings = InterpreterSettings.from_settings(loaded)
    if offset is not None:
        settings = settings.with_offset(np.array(offset))
    program = interpret(text, 't.ngc', settings)
    return check_program(program, ProgramCheckSettings.from_settings(machine, loaded))


def test_extents_lengths_and_feeds_of_a_small_program() -> None:
    report = check('G0 X10 Y0 Z5\nG1 Z0 F600\nG3 X-10 Y0 I-10 J0\nG1 Y-5 F1200\nG0 Z5\nM2\n',
                   offset=(0.01, 0.0, -0.02))
    assert report.ok
    np.testing.assert_allclose(report.extent_min, [0.0, -0.005, -0.02], atol=1e-12)
    # The first rapid starts where the tool is (the isotropic point): extents include it.
    np.testing.assert_allclose(report.extent_max, [0.02, 0.01, 0.0], atol=1e-12)
    assert report.rapid_length == pytest.approx(math.hypot(0.02, 0.015) + 0.005)
    assert report.feed_length == pytest.approx(0.005 + math.pi * 0.01 + 0.005)
    assert report.max_feed == pytest.approx(0.02)
    assert report.nominal_feed_time == pytest.approx(0.005 / 0.01 + math.pi * 0.01 / 0.01
                                                     + 0.005 / 0.02)


def test_cycle_time_comes_from_the_planner() -> None:
    # 20 mm at 1 mm/s: the ramps at 30 m/s^2 cost microseconds; dwell 1.5 s adds, M0 adds nothing.
    report = check('G1 X20 F60\nG4 P1.5\nM0\nG1 X0\n')
    assert report.ok
    assert report.cycle_time == pytest.approx(40.0 + 1.5, abs=0.05)
    assert report.stops == 1 and report.dwell_time == 1.5
    # A fast square: the corners and the acceleration make it slower than length / F.
    square = check('G1 X20 F6000\nY20\nX0\nY0\n')
    assert square.cycle_time > square.nominal_feed_time


def test_an_arc_bulging_out_of_the_cube_between_samples_is_caught() -> None:
    # Radius 15 mm centred so that only the arc's extremum passes the cube by 4 um; the end
    # points and every point of a 1 mm sampling but the extremum lie inside.
    for excess, ok in ((0.004, False), (-0.004, True)):
        centre = CUBE_MAX_MM + excess - 15.0
        report = check(f'G0 X{centre:.6f} Y-15\nG3 X{centre:.6f} Y15 I0 J15 F600\nG0 X0 Y0\n')
        assert report.ok is ok, excess
        if not ok:
            assert report.failure.source.line == 2 and report.failure.rule == 'workspace'
            assert report.failure.point[0] == pytest.approx((CUBE_MAX_MM + excess) * 1e-3, abs=1e-9)


def test_the_first_offending_line_is_reported() -> None:
    report = check(f'G1 X10 F600\nG1 X{CUBE_MAX_MM + 5:.3f}\nG1 X{CUBE_MAX_MM + 50:.3f}\n')
    assert not report.ok and report.failure.source.line == 2
    assert 'outside the workspace cube' in report.failure.reason
    assert report.cycle_time is None
    assert report.extent_max[0] == pytest.approx((CUBE_MAX_MM + 50) * 1e-3, abs=1e-6)


def test_psi_and_kappa_bounds_are_the_guards() -> None:
    # With a stricter kappa ceiling a corner of the cube fails by the kappa rule.
    strict = with_values(LOADED, {'guard.halt_kappa': 3.0, 'guard.slow_kappa': 2.0})
    corner = MACHINE.workspace.cube_min * 1e3 + 1.0
    text = f'G0 X0 Y0 Z0\nG1 X{corner:.3f} Y{corner:.3f} Z{corner:.3f} F600\n'
    assert check(text).ok
    report = check(text, strict)
    assert not report.ok and report.failure.rule == 'kappa' and report.failure.source.line == 2


def test_a_feed_above_the_machine_fails_on_its_line() -> None:
    report = check('G1 X1 F600\nG1 X2 F200000\n')
    assert not report.ok and report.failure.rule == 'feed' and report.failure.source.line == 2
    assert 'limits.max_feed_velocity' in report.failure.reason


def test_every_sample_program_is_runnable_and_warns_about_ignored_words() -> None:
    for path in sorted(PROGRAMS.iterdir()):
        report = check(path.read_text())
        assert report.ok, (path.name, report.failure)
        assert report.cycle_time >= report.nominal_feed_time + report.dwell_time - 1e-3
    fusion = check((PROGRAMS / 'fusion_contour.ngc').read_text())
    assert any('M6' in warning for warning in fusion.warnings)
    np.testing.assert_allclose(fusion.extent_min, [0.0, 0.0, -0.001], atol=1e-12)
    np.testing.assert_allclose(fusion.extent_max, [0.03, 0.03, 0.015], atol=1e-12)


def test_a_run_the_planner_refuses_fails_at_its_first_line() -> None:
    machine = MACHINE
    settings = ProgramCheckSettings.from_settings(machine, LOADED)
    settings = replace(settings, planner=replace(settings.planner, max_path_segments=2))
    program = interpret('G0 X1\nG1 X2 F600\nX3\nX4\n', 't.ngc',
                        InterpreterSettings.from_settings(LOADED))
    report = check_program(program, settings)
    assert not report.ok and report.failure.rule == 'planner'
    assert report.failure.source.line == 2 and 'max_path_segments' in report.failure.reason
    assert report.cycle_time is None
