"""Replay's restamping (bag.playback.Restamper, bag.cdr stamp offsets) and the replay options,
without DDS: messages serialized by the independent ``rosbags`` serializer, read back by it."""
from __future__ import annotations

import argparse

import pytest

from orthoglide_ros.bag import DecodeError
from orthoglide_ros.bag.cdr import starts_with_header, stamp_offsets
from orthoglide_ros.bag.definitions import full_definition
from orthoglide_ros.bag.playback import Restamper
from orthoglide_ros.bag.reader import Channel, Schema
from orthoglide_ros.cli import build_parser
from orthoglide_ros.cli.bag import replay_arguments
from support.synthetic import STORE

T = STORE.types
RECORDED_NS = 1_700_000_000_123_456_789     # log time of the message in the bag
STAMP_NS = RECORDED_NS - 2_000_000          # stamped 2 ms before it was received
LIVE_NS = 1_800_000_000_987_654_321         # when the replay publishes it
TYPES = ['nav_msgs/msg/Path', 'geometry_msgs/msg/PointStamped', 'std_msgs/msg/Float64',
         'trajectory_msgs/msg/JointTrajectory', 'diagnostic_msgs/msg/DiagnosticStatus']


def time_of(ns: int):
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(ns: int, frame: str = 'orthoglide_base'):
    return T['std_msgs/msg/Header'](stamp=time_of(ns), frame_id=frame)


def ns_of(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def path(stamps: list[int]) -> bytes:
    pose = T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=0.01, y=0.02, z=0.03),
                                       orientation=T['geometry_msgs/msg/Quaternion'](x=0, y=0, z=0, w=1))
    poses = [T['geometry_msgs/msg/PoseStamped'](header=header(ns, 'f' * i), pose=pose)
             for i, ns in enumerate(stamps)]
    return bytes(STORE.serialize_cdr(T['nav_msgs/msg/Path'](header=header(STAMP_NS), poses=poses),
                                     'nav_msgs/msg/Path'))


def restamper(enabled: bool = True) -> Restamper:
    schemas = {i: Schema(i, name, 'ros2msg', full_definition(name)) for i, name in enumerate(TYPES, 1)}
    channels = {i: Channel(i, f'/topic{i}', i, 'cdr', {}, name) for i, name in enumerate(TYPES, 1)}
    return Restamper(channels, schemas, enabled)


def test_types_that_start_with_a_header() -> None:
    starting = {name: starts_with_header(full_definition(name)) for name in TYPES}
    assert starting == {'nav_msgs/msg/Path': True, 'geometry_msgs/msg/PointStamped': True,
                        'std_msgs/msg/Float64': False, 'trajectory_msgs/msg/JointTrajectory': True,
                        'diagnostic_msgs/msg/DiagnosticStatus': False}
    assert not starts_with_header('# std_msgs/Header header\nfloat64 data\n')


def test_a_path_and_its_poses_move_onto_the_live_clock() -> None:
    """Every non-zero stamp keeps its offset from the recorded arrival; unset (0) stays 0."""
    data = path([STAMP_NS, 0, STAMP_NS + 5])
    out = STORE.deserialize_cdr(restamper()(1, data, RECORDED_NS, LIVE_NS), 'nav_msgs/msg/Path')
    shift = LIVE_NS - RECORDED_NS
    assert ns_of(out.header.stamp) == STAMP_NS + shift
    assert [ns_of(p.header.stamp) for p in out.poses] == [STAMP_NS + shift, 0, STAMP_NS + 5 + shift]
    assert [p.header.frame_id for p in out.poses] == ['', 'f', 'ff']
    assert out.header.frame_id == 'orthoglide_base' and out.poses[2].pose.position.z == 0.03
    assert len(stamp_offsets('nav_msgs/msg/Path', data)) == 4


def test_a_setpoint_is_restamped_and_a_float_is_not() -> None:
    point = T['geometry_msgs/msg/PointStamped'](header=header(STAMP_NS),
                                                 point=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0))
    data = bytes(STORE.serialize_cdr(point, 'geometry_msgs/msg/PointStamped'))
    out = STORE.deserialize_cdr(restamper()(2, data, RECORDED_NS, LIVE_NS),
                                'geometry_msgs/msg/PointStamped')
    assert ns_of(out.header.stamp) == STAMP_NS + LIVE_NS - RECORDED_NS and out.point.z == 3.0
    scale = bytes(STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=0.5), 'std_msgs/msg/Float64'))
    assert restamper()(3, scale, RECORDED_NS, LIVE_NS) == scale
    assert restamper().stamped(2) and not restamper().stamped(3)


def test_disabled_keeps_the_recorded_bytes() -> None:
    data = path([STAMP_NS])
    assert restamper(enabled=False)(1, data, RECORDED_NS, LIVE_NS) == data
    assert not restamper(enabled=False).stamped(1)


def test_a_message_too_short_for_its_stamps_is_refused() -> None:
    data = path([STAMP_NS, STAMP_NS])
    with pytest.raises(DecodeError):
        restamper()(1, data[:-60], RECORDED_NS, LIVE_NS)
    with pytest.raises(DecodeError):
        restamper()(2, data[:9], RECORDED_NS, LIVE_NS)


def replay_options(*extra: str) -> argparse.Namespace:
    return build_parser().parse_args(['replay', 'bags/demo.mcap', *extra])


def test_replay_restamps_by_default_and_keep_stamps_turns_it_off() -> None:
    assert 'replay.restamp:=true' in replay_arguments(replay_options())
    assert 'replay.restamp:=false' in replay_arguments(replay_options('--keep-stamps'))
