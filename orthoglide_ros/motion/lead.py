"""How far ahead a motion from rest must start: the chain's measured latency (pure).

The trajectory node publishes a chunk; kinematics maps it, the guard forwards it and answers
with a speed_scale message for every forwarded chunk. The time from a chunk's publication to
the speed_scale that follows it is a round trip through the same three Python hops (plus the
node's own wake-up) that a chunk takes to the driver. A motion from rest starts a few
milliseconds ahead when that is fast (under SCHED_FIFO, ~1-2 ms a hop) and further ahead when
the machine is loaded and the chain slows down, so that its first chunk is never stale.
Before any round trip is measured (the first motion after the node started)
nothing is known about the chain: the lead is the ceiling.
"""
from __future__ import annotations

from collections import deque

ROUND_TRIPS = 200        # the last round trips the worst is taken over
MARGIN = 1.5             # the lead is this times the worst round trip ...
SLACK_NS = 2_000_000     # ... plus this, ns


class ChainLatency:
    """Round trips chunk -> speed_scale (ns), paired in order; the lead they call for."""

    def __init__(self) -> None:
        self._sent: deque[int] = deque()
        self._trips: deque[int] = deque(maxlen=ROUND_TRIPS)

    def sent(self, now_ns: int) -> None:
        """A chunk was published at ``now_ns``."""
        self._sent.append(now_ns)

    def answered(self, now_ns: int) -> None:
        """A speed_scale arrived at ``now_ns``: the answer to the oldest unanswered chunk."""
        if self._sent:
            self._trips.append(now_ns - self._sent.popleft())

    def forget_unanswered(self) -> None:
        """The guard halted or was reset, or the stream ended: pairs start afresh."""
        self._sent.clear()

    @property
    def worst_ns(self) -> int:
        return max(self._trips, default=0)

    def lead_ns(self, floor_ns: int, ceiling_ns: int) -> int:
        """MARGIN x the worst round trip + SLACK_NS, within [floor_ns, ceiling_ns]; the ceiling
        while no round trip is known."""
        wanted = int(MARGIN * self.worst_ns) + SLACK_NS if self._trips else ceiling_ns
        return min(max(wanted, floor_ns), ceiling_ns)
