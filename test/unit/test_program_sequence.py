"""How a Program is cut into planner calls: runs, caps, tolerances, stops, chords."""
from __future__ import annotations

import numpy as np
import pytest

from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.sequence import PathRun, SequenceSettings, sequence
from orthoglide_ros.program.settings import InterpreterSettings
from orthoglide_ros.program.toolpath import ArcMove, Dwell, ProgramStop

LOADED = load_settings()
PROGRAM_SETTINGS = InterpreterSettings.from_settings(LOADED)
SETTINGS = SequenceSettings.from_settings(LOADED)


def commands(text: str, settings: SequenceSettings = SETTINGS):
    return sequence(interpret(text, 't.ngc', PROGRAM_SETTINGS), settings)


def kinds(result) -> list[str]:
    return [('rapid' if c.rapid else 'feed') if isinstance(c, PathRun) else type(c).__name__
            for c in result]


def test_feed_moves_blend_into_one_run_with_their_caps_and_lines() -> None:
    result = commands('G0 X1\nY1\nG1 X2 F600\nG3 X3 Y2 R1 F300\nG1 Y5 F1200\nG0 Z5\n')
    assert kinds(result) == ['rapid', 'feed', 'rapid']
    rapid, feed, _ = result
    assert len(rapid.points) == 2 and np.all(rapid.speeds == LOADED.limits.max_feed_velocity)
    lines = [source.line for source in feed.sources]
    assert lines[0] == 3 and lines[-1] == 5 and lines.count(4) > 10      # the arc's chords
    np.testing.assert_allclose(feed.speeds[np.array(lines) == 3], 0.01)
    np.testing.assert_allclose(feed.speeds[np.array(lines) == 4], 0.005)
    np.testing.assert_allclose(feed.speeds[np.array(lines) == 5], 0.02)
    np.testing.assert_allclose(feed.start, rapid.end)
    assert feed.tolerance == LOADED.program.path_tolerance and not feed.exact_stop


def test_arcs_arrive_as_chords_within_a_micrometre() -> None:
    text = 'G0 X20 Y0\nG3 X-20 Y0 I-20 J0 F600\n'
    run = commands(text)[1]
    arc = interpret(text, 't', PROGRAM_SETTINGS).motions[1]
    assert isinstance(arc, ArcMove)
    np.testing.assert_allclose(run.points, arc.points(1e-6))
    np.testing.assert_allclose(run.end, arc.end)


def test_exact_stop_tolerance_changes_dwells_and_stops_end_runs() -> None:
    result = commands('G1 X1 F60\nX2\nG61 X3\nX4\nG64 X5\nX6\nG64 P0.01 X7\nG4 P1\nX8\nM0\nX9\nM1\n'
                      'X10\n')
    assert kinds(result) == ['feed', 'feed', 'feed', 'feed', 'feed', 'Dwell', 'feed',
                             'ProgramStop', 'feed', 'ProgramStop', 'feed']
    assert [len(c.points) for c in result if isinstance(c, PathRun)] == [2, 1, 1, 2, 1, 1, 1, 1]
    assert result[1].exact_stop and result[2].exact_stop and not result[3].exact_stop
    assert result[4].tolerance == pytest.approx(1e-5)
    assert isinstance(result[5], Dwell) and result[5].seconds == 1
    assert isinstance(result[9], ProgramStop) and result[9].optional


def test_zero_length_moves_are_dropped_and_notices_do_not_break_runs() -> None:
    result = commands('G1 X1 F60\nX1\nM8\nS100\nX2\nG0 X2\n')
    assert kinds(result) == ['feed']
    assert [source.line for source in result[0].sources] == [1, 5]


def test_long_runs_are_split_at_max_points() -> None:
    settings = SequenceSettings(SETTINGS.rapid_speed, SETTINGS.path_tolerance, max_points=3)
    text = 'G1 F60\n' + ''.join(f'X{i}\n' for i in range(1, 8))
    runs = commands(text, settings)
    assert [len(run.points) for run in runs] == [3, 3, 1]
    np.testing.assert_allclose(runs[1].start, runs[0].end)
    np.testing.assert_allclose(runs[2].end, [0.007, 0, 0])
