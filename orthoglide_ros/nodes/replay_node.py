"""replay_node (node ``replay``): publishes a bag's messages with their recorded timing and QoS.

Shell only: publishers, the ~/pause and ~/resume services, the optional /clock timer and the
playing thread. Timing and topic selection are :mod:`orthoglide_ros.bag.playback`; messages are
published as the recorded CDR bytes (no deserialization). Messages play in file order (the
recorder's arrival order), each at its recorded receive time scaled by ``replay.rate``, header
stamps moved onto the node's clock by that timing (``replay.restamp``, :class:`Restamper`). The
node exits when the bag has played (unless ``replay.loop``).
"""
from __future__ import annotations

import threading
import time

from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from orthoglide_ros.core import params
from orthoglide_ros.bag import BagReader, DecodeError
from orthoglide_ros.bag.qos import INFINITE_NS, QosProfile, replay_offer
from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.bag.playback import (
    PlaybackClock, Restamper, parse_remaps, parse_topics, remapped,
)
from orthoglide_ros.nodes.common import SuiteNode, declare_machine, run
from orthoglide_ros.nodes.discovery import message_class

_ACK_TIMEOUT = Duration(seconds=5.0)


def _duration(ns: int) -> Duration:
    return Duration(nanoseconds=0) if ns >= INFINITE_NS else Duration(nanoseconds=ns)


def ros_qos(profile: QosProfile) -> QoSProfile:
    """The rclpy profile of a recorded offer (infinite durations become 'unspecified')."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=profile.depth,
        reliability=ReliabilityPolicy[profile.reliability.upper()],
        durability=DurabilityPolicy[profile.durability.upper()],
        deadline=_duration(profile.deadline_ns), lifespan=_duration(profile.lifespan_ns),
        liveliness=LivelinessPolicy[profile.liveliness.upper()],
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration_ns))


class ReplayNode(SuiteNode):
    def __init__(self) -> None:
        super().__init__('replay')
        self.machine, settings = declare_machine(self, params.REPLAY)
        replay = self._settings = settings.replay
        if not replay.bag:
            raise ConfigError('replay.bag: no bag given')
        self._reader = BagReader(replay.bag)
        wanted = parse_topics(replay.topics)
        remaps = parse_remaps(replay.remap)
        topics = {channel.topic for channel in self._reader.info.channels.values()}
        if wanted is not None:
            missing = sorted(t for t in wanted if t not in topics and '/' + t not in topics)
            if missing:
                raise ConfigError(f'replay.topics: the bag has no topic {missing[0]!r} '
                                  f'(it has {", ".join(sorted(topics))})')
            wanted = {t for t in topics if t in wanted or t.lstrip('/') in wanted}
        self._channels = self._reader.channels_for(wanted)
        self._topics = {channel.topic for channel in self._channels.values()}
        self._outputs = {
            channel_id: self.create_publisher(message_class(channel.type_name),
                                              remapped(channel.topic, remaps),
                                              ros_qos(replay_offer(channel.offered_qos)))
            for channel_id, channel in self._channels.items()}
        self._playback = PlaybackClock(replay.rate, replay.start_paused)
        # With /clock from the bag the receivers live in bag time: the recorded stamps are right.
        self._restamp = Restamper(self._channels, self._reader.info.schemas,
                                  replay.restamp and not replay.clock)
        self._playing = False
        self._stopping = threading.Event()
        if replay.clock:
            self._clock_publisher = self.create_publisher(Clock, '/clock', 10)
            self.create_timer(1.0 / replay.clock_rate, self._publish_clock)
        self.create_service(Trigger, '~/pause', self._pause)
        self.create_service(Trigger, '~/resume', self._resume)
        self.get_logger().info(
            f'replaying {self._reader.path} ({self._reader.info.duration:.3f} s) at rate '
            f'{replay.rate:g}: {", ".join(sorted(remapped(t, remaps) for t in self._topics))}'
            + (' (paused; call ~/resume)' if replay.start_paused else '')
            + ('; header stamps moved onto the live clock' if any(
                map(self._restamp.stamped, self._channels)) else ''))
        self._thread = threading.Thread(target=self._play, daemon=True)
        self._thread.start()

    def _publish_clock(self) -> None:
        if self._playing:
            seconds, nanoseconds = divmod(self._playback.bag_time(time.monotonic()), 1_000_000_000)
            self._clock_publisher.publish(Clock(clock=Time(sec=seconds, nanosec=nanoseconds)))

    def _pause(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self._playback.pause(time.monotonic())
        response.message = 'paused' if response.success else 'already paused'
        return response

    def _resume(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self._playback.resume(time.monotonic())
        response.message = 'playing' if response.success else 'not paused'
        return response

    def _play(self) -> None:
        if self._stopping.wait(self._settings.delay):
            return
        start = self._reader.info.start_time + int(self._settings.start_offset * 1e9)
        count = 0
        while True:
            self._playback.restart(start, time.monotonic())
            self._playing = True
            for channel_id, _, log_time, _, data in self._reader.raw_messages(self._channels):
                if log_time < start:
                    continue
                if not self._playback.wait_until(log_time, time.monotonic):
                    return
                try:
                    data = self._restamp(channel_id, data, log_time,
                                         self.get_clock().now().nanoseconds)
                except DecodeError as error:
                    self.get_logger().warning(f'{self._channels[channel_id].topic}: published as '
                                              f'recorded, not restamped ({error})')
                self._outputs[channel_id].publish(data)
                count += 1
            if not self._settings.loop:
                break
        for publisher in self._outputs.values():
            publisher.wait_for_all_acked(_ACK_TIMEOUT)
        self.get_logger().info(f'replay finished: {count} messages')
        self.context.try_shutdown()

    def destroy_node(self) -> None:
        self._stopping.set()
        self._playback.stop()
        self._thread.join(5.0)
        self._reader.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run(ReplayNode, args)
