"""Recovery of a cut-off bag (a killed recorder): a complete, indexed copy of what is readable.

A recorder killed with SIGKILL leaves a file without its summary and footer, its last chunk cut
off: :class:`~orthoglide_ros.bag.reader.BagReader` reads it up to the last complete record, but
readers that need the footer (``rosbags``, the ``mcap`` library, Foxglove) refuse it.
:func:`recover` reads it with :class:`BagReader` and writes everything readable with
:class:`BagWriter`: schemas and channels (with their metadata as recorded), every message of
every complete chunk (log and publish time, sequence, bytes unchanged, file order), the metadata
records (the ``orthoglide`` machine description among them; ``rosbag2`` is written anew with
the recovered counts), attachments, then chunk and message indexes, statistics, summary, footer
and the end magic. The copy also gets an ``orthoglide_recovery`` record naming the source and
its truncation, so that ``orthoglide check`` reports the run as cut off, as it does for the
source. What cannot be recovered: the messages of the cut-off chunk (its CRC cannot be
checked), and schemas no channel refers to (the writer registers a type with its first topic).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from orthoglide_ros.core.errors import BagError
from orthoglide_ros.bag.metadata import RECOVERY_NAME, recovery_metadata
from orthoglide_ros.bag.reader import BagReader
from orthoglide_ros.bag.writer import BagWriter

ROSBAG2_METADATA = 'rosbag2'     # written by BagWriter.close with the bag's own counts


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover` wrote, and what it could not take from the source."""

    destination: Path
    messages: int
    channels: int
    metadata: int           # metadata records copied (the new rosbag2 and recovery ones aside)
    attachments: int
    lost_bytes: int         # bytes of the source after its last complete record
    truncation: str         # the source's truncation; '' when it was complete

    def summary(self) -> str:
        """One line: what was recovered and what was lost."""
        lost = (f'lost the last {self.lost_bytes} bytes ({self.truncation})' if self.truncation
                else 'lost nothing (the source was complete)')
        return (f'recovered {self.messages} messages on {self.channels} topics, {self.metadata} '
                f'metadata records, {self.attachments} attachments into {self.destination}; {lost}')


def recover(source: Path | str, destination: Path | str) -> Recovery:
    """Write a complete, indexed copy of what ``source`` holds readably to ``destination``.

    Raises BagError (source unreadable or corrupt, destination existing or not writable); no
    file is then left behind: the copy is written beside ``destination`` and renamed when done.
    """
    source, destination = Path(source), Path(destination)
    if destination.exists():
        raise BagError(f'{destination}: exists; recover writes a new file')
    partial = destination.with_name(destination.name + '.partial')
    with BagReader(source) as reader:
        info = reader.info
        channels = reader.channels_for(None)    # BagError for a channel without a ros2msg schema
        copied = {name: values for name, values in info.metadata.items()
                  if name not in (ROSBAG2_METADATA, RECOVERY_NAME)}
        try:
            with BagWriter(partial) as writer:
                channel_ids = {}
                for channel_id, channel in sorted(channels.items()):
                    schema = info.schemas[channel.schema_id]
                    channel_ids[channel_id] = writer.add_channel(
                        channel.topic, schema.name, schema.data, channel.offered_qos,
                        channel.metadata.get('topic_type_hash', ''), channel.metadata).id
                for name, values in copied.items():
                    writer.add_metadata(name, values)
                if info.truncated:
                    writer.add_metadata(RECOVERY_NAME, recovery_metadata(source.name, info.truncation))
                for attachment in info.attachments:
                    writer.add_attachment(attachment.name, attachment.media_type, attachment.data,
                                          attachment.log_time, attachment.create_time)
                for channel_id, sequence, log_time, publish_time, data in reader.raw_messages(
                        channel_ids):
                    writer.write(channel_ids[channel_id], log_time, data, publish_time, sequence)
            os.replace(partial, destination)
        finally:
            partial.unlink(missing_ok=True)
    return Recovery(destination, writer.message_count, len(channel_ids), len(copied),
                    len(info.attachments), info.size - info.readable_size if info.truncated else 0,
                    info.truncation)
