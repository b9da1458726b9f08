"""The start lead from the chain's measured round trips (motion/lead.py)."""
from __future__ import annotations

from orthoglide_ros.motion.lead import (MARGIN, MIN_ROUND_TRIPS, ROUND_TRIPS, SLACK_NS,
                                        ChainLatency)

MS = 1_000_000
FLOOR, CEILING = 10 * MS, 200 * MS


def _trips(latency: ChainLatency, first_ms: int, took_ms: list[int]) -> None:
    """Chunks sent 20 ms apart from ``first_ms``, each answered ``took_ms`` later."""
    for k, took in enumerate(took_ms):
        latency.sent((first_ms + 20 * k) * MS, short=True)
        latency.answered((first_ms + 20 * k + took) * MS)


def test_until_enough_round_trips_are_known_the_lead_is_the_ceiling() -> None:
    latency = ChainLatency()
    assert latency.lead_ns(FLOOR, CEILING) == CEILING
    _trips(latency, 0, [3] * (MIN_ROUND_TRIPS - 1))
    assert latency.lead_ns(FLOOR, CEILING) == CEILING
    _trips(latency, 1000, [3])
    assert latency.lead_ns(FLOOR, CEILING) == FLOOR


def test_the_lead_follows_the_worst_recent_round_trip_within_bounds() -> None:
    latency = ChainLatency()
    _trips(latency, 0, [3, 4, 30, 2] * MIN_ROUND_TRIPS)
    assert latency.worst_ns == 30 * MS
    assert latency.lead_ns(FLOOR, CEILING) == int(MARGIN * 30 * MS) + SLACK_NS
    _trips(latency, 5000, [1000])                # a stall of a second: capped
    assert latency.lead_ns(FLOOR, CEILING) == CEILING
    _trips(latency, 10000, [1] * ROUND_TRIPS)    # fast again: the stall ages out
    assert latency.lead_ns(FLOOR, CEILING) == FLOOR


def test_answers_without_a_chunk_and_forgotten_chunks_pair_nothing() -> None:
    latency = ChainLatency()
    latency.answered(5 * MS)                    # a reset's speed_scale: no chunk pending
    latency.sent(0, short=True)
    latency.forget_unanswered()                 # the guard halted
    latency.answered(900 * MS)
    assert latency.worst_ns == 0


def test_long_chunks_are_paired_but_do_not_set_the_lead() -> None:
    latency = ChainLatency()
    latency.sent(0, short=True)
    latency.sent(1 * MS, short=False)           # a re-plan's long chunk, slow at every hop
    latency.sent(2 * MS, short=True)
    for answered in (4, 60, 7):
        latency.answered(answered * MS)
    assert latency.worst_ns == 5 * MS           # the short ones: 4 and 5 ms; not the 59 ms
