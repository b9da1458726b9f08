"""Replay timing and topic selection (pure; used by the replay node).

Bag time is the recorded receive time (MCAP log time, ns). A :class:`PlaybackClock` maps it to
the monotonic clock: while playing, bag time advances ``rate`` times as fast as wall time;
while paused it stands still; resuming continues from where it stopped.
"""
from __future__ import annotations

import threading
from typing import Callable

from orthoglide_ros.core.errors import ConfigError


def parse_topics(text: str) -> set[str] | None:
    """Space-separated topic names; None (all topics) for an empty string."""
    names = text.split()
    return set(names) if names else None


def parse_remaps(text: str) -> dict[str, str]:
    """Space-separated ``FROM:=TO`` pairs; ConfigError for anything else."""
    remaps = {}
    for item in text.split():
        source, separator, target = item.partition(':=')
        if not separator or not source or not target:
            raise ConfigError(f'replay.remap: {item!r} is not FROM:=TO')
        remaps[source] = target
    return remaps


def remapped(topic: str, remaps: dict[str, str]) -> str:
    """``topic`` renamed by ``remaps``, which may name it with or without the leading slash."""
    for name in (topic, topic.lstrip('/')):
        if name in remaps:
            return remaps[name]
    return topic


class PlaybackClock:
    """Bag time <-> monotonic time with a rate, pause and resume; thread-safe.

    ``wait_until(bag_ns)`` blocks the playing thread until that bag time is due (or ``stop``);
    ``pause``/``resume``/``stop`` come from service callbacks on another thread.
    """

    def __init__(self, rate: float, paused: bool) -> None:
        self.rate = rate
        self._condition = threading.Condition()
        self._paused = paused
        self._stopped = False
        self._bag_anchor = 0       # bag time (ns) at the anchor
        self._wall_anchor = 0.0    # monotonic time (s) at the anchor

    def restart(self, bag_ns: int, now: float) -> None:
        """Make ``bag_ns`` the bag time at monotonic time ``now`` (start, or start of a loop)."""
        with self._condition:
            self._bag_anchor, self._wall_anchor = bag_ns, now
            self._condition.notify_all()

    def bag_time(self, now: float) -> int:
        with self._condition:
            return self._bag_time(now)

    def _bag_time(self, now: float) -> int:
        if self._paused:
            return self._bag_anchor
        return self._bag_anchor + int((now - self._wall_anchor) * self.rate * 1e9)

    @property
    def paused(self) -> bool:
        return self._paused

    def pause(self, now: float) -> bool:
        """Freeze bag time; False when already paused."""
        with self._condition:
            if self._paused:
                return False
            self._bag_anchor, self._wall_anchor = self._bag_time(now), now
            self._paused = True
            self._condition.notify_all()
            return True

    def resume(self, now: float) -> bool:
        """Continue from the frozen bag time; False when not paused."""
        with self._condition:
            if not self._paused:
                return False
            self._wall_anchor = now
            self._paused = False
            self._condition.notify_all()
            return True

    def stop(self) -> None:
        with self._condition:
            self._stopped = True
            self._condition.notify_all()

    def wait_until(self, bag_ns: int, monotonic: Callable[[], float]) -> bool:
        """Block until bag time reaches ``bag_ns``; False when stopped meanwhile."""
        with self._condition:
            while not self._stopped:
                now = monotonic()
                if not self._paused:
                    remaining = (bag_ns - self._bag_time(now)) / (self.rate * 1e9)
                    if remaining <= 0.0:
                        return True
                    self._condition.wait(remaining)
                else:
                    self._condition.wait()
            return False
