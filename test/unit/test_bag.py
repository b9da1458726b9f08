"""orthoglide_ros.bag without DDS: writer/reader round trip, independent readers, malformed and
truncated files, message definitions, QoS YAML and the CDR decoders."""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2.storage_mcap import McapReader

from orthoglide_ros.bag import (
    BagError, BagReader, BagWriter, CorruptBagError, DecodeError, DefinitionNotFoundError,
    EmptyBagError, NotMcapError, TruncatedBagError, UnknownSchemaError, cdr,
)
from orthoglide_ros.bag.definitions import SEPARATOR, dependencies, full_definition
from orthoglide_ros.bag.qos import (
    QosProfile, offered_qos_yaml, parse_offered_qos, subscription_request,
)
from orthoglide_ros.bag.records import MAGIC
from support.synthetic import STORE, cartesian_trajectory, joint_trajectory, serialize

JOINT_STATE = 'sensor_msgs/msg/JointState'
TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'
STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'


def joint_state(index: int) -> bytes:
    types = STORE.types
    message = types[JOINT_STATE](
        header=types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](sec=index, nanosec=7),
                                            frame_id='base'),
        name=['actuator_x', 'actuator_y', 'actuator_z'], position=np.array([0.3, 0.31, index * 1e-3]),
        velocity=np.array([0.0, 0.1, 0.2]), effort=np.zeros(0))
    return serialize(message, JOINT_STATE)


def status(level: int, reason: str) -> bytes:
    types = STORE.types
    return serialize(types[STATUS](level=level, name='/guard', message='m', hardware_id='h', values=[
        types['diagnostic_msgs/msg/KeyValue'](key='state', value='ready'),
        types['diagnostic_msgs/msg/KeyValue'](key='reason', value=reason)]), STATUS)


def write_sample(path: Path, count: int = 500, **options) -> dict[str, list[bytes]]:
    """Two topics, ``count`` joint states and a status every 50; returns what was written."""
    written: dict[str, list[bytes]] = {'/joint_states': [], '/guard_status': []}
    with BagWriter(path, **options) as writer:
        writer.add_metadata('orthoglide', {'parameters': '{"machine.leg_length": 0.31}'})
        states = writer.add_channel('/joint_states', JOINT_STATE, full_definition(JOINT_STATE),
                                    [QosProfile(depth=50)], 'RIHS01_abc')
        statuses = writer.add_channel('/guard_status', STATUS, full_definition(STATUS),
                                      [QosProfile(depth=1, durability='transient_local')])
        for index in range(count):
            data = joint_state(index)
            writer.write(states.id, 1_000_000_000 + index * 2_000_000, data)
            written['/joint_states'].append(data)
            if index % 50 == 0:
                data = status(index % 3, f'r{index}')
                writer.write(statuses.id, 1_000_000_001 + index * 2_000_000, data)
                written['/guard_status'].append(data)
    return written


def test_round_trip_keeps_every_message_and_the_metadata(tmp_path: Path) -> None:
    path = tmp_path / 'a.mcap'
    written = write_sample(path)
    with BagReader(path) as reader:
        info = reader.info
        assert info.has_summary and not info.truncated
        assert info.message_count == 510
        assert info.metadata['orthoglide'] == {'parameters': '{"machine.leg_length": 0.31}'}
        assert 'serialized_metadata' in info.metadata['rosbag2']
        channels = info.channels_by_topic()
        assert channels['/joint_states'].type_name == JOINT_STATE
        assert channels['/joint_states'].metadata['topic_type_hash'] == 'RIHS01_abc'
        assert channels['/guard_status'].offered_qos == [QosProfile(depth=1, durability='transient_local')]
        assert info.schemas[channels['/joint_states'].schema_id].data == full_definition(JOINT_STATE)
        read: dict[str, list[bytes]] = {'/joint_states': [], '/guard_status': []}
        for message in reader.messages():
            read[message.channel.topic].append(message.data)
        assert read == written
        assert [m.data for m in reader.messages(['/guard_status'])] == written['/guard_status']
    assert info.start_time == 1_000_000_000 and info.end_time == 1_000_000_000 + 499 * 2_000_000


def test_independent_readers_decode_every_message(tmp_path: Path) -> None:
    """rosbags (its rosbag2 MCAP storage) and the mcap library with mcap_ros2 decode everything."""
    path = tmp_path / 'a.mcap'
    write_sample(path, chunk_size=4096)
    storage = McapReader(path)
    storage.open()
    decoded = [STORE.deserialize_cdr(data, connection.msgtype)
               for connection, _, data in storage.messages(storage.connections)]
    qos = {c.topic: c.ext.offered_qos_profiles[0] for c in storage.connections}
    storage.close()
    assert len(decoded) == 510
    assert [round(m.position[2], 6) for m in decoded if hasattr(m, 'position')] == \
        [round(i * 1e-3, 6) for i in range(500)]
    assert qos['/guard_status'].durability.name == 'TRANSIENT_LOCAL' and qos['/joint_states'].depth == 50
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == 510 and len(summary.chunk_indexes) > 1
        assert reader.get_header().profile == 'ros2'
        messages = list(reader.iter_decoded_messages())
    assert len(messages) == 510
    assert {schema.encoding for schema, *_ in messages} == {'ros2msg'}
    assert {channel.message_encoding for _, channel, *_ in messages} == {'cdr'}
    levels = [decoded.level for _, channel, _, decoded in messages if channel.topic == '/guard_status']
    assert levels == [i * 50 % 3 for i in range(10)]


def test_rosbag2_metadata_record_describes_the_bag(tmp_path: Path) -> None:
    import yaml
    path = tmp_path / 'a.mcap'
    write_sample(path)
    with BagReader(path) as reader:
        document = yaml.safe_load(reader.info.metadata['rosbag2']['serialized_metadata'])
    assert document['version'] == 9 and document['storage_identifier'] == 'mcap'
    assert document['message_count'] == 510 and document['relative_file_paths'] == ['a.mcap']
    topics = {t['topic_metadata']['name']: t for t in document['topics_with_message_count']}
    assert topics['/joint_states']['message_count'] == 500
    assert topics['/joint_states']['topic_metadata']['serialization_format'] == 'cdr'
    assert topics['/guard_status']['topic_metadata']['offered_qos_profiles'][0]['durability'] == 'transient_local'
    assert document['duration']['nanoseconds'] == 499 * 2_000_000


def test_definitions_concatenate_dependencies_once_depth_first_sorted() -> None:
    text = full_definition(JOINT_STATE)
    assert text.startswith('# This is a message')
    headers = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert headers == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert text.count(SEPARATOR) == 2
    trajectory = full_definition('trajectory_msgs/msg/MultiDOFJointTrajectory')
    names = [line[5:] for line in trajectory.splitlines() if line.startswith('MSG: ')]
    assert len(names) == len(set(names))
    assert names[:2] == ['std_msgs/Header', 'builtin_interfaces/Time']   # depth first
    assert dependencies('Point position\nfloat64 x\n# Foo bar\nstd_msgs/Header h\n', 'geometry_msgs') == \
        ['geometry_msgs/Point', 'std_msgs/Header']
    with pytest.raises(DefinitionNotFoundError, match='no_such_msgs/msg/Thing'):
        full_definition('no_such_msgs/msg/Thing')
    with pytest.raises(DefinitionNotFoundError, match='not a message type'):
        full_definition('JointState')


def test_qos_yaml_round_trip_and_legacy_integers() -> None:
    profiles = [QosProfile(depth=200), QosProfile(depth=1, durability='transient_local',
                                                  reliability='best_effort', deadline_ns=1_500_000_000)]
    text = offered_qos_yaml(profiles)
    assert '- history: keep_last\n  depth: 200\n  reliability: reliable\n' in text
    assert 'sec: 9223372036\n    nsec: 854775807' in text
    assert parse_offered_qos(text) == profiles
    legacy = text.replace('keep_last', '1').replace('reliable', '1').replace('volatile', '2')
    assert parse_offered_qos(legacy)[0] == profiles[0]
    assert offered_qos_yaml([]) == '' and parse_offered_qos('') == []
    with pytest.raises(BagError, match='not valid YAML'):
        parse_offered_qos('- [unclosed')
    assert subscription_request(profiles) == ('best_effort', 'volatile')
    assert subscription_request([QosProfile(durability='transient_local')]) == ('reliable', 'transient_local')


@pytest.mark.parametrize('content, error, message', [
    (b'', EmptyBagError, 'empty'),
    (b'hello, this is not a bag\n', NotMcapError, 'not an MCAP file'),
    (MAGIC[:5], TruncatedBagError, 'header'),
    (MAGIC + b'\x01\x40\x00\x00\x00\x00\x00\x00\x00\x04\x00', TruncatedBagError, 'header'),
])
def test_malformed_files_are_refused_with_a_reason(tmp_path: Path, content: bytes, error: type,
                                                   message: str) -> None:
    path = tmp_path / 'bad.mcap'
    path.write_bytes(content)
    with pytest.raises(error, match=message):
        BagReader(path)


def test_wrong_profile_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / 'other.mcap'
    header = struct.pack('<I', 8) + b'protobuf' + struct.pack('<I', 0)
    path.write_bytes(MAGIC + struct.pack('<BQ', 1, len(header)) + header)
    with pytest.raises(UnknownSchemaError, match="profile 'protobuf'"):
        BagReader(path)
    with pytest.raises(NotMcapError, match='cannot open'):
        BagReader(tmp_path / 'missing.mcap')


def test_corrupt_chunk_is_reported(tmp_path: Path) -> None:
    path = tmp_path / 'a.mcap'
    write_sample(path, count=50)
    data = bytearray(path.read_bytes())
    chunk = data.index(b'zstd') + 4 + 8 + 20       # inside the compressed records of the first chunk
    data[chunk] ^= 0xFF
    path.write_bytes(bytes(data))
    with BagReader(path) as reader, pytest.raises(CorruptBagError, match='chunk at offset'):
        list(reader.messages())


def test_truncated_file_reads_every_complete_chunk(tmp_path: Path) -> None:
    full = tmp_path / 'full.mcap'
    written = write_sample(full, count=2000, chunk_size=8192)
    data = full.read_bytes()
    with open(full, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 5
    per_chunk = []
    with BagReader(full) as reader:
        for chunk in chunks:
            per_chunk.append(sum(1 for m in reader.messages()
                                 if chunk.message_start_time <= m.log_time <= chunk.message_end_time))
    for cut_chunk in (1, 3, len(chunks) - 1):
        chunk = chunks[cut_chunk]
        cut = chunk.chunk_start_offset + chunk.chunk_length // 2     # inside this chunk
        path = tmp_path / f'cut{cut_chunk}.mcap'
        path.write_bytes(data[:cut])
        with BagReader(path) as reader:
            assert reader.info.truncated and not reader.info.has_summary
            assert f'truncated at byte {chunk.chunk_start_offset}' in reader.info.truncation
            messages = list(reader.messages())
        expected = sum(per_chunk[:cut_chunk])
        assert len(messages) == reader.info.message_count == expected
        states = [m.data for m in messages if m.channel.topic == '/joint_states']
        assert states == written['/joint_states'][:len(states)]
        assert reader.info.metadata['orthoglide']['parameters'].startswith('{')
    header_only = tmp_path / 'header_only.mcap'
    header_only.write_bytes(data[:chunks[0].chunk_start_offset])
    with BagReader(header_only) as reader:
        assert reader.info.truncated and reader.info.message_count == 0


def test_writer_refuses_use_after_close_and_existing_files(tmp_path: Path) -> None:
    path = tmp_path / 'a.mcap'
    writer = BagWriter(path)
    channel = writer.add_channel('/x', JOINT_STATE, full_definition(JOINT_STATE))
    writer.close()
    writer.close()     # idempotent
    with pytest.raises(BagError, match='closed'):
        writer.write(channel.id, 1, joint_state(0))
    with pytest.raises(BagError, match='cannot create'):
        BagWriter(path)


def test_chunks_are_written_by_age_while_the_writer_is_open(tmp_path: Path) -> None:
    """A chunk older than chunk_interval reaches the file without further messages."""
    import time
    path = tmp_path / 'a.mcap'
    writer = BagWriter(path, chunk_interval=0.05)
    channel = writer.add_channel('/joint_states', JOINT_STATE, full_definition(JOINT_STATE))
    writer.write(channel.id, 5, joint_state(1))
    deadline = time.monotonic() + 10.0
    while b'zstd' not in path.read_bytes():
        assert time.monotonic() < deadline, 'the chunk was not written'
        time.sleep(0.01)
    with BagReader(path) as reader:      # still open: readable as a truncated bag
        assert reader.info.truncated and reader.info.message_count == 1
    writer.close()


def test_cdr_decoders_match_the_rosbags_serializer() -> None:
    state = cdr.decoder(JOINT_STATE)(joint_state(42))
    assert state.stamp_ns == 42_000_000_007 and state.names == ('actuator_x', 'actuator_y', 'actuator_z')
    assert state.position == pytest.approx((0.3, 0.31, 0.042)) and state.velocity == (0.0, 0.1, 0.2)
    offsets = np.array([0.0, 0.001, 0.002])
    rho = np.arange(9.0).reshape(3, 3)
    chunk = cdr.decoder(TRAJECTORY)(serialize(joint_trajectory(5_000_000_123, offsets, rho, rho + 10, rho + 20),
                                              TRAJECTORY))
    assert chunk.stamp_ns == 5_000_000_123 and chunk.names == ('actuator_x', 'actuator_y', 'actuator_z')
    assert chunk.table.shape == (3, 10)
    np.testing.assert_allclose(chunk.table[:, 0], offsets)
    np.testing.assert_array_equal(chunk.table[:, 1:4], rho)
    np.testing.assert_array_equal(chunk.table[:, 7:10], rho + 20)
    multi = cdr.decoder('trajectory_msgs/msg/MultiDOFJointTrajectory')(serialize(
        cartesian_trajectory(9, offsets, rho * 0.01, rho * 0.1, rho, 'orthoglide_base'),
        'trajectory_msgs/msg/MultiDOFJointTrajectory'))
    assert multi.frame_id == 'orthoglide_base' and multi.names == ('tool',)
    np.testing.assert_array_equal(multi.table[:, 1:4], rho * 0.01)
    np.testing.assert_array_equal(multi.table[:, 4:7], rho * 0.1)
    decoded = cdr.decoder(STATUS)(status(2, 'kappa 7.9 > 7.5'))
    assert decoded.level == 2 and decoded.values == {'state': 'ready', 'reason': 'kappa 7.9 > 7.5'}
    types = STORE.types
    array = cdr.decoder('diagnostic_msgs/msg/DiagnosticArray')(serialize(types['diagnostic_msgs/msg/DiagnosticArray'](
        header=types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](sec=1, nanosec=2), frame_id=''),
        status=[STORE.deserialize_cdr(status(1, 'a'), STATUS), STORE.deserialize_cdr(status(0, 'b'), STATUS)]),
        'diagnostic_msgs/msg/DiagnosticArray'))
    assert array.stamp_ns == 1_000_000_002 and [s.values['reason'] for s in array.status] == ['a', 'b']
    pose = types['geometry_msgs/msg/PoseStamped'](header=types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=3, nanosec=0), frame_id='f'),
        pose=types['geometry_msgs/msg/Pose'](position=types['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0),
                                             orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)))
    path = cdr.decoder('nav_msgs/msg/Path')(serialize(types['nav_msgs/msg/Path'](
        header=pose.header, poses=[pose, pose]), 'nav_msgs/msg/Path'))
    np.testing.assert_array_equal(path.points, [[1, 2, 3], [1, 2, 3]])
    assert cdr.decoder('std_msgs/msg/Float64')(serialize(types['std_msgs/msg/Float64'](data=0.25),
                                                         'std_msgs/msg/Float64')).data == 0.25


@pytest.mark.parametrize('data, message', [
    (b'', 'too short for a CDR message'), (b'\x01\x00\x00\x00' + bytes(40), 'encapsulation'),
    (b'\x00\x01\x00\x00\x01\x00', 'malformed'),
])
def test_cdr_decoders_refuse_malformed_messages(data: bytes, message: str) -> None:
    with pytest.raises(DecodeError, match=message):
        cdr.decoder(JOINT_STATE)(data)
    with pytest.raises(DecodeError):
        cdr.decoder(JOINT_STATE)(joint_state(3)[:30])
    with pytest.raises(UnknownSchemaError, match='no CDR decoder'):
        cdr.decoder('sensor_msgs/msg/Image')


def test_batch_decoding_matches_one_by_one_and_isolates_bad_messages() -> None:
    offsets = np.array([0.0, 0.001])
    rho = np.arange(6.0).reshape(2, 3)
    messages = [serialize(joint_trajectory(i, offsets, rho + i, rho, rho), TRAJECTORY) for i in range(5)]
    other_names = STORE.deserialize_cdr(messages[0], TRAJECTORY)
    other_names.joint_names = ['actuator_z', 'actuator_y', 'actuator_x']     # same length, other structure
    messages.append(serialize(other_names, TRAJECTORY))
    messages.append(messages[1][:-9])                                          # cut short
    batches, errors = cdr.decode_batch(TRAJECTORY, messages)
    assert [index for index, _ in errors] == [6]
    assert sorted(len(b.indices) for b in batches) == [1, 5]
    one_by_one = cdr.decoder(TRAJECTORY)
    for batch in batches:
        for row, index in enumerate(batch.indices):
            single = one_by_one(messages[index])
            assert batch.layout.names == single.names and batch.stamps[row] == single.stamp_ns
            np.testing.assert_array_equal(batch.values[row].reshape(2, 9), single.table[:, 1:])
            np.testing.assert_allclose(batch.durations[row], single.table[:, 0])
    states, errors = cdr.decode_batch(JOINT_STATE, [joint_state(i) for i in range(100)])
    assert errors == [] and len(states) == 1
    np.testing.assert_allclose(states[0].values[:, 2], np.arange(100) * 1e-3)


def test_joint_states_with_varying_effort_decode_in_one_batch() -> None:
    """The driver's effort changes every message: it must not split the batch (one per message
    made the checker quadratic in the number of joint states)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from orthoglide_ros.bag.cdr import decode_batch
    messages = [serialize_message(JointState(name=['actuator_x', 'actuator_y', 'actuator_z'],
                                             position=[0.3, 0.31, 0.32 + i * 1e-6],
                                             velocity=[0.0, 0.1, 0.2], effort=[i * 0.5, -i, 2.0 * i]))
                for i in range(500)]
    batches, errors = decode_batch('sensor_msgs/msg/JointState', messages)
    assert not errors and len(batches) == 1
    assert batches[0].values[:, 2] == pytest.approx(0.32 + np.arange(500) * 1e-6)
