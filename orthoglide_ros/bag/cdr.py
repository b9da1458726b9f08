"""Decoding of the CDR messages the checker reads (little-endian XCDR1, as Fast DDS sends them).

A message is a 4-byte encapsulation header (``00 01``: CDR little endian) and the fields in
order; a primitive is aligned to its size counted from the end of the header; a string is a
u32 length (with the terminating NUL) and its bytes; a sequence a u32 count and its elements.
Only the types of the suite that the checker needs are decoded (``DECODERS``), each into a
small named tuple; anything malformed raises :class:`DecodeError`.
"""
from __future__ import annotations

import struct
from typing import Any, Callable, NamedTuple

import numpy as np

from .errors import DecodeError, UnknownSchemaError

_ORIGIN = 4
_UINT32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
_VECTOR3 = struct.Struct('<3d')
_TWIST = struct.Struct('<6d')
_POSE = struct.Struct('<7d')
_DOUBLE = struct.Struct('<d')


class JointStateMsg(NamedTuple):
    stamp_ns: int
    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]


class TrajectoryMsg(NamedTuple):
    """JointTrajectory or MultiDOFJointTrajectory: rows of [t, position.., velocity.., acceleration..].

    For a MultiDOFJointTrajectory the row holds the first transform's translation and the
    first twists' linear parts (the tool point P, its velocity and acceleration).
    """

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    table: np.ndarray


class PointMsg(NamedTuple):
    """PointStamped, or TwistStamped's linear velocity."""

    stamp_ns: int
    frame_id: str
    point: tuple[float, float, float]


class Float64Msg(NamedTuple):
    data: float


class StatusMsg(NamedTuple):
    level: int
    name: str
    message: str
    hardware_id: str
    values: dict[str, str]


class DiagnosticArrayMsg(NamedTuple):
    stamp_ns: int
    status: list[StatusMsg]


class PathMsg(NamedTuple):
    stamp_ns: int
    frame_id: str
    points: np.ndarray          # (N, 3) positions of the poses


def _align(position: int, size: int) -> int:
    return position + (-(position - _ORIGIN) % size)


def _count(data: bytes, position: int) -> tuple[int, int]:
    position = _align(position, 4)
    return _UINT32.unpack_from(data, position)[0], position + 4


def _string(data: bytes, position: int) -> tuple[str, int]:
    length, position = _count(data, position)
    end = position + length
    if length == 0 or end > len(data):
        raise DecodeError('string length runs past the end of the message')
    return data[position:end - 1].decode(), end


def _strings(data: bytes, position: int) -> tuple[tuple[str, ...], int]:
    count, position = _count(data, position)
    items = []
    for _ in range(count):
        item, position = _string(data, position)
        items.append(item)
    return tuple(items), position


def _doubles(data: bytes, position: int) -> tuple[tuple[float, ...], int]:
    count, position = _count(data, position)
    if count == 0:
        return (), position
    position = _align(position, 8)
    return struct.unpack_from(f'<{count}d', data, position), position + 8 * count


def _header(data: bytes, position: int = _ORIGIN) -> tuple[int, str, int]:
    """std_msgs/Header: (stamp ns, frame_id, position after it)."""
    sec, nanosec = _TIME.unpack_from(data, position)
    frame_id, position = _string(data, position + 8)
    return sec * 1_000_000_000 + nanosec, frame_id, position


def _duration(data: bytes, position: int) -> tuple[float, int]:
    position = _align(position, 4)
    sec, nanosec = _TIME.unpack_from(data, position)
    return sec + nanosec * 1e-9, position + 8


def decode_joint_state(data: bytes) -> JointStateMsg:
    stamp, _, position = _header(data)
    names, position = _strings(data, position)
    positions, position = _doubles(data, position)
    velocities, _ = _doubles(data, position)
    return JointStateMsg(stamp, names, positions, velocities)


def decode_joint_trajectory(data: bytes) -> TrajectoryMsg:
    stamp, frame_id, position = _header(data)
    names, position = _strings(data, position)
    count, position = _count(data, position)
    rows = []
    for _ in range(count):
        positions, position = _doubles(data, position)
        velocities, position = _doubles(data, position)
        accelerations, position = _doubles(data, position)
        _, position = _doubles(data, position)          # effort
        time_from_start, position = _duration(data, position)
        if not len(positions) == len(velocities) == len(accelerations) == len(names):
            raise DecodeError('a trajectory point has fewer values than joints '
                              '(positions, velocities and accelerations are required)')
        rows.append((time_from_start, *positions, *velocities, *accelerations))
    return TrajectoryMsg(stamp, frame_id, names, np.array(rows, dtype=np.float64).reshape(
        count, 1 + 3 * len(names)))


def _vectors(data: bytes, position: int, layout: struct.Struct) -> tuple[list[tuple], int]:
    count, position = _count(data, position)
    position = _align(position, 8)
    items = []
    for _ in range(count):
        items.append(layout.unpack_from(data, position))
        position += layout.size
    return items, position


def decode_multi_dof_trajectory(data: bytes) -> TrajectoryMsg:
    stamp, frame_id, position = _header(data)
    names, position = _strings(data, position)
    count, position = _count(data, position)
    rows = []
    for _ in range(count):
        transforms, position = _vectors(data, position, _POSE)
        velocities, position = _vectors(data, position, _TWIST)
        accelerations, position = _vectors(data, position, _TWIST)
        time_from_start, position = _duration(data, position)
        if not (transforms and velocities and accelerations):
            raise DecodeError('a Cartesian trajectory point needs a transform, a velocity and an '
                              'acceleration')
        rows.append((time_from_start, *transforms[0][:3], *velocities[0][:3], *accelerations[0][:3]))
    return TrajectoryMsg(stamp, frame_id, names, np.array(rows, dtype=np.float64).reshape(count, 10))


def decode_stamped_vector(data: bytes) -> PointMsg:
    """PointStamped's point or TwistStamped's linear velocity: both are a header and 3 doubles."""
    stamp, frame_id, position = _header(data)
    return PointMsg(stamp, frame_id, _VECTOR3.unpack_from(data, _align(position, 8)))


def decode_float64(data: bytes) -> Float64Msg:
    return Float64Msg(_DOUBLE.unpack_from(data, _ORIGIN)[0])


def _status(data: bytes, position: int) -> tuple[StatusMsg, int]:
    level = data[position]
    name, position = _string(data, position + 1)
    message, position = _string(data, position)
    hardware_id, position = _string(data, position)
    count, position = _count(data, position)
    values = {}
    for _ in range(count):
        key, position = _string(data, position)
        values[key], position = _string(data, position)
    return StatusMsg(level, name, message, hardware_id, values), position


def decode_diagnostic_status(data: bytes) -> StatusMsg:
    return _status(data, _ORIGIN)[0]


def decode_diagnostic_array(data: bytes) -> DiagnosticArrayMsg:
    stamp, _, position = _header(data)
    count, position = _count(data, position)
    statuses = []
    for _ in range(count):
        status, position = _status(data, position)
        statuses.append(status)
    return DiagnosticArrayMsg(stamp, statuses)


def decode_path(data: bytes) -> PathMsg:
    stamp, frame_id, position = _header(data)
    count, position = _count(data, position)
    points = []
    for _ in range(count):
        _, _, position = _header(data, _align(position, 4))
        position = _align(position, 8)
        points.append(_POSE.unpack_from(data, position)[:3])
        position += _POSE.size
    return PathMsg(stamp, frame_id, np.array(points, dtype=np.float64).reshape(count, 3))


DECODERS: dict[str, Callable[[bytes], Any]] = {
    'sensor_msgs/msg/JointState': decode_joint_state,
    'trajectory_msgs/msg/JointTrajectory': decode_joint_trajectory,
    'trajectory_msgs/msg/MultiDOFJointTrajectory': decode_multi_dof_trajectory,
    'geometry_msgs/msg/PointStamped': decode_stamped_vector,
    'geometry_msgs/msg/TwistStamped': decode_stamped_vector,
    'std_msgs/msg/Float64': decode_float64,
    'diagnostic_msgs/msg/DiagnosticStatus': decode_diagnostic_status,
    'diagnostic_msgs/msg/DiagnosticArray': decode_diagnostic_array,
    'nav_msgs/msg/Path': decode_path,
}


def check_encapsulation(data: bytes) -> None:
    """Little-endian plain CDR only (what ROS 2 Jazzy's Fast DDS sends for these types)."""
    if len(data) < 4 or data[0] != 0 or data[1] != 1:
        raise DecodeError(f'unsupported CDR encapsulation {bytes(data[:2]).hex() or "(none)"} '
                          '(expected 0001, little-endian CDR)')


def decoder(type_name: str) -> Callable[[bytes], Any]:
    """The decoder of ``type_name``, wrapped so that every failure is a DecodeError."""
    try:
        decode = DECODERS[type_name]
    except KeyError:
        raise UnknownSchemaError(f'no CDR decoder for {type_name}') from None

    def checked(data: bytes) -> Any:
        check_encapsulation(data)
        try:
            return decode(data)
        except DecodeError as error:
            raise DecodeError(f'{type_name}: {error}') from None
        except (struct.error, IndexError, UnicodeDecodeError, ValueError) as error:
            raise DecodeError(f'{type_name}: malformed message ({error})') from None

    return checked
