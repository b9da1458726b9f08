"""The reference stream's chunk sizes, late starts and leads (motion/stream.py), on the real
planner."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.motion.lead import MIN_ROUND_TRIPS
from orthoglide_ros.motion.planner import Planner, PlannerSettings
from orthoglide_ros.motion.stream import StreamTiming
from orthoglide_ros.safety.rules import GuardLimits

MS = 1_000_000
SAMPLES = 10          # a chunk_duration of 10 samples
TARGET = np.array([0.02, -0.02, 0.02])   # m


@pytest.fixture(scope='module')
def loaded():
    return load_settings()


def _planner(loaded) -> Planner:
    machine = load_machine()
    planner = Planner(machine, GuardLimits.from_settings(machine, loaded.guard),
                      PlannerSettings.from_settings(loaded.trajectory))
    planner.reset(np.zeros(3))
    return planner


def _start(planner: Planner, stream: StreamTiming, at: int = 5) -> None:
    stream.from_rest()
    planner.move_to(TARGET, at, speed=0.05)      # ~0.7 s: longer than every horizon here
    stream.started(from_rest=True)


def test_a_motion_from_rest_starts_short_and_doubles_up_to_the_horizon(loaded) -> None:
    planner = _planner(loaded)
    stream = StreamTiming(planner.settings.period_ns)
    _start(planner, stream)
    first = planner.next_index
    horizon = (first + 300) * stream.period_ns
    chunks = list(stream.chunks(planner, horizon, SAMPLES, lambda: 0))
    sizes = [len(chunk) for chunk in chunks]
    assert sizes == [10, 20, 40, 80, 151]           # the last: what is left to the horizon
    assert sum(sizes) == 301 and planner.next_index == first + 301      # up to the horizon
    stamps = [chunk.stamp_ns // stream.period_ns for chunk in chunks]
    assert stamps == list(first + np.cumsum([0] + sizes[:-1]))          # contiguous, undelayed
    # Later fills: what is due in one chunk (at least SAMPLES), no more doubling.
    more = list(stream.chunks(planner, horizon + 3 * SAMPLES * stream.period_ns, SAMPLES,
                              lambda: 0))
    assert [len(chunk) for chunk in more] == [3 * SAMPLES]
    assert stream.delay_ns == 0 and stream.take_late_start() == 0


def test_a_command_while_moving_goes_out_in_one_chunk(loaded) -> None:
    planner = _planner(loaded)
    stream = StreamTiming(planner.settings.period_ns)
    planner.move_to(TARGET, 5, speed=0.05)
    stream.started(from_rest=False)
    horizon = (planner.next_index + 199) * stream.period_ns
    assert [len(chunk) for chunk in stream.chunks(planner, horizon, SAMPLES, lambda: 0)] == [200]


def test_a_late_start_delays_the_whole_motion_on_the_grid(loaded) -> None:
    planner = _planner(loaded)
    period = planner.settings.period_ns
    stream = StreamTiming(period)
    _start(planner, stream)
    first = planner.next_index
    # The earliest a first sample may be: 3.5 periods after the planned one.
    chunks = list(stream.chunks(planner, (first + 100) * period, SAMPLES,
                                lambda: first * period + 7 * period // 2))
    assert stream.delay_ns == 4 * period
    assert chunks[0].stamp_ns == (first + 4) * period
    assert all(b.stamp_ns - a.stamp_ns == len(a) * period for a, b in zip(chunks, chunks[1:]))
    assert stream.take_late_start() == 4 * period and stream.take_late_start() == 0
    # The delay stays for the rest of the motion, and only a new start from rest clears it.
    later = next(stream.chunks(planner, (first + 200) * period, SAMPLES, lambda: 0))
    assert later.stamp_ns == (first + 4 + 101) * period
    stream.from_rest()
    assert stream.delay_ns == 0


def test_the_start_lead_follows_the_chain_within_its_bounds(loaded) -> None:
    trajectory = dataclasses.replace(loaded.trajectory, start_lead=0.01, replan_delay=0.2,
                                     jog_lead=0.15, lead_time=0.25)
    stream = StreamTiming(MS)
    assert stream.start_lead(trajectory, realtime=False) == pytest.approx(0.2)
    assert stream.start_lead(trajectory, realtime=True) == pytest.approx(0.2)   # nothing known
    for k in range(MIN_ROUND_TRIPS):
        stream.latency.sent(k * 20 * MS, short=True)
        stream.latency.answered((k * 20 + 40) * MS if k == 3 else (k * 20 + 4) * MS)
    # 1.5 x the worst trip (40 ms) + 2 ms, within [start_lead, replan_delay].
    assert stream.start_lead(trajectory, realtime=True) == pytest.approx(0.062)
    assert stream.start_lead(trajectory, realtime=False) == pytest.approx(0.2)
    # A jog: its own lead, or twice the start lead, at most lead_time.
    assert stream.jog_lead(trajectory, realtime=True) == pytest.approx(0.15)
    slow = dataclasses.replace(trajectory, jog_lead=0.05)
    assert stream.jog_lead(slow, realtime=True) == pytest.approx(0.124)
    assert stream.jog_lead(slow, realtime=False) == pytest.approx(0.25)
