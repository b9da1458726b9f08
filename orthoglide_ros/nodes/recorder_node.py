"""recorder_node (node ``recorder``): records topics of the graph into an MCAP bag.

Shell only: topic discovery, raw subscriptions and the ~/split service. The bag format is
:mod:`orthoglide_ros.bag` (written from its own thread); what goes into the bag besides the
messages is :mod:`orthoglide_ros.bag.metadata`. Messages are recorded as the raw CDR bytes DDS
delivered (``raw=True``), with the DDS receive time as log time and the source time as
publish time, so nothing is deserialized on the hot path. The subscriptions are drained from a
loop (``recorder.poll_period``, a thread: nodes/common.NodeLoop), every queued message at once,
not one executor wake-up per message; the log times are still each message's receive time.
"""
from __future__ import annotations

import sys
import time
from datetime import datetime
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from std_srvs.srv import Trigger

from orthoglide_ros.core import params
from orthoglide_ros.bag import BagError, BagWriter
from orthoglide_ros.bag.qos import QosProfile
from orthoglide_ros.core.settings import load_parameters, to_values
from orthoglide_ros.bag.metadata import (
    bag_path, parameter_files, program_record_name, run_metadata, run_parameters, METADATA_NAME,
)
from orthoglide_ros.tools.process import lower_priority
from orthoglide_ros.nodes.common import (STATUS_QOS, PolledSubscription, SuiteNode,
                                         declare_machine, run)
from orthoglide_ros.nodes.discovery import discover

_DRAIN_QUIET = 0.25   # s without a message that ends the drain at shutdown
_DRAIN_LIMIT = 3.0    # s at most


class RecorderNode(SuiteNode):
    """Subscribes to the configured topics as they appear and writes every message to a bag."""

    def __init__(self) -> None:
        super().__init__('recorder')
        self.machine, settings = declare_machine(self, params.RECORDER)
        self._settings = settings.recorder
        lower_priority(self._settings.niceness)
        parameters = run_parameters(load_parameters(node_name=self.get_name()),
                                    parameter_files(sys.argv), to_values(settings), self.get_name())
        self._metadata = run_metadata(parameters, self.get_fully_qualified_name())
        self._wanted = {self.resolve_topic_name(topic) for topic in self._settings.topics}
        self._recording: dict[str, tuple[PolledSubscription, Any]] = {}
        self._channels: list[tuple[str, str, str, list[QosProfile], str]] = []
        self._skipped: set[str] = set()
        self._parts = 0                 # bags opened by ~/split
        self._writer = self._open_writer()
        self.create_timer(self._settings.discovery_period, self._discover)
        self.create_service(Trigger, '~/split', self._split)
        # Each part-program job the trajectory node starts: a metadata record (bag/metadata.py).
        self.create_subscription(DiagnosticStatus, 'program_job', self._on_job, STATUS_QOS)
        self.get_logger().info(f'recording {", ".join(sorted(self._wanted))} to {self._writer.path}')
        self._discover()
        self.create_loop(self._settings.poll_period, self._poll, 'poll')

    def _open_writer(self) -> BagWriter:
        recorder = self._settings
        path = bag_path(recorder.output, recorder.directory, recorder.prefix, datetime.now(),
                        self._parts)
        writer = BagWriter(path, chunk_size=recorder.chunk_size,
                           chunk_interval=recorder.chunk_interval,
                           compression_level=recorder.compression_level,
                           queue_size=recorder.queue_size)
        writer.add_metadata(METADATA_NAME, self._metadata)
        self._jobs = 0                  # job records in this bag
        for channel in self._channels:
            writer.add_channel(*channel)
        return writer

    def _discover(self) -> None:
        """Subscribe to every configured topic that now has a publisher."""
        for found in discover(self, self._wanted, self._recording, self._skipped, 'recording'):
            channel = (found.topic, found.type_name, found.definition, found.offers, found.type_hash)
            self._channels.append(channel)
            channel_id = self._writer.add_channel(*channel).id
            callback = self._recorder(channel_id)
            subscription = PolledSubscription(self, found.msg_type, found.topic,
                                              found.qos(self._settings.subscription_depth), raw=True)
            self._recording[found.topic] = (subscription, callback)
            self.get_logger().info(f'recording {found.topic} ({found.type_name}, '
                                   f'{found.reliability}, {found.durability})')

    def _poll(self) -> int:
        """Write every message the recording subscriptions hold; how many there were."""
        count = 0
        for subscription, callback in self._recording.values():
            for data, info in subscription.take_with_info():
                callback(data, info)
                count += 1
        return count

    def _on_job(self, msg: DiagnosticStatus) -> None:
        self._jobs += 1
        self._writer.add_metadata(program_record_name(self._jobs),
                                  {pair.key: pair.value for pair in msg.values})

    def _recorder(self, channel_id: int):
        def record(data: bytes, info: dict[str, int]) -> None:
            self._writer.write(channel_id, info['received_timestamp'] or time.time_ns(), data,
                               info['source_timestamp'], info['publication_sequence_number'])
        return record

    def _split(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Close the current bag and continue in a new one (same topics)."""
        old = self._writer
        try:
            self._parts += 1
            self._writer = self._open_writer()
            old.close()
        except BagError as error:
            response.success, response.message = False, str(error)
            return response
        self.get_logger().info(f'closed {old.path} ({old.message_count} messages); '
                               f'recording to {self._writer.path}')
        response.success, response.message = True, str(self._writer.path)
        return response

    def _drain(self) -> None:
        """Take what DDS still holds after shutdown was requested, so that nothing is lost."""
        deadline = quiet_since = time.monotonic()
        deadline += _DRAIN_LIMIT
        while time.monotonic() < deadline and time.monotonic() - quiet_since < _DRAIN_QUIET:
            if self._poll():
                quiet_since = time.monotonic()
            else:
                time.sleep(0.02)

    def destroy_node(self) -> None:
        self.stop_loops()
        try:
            self._drain()
        finally:
            try:
                self._writer.close()
                self.get_logger().info(f'closed {self._writer.path}: {self._writer.message_count} '
                                       f'messages, writer queue peak {self._writer.queue_peak}')
            except BagError as error:
                self.get_logger().error(str(error))
            super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run(RecorderNode, args)
