"""The reference stream's timing: how far ahead a motion starts, how it is cut into chunks (pure).

The trajectory node publishes the samples of the planner (or of a jog) as chunks until the
reference reaches a horizon ahead of the clock. Three rules decide the chunks, here, apart
from the node's wiring:

- **Chunk sizes.** A chunk holds at least ``samples`` (chunk_duration) of samples; when more is
  due at once (a re-plan, after a stall) one chunk covers all of it, so every receiver takes
  one message instead of a burst, which a busy single-threaded executor (the driver's) would
  drain one per wake-up, hundreds of milliseconds late. A motion from rest, whose first sample
  is only the start lead ahead, starts with one chunk_duration and doubles from chunk to chunk
  up to the horizon: each hop's work grows with a chunk's samples (~0.1 ms per sample in
  Python), so every chunk reaches the driver before the previous one runs out.
- **The start lead** (:meth:`StreamTiming.start_lead`): from a motion-from-rest's first
  chunk to its first sample, the chain's measured latency (:mod:`orthoglide_ros.motion.lead`)
  within [start_lead, replan_delay]; without real-time priority a hop can wait 100-200 ms for
  the CPU (docs/architecture.md), so the start keeps the replan delay.
- **A late start.** Downstream refuses samples in the past (the guard halts on a stale chunk).
  A motion that starts at rest can start later as a whole, so when planning took part of the
  start lead, the motion is delayed until its first sample is a whole start lead ahead of the
  clock at publication (on the sample grid): the three hops to the driver always get that
  time. The delay stays until the next motion from rest (:attr:`StreamTiming.delay_ns`: the
  planner's clock runs that far behind the ROS clock).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Callable, Iterator, Protocol

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.settings import TrajectorySettings
from orthoglide_ros.motion.lead import ChainLatency


class SampleSource(Protocol):
    """What the stream cuts: the planner or a jog (samples on the grid n * period)."""

    @property
    def next_index(self) -> int: ...

    def sample(self, count: int) -> TrajectoryChunk | None: ...


class StreamTiming:
    """Chunks of a sample source up to a horizon, and the timing of a motion from rest."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.latency = ChainLatency()      # chunk -> speed_scale round trips
        self.delay_ns = 0                  # ns a late-started motion is published later
        self._check_start = False          # the next chunk is a motion's first from rest
        self._start_chunks = 0             # while a motion from rest starts: its next chunk's number
        self._late_ns = 0                  # the last late start's delay, not yet taken

    def start_lead(self, trajectory: TrajectorySettings, realtime: bool) -> float:
        """s from a motion-from-rest's first chunk to its first sample (module docstring)."""
        delay = trajectory.replan_delay
        if not realtime:
            return delay
        return self.latency.lead_ns(int(trajectory.start_lead * 1e9), int(delay * 1e9)) * 1e-9

    def jog_lead(self, trajectory: TrajectorySettings, realtime: bool) -> float:
        """s a jog stream is published ahead: jog_lead, or twice the start lead when the chain
        is slower, at most lead_time."""
        return min(max(trajectory.jog_lead, 2.0 * self.start_lead(trajectory, realtime)),
                   trajectory.lead_time)

    def from_rest(self) -> None:
        """A motion from rest is about to be planned: no delay, everything sent so far has been
        answered or lost, its first chunk is timed and the chunks double from there."""
        self.delay_ns = 0
        self.latency.forget_unanswered()

    def started(self, from_rest: bool) -> None:
        """A command was planned: from rest (its first chunk checked, sizes doubling) or not."""
        self._check_start = from_rest
        self._start_chunks = 1 if from_rest else 0

    def check_next_start(self) -> None:
        """The next chunk starts a motion from rest (the job runner's): time it."""
        self._check_start = True

    def chunks(self, source: SampleSource, horizon_ns: int, samples: int,
               earliest_ns: Callable[[], int]) -> Iterator[TrajectoryChunk]:
        """The chunks of ``source`` until its next sample is beyond ``horizon_ns`` (planner's
        clock), each at least ``samples`` long (module docstring), delayed by :attr:`delay_ns`.
        ``earliest_ns()``: the ROS clock plus the start lead, the earliest a motion's first
        sample from rest may be."""
        while source.next_index * self.period_ns <= horizon_ns:
            due = (horizon_ns - source.next_index * self.period_ns) // self.period_ns + 1
            count = max(samples, int(due))
            if self._start_chunks:
                count = min(count, samples << (self._start_chunks - 1))
                self._start_chunks = self._start_chunks + 1 if count < due else 0
            chunk = source.sample(count)
            if chunk is None:
                return
            if self._check_start:
                self._check_start = False
                late = -(-(earliest_ns() - chunk.stamp_ns) // self.period_ns) * self.period_ns
                if late > 0:
                    self.delay_ns = self._late_ns = late
            if self.delay_ns:
                chunk = replace(chunk, stamp_ns=chunk.stamp_ns + self.delay_ns)
            yield chunk

    def take_late_start(self) -> int:
        """ns the last motion from rest was delayed by, once (0: none since the last call)."""
        late, self._late_ns = self._late_ns, 0
        return late
