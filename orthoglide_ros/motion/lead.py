"""How far ahead a motion from rest must start: the chain's measured latency (pure).

The trajectory node publishes a chunk; kinematics maps it, the guard forwards it and answers
with a speed_scale message for every forwarded chunk. The time from a chunk's publication to
the answer's publication (its DDS ``source_timestamp``, stamped by the guard right after it
forwarded the chunk) is the chunk's way to the driver but for the last hop, which the driver,
highest of the chain, takes within a fraction of a millisecond (SLACK_NS covers it). Timing
the answer's arrival instead would add the trajectory node's own work: at a start it is still
sampling and publishing the chunks behind the first one, and the reply waits for that and for
the hops' work on them (measured: 10-15 ms instead of 4-8 ms). Both stamps are on the system
clock; on two hosts their clocks must agree, as every stamp of the chain assumes. A motion from
rest starts a few milliseconds ahead when that is fast (under SCHED_FIFO, ~1-2 ms a hop) and further ahead when
the machine is loaded and the chain slows down, so that its first chunk is never stale.
Only chunks no longer than a motion's first chunk count: a re-plan's chunk of a few hundred
samples takes longer at every hop, but a motion from rest waits only for its short first chunk
(the longer ones behind it have that chunk's duration to follow). Until MIN_ROUND_TRIPS are
measured (the first motions after the node started, when new DDS connections are still slow)
too little is known about the chain: the lead is the ceiling.
"""
from __future__ import annotations

from collections import deque

ROUND_TRIPS = 200        # the last round trips the worst is taken over
MIN_ROUND_TRIPS = 20     # fewer known: the ceiling
MARGIN = 1.5             # the lead is this times the worst round trip ...
SLACK_NS = 2_000_000     # ... plus this, ns


class ChainLatency:
    """Round trips chunk -> speed_scale (ns) of short chunks, paired in order; the lead they
    call for."""

    def __init__(self) -> None:
        self._sent: deque[tuple[int, bool]] = deque()
        self._trips: deque[int] = deque(maxlen=ROUND_TRIPS)

    def sent(self, now_ns: int, short: bool) -> None:
        """A chunk was published at ``now_ns``; ``short``: no longer than a motion's first."""
        self._sent.append((now_ns, short))

    def answered(self, published_ns: int) -> None:
        """A speed_scale published at ``published_ns``: the answer to the oldest unanswered
        chunk."""
        if self._sent:
            sent_ns, short = self._sent.popleft()
            if short:
                self._trips.append(published_ns - sent_ns)

    def forget_unanswered(self) -> None:
        """The guard halted or was reset, or the stream ended: pairs start afresh."""
        self._sent.clear()

    @property
    def worst_ns(self) -> int:
        return max(self._trips, default=0)

    def lead_ns(self, floor_ns: int, ceiling_ns: int) -> int:
        """MARGIN x the worst round trip + SLACK_NS, within [floor_ns, ceiling_ns]; the ceiling
        while fewer than MIN_ROUND_TRIPS are known."""
        known = len(self._trips) >= MIN_ROUND_TRIPS
        wanted = int(MARGIN * self.worst_ns) + SLACK_NS if known else ceiling_ns
        return min(max(wanted, floor_ns), ceiling_ns)
