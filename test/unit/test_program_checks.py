"""The program checks of a recorded run (analysis/program_checks.py) on runs made by the real
runner and planner (test_runner's bench): a clean run passes; a feed above F, a path off the
program, a dwell cut short and an M0 not honoured each fail, naming the line."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from orthoglide_ros.analysis.checker import CheckResult
from orthoglide_ros.analysis.program_checks import program_checks
from orthoglide_ros.analysis.run_data import RunData, Stream
from orthoglide_ros.bag.cdr import StatusMsg
from orthoglide_ros.program.runner import JobState
from test_planner import LOADED, MACHINE, SETTINGS
from test_runner import GUARD, Bench

PROGRAM = ('G21 G90\nG0 X-10 Y-10 Z5\nG1 Z0 F600\nX10 F1200\nG4 P0.4\nG2 X10 Y10 I0 J10\n'
           'M0\nG1 X-10\nG0 Z5\nM2\n')


def recorded(bench: Bench, job, statuses: list[tuple[int, dict[str, str]]]) -> RunData:
    """The bench's run as a checker sees a bag of it: the reference stream, program_status
    and the job record (times on the sample grid, ns)."""
    indices, p, v, a = bench.arrays()
    period = SETTINGS.period_ns
    times = indices * period
    stream = Stream(times, p, v, a, times[:1], times[:1], times[:1], times[-1:], np.zeros(0, np.int64))
    settings = job.settings
    run = RunData('synthetic', False, '', int(times[0]) - 10**9, 60.0, MACHINE, GUARD, LOADED,
                  'synthetic')
    run.streams['cartesian_reference'] = stream
    run.statuses = [(index * period, 'program_status', StatusMsg(0, '/trajectory/program', '', '',
                                                                 values)) for index, values in statuses]
    run.programs = [{'name': job.name, 'text': job.program.text,
                     'origin': json.dumps(job.origin.tolist()),
                     'work_offsets': json.dumps(settings.work_offsets.tolist()),
                     'g28_position': json.dumps(settings.g28_position.tolist()),
                     'path_tolerance': repr(settings.path_tolerance), 'from_line': '0'}]
    return run


def clean_run() -> tuple[Bench, RunData]:
    bench = Bench()
    job = bench.runner.load('part.ngc', PROGRAM, bench.position)
    bench.runner.start(bench.position, bench.now, bench.at)
    statuses = [(bench.now, {'state': 'running', 'line': '0'})]
    bench.run_until(JobState.STOPPED)
    statuses.append((bench.now, {'state': 'stopped', 'line': '7', 'reason': 'M0'}))
    bench.settle(1.0)
    statuses.append((bench.now, {'state': 'running', 'line': '7'}))
    bench.runner.resume(bench.now, bench.at)
    bench.run_until(JobState.DONE)
    statuses.append((bench.now, {'state': 'done', 'line': '10'}))
    return bench, recorded(bench, job, statuses)


@pytest.fixture(scope='module')
def clean() -> tuple[Bench, RunData]:
    return clean_run()


def by_name(results: list[CheckResult]) -> dict[str, CheckResult]:
    return {result.name.split(': ')[1]: result for result in results}


def test_a_clean_program_run_passes_and_reaches_the_feed(clean) -> None:
    _, run = clean
    results = by_name(program_checks(run))
    assert set(results) == {'commanded path', 'measured path', 'programmed feed', 'dwell', 'M0/M1'}
    for name in ('commanded path', 'programmed feed', 'dwell', 'M0/M1'):
        assert results[name].passed is True, results[name]
    assert results['measured path'].passed is None      # no joint_states in this run
    assert results['programmed feed'].value == pytest.approx(100.0, abs=0.1)
    assert results['commanded path'].value <= 0.1


def test_a_feed_above_f_fails_and_names_the_line(clean) -> None:
    _, run = clean
    slower = replace(run, programs=[dict(run.programs[0], text=PROGRAM.replace('F1200', 'F1000'))])
    feed = by_name(program_checks(slower))['programmed feed']
    assert feed.passed is False and feed.value == pytest.approx(120.0, abs=0.5)
    assert 'part.ngc:4 (X10 F1000)' in feed.detail or 'part.ngc:6' in feed.detail, feed.detail


def test_a_path_off_the_program_fails(clean) -> None:
    _, run = clean
    moved = replace(run, programs=[dict(run.programs[0], text=PROGRAM.replace('X10 F1200', 'X10.3 F1200'))])
    path = by_name(program_checks(moved))['commanded path']
    assert path.passed is False and path.value > 0.1
    assert 'part.ngc:' in path.detail


def test_a_dwell_cut_short_and_an_m0_not_honoured_fail(clean) -> None:
    bench, run = clean
    longer = replace(run, programs=[dict(run.programs[0], text=PROGRAM.replace('G4 P0.4', 'G4 P0.9'))])
    dwell = by_name(program_checks(longer))['dwell']
    assert dwell.passed is False and 'part.ngc:5' in dwell.detail
    never_stopped = replace(run, statuses=[s for s in run.statuses if s[2].values['state'] != 'stopped'])
    stops = by_name(program_checks(never_stopped))['M0/M1']
    assert stops.passed is False and 'part.ngc:7: no stop' in stops.detail
