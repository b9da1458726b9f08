"""An MCAP writer producing what rosbag2's MCAP storage plugin writes, from a background thread.

Layout (all of it readable by ``ros2 bag``, Foxglove, ``rosbags`` and the ``mcap`` library):
header (profile ``ros2``); schema and channel records in the data section as topics appear
(schema encoding ``ros2msg`` with the full definition, channel message encoding ``cdr`` and
metadata ``offered_qos_profiles`` / ``topic_type_hash``); metadata and attachment records; zstd
chunks of message records, each followed by its message indexes; on close the ``rosbag2``
metadata record (``serialized_metadata``: the bag's YAML description), the data end record and
a summary (schemas, channels, chunk indexes, attachment indexes, metadata indexes, statistics,
summary offsets) and footer.

Why a thread: callers (a ROS subscription callback) only enqueue raw bytes; framing, zstd and
file I/O happen in the writer thread. A chunk is closed when it holds ``chunk_size`` bytes or
its first message is ``chunk_interval`` s old, then written and flushed, so that a killed
process leaves a file readable up to its last complete chunk.
"""
from __future__ import annotations

import os
import queue
import struct
import threading
import time
import zlib
from array import array
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import yaml
import zstandard

from orthoglide_ros.core.errors import BagError
from orthoglide_ros.bag.qos import QosProfile, offered_qos_yaml
from orthoglide_ros.bag.records import (
    CHUNK_FIELDS, COMPRESSION, MAGIC, MESSAGE_ENCODING, MESSAGE_PREFIX, PROFILE, SCHEMA_ENCODING,
    Op, record, string, string_map,
)

ROSBAG2_METADATA_VERSION = 9        # Jazzy
ROS_DISTRO = 'jazzy'
LIBRARY = 'orthoglide_ros bag writer (rosbag2_storage_mcap layout)'

_MESSAGE, _SCHEMA, _CHANNEL, _METADATA, _ATTACHMENT, _CLOSE = range(6)


@dataclass(frozen=True)
class ChannelInfo:
    """A topic of the bag: its MCAP channel id, type and the QoS its publishers offered."""

    id: int
    topic: str
    type_name: str
    offered_qos: tuple[QosProfile, ...]
    type_hash: str = ''
    metadata: Mapping[str, str] = field(default_factory=dict)   # further channel metadata


@dataclass
class _ChunkIndex:
    start_time: int
    end_time: int
    offset: int
    length: int
    index_offsets: dict[int, int]
    index_length: int
    compressed_size: int
    uncompressed_size: int


class BagWriter:
    """Write one MCAP file; every public method is thread-safe and returns without file I/O.

    ``write`` blocks only while the queue holds ``queue_size`` items (back-pressure instead of
    losing messages). Errors of the writer thread (e.g. a full disk) are raised as BagError by
    the next call. ``close`` drains the queue and finalises the file.
    """

    def __init__(self, path: Path | str, *, chunk_size: int = 1 << 20, chunk_interval: float = 1.0,
                 compression_level: int = 1, queue_size: int = 100_000) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, 'xb')
        except OSError as error:
            raise BagError(f'{self.path}: cannot create ({error.strerror})') from None
        self._chunk_size = chunk_size
        self._chunk_interval = chunk_interval
        self._compressor = zstandard.ZstdCompressor(level=compression_level)
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._lock = threading.Lock()
        self._schema_ids: dict[str, int] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self._error: BaseException | None = None
        self._closed = False
        self.message_counts: dict[int, int] = defaultdict(int)
        self.queue_peak = 0
        # Writer-thread state.
        self._offset = 0
        self._schema_records: list[bytes] = []
        self._channel_records: list[bytes] = []
        self._metadata_index: list[bytes] = []
        self._attachment_index: list[bytes] = []
        self._chunk_indexes: list[_ChunkIndex] = []
        self._start_time: int | None = None
        self._end_time = 0
        self._reset_chunk()
        self._emit(MAGIC + record(Op.HEADER, string(PROFILE) + string(LIBRARY)))
        self._thread = threading.Thread(target=self._run, name=f'bag writer {self.path.name}',
                                        daemon=True)
        self._thread.start()

    # --- the caller's side ----------------------------------------------------------------
    def add_channel(self, topic: str, type_name: str, definition: str,
                    offered_qos: list[QosProfile] | tuple[QosProfile, ...] = (),
                    type_hash: str = '', metadata: Mapping[str, str] | None = None) -> ChannelInfo:
        """Register a topic (its schema once per type); returns its channel for :meth:`write`.

        ``metadata`` adds channel metadata keys, or replaces the written ones (a recovered bag
        keeps its channels' metadata as recorded).
        """
        with self._lock:
            if type_name not in self._schema_ids:
                schema_id = len(self._schema_ids) + 1
                self._schema_ids[type_name] = schema_id
                self._put((_SCHEMA, schema_id, type_name, definition))
            channel = ChannelInfo(len(self.channels) + 1, topic, type_name, tuple(offered_qos),
                                  type_hash, dict(metadata or {}))
            self.channels[channel.id] = channel
            self._put((_CHANNEL, channel, self._schema_ids[type_name]))
            return channel

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write an MCAP metadata record (string keys and values) into the data section."""
        self._put((_METADATA, name, dict(values)))

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int,
                       create_time_ns: int) -> None:
        """Write an MCAP attachment record (a file stored with the bag) into the data section."""
        self._put((_ATTACHMENT, name, media_type, bytes(data), log_time_ns, create_time_ns))

    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Enqueue one serialized (CDR) message; log time is the receive time in ns."""
        self.message_counts[channel_id] += 1
        self._put((_MESSAGE, channel_id, sequence & 0xFFFFFFFF, log_time_ns,
                   log_time_ns if publish_time_ns is None else publish_time_ns, data))

    def close(self) -> None:
        """Drain the queue, write the summary and footer, close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        if self._thread.is_alive():
            self._queue.put((_CLOSE,))
            self._thread.join()
        if self._error is not None:
            raise BagError(f'{self.path}: writing failed ({self._error})') from None

    @property
    def message_count(self) -> int:
        return sum(self.message_counts.values())

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _put(self, item: tuple) -> None:
        if self._error is not None:
            raise BagError(f'{self.path}: writing failed ({self._error})')
        if self._closed and item[0] != _CLOSE:
            raise BagError(f'{self.path}: the bag is closed')
        while True:
            try:
                self._queue.put(item, timeout=0.5)
                break
            except queue.Full:
                if not self._thread.is_alive():
                    raise BagError(f'{self.path}: the writer thread has stopped') from None
        size = self._queue.qsize()
        if size > self.queue_peak:
            self.queue_peak = size

    # --- the writer thread --------------------------------------------------------------
    def _run(self) -> None:
        try:
            while True:
                timeout = None
                if self._chunk_opened is not None:
                    timeout = max(0.0, self._chunk_opened + self._chunk_interval - time.monotonic())
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    self._flush_chunk()
                    continue
                kind = item[0]
                if kind == _MESSAGE:
                    self._add_message(*item[1:])
                elif kind == _CLOSE:
                    self._finish()
                    return
                else:
                    self._write_definition(item)
        except BaseException as error:  # reported to the caller by the next call
            self._error = error
            self._file.close()

    def _emit(self, data: bytes) -> None:
        self._file.write(data)
        self._offset += len(data)

    def _reset_chunk(self) -> None:
        self._chunk = bytearray()
        self._chunk_index: dict[int, array] = defaultdict(lambda: array('Q'))
        self._chunk_start = 2 ** 64 - 1
        self._chunk_end = 0
        self._chunk_opened: float | None = None

    def _add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                     data: bytes) -> None:
        if self._chunk_opened is None:
            self._chunk_opened = time.monotonic()
        offset = len(self._chunk)
        self._chunk += MESSAGE_PREFIX.pack(Op.MESSAGE, 22 + len(data), channel_id, sequence,
                                           log_time, publish_time)
        self._chunk += data
        self._chunk_index[channel_id].extend((log_time, offset))
        self._chunk_start = min(self._chunk_start, log_time)
        self._chunk_end = max(self._chunk_end, log_time)
        if len(self._chunk) >= self._chunk_size or \
                time.monotonic() - self._chunk_opened >= self._chunk_interval:
            self._flush_chunk()

    def _flush_chunk(self) -> None:
        if not self._chunk:
            return
        uncompressed = bytes(self._chunk)
        compressed = self._compressor.compress(uncompressed)
        chunk_offset = self._offset
        content = (CHUNK_FIELDS.pack(self._chunk_start, self._chunk_end, len(uncompressed),
                                     zlib.crc32(uncompressed))
                   + string(COMPRESSION) + struct.pack('<Q', len(compressed)))
        self._emit(record(Op.CHUNK, content + compressed))
        chunk_length = self._offset - chunk_offset
        index_offsets = {}
        for channel_id in sorted(self._chunk_index):
            entries = self._chunk_index[channel_id].tobytes()
            index_offsets[channel_id] = self._offset
            self._emit(record(Op.MESSAGE_INDEX, struct.pack('<HI', channel_id, len(entries)) + entries))
        self._chunk_indexes.append(_ChunkIndex(
            self._chunk_start, self._chunk_end, chunk_offset, chunk_length, index_offsets,
            self._offset - chunk_offset - chunk_length, len(compressed), len(uncompressed)))
        self._start_time = self._chunk_start if self._start_time is None else min(
            self._start_time, self._chunk_start)
        self._end_time = max(self._end_time, self._chunk_end)
        self._reset_chunk()
        self._file.flush()

    def _write_definition(self, item: tuple) -> None:
        """Schema, channel, metadata and attachment records go straight into the data section."""
        kind = item[0]
        if kind == _SCHEMA:
            _, schema_id, type_name, definition = item
            data = definition.encode()
            body = record(Op.SCHEMA, struct.pack('<H', schema_id) + string(type_name)
                          + string(SCHEMA_ENCODING) + struct.pack('<I', len(data)) + data)
            self._schema_records.append(body)
        elif kind == _CHANNEL:
            _, channel, schema_id = item
            metadata = {'offered_qos_profiles': offered_qos_yaml(list(channel.offered_qos)),
                        'topic_type_hash': channel.type_hash, **channel.metadata}
            body = record(Op.CHANNEL, struct.pack('<HH', channel.id, schema_id)
                          + string(channel.topic) + string(MESSAGE_ENCODING) + string_map(metadata))
            self._channel_records.append(body)
        elif kind == _ATTACHMENT:
            _, name, media_type, data, log_time, create_time = item
            fields = (struct.pack('<QQ', log_time, create_time) + string(name) + string(media_type)
                      + struct.pack('<Q', len(data)) + data)
            body = record(Op.ATTACHMENT, fields + struct.pack('<I', zlib.crc32(fields)))
            self._attachment_index.append(record(Op.ATTACHMENT_INDEX, struct.pack(
                '<QQQQQ', self._offset, len(body), log_time, create_time, len(data))
                + string(name) + string(media_type)))
        else:
            _, name, values = item
            body = record(Op.METADATA, string(name) + string_map(values))
            self._metadata_index.append(record(Op.METADATA_INDEX, struct.pack(
                '<QQ', self._offset, len(body)) + string(name)))
        self._emit(body)
        self._file.flush()

    def rosbag2_metadata(self) -> str:
        """The ``serialized_metadata`` YAML of the ``rosbag2`` record (rosbag2's BagMetadata)."""
        start = self._start_time or 0
        duration = max(0, self._end_time - start) if self._start_time is not None else 0
        count = self.message_count
        topics = [{
            'topic_metadata': {
                'name': channel.topic, 'type': channel.type_name,
                'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': [q.to_rosbag2() for q in channel.offered_qos],
                'type_description_hash': channel.type_hash,
            },
            'message_count': self.message_counts.get(channel.id, 0),
        } for channel in self.channels.values()]
        document = {
            'version': ROSBAG2_METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.path.name],
            'files': [{'path': self.path.name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': {},
            'ros_distro': ROS_DISTRO,
        }
        return yaml.safe_dump(document, sort_keys=False, default_flow_style=False)

    def _finish(self) -> None:
        self._flush_chunk()
        self._write_definition((_METADATA, 'rosbag2', {'serialized_metadata': self.rosbag2_metadata()}))
        self._emit(record(Op.DATA_END, struct.pack('<I', 0)))
        summary_start = self._offset
        summary = bytearray()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: list[bytes]) -> None:
            if records:
                groups.append((opcode, summary_start + len(summary), sum(map(len, records))))
                summary.extend(b''.join(records))

        group(Op.SCHEMA, self._schema_records)
        group(Op.CHANNEL, self._channel_records)
        group(Op.CHUNK_INDEX, [self._chunk_index_record(c) for c in self._chunk_indexes])
        group(Op.ATTACHMENT_INDEX, self._attachment_index)
        group(Op.METADATA_INDEX, self._metadata_index)
        counts = b''.join(struct.pack('<HQ', channel_id, self.message_counts.get(channel_id, 0))
                          for channel_id in sorted(self.channels))
        group(Op.STATISTICS, [record(Op.STATISTICS, struct.pack(
            '<QHIIIIQQ', self.message_count, len(self._schema_records), len(self.channels),
            len(self._attachment_index), len(self._metadata_index), len(self._chunk_indexes), self._start_time or 0,
            self._end_time) + struct.pack('<I', len(counts)) + counts)])
        summary_offset_start = summary_start + len(summary)
        for opcode, start, length in groups:
            summary.extend(record(Op.SUMMARY_OFFSET, struct.pack('<BQQ', opcode, start, length)))
        footer_head = struct.pack('<BQQQ', Op.FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(bytes(summary) + footer_head)
        self._emit(bytes(summary) + footer_head + struct.pack('<I', crc) + MAGIC)
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    @staticmethod
    def _chunk_index_record(chunk: _ChunkIndex) -> bytes:
        offsets = b''.join(struct.pack('<HQ', channel_id, offset)
                           for channel_id, offset in sorted(chunk.index_offsets.items()))
        return record(Op.CHUNK_INDEX, struct.pack('<QQQQ', chunk.start_time, chunk.end_time,
                                                  chunk.offset, chunk.length)
                      + struct.pack('<I', len(offsets)) + offsets
                      + struct.pack('<Q', chunk.index_length) + string(COMPRESSION)
                      + struct.pack('<QQ', chunk.compressed_size, chunk.uncompressed_size))
