"""A recorded run as numpy signals: what the checker and the report work on (pure).

One pass over the bag decodes the suite's topics (:mod:`orthoglide_ros.bag.cdr`) and
rebuilds:
- the command streams (cartesian_reference, joint_reference, joint_command) from their chunks,
  with the receiver's rule: a chunk that starts at or before the last buffered sample replaces
  the buffered samples from its first sample on (docs/interfaces.md, "Reference streams");
- the measured actuator positions (joint_states, in actuator_x/y/z order);
- setpoints, paths, speed_scale and every status message.
Times are int64 ns on the recording's clock (header stamps for signals, MCAP log times for
arrival); ``t0`` is the first log time of the bag.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from orthoglide_ros.core import params
from orthoglide_ros.bag import BagReader, EmptyBagError, UnknownSchemaError
from orthoglide_ros.bag.cdr import Batch, StatusMsg, decode_batch, decoder
from orthoglide_ros.core.chunk import ChunkBuffer
from orthoglide_ros.core.errors import ConfigError, DecodeError, MessageError
from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription, joint_order
from orthoglide_ros.core.settings import Settings, load_parameters, settings_from_values
from orthoglide_ros.bag.metadata import (
    parameters_from_metadata, programs_from_metadata, recovered_truncation,
)

# Suite topic (relative name) -> the type the checker expects on it.
SUITE_TYPES: dict[str, str] = {
    'setpoint': 'geometry_msgs/msg/PointStamped',
    'path': 'nav_msgs/msg/Path',
    'speed_scale': 'std_msgs/msg/Float64',
    'cartesian_reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    'joint_reference': 'trajectory_msgs/msg/JointTrajectory',
    'joint_command': 'trajectory_msgs/msg/JointTrajectory',
    'joint_states': 'sensor_msgs/msg/JointState',
    'trajectory_status': 'diagnostic_msgs/msg/DiagnosticStatus',
    'guard_status': 'diagnostic_msgs/msg/DiagnosticStatus',
    'driver_status': 'diagnostic_msgs/msg/DiagnosticStatus',
    'kinematics_status': 'diagnostic_msgs/msg/DiagnosticStatus',
    'program_status': 'diagnostic_msgs/msg/DiagnosticStatus',
    'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
STREAMS = ('cartesian_reference', 'joint_reference', 'joint_command')


@dataclass
class Stream:
    """A rebuilt command stream: sample times (ns), positions/velocities/accelerations (N, 3).

    ``chunk_*`` describe the chunks as they arrived: log time (the recorder's receive time),
    publish time (the publisher's send time; the log time where the bag has none), first and last
    sample time (ns);
    ``replaced_at`` holds the first sample time of every chunk that replaced buffered samples
    (a motion redirected while it ran).
    """

    times: np.ndarray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    chunk_log_times: np.ndarray
    chunk_publish_times: np.ndarray
    chunk_starts: np.ndarray
    chunk_ends: np.ndarray
    replaced_at: np.ndarray

    def __len__(self) -> int:
        return int(self.times.shape[0])


@dataclass
class Measured:
    """joint_states: stamps (ns) and actuator positions/velocities (N, 3), actuator order."""

    times: np.ndarray
    positions: FloatArray
    velocities: FloatArray


@dataclass
class TopicStats:
    topic: str
    type_name: str
    count: int
    first_log_time: int
    last_log_time: int

    @property
    def rate(self) -> float:
        """Mean message rate, Hz (0 for fewer than two messages)."""
        span = (self.last_log_time - self.first_log_time) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class RunData:
    path: str
    truncated: bool
    truncation: str
    t0: int
    duration: float
    machine: MachineDescription
    limits: GuardLimits
    settings: Settings
    machine_source: str
    streams: dict[str, Stream] = field(default_factory=dict)
    measured: Measured | None = None
    setpoint_log_times: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    setpoints: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    paths: list[tuple[int, FloatArray]] = field(default_factory=list)    # (time sent ns, points)
    speed_scale: tuple[np.ndarray, np.ndarray] = field(
        default_factory=lambda: (np.zeros(0, np.int64), np.zeros(0)))
    statuses: list[tuple[int, str, StatusMsg]] = field(default_factory=list)
    decode_errors: list[tuple[str, int, str]] = field(default_factory=list)
    topics: list[TopicStats] = field(default_factory=list)
    # The part-program jobs of the run (bag/metadata.py), in the order they ran.
    programs: list[dict[str, str]] = field(default_factory=list)

    def seconds(self, ns: np.ndarray | int) -> np.ndarray | float:
        """Times relative to the start of the bag, s."""
        return (np.asarray(ns, dtype=np.int64) - self.t0) * 1e-9


def run_settings(bag_parameters: Mapping[str, Any] | None, overrides: Mapping[str, Any]
                 ) -> Settings:
    """Shipped defaults, then the bag's stored parameters (known keys), then ``overrides``."""
    values: dict[str, Any] = dict(load_parameters())
    if bag_parameters is not None:
        values.update({k: v for k, v in bag_parameters.items() if k in params.SPECS})
    values.update(overrides)
    return settings_from_values(values, 'bag parameters')


class _Chunks:
    """Accumulates the chunks of one stream and rebuilds it with the replacement rule."""

    def __init__(self) -> None:
        self.samples = ChunkBuffer()
        self.log_times: list[int] = []
        self.publish_times: list[int] = []
        self.starts: list[int] = []
        self.ends: list[int] = []
        self.replaced_at: list[int] = []

    def add(self, log_time: int, publish_time: int, times: np.ndarray, table: np.ndarray) -> None:
        """One chunk: its sample times (ns) and rows [position, velocity, acceleration] (n, 9)."""
        if times.shape[0] == 0:
            return
        self.log_times.append(log_time)
        self.publish_times.append(publish_time or log_time)
        self.starts.append(int(times[0]))
        self.ends.append(int(times[-1]))
        if self.samples.add(times, table):
            self.replaced_at.append(int(times[0]))

    def stream(self) -> Stream:
        samples = self.samples
        return Stream(samples.times_ns, samples.positions, samples.velocities, samples.accelerations,
                      np.array(self.log_times, np.int64), np.array(self.publish_times, np.int64),
                      np.array(self.starts, np.int64),
                      np.array(self.ends, np.int64), np.array(self.replaced_at, np.int64))


def _suite_channels(reader: BagReader, namespace: str | None) -> dict[str, int]:
    """Suite topic name -> channel id; the namespace is found when not given."""
    by_name: dict[str, list[tuple[str, int]]] = defaultdict(list)
    for channel in reader.info.channels.values():
        prefix, _, name = channel.topic.rpartition('/')
        if name in SUITE_TYPES:
            by_name[name].append((prefix, channel.id))
    if namespace is None:
        namespaces = {prefix for name, found in by_name.items() if name != 'diagnostics'
                      for prefix, _ in found}
        if len(namespaces) > 1:
            raise ConfigError(f'the bag holds the suite in several namespaces '
                              f'({", ".join(sorted(n or "/" for n in namespaces))}); pass --namespace')
        namespace = namespaces.pop() if namespaces else ''
    namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
    selected = {}
    for name, found in by_name.items():
        for prefix, channel_id in found:
            if prefix == namespace or (name == 'diagnostics' and prefix == ''):
                selected[name] = channel_id
    for name, channel_id in selected.items():
        type_name = reader.info.channels[channel_id].type_name
        if type_name != SUITE_TYPES[name]:
            raise UnknownSchemaError(f'{reader.path}: topic {reader.info.channels[channel_id].topic} '
                                     f'has type {type_name or "(no schema)"}, the checker expects '
                                     f'{SUITE_TYPES[name]}')
    return selected


def load_run(reader: BagReader, overrides: Mapping[str, Any] | None = None,
             namespace: str | None = None,
             progress: Callable[[float], None] | None = None) -> RunData:
    """Decode a bag into a :class:`RunData` (BagError/ConfigError when it cannot be used)."""
    info = reader.info
    if info.message_count == 0:
        raise EmptyBagError(f'{reader.path}: the bag holds no messages'
                            + (f' ({info.truncation})' if info.truncated else ''))
    channels = _suite_channels(reader, namespace)
    stored = parameters_from_metadata(info.metadata)
    if stored is None and not overrides:
        raise ConfigError(f'{reader.path}: the bag holds no machine description (no orthoglide '
                          'metadata record); pass --config FILE')
    settings = run_settings(stored, overrides or {})
    machine = MachineDescription.from_settings(settings)
    source = 'the bag' if stored is not None else 'the command line / shipped config'
    if stored is not None and overrides:
        source = 'the bag, with command-line overrides'
    # A recovered bag is a complete file of a run that was cut off: still incomplete here.
    truncation = info.truncation or recovered_truncation(info.metadata)
    run = RunData(str(reader.path), bool(truncation), truncation, info.start_time, info.duration,
                  machine, GuardLimits.from_settings(machine, settings.guard), settings, source)
    run.programs = programs_from_metadata(info.metadata)
    names = {channel_id: name for name, channel_id in channels.items()}
    batched: dict[str, tuple[list[int], list[int], list[bytes]]] = {
        name: ([], [], []) for name in STREAMS + ('joint_states',) if name in channels}
    setpoint_times: list[int] = []
    setpoint_rows: list[tuple[float, float, float]] = []
    scale_times: list[int] = []
    scale_values: list[float] = []
    decoders = {channel_id: decoder(SUITE_TYPES[name]) for channel_id, name in names.items()
                if name not in batched}
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    counts: dict[int, int] = defaultdict(int)
    for channel_id, _, log_time, publish_time, data in reader.raw_messages(info.channels, progress):
        counts[channel_id] += 1
        last[channel_id] = log_time
        if channel_id not in first:
            first[channel_id] = log_time
        name = names.get(channel_id)
        if name is None:
            continue
        if name in batched:            # decoded together after the pass, at numpy speed
            batched[name][0].append(log_time)
            batched[name][1].append(publish_time)
            batched[name][2].append(data)
            continue
        try:
            message = decoders[channel_id](data)
            if name == 'setpoint':
                setpoint_times.append(log_time)
                setpoint_rows.append(message.point)
            elif name == 'path':
                # When it was sent (the DDS source time): the recorder may hear a path after
                # the trajectory node has started on it (seen: 13 ms later, on a loaded machine).
                run.paths.append((min(log_time, publish_time or log_time), message.points))
            elif name == 'speed_scale':
                scale_times.append(log_time)
                scale_values.append(message.data)
            elif name == 'diagnostics':
                run.statuses.extend((log_time, name, status) for status in message.status)
            else:                      # a *_status topic
                run.statuses.append((log_time, name, message))
        except DecodeError as error:
            run.decode_errors.append((name, log_time, str(error)))
    for name, (log_times, publish_times, messages) in batched.items():
        if name == 'joint_states':
            run.measured = _measured(run, log_times, messages)
        else:
            run.streams[name] = _stream(run, name, log_times, publish_times, messages)
    run.setpoint_log_times = np.array(setpoint_times, dtype=np.int64)
    run.setpoints = np.array(setpoint_rows, dtype=np.float64).reshape(-1, 3)
    run.speed_scale = (np.array(scale_times, dtype=np.int64), np.array(scale_values))
    run.statuses.sort(key=lambda item: item[0])
    run.topics = [TopicStats(channel.topic, channel.type_name, counts.get(cid, 0), first.get(cid, 0),
                             last.get(cid, 0)) for cid, channel in sorted(info.channels.items())]
    return run


def _batches(run: RunData, name: str, log_times: list[int], messages: list[bytes]
             ) -> list[tuple[Batch, list[int] | None]]:
    """Batch-decode one topic with the actuator column order of each batch (None: Cartesian).

    Malformed messages, wrong joint names and a wrong frame become decode errors.
    """
    batches, errors = decode_batch(SUITE_TYPES[name], messages)
    run.decode_errors += [(name, log_times[index], reason) for index, reason in errors]
    usable = []
    for batch in batches:
        try:
            if name == 'cartesian_reference':
                order = None
                if batch.layout.frame_id != run.machine.frame_id:
                    raise DecodeError(f'frame {batch.layout.frame_id!r}, expected {run.machine.frame_id!r}')
            else:
                order = joint_order(batch.layout.names)
        except (DecodeError, MessageError) as error:
            run.decode_errors += [(name, log_times[i], str(error)) for i in batch.indices]
            continue
        usable.append((batch, order))
    return usable


def _measured(run: RunData, log_times: list[int], messages: list[bytes]) -> Measured | None:
    """joint_states in actuator order, sorted by stamp; velocities NaN where none were sent."""
    times, positions, velocities = [], [], []
    for batch, order in _batches(run, 'joint_states', log_times, messages):
        values = batch.values
        times.append(batch.stamps)
        positions.append(values[:, 0:3][:, order])
        velocities.append(values[:, 3:6][:, order] if values.shape[1] == 6
                          else np.full((len(values), 3), np.nan))
    if not times:
        return None
    stamps = np.concatenate(times)
    ordering = np.argsort(stamps, kind='stable')
    return Measured(stamps[ordering], np.concatenate(positions)[ordering],
                    np.concatenate(velocities)[ordering])


def _stream(run: RunData, name: str, log_times: list[int], publish_times: list[int],
            messages: list[bytes]) -> Stream:
    """Rebuild a command stream from its chunks in arrival order (the replacement rule)."""
    chunks_by_index: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for batch, order in _batches(run, name, log_times, messages):
        points = batch.durations.shape[1]
        values = batch.values.reshape(len(batch.indices), points, 9)
        if order is not None:        # per point: 3 positions, 3 velocities, 3 accelerations
            values = values[:, :, [block * 3 + i for block in range(3) for i in order]]
        times = batch.stamps[:, np.newaxis] + np.round(batch.durations * 1e9).astype(np.int64)
        for row, index in enumerate(batch.indices):
            chunks_by_index[int(index)] = (times[row], values[row])
    chunks = _Chunks()
    for index in sorted(chunks_by_index):
        chunks.add(log_times[index], publish_times[index], *chunks_by_index[index])
    return chunks.stream()
