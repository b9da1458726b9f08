"""Conversions between ROS messages and the pure core's chunks, with the checks of the edge.

A malformed message raises MessageError with a reason a user can act on; the node reports it
on its status topic and keeps running.
"""
from __future__ import annotations

import math
import struct
from typing import Callable, NamedTuple

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Transform, Twist
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory,
                                 MultiDOFJointTrajectoryPoint)

from orthoglide_ros.bag.cdr import (
    TrajectoryMsg, decoder, decode_joint_trajectory, decode_tool_trajectory,
    encode_joint_trajectory, encode_multi_dof_trajectory, joint_state_layout, trajectory_head,
)
from orthoglide_ros.core.chunk import TrajectoryChunk, chunk_rows
from orthoglide_ros.core.errors import DecodeError, MessageError
from orthoglide_ros.core.machine import JOINT_NAMES, joint_order


TOOL_JOINT = 'tool'   # the single "joint" of MultiDOFJointTrajectory: the tool point P
_STAMP = struct.Struct('<iI')       # builtin_interfaces/Time in little-endian CDR
_DECODE_PATH = decoder('nav_msgs/msg/Path')


def time_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_time(ns: int) -> Time:
    """Integer nanoseconds to builtin_interfaces/Time."""
    seconds, nanoseconds = divmod(int(ns), 1_000_000_000)
    return Time(sec=seconds, nanosec=nanoseconds)


def duration_to_s(duration: Duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def s_to_duration(seconds: float) -> Duration:
    whole, nanoseconds = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return Duration(sec=whole, nanosec=nanoseconds)


def joint_chunk_to_msg(chunk: TrajectoryChunk) -> JointTrajectory:
    """A joint-space chunk as trajectory_msgs/JointTrajectory (joint names actuator_x/y/z)."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(chunk.stamp_ns)
    msg.joint_names = list(JOINT_NAMES)
    msg.points = [
        JointTrajectoryPoint(positions=p.tolist(), velocities=v.tolist(), accelerations=a.tolist(),
                             time_from_start=s_to_duration(t))
        for t, p, v, a in zip(chunk.time_from_start, chunk.positions, chunk.velocities,
                              chunk.accelerations)
    ]
    return msg


def joint_chunk_to_cdr(chunk: TrajectoryChunk) -> bytes:
    """:func:`joint_chunk_to_msg`, serialized (to publish): ~10x faster than building it."""
    return encode_joint_trajectory(chunk.stamp_ns, JOINT_NAMES, chunk.time_from_start,
                                   chunk_rows(chunk))


def _decoded(decode: Callable[[bytes], TrajectoryMsg], data: bytes
             ) -> tuple[str, tuple[str, ...], Callable[[], TrajectoryMsg]]:
    """frame_id and names of serialized chunk ``data`` and its decoding (MessageError if
    malformed: a point with the wrong counts, a message shorter than its points, no points)."""
    try:
        frame_id, names, count = trajectory_head(data)
    except (DecodeError, struct.error, UnicodeDecodeError) as error:
        raise MessageError(f'malformed message: {error}') from None

    def points() -> TrajectoryMsg:
        if not count:
            raise MessageError('the trajectory has no points')
        try:
            return decode(data)
        except (DecodeError, struct.error, IndexError) as error:
            raise MessageError(str(error)) from None
    return frame_id, names, points


def joint_chunk_from_cdr(data: bytes) -> TrajectoryChunk:
    """:func:`joint_chunk_from_msg` of a serialized JointTrajectory (a raw subscription): the
    same checks in the same order, without rclpy's message objects (docs/architecture.md)."""
    _, names, points = _decoded(decode_joint_trajectory, data)
    order = joint_order(names)
    decoded = points()
    table = decoded.table
    return TrajectoryChunk(stamp_ns=decoded.stamp_ns, time_from_start=table[:, 0],
                           positions=table[:, 1:4][:, order], velocities=table[:, 4:7][:, order],
                           accelerations=table[:, 7:10][:, order])


def joint_chunk_from_msg(msg: JointTrajectory) -> TrajectoryChunk:
    """Check and convert a JointTrajectory; velocities and accelerations are required."""
    order = joint_order(msg.joint_names)
    if not msg.points:
        raise MessageError('the trajectory has no points')
    for index, point in enumerate(msg.points):
        for field in ('positions', 'velocities', 'accelerations'):
            if len(getattr(point, field)) != 3:
                raise MessageError(f'point {index}: {field} has {len(getattr(point, field))} values, '
                                   'expected 3')
    table = np.array([[*point.positions, *point.velocities, *point.accelerations]
                      for point in msg.points], dtype=np.float64)
    return TrajectoryChunk(
        stamp_ns=time_to_ns(msg.header.stamp),
        time_from_start=np.array([duration_to_s(p.time_from_start) for p in msg.points]),
        positions=table[:, 0:3][:, order],
        velocities=table[:, 3:6][:, order],
        accelerations=table[:, 6:9][:, order],
    )


def cartesian_chunk_to_msg(chunk: TrajectoryChunk, frame_id: str) -> MultiDOFJointTrajectory:
    """A Cartesian chunk of the tool point as MultiDOFJointTrajectory (one joint, 'tool')."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(chunk.stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [TOOL_JOINT]
    points = []
    for t, p, v, a in zip(chunk.time_from_start, chunk.positions, chunk.velocities,
                          chunk.accelerations):
        transform = Transform()
        transform.translation.x, transform.translation.y, transform.translation.z = p.tolist()
        velocity, acceleration = Twist(), Twist()
        velocity.linear.x, velocity.linear.y, velocity.linear.z = v.tolist()
        acceleration.linear.x, acceleration.linear.y, acceleration.linear.z = a.tolist()
        points.append(MultiDOFJointTrajectoryPoint(
            transforms=[transform], velocities=[velocity], accelerations=[acceleration],
            time_from_start=s_to_duration(t)))
    msg.points = points
    return msg


def cartesian_chunk_to_cdr(chunk: TrajectoryChunk, frame_id: str) -> bytes:
    """:func:`cartesian_chunk_to_msg`, serialized (to publish): ~18x faster than building it."""
    return encode_multi_dof_trajectory(chunk.stamp_ns, frame_id, TOOL_JOINT, chunk.time_from_start,
                                       chunk.positions, chunk.velocities, chunk.accelerations)


def cartesian_chunk_from_cdr(data: bytes, frame_id: str) -> TrajectoryChunk:
    """:func:`cartesian_chunk_from_msg` of a serialized MultiDOFJointTrajectory (a raw
    subscription): the same checks in the same order, without rclpy's message objects."""
    frame, names, points = _decoded(decode_tool_trajectory, data)
    if frame != frame_id:
        raise MessageError(f'frame_id must be {frame_id!r}, got {frame!r}')
    if list(names) != [TOOL_JOINT]:
        raise MessageError(f'joint_names must be [{TOOL_JOINT!r}], got {list(names)}')
    decoded = points()
    table = decoded.table
    return TrajectoryChunk(stamp_ns=decoded.stamp_ns, time_from_start=table[:, 0],
                           positions=table[:, 1:4], velocities=table[:, 4:7],
                           accelerations=table[:, 7:10])


def cartesian_chunk_from_msg(msg: MultiDOFJointTrajectory, frame_id: str) -> TrajectoryChunk:
    """Check and convert a Cartesian chunk: the frame, one 'tool' joint, full derivatives."""
    if msg.header.frame_id != frame_id:
        raise MessageError(f'frame_id must be {frame_id!r}, got {msg.header.frame_id!r}')
    if list(msg.joint_names) != [TOOL_JOINT]:
        raise MessageError(f'joint_names must be [{TOOL_JOINT!r}], got {list(msg.joint_names)}')
    if not msg.points:
        raise MessageError('the trajectory has no points')
    rows = []
    for index, point in enumerate(msg.points):
        if not (len(point.transforms) == len(point.velocities) == len(point.accelerations) == 1):
            raise MessageError(f'point {index}: expected one transform, velocity and acceleration')
        p, v, a = point.transforms[0].translation, point.velocities[0].linear, point.accelerations[0].linear
        rows.append((duration_to_s(point.time_from_start), p.x, p.y, p.z, v.x, v.y, v.z, a.x, a.y, a.z))
    table = np.array(rows, dtype=np.float64)
    return TrajectoryChunk(stamp_ns=time_to_ns(msg.header.stamp), time_from_start=table[:, 0],
                           positions=table[:, 1:4], velocities=table[:, 4:7],
                           accelerations=table[:, 7:10])


def joint_state_from_msg(msg: JointState) -> tuple[int, np.ndarray, np.ndarray | None]:
    """Stamp (ns), actuator positions (3,) m and velocities (3,) m/s (None if not sent) of a
    sensor_msgs/JointState with the three actuators in any order."""
    order = joint_order(msg.name)
    if len(msg.position) != 3:
        raise MessageError(f'position has {len(msg.position)} values, expected 3')
    if len(msg.velocity) not in (0, 3):
        raise MessageError(f'velocity has {len(msg.velocity)} values, expected 3 or none')
    positions = np.asarray(msg.position, dtype=np.float64)[order]
    velocities = np.asarray(msg.velocity, dtype=np.float64)[order] if len(msg.velocity) else None
    for field, values in (('position', positions), ('velocity', velocities)):
        if values is not None and not np.all(np.isfinite(values)):
            raise MessageError(f'{field} contains NaN or Inf')
    return time_to_ns(msg.header.stamp), positions, velocities


def _value_bytes(data: bytes, position_at: int, velocity_at: int | None) -> bytes:
    """The bytes of a serialized JointState's three positions and three velocities (if any)."""
    return data[position_at:position_at + 24] + (
        b'' if velocity_at is None else data[velocity_at:velocity_at + 24])


class _Offsets(NamedTuple):
    """Where a good serialized JointState keeps its values (:class:`JointStateDecoder`)."""

    length: int                                    # bytes of the whole message
    fixed: tuple[tuple[int, int, bytes], ...]     # (start, end, bytes) outside stamp and doubles
    position_at: int                               # offset of the three positions
    velocity_at: int | None                        # of the three velocities (None: none)
    order: tuple[int, ...]                         # the joints' order in the message


class JointStateDecoder:
    """:func:`joint_state_from_msg` for serialized joint_states (a raw subscription), with
    the checks and refusals of that function, at a fraction of its cost.

    The driver's messages keep one layout (names, counts, so the byte offsets of the values):
    once a message has been deserialized and found good, a message of the same length whose
    bytes outside the stamp and the values equal it is read at those offsets (~5 us instead of
    ~50 us through rclpy's message, 500 times a second while moving). When its positions and
    velocities are also the last ones (at rest, where only the stamp and the efforts change)
    the very same arrays are returned, which tells a caller that nothing it uses changed
    (treat them as read-only). A malformed message raises MessageError each time.
    """

    def __init__(self) -> None:
        self._layout: _Offsets | None = None
        self._last: tuple[bytes, np.ndarray, np.ndarray | None] | None = None

    def decode(self, data: bytes) -> tuple[int, np.ndarray, np.ndarray | None]:
        """Stamp (ns), actuator positions (3,) m and velocities (3,) m/s or None."""
        layout = self._layout
        if layout is not None and len(data) == layout.length and all(
                data[start:end] == part for start, end, part in layout.fixed):
            sec, nanosec = _STAMP.unpack_from(data, 4)
            return sec * 1_000_000_000 + nanosec, *self._values_at(data, layout)
        msg = deserialize_message(data, JointState)
        stamp_ns, positions, velocities = joint_state_from_msg(msg)
        self._layout = layout = self._layout_of(data, msg)
        self._last = None if layout is None else (
            _value_bytes(data, layout.position_at, layout.velocity_at), positions, velocities)
        return stamp_ns, positions, velocities

    def _values_at(self, data: bytes, layout: _Offsets
                   ) -> tuple[np.ndarray, np.ndarray | None]:
        values = _value_bytes(data, layout.position_at, layout.velocity_at)
        last = self._last
        if last is not None and values == last[0]:
            return last[1], last[2]
        numbers = struct.unpack(f'<{len(values) // 8}d', values)
        if not all(map(math.isfinite, numbers[:3])):
            raise MessageError('position contains NaN or Inf')
        if not all(map(math.isfinite, numbers[3:])):
            raise MessageError('velocity contains NaN or Inf')
        positions = np.array([numbers[k] for k in layout.order])
        velocities = (np.array([numbers[3 + k] for k in layout.order])
                      if layout.velocity_at is not None else None)
        self._last = (values, positions, velocities)
        return positions, velocities

    @staticmethod
    def _layout_of(data: bytes, msg: JointState) -> _Offsets | None:
        """Where a good message keeps its values (little-endian CDR only; None otherwise)."""
        if data[:2] != b'\x00\x01':
            return None
        try:
            layout = joint_state_layout(data)
        except (DecodeError, struct.error):
            return None
        doubles = np.concatenate([layout.doubles, layout.ignored])
        skip = {4 + k for k in range(8)} | {int(at) + k for at in doubles for k in range(8)}
        parts, start = [], 0
        for index in range(len(data) + 1):
            if index == len(data) or index in skip:
                if index > start:
                    parts.append((start, index, data[start:index]))
                start = index + 1
        velocity_at = int(layout.doubles[3]) if len(layout.doubles) == 6 else None
        return _Offsets(len(data), tuple(parts), int(layout.doubles[0]), velocity_at,
                        tuple(int(k) for k in joint_order(msg.name)))


def path_from_cdr(data: bytes, frame_id: str) -> tuple[Header, np.ndarray]:
    """The header and the points (N, 3) m of a serialized nav_msgs/Path (a raw subscription).

    A path of 100,000 poses decodes in a few ms (rclpy's message objects took 3.5 s). Every
    pose's frame_id must be ``frame_id`` or empty; MessageError when it is not or when the
    message is malformed (the header's own frame is the caller's to check)."""
    try:
        decoded = _DECODE_PATH(data)
    except DecodeError as error:
        raise MessageError(str(error)) from None
    for frame, index in sorted(decoded.pose_frames.items(), key=lambda item: item[1]):
        if frame not in ('', frame_id):
            raise MessageError(f'pose {index}: frame_id must be {frame_id!r} or empty, '
                               f'got {frame!r}')
    sec, nanosec = divmod(decoded.stamp_ns, 1_000_000_000)
    header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=decoded.frame_id)
    return header, decoded.points
