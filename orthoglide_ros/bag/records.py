"""The MCAP record layer shared by the writer and the reader (https://mcap.dev/spec).

A file is the magic, records (opcode u8, content length u64, content), and the magic again.
Strings are a u32 byte length and UTF-8; maps a u32 byte length and key/value pairs; all
integers little-endian.
"""
from __future__ import annotations

import struct
from typing import Mapping

MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
COMPRESSION = 'zstd'


class Op:
    """Record opcodes."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


RECORD_PREFIX = struct.Struct('<BQ')                 # opcode, content length
MESSAGE_PREFIX = struct.Struct('<BQHIQQ')            # + channel, sequence, log, publish time
MESSAGE_FIELDS = struct.Struct('<HIQQ')
CHUNK_FIELDS = struct.Struct('<QQQI')                # start, end, uncompressed size, crc
FOOTER_LENGTH = 8 + 8 + 4
FOOTER_SIZE = RECORD_PREFIX.size + FOOTER_LENGTH + len(MAGIC)


def string(text: str) -> bytes:
    encoded = text.encode()
    return struct.pack('<I', len(encoded)) + encoded


def string_map(values: Mapping[str, str]) -> bytes:
    body = b''.join(string(key) + string(values[key]) for key in sorted(values))
    return struct.pack('<I', len(body)) + body


def record(opcode: int, content: bytes) -> bytes:
    return RECORD_PREFIX.pack(opcode, len(content)) + content


def read_string(buffer: bytes | memoryview, offset: int) -> tuple[str, int]:
    """A string at ``offset``; returns it and the offset after it. IndexError/struct.error when short."""
    (length,) = struct.unpack_from('<I', buffer, offset)
    end = offset + 4 + length
    if end > len(buffer):
        raise struct.error('string runs past the end of its record')
    return bytes(buffer[offset + 4:end]).decode(), end


def read_string_map(buffer: bytes | memoryview, offset: int) -> tuple[dict[str, str], int]:
    (length,) = struct.unpack_from('<I', buffer, offset)
    position, end = offset + 4, offset + 4 + length
    if end > len(buffer):
        raise struct.error('map runs past the end of its record')
    values = {}
    while position < end:
        key, position = read_string(buffer, position)
        values[key], position = read_string(buffer, position)
    return values, end
