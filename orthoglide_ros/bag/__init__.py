"""ROS 2 bags in MCAP, the way rosbag2 writes them; pure Python, no rclpy.

Split like the ``rosbags`` package, except that its exceptions (one per failure, all
subclasses of BagError) live with every other in :mod:`orthoglide_ros.core.errors`:
:mod:`.definitions` (full .msg definitions), :mod:`.qos` (offered QoS YAML), :mod:`.records`
(the MCAP record layer), :mod:`.writer`, :mod:`.reader` and :mod:`.cdr` (decoding the suite's
message types). docs/bags.md describes the file layout and its guarantees.
"""
from orthoglide_ros.core.errors import (
    BagError, CorruptBagError, DecodeError, DefinitionNotFoundError, EmptyBagError, NotMcapError,
    TruncatedBagError, UnknownSchemaError,
)
from orthoglide_ros.bag.reader import BagInfo, BagReader, Channel, Message
from orthoglide_ros.bag.writer import BagWriter, ChannelInfo

__all__ = ['BagError', 'BagInfo', 'BagReader', 'BagWriter', 'Channel', 'ChannelInfo',
           'CorruptBagError', 'DecodeError', 'DefinitionNotFoundError', 'EmptyBagError', 'Message',
           'NotMcapError', 'TruncatedBagError', 'UnknownSchemaError']
