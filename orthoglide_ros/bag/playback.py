"""Replay timing and topic selection (pure; used by the replay node).

Bag time is the recorded receive time (MCAP log time, ns). A :class:`PlaybackClock` maps it to
the monotonic clock: while playing, bag time advances ``rate`` times as fast as wall time;
while paused it stands still; resuming continues from where it stopped. A :class:`Restamper`
moves header stamps onto the live clock with the same timing.
"""
from __future__ import annotations

import threading
from typing import Callable, Mapping

from orthoglide_ros.bag.cdr import shift_stamps, stamp_offsets, starts_with_header
from orthoglide_ros.bag.reader import Channel, Schema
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


class Restamper:
    """Moves a replayed message's header stamps by the replay's timing, onto the live clock.

    A message recorded (received) at log time ``t`` and published again at live time ``now``
    gets every non-zero header stamp shifted by ``now - t`` (the top-level header of every type
    that starts with one, and each pose's header of a nav_msgs/Path), so the stamp keeps the
    offset from its arrival it had when recorded: a replayed setpoint or path is as current for
    the live trajectory node (``trajectory.stamp_tolerance``) as the original was. Disabled
    (``enabled`` False), messages go out as recorded, as with ``ros2 bag play``.
    """

    def __init__(self, channels: Mapping[int, Channel], schemas: Mapping[int, Schema],
                 enabled: bool) -> None:
        self._types = {channel_id: channel.type_name for channel_id, channel in channels.items()
                       if enabled and channel.schema_id in schemas
                       and starts_with_header(schemas[channel.schema_id].data)}

    def stamped(self, channel_id: int) -> bool:
        """True when this channel's messages are restamped."""
        return channel_id in self._types

    def __call__(self, channel_id: int, data: bytes, log_time: int, now_ns: int) -> bytes:
        """The bytes to publish; DecodeError when a stamped message is too short for its stamps."""
        type_name = self._types.get(channel_id)
        if type_name is None:
            return data
        return shift_stamps(data, stamp_offsets(type_name, data), now_ns - log_time)
