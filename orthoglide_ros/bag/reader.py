"""An MCAP reader for ros2 bags that says clearly what is wrong with a file and reads what it can.

- Not MCAP, empty, or cut off inside the header: :class:`NotMcapError`, :class:`EmptyBagError`,
  :class:`TruncatedBagError` on open.
- Complete file: the summary (schemas, channels, statistics, metadata index) is read from the
  footer's offsets, then messages stream chunk by chunk from the data section.
- Truncated file (a killed recorder: no summary, the last chunk cut off): one scan of the data
  section collects schemas, channels, metadata and counts up to the last complete record;
  ``info.truncated`` is set and ``info.truncation`` says where and why. Messages of complete
  chunks are all returned.
- Corrupt content (a CRC mismatch, an unknown compression, a record overrunning its chunk):
  :class:`CorruptBagError` naming the offset.
"""
from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import BinaryIO, Callable, Collection, Iterator

import zstandard

from orthoglide_ros.core.errors import (
    CorruptBagError, EmptyBagError, NotMcapError, TruncatedBagError, UnknownSchemaError,
)
from orthoglide_ros.bag.qos import QosProfile, parse_offered_qos
from orthoglide_ros.bag.records import (
    CHUNK_FIELDS, FOOTER_SIZE, MAGIC, MESSAGE_FIELDS, PROFILE, RECORD_PREFIX, Op, read_string,
    read_string_map,
)


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: str


@dataclass(frozen=True)
class Channel:
    """An MCAP channel: a topic, its schema (type) and its metadata."""

    id: int
    topic: str
    schema_id: int
    message_encoding: str
    metadata: dict[str, str]
    type_name: str = ''

    @cached_property
    def offered_qos(self) -> list[QosProfile]:
        """The recorded publishers' QoS (channel metadata ``offered_qos_profiles``)."""
        return parse_offered_qos(self.metadata.get('offered_qos_profiles', ''))


@dataclass(frozen=True)
class Attachment:
    """An MCAP attachment: a file stored with the bag (times in ns)."""

    name: str
    media_type: str
    log_time: int
    create_time: int
    data: bytes


@dataclass
class BagInfo:
    """What a bag holds; counts and times cover what is readable (ns since the epoch)."""

    path: Path
    size: int
    library: str = ''
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)
    channel_message_counts: dict[int, int] = field(default_factory=dict)
    start_time: int = 0
    end_time: int = 0
    chunk_count: int = 0
    has_summary: bool = False
    truncated: bool = False
    truncation: str = ''
    readable_size: int = 0      # bytes up to the end of the last complete record, when truncated

    @property
    def message_count(self) -> int:
        return sum(self.channel_message_counts.values())

    @property
    def duration(self) -> float:
        """Time from the first to the last message, s."""
        return max(0, self.end_time - self.start_time) * 1e-9

    def channels_by_topic(self) -> dict[str, Channel]:
        return {channel.topic: channel for channel in self.channels.values()}


@dataclass(frozen=True)
class Message:
    """One recorded message: raw CDR ``data`` received at ``log_time`` (ns)."""

    channel: Channel
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class BagReader:
    """Open an MCAP bag; ``info`` describes it, :meth:`messages` streams its messages."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        try:
            self._file: BinaryIO = open(self.path, 'rb')
            size = self.path.stat().st_size
        except OSError as error:
            raise NotMcapError(f'{self.path}: cannot open ({error.strerror})') from None
        self.info = BagInfo(self.path, size)
        self._decompressor = zstandard.ZstdDecompressor()
        try:
            self._data_start = self._read_header()
            self._data_end = size
            if not self._read_summary():
                self._scan()
        except BaseException:
            self._file.close()
            raise

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- opening ---------------------------------------------------------------------------
    def _read_header(self) -> int:
        head = self._file.read(len(MAGIC) + RECORD_PREFIX.size)
        if not head:
            raise EmptyBagError(f'{self.path}: the file is empty')
        if not MAGIC.startswith(head[:len(MAGIC)]) or (len(head) >= len(MAGIC) and head[:8] != MAGIC):
            raise NotMcapError(f'{self.path}: not an MCAP file (no MCAP magic at its start)')
        if len(head) < len(MAGIC) + RECORD_PREFIX.size:
            raise TruncatedBagError(f'{self.path}: truncated inside the MCAP header')
        opcode, length = RECORD_PREFIX.unpack_from(head, len(MAGIC))
        if opcode != Op.HEADER:
            raise CorruptBagError(f'{self.path}: the first record is not an MCAP header')
        content = self._file.read(length)
        if len(content) < length:
            raise TruncatedBagError(f'{self.path}: truncated inside the MCAP header')
        try:
            profile, position = read_string(content, 0)
            self.info.library, _ = read_string(content, position)
        except (struct.error, UnicodeDecodeError):
            raise CorruptBagError(f'{self.path}: malformed MCAP header') from None
        if profile != PROFILE:
            raise UnknownSchemaError(f'{self.path}: MCAP profile {profile!r}, expected {PROFILE!r} '
                                     '(a ROS 2 bag)')
        return len(MAGIC) + RECORD_PREFIX.size + length

    def _read_at(self, offset: int, length: int) -> bytes:
        self._file.seek(offset)
        return self._file.read(length)

    def _read_summary(self) -> bool:
        """Read the summary through the footer; False when there is none (truncated or absent)."""
        size = self.info.size
        if size < self._data_start + FOOTER_SIZE:
            return False
        footer = self._read_at(size - FOOTER_SIZE, FOOTER_SIZE)
        if footer[-len(MAGIC):] != MAGIC or footer[0] != Op.FOOTER:
            return False
        summary_start, summary_offset_start, crc = struct.unpack_from('<QQI', footer, RECORD_PREFIX.size)
        if summary_start == 0:
            return False
        footer_offset = size - FOOTER_SIZE
        if not self._data_start <= summary_start <= footer_offset:
            raise CorruptBagError(f'{self.path}: the footer points outside the file')
        summary = self._read_at(summary_start, footer_offset - summary_start)
        if crc and zlib.crc32(summary + footer[:RECORD_PREFIX.size + 16]) != crc:
            raise CorruptBagError(f'{self.path}: summary CRC mismatch')
        statistics_seen = False
        metadata_offsets: list[tuple[int, int]] = []
        for opcode, content, _ in self._records(summary, 0, len(summary), summary_start):
            if opcode == Op.STATISTICS:
                statistics_seen = True
                self._parse_statistics(content)
            elif opcode in (Op.METADATA_INDEX, Op.ATTACHMENT_INDEX):
                metadata_offsets.append(struct.unpack_from('<QQ', content, 0))
            else:
                self._definition(opcode, content)
        if not statistics_seen:
            return False
        for offset, length in sorted(metadata_offsets):
            block = self._read_at(offset, length)
            for opcode, content, _ in self._records(block, 0, len(block), offset):
                self._definition(opcode, content)
        self._data_end = summary_start
        self.info.has_summary = True
        return True

    def _parse_statistics(self, content: bytes) -> None:
        (_, _, _, _, _, self.info.chunk_count, self.info.start_time,
         self.info.end_time) = struct.unpack_from('<QHIIIIQQ', content, 0)
        (length,) = struct.unpack_from('<I', content, 42)
        self.info.channel_message_counts = {
            channel_id: count for channel_id, count in struct.iter_unpack('<HQ', content[46:46 + length])}

    def _scan(self) -> None:
        """No summary: walk the whole data section, counting what is readable."""
        counts: dict[int, int] = defaultdict(int)
        start, end = 2 ** 64 - 1, 0
        for channel_id, _, log_time, _, _ in self._iterate(None, definitions=True):
            counts[channel_id] += 1
            start = min(start, log_time)
            end = max(end, log_time)
        self.info.channel_message_counts = dict(counts)
        self.info.start_time, self.info.end_time = (start, end) if counts else (0, 0)

    # --- records ---------------------------------------------------------------------------
    def _records(self, buffer: bytes, position: int, end: int, base: int
                 ) -> Iterator[tuple[int, bytes, int]]:
        """(opcode, content, file offset) of the records in ``buffer[position:end]``."""
        while position < end:
            if position + RECORD_PREFIX.size > end:
                raise CorruptBagError(f'{self.path}: record at offset {base + position} is cut off')
            opcode, length = RECORD_PREFIX.unpack_from(buffer, position)
            body = position + RECORD_PREFIX.size
            if body + length > end:
                raise CorruptBagError(f'{self.path}: record at offset {base + position} overruns '
                                      'its section')
            yield opcode, buffer[body:body + length], base + position
            position = body + length

    def _definition(self, opcode: int, content: bytes) -> None:
        """Schema, channel, metadata and attachment records, wherever they appear."""
        try:
            if opcode == Op.SCHEMA:
                (schema_id,) = struct.unpack_from('<H', content, 0)
                name, position = read_string(content, 2)
                encoding, position = read_string(content, position)
                (length,) = struct.unpack_from('<I', content, position)
                data = content[position + 4:position + 4 + length].decode()
                self.info.schemas[schema_id] = Schema(schema_id, name, encoding, data)
            elif opcode == Op.CHANNEL:
                channel_id, schema_id = struct.unpack_from('<HH', content, 0)
                topic, position = read_string(content, 4)
                encoding, position = read_string(content, position)
                metadata, _ = read_string_map(content, position)
                schema = self.info.schemas.get(schema_id)
                self.info.channels[channel_id] = Channel(channel_id, topic, schema_id, encoding, metadata,
                                                         schema.name if schema else '')
            elif opcode == Op.METADATA:
                name, position = read_string(content, 0)
                self.info.metadata[name], _ = read_string_map(content, position)
            elif opcode == Op.ATTACHMENT:
                log_time, create_time = struct.unpack_from('<QQ', content, 0)
                name, position = read_string(content, 16)
                media_type, position = read_string(content, position)
                (length,) = struct.unpack_from('<Q', content, position)
                data = content[position + 8:position + 8 + length]
                (crc,) = struct.unpack_from('<I', content, position + 8 + length)
                if crc and zlib.crc32(content[:position + 8 + length]) != crc:
                    raise CorruptBagError(f'{self.path}: attachment {name!r} fails its CRC check')
                self.info.attachments.append(Attachment(name, media_type, log_time, create_time, data))
        except (struct.error, UnicodeDecodeError) as error:
            raise CorruptBagError(f'{self.path}: malformed record (opcode {opcode:#04x}: {error})') from None

    def _truncated(self, offset: int, what: str) -> None:
        self.info.truncated = True
        self.info.readable_size = offset
        self.info.truncation = (f'truncated at byte {offset} of {self.info.size} ({what}); '
                                'read up to the last complete record')

    def _iterate(self, channel_ids: Collection[int] | None, definitions: bool = False
                 ) -> Iterator[tuple[int, int, int, int, bytes]]:
        """(channel id, sequence, log time, publish time, data) in file order."""
        file = self._file
        file.seek(self._data_start)
        position, end = self._data_start, self._data_end
        while position < end:
            head = file.read(RECORD_PREFIX.size)
            if len(head) < RECORD_PREFIX.size:
                self._truncated(position, 'a record header is cut off')
                return
            opcode, length = RECORD_PREFIX.unpack(head)
            if opcode == Op.DATA_END or opcode == Op.FOOTER:
                return
            if position + RECORD_PREFIX.size + length > self.info.size:
                self._truncated(position, f'record {opcode:#04x} of {length} bytes is cut off')
                return
            if opcode in (Op.CHUNK, Op.MESSAGE) or (definitions and opcode in (
                    Op.SCHEMA, Op.CHANNEL, Op.METADATA, Op.ATTACHMENT)):
                content = file.read(length)
                if opcode == Op.CHUNK:
                    yield from self._chunk_messages(content, position, channel_ids, definitions)
                    if definitions:
                        self.info.chunk_count += 1
                elif opcode == Op.MESSAGE:
                    channel_id, sequence, log_time, publish_time = MESSAGE_FIELDS.unpack_from(content, 0)
                    if channel_ids is None or channel_id in channel_ids:
                        yield channel_id, sequence, log_time, publish_time, content[22:]
                else:
                    self._definition(opcode, content)
            else:
                file.seek(length, 1)
            position += RECORD_PREFIX.size + length
        if not self.info.has_summary:
            self._truncated(position, 'the file ends without a data end record and summary')

    def _chunk_messages(self, content: bytes, offset: int, channel_ids: Collection[int] | None,
                        definitions: bool) -> Iterator[tuple[int, int, int, int, bytes]]:
        _, _, size, crc = CHUNK_FIELDS.unpack_from(content, 0)
        compression, position = read_string(content, CHUNK_FIELDS.size)
        (compressed_size,) = struct.unpack_from('<Q', content, position)
        payload = content[position + 8:position + 8 + compressed_size]
        if compression == 'zstd':
            try:
                records = self._decompressor.decompress(payload, max_output_size=size)
            except zstandard.ZstdError as error:
                raise CorruptBagError(f'{self.path}: chunk at offset {offset}: {error}') from None
        elif compression == '':
            records = payload
        else:
            raise CorruptBagError(f'{self.path}: chunk at offset {offset} uses compression '
                                  f'{compression!r} (only zstd and none are supported)')
        if len(records) != size or (crc and zlib.crc32(records) != crc):
            raise CorruptBagError(f'{self.path}: chunk at offset {offset} fails its size or CRC check')
        unpack_prefix, unpack_fields = RECORD_PREFIX.unpack_from, MESSAGE_FIELDS.unpack_from
        position, end = 0, len(records)
        while position < end:
            opcode, length = unpack_prefix(records, position)
            body = position + 9
            stop = body + length
            if stop > end:
                raise CorruptBagError(f'{self.path}: a record overruns the chunk at offset {offset}')
            if opcode == Op.MESSAGE:
                channel_id, sequence, log_time, publish_time = unpack_fields(records, body)
                if channel_ids is None or channel_id in channel_ids:
                    yield channel_id, sequence, log_time, publish_time, records[body + 22:stop]
            elif opcode in (Op.SCHEMA, Op.CHANNEL):
                self._definition(opcode, records[body:stop])
            position = stop

    # --- messages --------------------------------------------------------------------------
    def channels_for(self, topics: Collection[str] | None) -> dict[int, Channel]:
        """The channels of ``topics`` (all when None); raises UnknownSchemaError for a bad one."""
        selected = {cid: ch for cid, ch in self.info.channels.items()
                    if topics is None or ch.topic in topics}
        for channel in selected.values():
            schema = self.info.schemas.get(channel.schema_id)
            if schema is None:
                raise UnknownSchemaError(f'{self.path}: topic {channel.topic} refers to schema '
                                         f'{channel.schema_id}, which the bag does not hold')
            if schema.encoding != 'ros2msg' or channel.message_encoding != 'cdr':
                raise UnknownSchemaError(f'{self.path}: topic {channel.topic} is {schema.encoding}/'
                                         f'{channel.message_encoding}, expected ros2msg/cdr')
        return selected

    def messages(self, topics: Collection[str] | None = None,
                 progress: Callable[[float], None] | None = None) -> Iterator[Message]:
        """Messages of ``topics`` (all when None) in file order (the recorder's arrival order).

        ``progress`` is called with the fraction of the file read, every 4096 messages.
        """
        channels = self.channels_for(topics)
        for channel_id, sequence, log_time, publish_time, data in self.raw_messages(
                channels, progress):
            yield Message(channels[channel_id], sequence, log_time, publish_time, data)

    def raw_messages(self, channels: Collection[int], progress: Callable[[float], None] | None = None
                     ) -> Iterator[tuple[int, int, int, int, bytes]]:
        """The fast path: (channel id, sequence, log time, publish time, data) tuples."""
        wanted = set(channels)
        if progress is None:
            yield from self._iterate(wanted)
            return
        size = max(1, self.info.size)
        for count, item in enumerate(self._iterate(wanted)):
            if count % 4096 == 0:
                progress(self._file.tell() / size)
            yield item
        progress(1.0)
