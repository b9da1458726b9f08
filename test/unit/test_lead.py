"""The start lead from the chain's measured round trips (motion/lead.py)."""
from __future__ import annotations

from orthoglide_ros.motion.lead import MARGIN, ROUND_TRIPS, SLACK_NS, ChainLatency

MS = 1_000_000
FLOOR, CEILING = 10 * MS, 200 * MS


def test_without_round_trips_the_lead_is_the_ceiling() -> None:
    assert ChainLatency().lead_ns(FLOOR, CEILING) == CEILING


def test_the_lead_follows_the_worst_recent_round_trip_within_bounds() -> None:
    latency = ChainLatency()
    for sent, took in [(0, 3), (20, 4), (40, 30), (60, 2)]:
        latency.sent(sent * MS)
    for sent, took in [(0, 3), (20, 4), (40, 30), (60, 2)]:
        latency.answered((sent + took) * MS)
    assert latency.worst_ns == 30 * MS
    assert latency.lead_ns(FLOOR, CEILING) == int(MARGIN * 30 * MS) + SLACK_NS
    latency.sent(100 * MS)
    latency.answered(1100 * MS)                 # a stall of a second: capped
    assert latency.lead_ns(FLOOR, CEILING) == CEILING
    for k in range(ROUND_TRIPS):                # fast again: the stall ages out
        latency.sent((2000 + k) * MS)
        latency.answered((2001 + k) * MS)
    assert latency.lead_ns(FLOOR, CEILING) == FLOOR


def test_answers_without_a_chunk_and_forgotten_chunks_pair_nothing() -> None:
    latency = ChainLatency()
    latency.answered(5 * MS)                    # a reset's speed_scale: no chunk pending
    latency.sent(0)
    latency.forget_unanswered()                 # the guard halted
    latency.answered(900 * MS)
    assert latency.worst_ns == 0
