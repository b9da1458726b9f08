"""``orthoglide bag recover``: a bag cut off as a killed recorder leaves it becomes a complete,
indexed file that rosbags and the mcap library read, holding what the cut file held."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2.storage_mcap import McapReader

from orthoglide_ros.analysis.checker import check_run
from orthoglide_ros.analysis.run_data import load_run
from orthoglide_ros.bag import BagError, BagReader, BagWriter
from orthoglide_ros.bag.definitions import full_definition
from orthoglide_ros.bag.records import MAGIC, RECORD_PREFIX, Op
from orthoglide_ros.bag.recovery import recover
from support.synthetic import STORE

REFERENCE = Path(__file__).resolve().parents[2] / 'bags' / 'reference_run.mcap'
ORTHOGLIDE = str(Path(sys.executable).parent / 'orthoglide')
DATA = REFERENCE.read_bytes()


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, record size) of the top-level records of a complete MCAP file."""
    position, found = len(MAGIC), []
    while position < len(data) - len(MAGIC):
        opcode, length = RECORD_PREFIX.unpack_from(data, position)
        found.append((position, opcode, RECORD_PREFIX.size + length))
        position += RECORD_PREFIX.size + length
    return found


def cut_points() -> list[int]:
    """Where a killed recorder can leave the file: at, just after and in the middle of a record
    of every kind (header, schemas, channels, metadata, every third chunk, message indexes, data
    end, the summary), a byte before the end, and the complete file."""
    points, chunks = set(), 0
    for offset, opcode, size in records(DATA):
        chunks += opcode == Op.CHUNK
        first_of_kind = opcode not in {kind for _, kind, _ in records(DATA[:offset])}
        if first_of_kind or (opcode == Op.CHUNK and chunks % 3 == 0) or opcode == Op.DATA_END:
            points.update((offset, offset + 5, offset + size // 2))
    points.update((len(DATA) - 1, len(DATA)))
    return sorted(points)


def messages(path: Path) -> list[tuple[str, int, int, int, bytes]]:
    with BagReader(path) as reader:
        return [(m.channel.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for m in reader.messages()]


def check_result(path: Path) -> object:
    """The checker's verdict as data (the file name aside), or the error it refuses with."""
    try:
        with BagReader(path) as reader:
            data = check_run(load_run(reader)).to_json()
    except BagError as error:
        return type(error).__name__
    data.pop('bag')
    return data


def read_with_rosbags(path: Path, deserialize: bool) -> int:
    """The messages rosbags' rosbag2 MCAP storage reads (and deserializes); their number."""
    storage = McapReader(path)
    storage.open()
    try:
        return sum(1 for connection, _, data in storage.messages(storage.connections)
                   if not deserialize or STORE.deserialize_cdr(data, connection.msgtype) is not None)
    finally:
        storage.close()


def read_with_mcap(path: Path, decode: bool) -> tuple[int, int, dict[str, dict[str, str]]]:
    """(statistics message count, messages read (decoded with mcap_ros2), metadata) by the mcap
    library, through the summary and its indexes."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count
        read = (sum(1 for *_, message in reader.iter_decoded_messages() if message is not None)
                if decode else sum(1 for _ in reader.iter_messages()))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return summary.statistics.message_count, read, metadata


def recover_at(cut: int, directory: Path) -> tuple[Path, Path, object]:
    """The reference bag cut at ``cut`` bytes, its recovery, and the Recovery (or the BagError)."""
    cut_file, out = directory / f'cut{cut}.mcap', directory / f'recovered{cut}.mcap'
    cut_file.write_bytes(DATA[:cut])
    try:
        return cut_file, out, recover(cut_file, out)
    except BagError as error:
        return cut_file, out, error


def test_every_cut_point_of_a_recorded_bag_is_recovered(tmp_path: Path) -> None:
    points = cut_points()
    assert len(points) > 30
    with BagReader(REFERENCE) as reader:
        parameters = reader.info.metadata['orthoglide']
        topics = {channel.topic for channel in reader.info.channels.values()}
    data_end = next(offset for offset, opcode, _ in records(DATA) if opcode == Op.DATA_END)
    last_channel = max(offset + size for offset, opcode, size in records(DATA)
                       if opcode == Op.CHANNEL and offset < data_end)
    recovered_any = with_parameters = 0
    for cut in points:
        cut_file, out, result = recover_at(cut, tmp_path)
        if isinstance(result, BagError):     # cut inside the header: nothing to recover
            assert cut < records(DATA)[1][0], (cut, result)
            assert not out.exists()
            continue
        source = messages(cut_file)
        assert messages(out) == source, cut
        with BagReader(cut_file) as reader:
            assert result.truncation == reader.info.truncation
            kept = {name: values for name, values in reader.info.metadata.items() if name != 'rosbag2'}
        assert result.messages == len(source)
        assert read_with_rosbags(out, deserialize=False) == len(source), cut
        count, read, metadata = read_with_mcap(out, decode=False)
        assert count == read == len(source), cut
        with BagReader(out) as reader:
            assert reader.info.has_summary and not reader.info.truncated
            assert metadata == reader.info.metadata and 'rosbag2' in metadata
            assert {n: v for n, v in metadata.items() if n not in ('rosbag2', 'orthoglide_recovery')} == kept
            if cut >= last_channel:      # past the last channel record: every topic is there
                assert {c.topic for c in reader.info.channels.values()} == topics
        if 'orthoglide' in kept:
            assert metadata['orthoglide'] == parameters
            with_parameters += 1
        recovered_any += bool(source)
    assert recovered_any > 15 and with_parameters > 15


def test_recovered_bags_decode_and_check_as_the_cut_ones(tmp_path: Path) -> None:
    """Both independent readers decode every recovered message; the checker's verdict is the
    cut bag's (a cut-off run stays cut off: 'bag complete' fails on both)."""
    chunks = [offset for offset, opcode, _ in records(DATA) if opcode == Op.CHUNK]
    data_end = next(offset for offset, opcode, _ in records(DATA) if opcode == Op.DATA_END)
    for cut in (chunks[0] + 50, chunks[len(chunks) // 2] + 7, data_end + 40, len(DATA)):
        cut_file, out, result = recover_at(cut, tmp_path)
        assert not isinstance(result, BagError), result
        count = len(messages(cut_file))
        assert read_with_rosbags(out, deserialize=True) == count
        assert read_with_mcap(out, decode=True)[:2] == (count, count)
        assert check_result(out) == check_result(cut_file), cut


def test_the_command_line_summary_and_check_agree(tmp_path: Path) -> None:
    chunks = [offset for offset, opcode, _ in records(DATA) if opcode == Op.CHUNK]
    cut_file, out = tmp_path / 'killed.mcap', tmp_path / 'recovered.mcap'
    cut_file.write_bytes(DATA[:chunks[-3] + 100])      # a recorder killed mid-chunk
    result = subprocess.run([ORTHOGLIDE, 'bag', 'recover', str(cut_file), str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip()
    assert '\n' not in line and line.startswith('recovered ') and 'lost the last 100 bytes' in line
    assert f'truncated at byte {chunks[-3]}' in line
    as_json = subprocess.run([ORTHOGLIDE, 'bag', 'recover', str(cut_file), str(tmp_path / 'b.mcap'),
                              '--json'], capture_output=True, text=True, timeout=120)
    data = json.loads(as_json.stdout)
    assert data['lost_bytes'] == 100 and data['messages'] == len(messages(cut_file))
    checks = [subprocess.run([ORTHOGLIDE, 'check', str(path), '--json'], capture_output=True,
                             text=True, timeout=300) for path in (cut_file, out)]
    assert checks[0].returncode == checks[1].returncode == 1     # 'bag complete' fails on both
    reports = [json.loads(check.stdout) for check in checks]
    for report in reports:
        report.pop('bag')
    assert reports[0] == reports[1]
    assert reports[1]['complete'] is False and f'byte {chunks[-3]}' in reports[1]['truncation']


def corrupted_chunk() -> bytes:
    """The reference bag with one byte of its third chunk's compressed payload flipped."""
    offset, _, size = [r for r in records(DATA) if r[1] == Op.CHUNK][2]
    middle = offset + size // 2
    return DATA[:middle] + bytes([DATA[middle] ^ 0xFF]) + DATA[middle + 1:]


@pytest.mark.parametrize('content, reason', [
    (b'', 'empty'),
    (b'not an mcap file at all', 'not an MCAP file'),
    (DATA[:12], 'truncated inside the MCAP header'),
    (corrupted_chunk(), 'chunk at offset'),
])
def test_unreadable_input_exits_2_with_one_line(tmp_path: Path, content: bytes, reason: str) -> None:
    source, out = tmp_path / 'bad.mcap', tmp_path / 'out.mcap'
    source.write_bytes(content)
    result = subprocess.run([ORTHOGLIDE, 'bag', 'recover', str(source), str(out)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and reason in result.stderr, result.stderr
    assert not out.exists() and not (tmp_path / 'out.mcap.partial').exists()


def test_an_existing_output_is_refused(tmp_path: Path) -> None:
    out = tmp_path / 'out.mcap'
    out.write_bytes(b'keep me')
    result = subprocess.run([ORTHOGLIDE, 'bag', 'recover', str(REFERENCE), str(out)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'exists' in result.stderr
    assert out.read_bytes() == b'keep me'


def test_a_complete_bag_is_copied_whole_with_its_attachments(tmp_path: Path) -> None:
    source = tmp_path / 'with_attachment.mcap'
    with BagWriter(source, chunk_size=256) as writer:
        channel = writer.add_channel('/speed_scale', 'std_msgs/msg/Float64',
                                     full_definition('std_msgs/msg/Float64'))
        writer.add_metadata('orthoglide', {'parameters': '{}', 'node': 'test'})
        writer.add_attachment('setup.yaml', 'application/yaml', b'machine: {}\n', 5, 6)
        for index in range(50):
            writer.write(channel.id, 1_000 + index, b'\x00\x01\x00\x00' + bytes(8), sequence=index)
    complete = tmp_path / 'complete_copy.mcap'
    assert recover(source, complete).summary().endswith('lost nothing (the source was complete)')
    cut = tmp_path / 'cut.mcap'
    written = source.read_bytes()
    chunks = [(offset, size) for offset, opcode, size in records(written) if opcode == Op.CHUNK]
    assert len(chunks) > 3
    cut.write_bytes(written[:chunks[3][0] + chunks[3][1] // 2])     # killed writing chunk 4
    recovered = tmp_path / 'recovered.mcap'
    result = recover(cut, recovered)
    assert result.attachments == 1 and 0 < result.messages < 50
    for path in (complete, recovered):
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            attachments = list(reader.iter_attachments())
            assert reader.get_summary().statistics.attachment_count == 1
        assert [(a.name, a.media_type, a.data, a.log_time, a.create_time) for a in attachments] == \
            [('setup.yaml', 'application/yaml', b'machine: {}\n', 5, 6)]
        with BagReader(path) as ours:
            assert [a.name for a in ours.info.attachments] == ['setup.yaml']
    assert messages(complete) == messages(source)
    assert messages(recovered) == messages(cut)
