"""The job runner, pure: a program through the real planner on a simulated clock.

Every sample within the actuator limits and the programmed feed of the move it is on; dwell at
rest for its time; M0/M1 stop at rest until resume; feed hold, abort, single block, run from
line; a refused program moves nothing; the run takes the check's cycle-time estimate.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from orthoglide_ros.core.errors import JobError
from orthoglide_ros.motion.planner import Planner
from orthoglide_ros.program.runner import JobState, Runner, RunnerSettings
from orthoglide_ros.program.toolpath import Program
from orthoglide_ros.safety.rules import GuardLimits
from support.programs import feed_ratios
from support.reference import ReferenceStream
from test_planner import LOADED, MACHINE, SETTINGS, assert_continuous, assert_limits

GUARD = GuardLimits.from_settings(MACHINE, LOADED.guard)
TICK = 10            # samples per node tick (10 ms)
DELAY = 200          # samples: replan delay
LEAD = 260           # samples produced ahead of the clock
START = 10_000

PROGRAM = """%
(runner test: modal lines, an arc, a dwell, M0, M1)
G21 G90 G17 G94
G0 X-20 Y-20 Z5
G1 Z-5 F600
X20 F1200
G3 X20 Y20 I0 J20
G4 P0.3
M0
G1 X-20 Y20 F3000
M1
G0 Z5
M2
%
"""


class Bench:
    """A planner and a runner on a simulated clock, as the trajectory node drives them."""

    def __init__(self, feed_override: float = 1.0, rapid_override: float = 1.0) -> None:
        self.planner = Planner(MACHINE, GUARD, replace(SETTINGS, feed_override=feed_override,
                                                       rapid_override=rapid_override))
        self.planner.reset(np.zeros(3))
        self.runner = Runner(self.planner, RunnerSettings.from_settings(MACHINE, LOADED))
        self.stream = ReferenceStream(SETTINGS.period_ns)
        self.now = START
        self.lines: list[int] = []
        self.states: list[tuple[int, JobState]] = []

    @property
    def at(self) -> int:
        return self.now + DELAY

    @property
    def position(self) -> np.ndarray:
        return self.planner.rest_position

    def step(self) -> None:
        self.runner.tick(self.now, self.at)
        while self.planner.next_index <= self.now + LEAD:
            chunk = self.planner.sample(max(TICK, self.now + LEAD - self.planner.next_index + 1))
            if chunk is None:
                break
            self.stream.add(chunk)
        status = self.runner.status(self.now)
        self.lines.append(status.line)
        if not self.states or self.states[-1][1] != status.state:
            self.states.append((self.now, status.state))
        self.now += TICK
        self.planner.advance(self.now)

    def run_until(self, *states: JobState, seconds: float = 60.0) -> None:
        for _ in range(int(seconds * 1000 / TICK)):
            self.step()
            if self.runner.state in states:
                return
        raise AssertionError(f'still {self.runner.state} after {seconds} s')

    def settle(self, seconds: float = 1.0) -> None:
        for _ in range(int(seconds * 1000 / TICK)):
            self.step()

    def arrays(self):
        return self.stream.arrays()


def assert_feeds_kept(bench: Bench, program: Program, override: float = 1.0) -> float:
    """Every sample's speed within F x override of the move it is closest to (feed moves;
    rapids within the machine's feed limit); returns the highest ratio on feed moves."""
    _, p, v, a = bench.arrays()
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    ratio, feed = feed_ratios(p, v, program, MACHINE, override)
    assert np.max(ratio) <= 1.0 + 1e-9, f'{np.max(ratio):.6f} of the feed at sample {np.argmax(ratio)}'
    return float(np.max(ratio[feed]))


def test_a_program_runs_with_its_feeds_dwell_and_stops() -> None:
    bench = Bench()
    job = bench.runner.load('test.ngc', PROGRAM, bench.position)
    assert bench.runner.state == JobState.LOADED
    bench.runner.start(bench.position, bench.now, bench.at)
    bench.run_until(JobState.STOPPED)
    status = bench.runner.status(bench.now)
    assert (status.line, status.reason) == (9, 'M0')
    # Stopped at rest: nothing moves until resume.
    before = len(bench.stream.buffer)
    bench.settle(1.0)
    _, p, v, _ = bench.arrays()
    assert not np.any(v[-1]) and len(bench.stream.buffer) == before
    bench.runner.resume(bench.now, bench.at)
    bench.run_until(JobState.DONE)       # M1 skipped: the optional stop is off
    assert 'M1 skipped' in bench.runner.warning
    status = bench.runner.status(bench.now)
    assert status.progress == 1.0 and status.line == 13
    ratio = assert_feeds_kept(bench, job.program)
    assert ratio > 0.99, f'the feed moves reach only {ratio:.3f} of F'
    # The lines reported only move forward.
    lines = [line for line in bench.lines if line]
    assert lines == sorted(lines) and {5, 6, 7, 8, 9, 10, 12} <= set(lines)
    _, p, v, _ = bench.arrays()
    assert np.allclose(p[-1], [-0.02, 0.02, 0.005], atol=1e-9)


def test_the_dwell_holds_at_rest_for_its_time_and_the_run_takes_the_estimate() -> None:
    program = 'G0 X-10 Y-10 Z0\nG1 X10 F1200\nG4 P0.5\nG1 Y10\nG2 X10 Y-10 I0 J-10\nM2\n'
    bench = Bench()
    job = bench.runner.load('dwell.ngc', program, bench.position)
    bench.runner.start(bench.position, bench.now, bench.at)
    bench.run_until(JobState.DONE)
    indices, p, v, a = bench.arrays()
    moving = np.linalg.norm(v, axis=1) > 0.0
    # The longest time at rest between two motions, where the program dwells (at X10 Y-10).
    rest = np.flatnonzero(~moving)
    gaps = np.diff(indices[moving])
    assert np.max(gaps) * SETTINGS.sample_period == pytest.approx(0.5, abs=0.003)
    at_dwell = indices[moving][np.argmax(gaps)]
    assert np.allclose(p[np.flatnonzero(indices == at_dwell)[0] + 1], [0.01, -0.01, 0.0], atol=1e-9)
    assert rest.size
    # From the first sample to the last at rest: the check's estimate within 1 %.
    duration = (indices[-1] - indices[0]) * SETTINGS.sample_period
    assert duration == pytest.approx(job.estimate, rel=0.01)


def test_feed_hold_resume_and_the_feed_override() -> None:
    bench = Bench(feed_override=2.0)
    job = bench.runner.load('test.ngc', PROGRAM.replace('M0', '').replace('M1', ''), bench.position)
    bench.runner.start(bench.position, bench.now, bench.at)
    bench.run_until(JobState.RUNNING)
    for _ in range(150):
        bench.step()
    bench.runner.hold(bench.at)
    assert bench.runner.state == JobState.HELD
    bench.settle(1.5)
    _, _, v, _ = bench.arrays()
    assert not np.any(v[-1])
    held = bench.runner.status(bench.now)
    bench.runner.resume(bench.now, bench.at)
    bench.run_until(JobState.DONE)
    assert held.line > 0 and held.progress < 1.0
    assert_feeds_kept(bench, job.program, override=2.0)


def test_abort_mid_program_stops_on_the_path() -> None:
    bench = Bench()
    bench.runner.load('test.ngc', PROGRAM, bench.position)
    bench.runner.start(bench.position, bench.now, bench.at)
    for _ in range(120):
        bench.step()
    bench.runner.abort(bench.at)
    assert bench.runner.state == JobState.ABORTED
    bench.settle(2.0)
    _, p, v, a = bench.arrays()
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    assert not np.any(v[-1]) and bench.planner.state == 'idle'
    with pytest.raises(JobError, match='no job'):
        bench.runner.abort(bench.at)


def test_single_block_stops_after_every_block() -> None:
    bench = Bench()
    program = 'G1 X10 F1200\nY10\nX0\nY0\nM2\n'
    bench.runner.load('blocks.ngc', program, bench.position)
    bench.runner.set_single_block(True)
    bench.runner.start(bench.position, bench.now, bench.at)
    stops = []
    for _ in range(4):
        bench.run_until(JobState.STOPPED, JobState.DONE)
        if bench.runner.state == JobState.DONE:
            break
        status = bench.runner.status(bench.now)
        stops.append((status.line, status.reason, bench.planner.rest_position.round(9).tolist()))
        bench.runner.resume(bench.now, bench.at)
    assert stops == [(1, 'single block', [0.01, 0.0, 0.0]), (2, 'single block', [0.01, 0.01, 0.0]),
                     (3, 'single block', [0.0, 0.01, 0.0]), (4, 'single block', [0.0, 0.0, 0.0])]
    bench.run_until(JobState.DONE)


def test_m1_stops_with_the_optional_stop_switch_on() -> None:
    bench = Bench()
    bench.runner.load('m1.ngc', 'G1 X10 F1200\nM1\nG1 X0\nM2\n', bench.position)
    bench.runner.set_optional_stop(True)
    bench.runner.start(bench.position, bench.now, bench.at)
    bench.run_until(JobState.STOPPED)
    assert (bench.runner.status(bench.now).line, bench.runner.reason) == (2, 'M1')


def test_run_from_a_line_retracts_crosses_and_goes_down_first() -> None:
    bench = Bench()
    program = 'G0 X-20 Y0 Z0\nG1 Z-10 F600\nG1 X20 F1200\nY20\nX-20\nG0 Z5\nM2\n'
    bench.runner.load('from.ngc', program, bench.position)
    bench.runner.start(bench.position, bench.now, bench.at, line=4)
    bench.run_until(JobState.DONE)
    _, p, v, a = bench.arrays()
    assert_limits(p, v, a)
    # Up to the safe height (5 mm, the program's highest z), across, down to X20 Y0 Z-10, then
    # line 4 (Y20) and on; never through lines 2-3.
    height = np.flatnonzero(np.isclose(p[:, 2], 0.005, rtol=0.0, atol=1e-9))
    assert height.size
    first = height[0]
    assert np.allclose(p[first], [0.0, 0.0, 0.005], atol=1e-9)
    reach = np.flatnonzero(np.all(np.isclose(p, [0.02, 0.0, -0.01], rtol=0.0, atol=1e-9), axis=1))
    assert reach.size and reach[0] > first
    assert np.all(np.abs(p[reach[0]:, 2] - (-0.01)) < 1e-9) or np.max(p[reach[0]:, 2]) <= 0.005 + 1e-9
    assert np.allclose(p[-1], [-0.02, 0.02, 0.005], atol=1e-9)
    # Between reaching the safe height and X20 Y0 the tool never goes below it until over it.
    across = p[first:reach[0]]
    over = np.linalg.norm(across[:, :2] - [0.02, 0.0], axis=1) < 1e-9
    assert np.all(across[~over, 2] >= 0.005 - 1e-9)


def test_a_refused_program_moves_nothing_and_names_the_line() -> None:
    bench = Bench()
    with pytest.raises(JobError, match=r'far\.ngc:2: '):
        bench.runner.load('far.ngc', 'G1 X10 F100\nG1 X500\nM2\n', bench.position)
    assert bench.runner.state == JobState.REFUSED
    assert bench.runner.status(bench.now).reason.startswith('far.ngc:2: ')
    with pytest.raises(JobError, match=r'bad\.ngc:1: '):
        bench.runner.load('bad.ngc', 'G1 X10 #1\n', bench.position)
    with pytest.raises(JobError, match='no program loaded'):
        bench.runner.start(bench.position, bench.now, bench.at)
    bench.settle(0.5)
    assert bench.planner.state == 'idle' and not len(bench.stream.buffer)


def test_mdi_runs_a_line_and_keeps_the_loaded_program() -> None:
    bench = Bench()
    bench.runner.load('test.ngc', PROGRAM, bench.position)
    bench.runner.mdi('G1 X5 Y5 F600', bench.position, bench.now, bench.at)
    assert bench.runner.active
    with pytest.raises(JobError, match='a job is running'):
        bench.runner.start(bench.position, bench.now, bench.at)
    bench.run_until(JobState.DONE)
    status = bench.runner.status(bench.now)
    assert (status.file, status.loaded) == ('mdi', 'test.ngc')
    assert np.allclose(bench.planner.rest_position, [0.005, 0.005, 0.0], atol=1e-9)
    # Started from elsewhere, the program is interpreted and checked again from there.
    bench.settle(0.5)
    bench.runner.start(bench.position, bench.now, bench.at)
    assert bench.runner.loaded.origin.tolist() == pytest.approx([0.005, 0.005, 0.0])


def test_a_rapid_runs_at_the_rapid_override() -> None:
    speeds = {}
    for override in (1.0, 0.25):
        bench = Bench(rapid_override=override, feed_override=0.1)
        bench.runner.load('rapid.ngc', 'G0 X-100 Y-100 Z-100\nM2\n', bench.position)
        bench.runner.start(bench.position, bench.now, bench.at)
        bench.run_until(JobState.DONE)
        _, p, v, a = bench.arrays()
        assert_limits(p, v, a)
        speeds[override] = float(np.max(np.linalg.norm(v, axis=1)))
    assert speeds[0.25] <= 0.25 * speeds[1.0] * (1 + 1e-6)
    assert speeds[0.25] >= 0.9 * 0.25 * speeds[1.0]


def test_a_machine_moved_during_a_stop_aborts_instead_of_cutting_a_straight_line() -> None:
    bench = Bench()
    bench.runner.load('test.ngc', PROGRAM, bench.position)
    bench.runner.start(bench.position, bench.now, bench.at)
    bench.run_until(JobState.STOPPED)
    bench.settle(0.5)
    bench.planner.reset(np.array([0.0, 0.0, 0.01]))     # re-synchronised elsewhere (moved by hand)
    bench.runner.resume(bench.now, bench.at)
    assert bench.runner.state == JobState.ABORTED
    assert 'not where the program left it' in bench.runner.reason
    assert bench.planner.state == 'idle'
