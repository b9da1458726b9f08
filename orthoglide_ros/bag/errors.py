"""Exception types of :mod:`orthoglide_ros.bag`, one per way a bag can be unusable.

The command line turns every :class:`BagError` into exit code 2 with its one-line message.
"""
from __future__ import annotations

from orthoglide_ros.core.errors import OrthoglideError


class BagError(OrthoglideError):
    """A bag cannot be written or read; the message says which file and why."""


class NotMcapError(BagError):
    """The file does not start with the MCAP magic bytes."""


class EmptyBagError(BagError):
    """The file is empty, or a valid MCAP file holds no messages."""


class TruncatedBagError(BagError):
    """The file ends before anything usable (not even one complete chunk)."""


class CorruptBagError(BagError):
    """A record is malformed: bad length, failed CRC, unknown compression."""


class UnknownSchemaError(BagError):
    """A channel has no schema, an encoding other than ros2msg/cdr, or a type we cannot decode."""


class DecodeError(BagError):
    """A CDR message does not match its type (too short, bad lengths, wrong encapsulation)."""


class DefinitionNotFoundError(BagError):
    """No installed .msg file defines a message type (or one of its dependencies)."""
