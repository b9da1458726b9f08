"""CDR (little-endian XCDR1, as Fast DDS sends it): decoding of the messages the checker reads,
and encoding of the chunk streams the nodes publish.

A message is a 4-byte encapsulation header (``00 01``: CDR little endian) and the fields in
order; a primitive is aligned to its size counted from the end of the header; a string is a
u32 length (with the terminating NUL) and its bytes; a sequence a u32 count and its elements
(an empty one has no alignment of its own). Only the types of the suite that the checker needs
are decoded (``DECODERS``), each into a small named tuple; anything malformed raises
:class:`DecodeError`. The trajectory encoders write every point at once with numpy: built as
rclpy message objects, a point cost a Python node ~0.1-0.3 ms (docs/performance.md).
"""
from __future__ import annotations

import struct
from functools import partial
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from orthoglide_ros.core.errors import DecodeError, UnknownSchemaError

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
    pose_frames: dict[str, int]  # each frame_id of the poses: the first pose with it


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


def _header(data: bytes, position: int = _ORIGIN) -> tuple[int, str, int]:
    """std_msgs/Header: (stamp ns, frame_id, position after it)."""
    sec, nanosec = _TIME.unpack_from(data, position)
    frame_id, position = _string(data, position + 8)
    return sec * 1_000_000_000 + nanosec, frame_id, position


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


def _pose_stamped(data: bytes, position: int) -> tuple[str, tuple[float, ...], int]:
    """geometry_msgs/PoseStamped from ``position``: frame_id, position (x, y, z), end."""
    _, frame, position = _header(data, _align(position, 4))
    position = _align(position, 8)
    return frame, _POSE.unpack_from(data, position)[:3], position + _POSE.size


def decode_path(data: bytes) -> PathMsg:
    """nav_msgs/Path. Poses from the second on start 8-aligned, so when their frame_ids are
    the first pose's they all have one size: read at once with numpy (100,000 poses in a few
    ms; rclpy's deserialisation takes seconds), else pose by pose."""
    stamp, frame_id, position = _header(data)
    count, position = _count(data, position)
    if count == 0:
        return PathMsg(stamp, frame_id, np.zeros((0, 3)), {})
    frame, first, position = _pose_stamped(data, position)
    frames, points = {frame: 0}, [first]
    label = frame.encode() + b'\x00'
    stride = _align(_ORIGIN + 12 + len(label), 8) - _ORIGIN + _POSE.size
    rest = count - 1
    if rest and 0 <= len(data) - position - rest * stride < 4:     # (4: trailing padding)
        rows = np.frombuffer(data, np.uint8, rest * stride, position).reshape(rest, stride)
        if (np.all(rows[:, 8:12].copy().view('<u4') == len(label))
                and np.all(rows[:, 12:12 + len(label)] == np.frombuffer(label, np.uint8))):
            tail = np.ndarray((rest, 3), '<f8', data, position + stride - _POSE.size,
                              (stride, 8))
            return PathMsg(stamp, frame_id, np.vstack([first, tail]), frames)
    for index in range(1, count):
        frame, point, position = _pose_stamped(data, position)
        frames.setdefault(frame, index)
        points.append(point)
    return PathMsg(stamp, frame_id, np.array(points, dtype=np.float64), frames)


# --- header stamps: where they are, to move them (replay onto the live clock) ----------------
def starts_with_header(definition: str) -> bool:
    """True when a type's first field is a ``std_msgs/Header`` (its full .msg definition text).

    Its stamp is then the message's first 8 bytes after the encapsulation header.
    """
    for line in definition.splitlines():
        field = line.split('#', 1)[0].split()
        if field:
            return field[0] in ('std_msgs/Header', 'Header') and len(field) == 2
    return False


def stamp_offsets(type_name: str, data: bytes) -> list[int]:
    """Byte offsets of the header stamps of one message whose type starts with a header.

    The top-level header always; for nav_msgs/msg/Path also every pose's header. DecodeError
    when the message is too short for them.
    """
    offsets = [_ORIGIN]
    try:
        _, _, position = _header(data)
        if type_name == 'nav_msgs/msg/Path':
            count, position = _count(data, position)
            for _ in range(count):
                position = _align(position, 4)
                offsets.append(position)
                _, _, position = _header(data, position)
                position = _align(position, 8) + _POSE.size
            if position > len(data):
                raise DecodeError('nav_msgs/msg/Path: the poses run past the end of the message')
    except struct.error:
        raise DecodeError(f'{type_name}: too short for its header stamps') from None
    return offsets


def shift_stamps(data: bytes, offsets: list[int], shift_ns: int) -> bytes:
    """``data`` with each stamp at ``offsets`` moved by ``shift_ns``; a zero stamp (unset) stays 0."""
    out = bytearray(data)
    for offset in offsets:
        sec, nanosec = _TIME.unpack_from(out, offset)
        stamp = sec * 1_000_000_000 + nanosec
        if stamp != 0:
            _TIME.pack_into(out, offset, *divmod(stamp + shift_ns, 1_000_000_000))
    return bytes(out)


# --- batch decoding: many messages of one type at numpy speed ---------------------------------
class Layout(NamedTuple):
    """Where one message keeps its values: byte offsets of the float64 values (in output order)
    and of each point's Duration (int32 sec, uint32 nanosec), with its names and frame."""

    names: tuple[str, ...]
    frame_id: str
    doubles: np.ndarray
    durations: np.ndarray
    ignored: np.ndarray = np.zeros(0, np.int64)   # float64 values not decoded (effort)


def _double_offsets(data: bytes, position: int, expected: int, what: str = 'a sequence'
                    ) -> tuple[list[int], int]:
    count, position = _count(data, position)
    if count != expected:
        raise DecodeError(f'{what} has {count} values, expected {expected}')
    if count == 0:
        return [], position
    position = _align(position, 8)
    return list(range(position, position + 8 * count, 8)), position + 8 * count


def joint_state_layout(data: bytes) -> Layout:
    """JointState with a position per joint and a velocity per joint or none (effort ignored)."""
    _, frame_id, position = _header(data)
    names, position = _strings(data, position)
    positions, position = _double_offsets(data, position, len(names))
    count, _ = _count(data, position)
    velocities, position = _double_offsets(data, position, len(names) if count else 0)
    count, _ = _count(data, position)
    efforts, position = _double_offsets(data, position, len(names) if count else 0)
    return Layout(names, frame_id, np.array(positions + velocities, np.int64), np.zeros(0, np.int64),
                  np.array(efforts, np.int64))


def trajectory_layout(data: bytes) -> Layout:
    """JointTrajectory: per point positions, velocities, accelerations (effort ignored)."""
    _, frame_id, position = _header(data)
    names, position = _strings(data, position)
    count, position = _count(data, position)
    doubles, durations, ignored = [], [], []
    for index in range(count):
        for field in ('positions', 'velocities', 'accelerations'):
            offsets, position = _double_offsets(data, position, len(names), f'point {index}: {field}')
            doubles += offsets
        effort, position = _count(data, position)
        if effort:
            position = _align(position, 8)
            ignored += range(position, position + 8 * effort, 8)
            position += 8 * effort
        position = _align(position, 4)
        durations.append(position)
        position += 8
    if position > len(data):
        raise DecodeError('the message is shorter than its points')
    return Layout(names, frame_id, np.array(doubles, np.int64), np.array(durations, np.int64),
                  np.array(ignored, np.int64))


def multi_dof_layout(data: bytes, exactly_one: bool = False) -> Layout:
    """MultiDOFJointTrajectory: per point the first transform's translation and the first
    velocity's and acceleration's linear parts (``exactly_one``: a point with more is refused
    too, as the suite's Cartesian chunks have one of each)."""
    _, frame_id, position = _header(data)
    names, position = _strings(data, position)
    count, position = _count(data, position)
    doubles, durations = [], []
    for index in range(count):
        for layout in (_POSE, _TWIST, _TWIST):
            items, position = _count(data, position)
            if items < 1 or (exactly_one and items != 1):
                raise DecodeError(f'point {index}: expected one transform, velocity and '
                                  'acceleration')
            position = _align(position, 8)
            doubles += [position, position + 8, position + 16]
            position += layout.size * items
        position = _align(position, 4)
        durations.append(position)
        position += 8
    if position > len(data):
        raise DecodeError('the message is shorter than its points')
    return Layout(names, frame_id, np.array(doubles, np.int64), np.array(durations, np.int64))


def _read(data: bytes, layout: Layout) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, values, durations s) of one message through its layout."""
    sec, nanosec = _TIME.unpack_from(data, _ORIGIN)
    raw = np.frombuffer(data, np.uint8)
    values = np.ascontiguousarray(raw[layout.doubles[:, None] + np.arange(8)]).view('<f8').ravel()
    seconds = np.ascontiguousarray(raw[layout.durations[:, None] + np.arange(4)]).view('<i4').ravel()
    nanoseconds = np.ascontiguousarray(raw[layout.durations[:, None] + 4 + np.arange(4)]).view('<u4').ravel()
    return sec * 1_000_000_000 + nanosec, values, seconds + nanoseconds * 1e-9


def decode_joint_state(data: bytes) -> JointStateMsg:
    layout = joint_state_layout(data)
    stamp, values, _ = _read(data, layout)
    count = len(layout.names)
    return JointStateMsg(stamp, layout.names, tuple(values[:count]), tuple(values[count:]))


def _decode_trajectory(layout_of: Callable[[bytes], Layout],
                       width: Callable[[Layout], int]) -> Callable[[bytes], TrajectoryMsg]:
    """A one-message decoder from a layout; rows [t, 3 values per joint or 9 for the tool]."""
    def decode(data: bytes) -> TrajectoryMsg:
        layout = layout_of(data)
        stamp, values, durations = _read(data, layout)
        table = np.column_stack([durations, values.reshape(len(durations), width(layout))])
        return TrajectoryMsg(stamp, layout.frame_id, layout.names, table)
    return decode


decode_joint_trajectory = _decode_trajectory(trajectory_layout, lambda layout: 3 * len(layout.names))
decode_multi_dof_trajectory = _decode_trajectory(multi_dof_layout, lambda layout: 9)
# The suite's Cartesian chunks: one transform, velocity and acceleration per point, exactly.
decode_tool_trajectory = _decode_trajectory(partial(multi_dof_layout, exactly_one=True),
                                            lambda layout: 9)


def trajectory_head(data: bytes) -> tuple[str, tuple[str, ...], int]:
    """frame_id, joint names and point count of a (MultiDOF)JointTrajectory, without its points."""
    _, frame_id, position = _header(data)
    names, position = _strings(data, position)
    return frame_id, names, _count(data, position)[0]

LAYOUTS: dict[str, Callable[[bytes], Layout]] = {
    'sensor_msgs/msg/JointState': joint_state_layout,
    'trajectory_msgs/msg/JointTrajectory': trajectory_layout,
    'trajectory_msgs/msg/MultiDOFJointTrajectory': multi_dof_layout,
}


class Batch(NamedTuple):
    """Messages (by index into the input) sharing one layout, decoded together."""

    indices: np.ndarray       # (n,)
    layout: Layout
    stamps: np.ndarray        # (n,) header stamps, ns
    values: np.ndarray        # (n, len(layout.doubles))
    durations: np.ndarray     # (n, len(layout.durations)) time_from_start, s


def _gather(rows: np.ndarray, offsets: np.ndarray, size: int, dtype: str) -> np.ndarray:
    """Values of ``dtype`` (``size`` bytes) at byte ``offsets`` of every row (n, L) of bytes."""
    picked = rows[:, offsets[:, np.newaxis] + np.arange(size)]
    return np.ascontiguousarray(picked).view(dtype).reshape(rows.shape[0], offsets.shape[0])


def decode_batch(type_name: str, messages: list[bytes]) -> tuple[list[Batch], list[tuple[int, str]]]:
    """Decode many messages of a type with a layout (LAYOUTS) at numpy speed.

    Messages of equal length are checked byte for byte against the first one's structure
    (everything but the stamp and the values: counts, names, frame, padding); those that match
    are read through its layout in one go, the others start a batch of their own. Returns the
    batches and (index, reason) of every message that does not decode.
    """
    layout_of = LAYOUTS[type_name]
    by_length: dict[int, list[int]] = {}
    for index, data in enumerate(messages):
        by_length.setdefault(len(data), []).append(index)
    batches, errors = [], []
    for length, indices in by_length.items():
        pending = np.array(indices, np.int64)
        rows = np.frombuffer(b''.join(messages[i] for i in indices), np.uint8).reshape(len(indices), length)
        remaining = np.arange(len(indices))
        while remaining.size:
            first = remaining[0]
            try:
                check_encapsulation(messages[pending[first]])
                layout = layout_of(messages[pending[first]])
            except (DecodeError, struct.error, IndexError, UnicodeDecodeError) as error:
                errors.append((int(pending[first]), f'{type_name}: {error}'))
                remaining = remaining[1:]
                continue
            value_bytes = np.concatenate([np.arange(4, 12), (layout.doubles[:, None] + np.arange(8)).ravel(),
                                          (layout.durations[:, None] + np.arange(8)).ravel(),
                                          (layout.ignored[:, None] + np.arange(8)).ravel()])
            structure = np.ones(length, bool)
            structure[value_bytes] = False
            same = np.all(rows[remaining][:, structure] == rows[first, structure], axis=1)
            members = remaining[same]
            block = rows[members]
            seconds = _gather(block, np.array([4]), 4, '<i4')[:, 0].astype(np.int64)
            nanoseconds = _gather(block, np.array([8]), 4, '<u4')[:, 0].astype(np.int64)
            durations = (_gather(block, layout.durations, 4, '<i4')
                         + _gather(block, layout.durations + 4, 4, '<u4') * 1e-9)
            batches.append(Batch(pending[members], layout, seconds * 1_000_000_000 + nanoseconds,
                                 _gather(block, layout.doubles, 8, '<f8'), durations))
            remaining = remaining[~same]
    return batches, errors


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
    if len(data) < 4:
        raise DecodeError(f'{len(data)} bytes: too short for a CDR message')
    if data[0] != 0 or data[1] != 1:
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


# --- encoding: the chunk streams, every point at once ------------------------------------------
_ENCAPSULATION = b'\x00\x01\x00\x00'
_INT32 = struct.Struct('<i')


def _put_u32(buffer: bytearray, value: int) -> None:
    buffer.extend(bytes(_align(len(buffer), 4) - len(buffer)))
    buffer.extend(_UINT32.pack(value))


def _put_string(buffer: bytearray, text: str) -> None:
    data = text.encode()
    _put_u32(buffer, len(data) + 1)
    buffer.extend(data + b'\x00')


def _prefix(stamp_ns: int, frame_id: str, names: Sequence[str], count: int) -> bytearray:
    """Header, joint names and the point count of a trajectory message."""
    buffer = bytearray(_ENCAPSULATION)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    buffer.extend(_TIME.pack(sec, nanosec))
    _put_string(buffer, frame_id)
    _put_u32(buffer, len(names))
    for name in names:
        _put_string(buffer, name)
    _put_u32(buffer, count)
    return buffer


def _record(start: int, kinds: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Offsets from ``start`` of the 4-byte integers ('I') and the float64s ('d') of one record
    laid out from the absolute position ``start``, and its length."""
    integers, doubles, position = [], [], start
    for kind in kinds:
        size = 4 if kind == 'I' else 8
        position = _align(position, size)
        (integers if kind == 'I' else doubles).append(position - start)
        position += size
    return np.array(integers, np.int64), np.array(doubles, np.int64), position - start


def _encode_points(prefix: bytearray, kinds: str, integers: np.ndarray, doubles: np.ndarray
                   ) -> bytes:
    """``prefix`` and one record per row of ``integers`` (N, i) and ``doubles`` (N, d).

    A record starts 4-aligned, so its padding depends only on whether it starts 8-aligned:
    the layout of each of the two cases is computed once."""
    layouts = {phase: _record(_ORIGIN + phase, kinds) for phase in (0, 4)}
    starts = np.empty(integers.shape[0], np.int64)
    position = len(prefix)
    for index in range(starts.shape[0]):
        starts[index] = position
        position += layouts[(position - _ORIGIN) % 8][2]
    eight = (starts - _ORIGIN) % 8 == 0
    integer_at = starts[:, None] + np.where(eight[:, None], layouts[0][0], layouts[4][0])
    double_at = starts[:, None] + np.where(eight[:, None], layouts[0][1], layouts[4][1])
    raw = np.zeros(position, np.uint8)
    raw[:len(prefix)] = np.frombuffer(bytes(prefix), np.uint8)
    raw[(integer_at[..., None] + np.arange(4)).ravel()] = (
        np.ascontiguousarray(integers, '<i8').astype('<u4').view(np.uint8).ravel())
    raw[(double_at[..., None] + np.arange(8)).ravel()] = (
        np.ascontiguousarray(doubles, '<f8').view(np.uint8).ravel())
    return raw.tobytes()


def _durations(times_s: np.ndarray) -> np.ndarray:
    """builtin_interfaces/Duration (sec, nanosec) of times >= 0 s, shape (N, 2)."""
    total = np.round(np.asarray(times_s, np.float64) * 1e9).astype(np.int64)
    return np.stack([total // 1_000_000_000, total % 1_000_000_000], axis=1)


def encode_joint_trajectory(stamp_ns: int, names: Sequence[str], times_s: np.ndarray,
                            rows: np.ndarray) -> bytes:
    """trajectory_msgs/JointTrajectory: per point positions, velocities and accelerations
    (``rows`` (N, 3 n) for n ``names``), no effort; empty frame_id."""
    joints = len(names)
    count = rows.shape[0]
    kinds = ('I' + 'd' * joints) * 3 + 'I' + 'II'
    integers = np.column_stack([np.full((count, 3), joints), np.zeros(count, np.int64),
                                _durations(times_s)])
    return _encode_points(_prefix(stamp_ns, '', names, count), kinds, integers, rows)


def encode_multi_dof_trajectory(stamp_ns: int, frame_id: str, joint: str, times_s: np.ndarray,
                                positions: np.ndarray, velocities: np.ndarray,
                                accelerations: np.ndarray) -> bytes:
    """trajectory_msgs/MultiDOFJointTrajectory of one joint: per point one transform (the
    position, identity rotation), one velocity and one acceleration (linear parts; angular 0)."""
    count = positions.shape[0]
    kinds = 'I' + 'd' * 7 + ('I' + 'd' * 6) * 2 + 'II'
    zeros = np.zeros((count, 3))
    rotation = np.column_stack([zeros, np.ones(count)])
    doubles = np.column_stack([positions, rotation, velocities, zeros, accelerations, zeros])
    integers = np.column_stack([np.ones((count, 3), np.int64), _durations(times_s)])
    return _encode_points(_prefix(stamp_ns, frame_id, [joint], count), kinds, integers, doubles)


class JointStateEncoder:
    """Serialized sensor_msgs/JointState for fixed joint ``names`` and three values per field
    (the driver's 500 Hz joint_states): a template with the stamp and the nine doubles packed
    in. Published as bytes this costs the driver ~15 us a message instead of ~50 us through
    an rclpy message object (docs/performance.md)."""

    def __init__(self, names: Sequence[str], count: int = 3) -> None:
        buffer = _prefix(0, '', names, 0)[:-4]      # header and names, without a point count
        self._offsets = []
        for _ in range(3):                          # position, velocity, effort
            _put_u32(buffer, count)
            buffer.extend(bytes(_align(len(buffer), 8) - len(buffer)))
            self._offsets.append(len(buffer))
            buffer.extend(bytes(8 * count))
        self._template = bytes(buffer)
        self._values = struct.Struct(f'<{count}d')

    def encode(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        buffer = bytearray(self._template)
        _TIME.pack_into(buffer, _ORIGIN, *divmod(int(stamp_ns), 1_000_000_000))
        for offset, values in zip(self._offsets, (position, velocity, effort)):
            self._values.pack_into(buffer, offset, *values)
        return bytes(buffer)


class StampedEncoder:
    """Serialized messages of a std_msgs/Header with a fixed ``frame_id`` and ``count``
    doubles: geometry_msgs/PointStamped (3) and TwistStamped (6, linear then angular), as
    kinematics publishes tool_state and tool_twist at 100 Hz."""

    def __init__(self, frame_id: str, count: int) -> None:
        buffer = _prefix(0, frame_id, (), 0)[:-8]    # the header, without name or point counts
        buffer.extend(bytes(_align(len(buffer), 8) - len(buffer)))
        self._offset = len(buffer)
        self._template = bytes(buffer + bytes(8 * count))
        self._values = struct.Struct(f'<{count}d')

    def encode(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        buffer = bytearray(self._template)
        _TIME.pack_into(buffer, _ORIGIN, *divmod(int(stamp_ns), 1_000_000_000))
        self._values.pack_into(buffer, self._offset, *values)
        return bytes(buffer)
