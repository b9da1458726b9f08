"""Synthetic recorded runs for the checker tests and the benchmark (bags written with our writer).

Motions are straight rest-to-rest moves with a 7th-order smoothstep (zero velocity,
acceleration and jerk at both ends); the actuator signals come from the pure core's exact
derivatives (kinematics.actuator_derivatives). The stream is cut into chunks like the pipeline
sends them, the measured joint_states follow the command with a small lag, and a setpoint
precedes each motion. ``RunSpec`` fields inject one known violation at a time. Messages are
serialized with the independent ``rosbags`` serializer.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

from orthoglide_ros.bag import BagWriter
from orthoglide_ros.bag.definitions import full_definition
from orthoglide_ros.bag.qos import QosProfile
from orthoglide_ros.core.kinematics import actuator_derivatives
from orthoglide_ros.core.machine import JOINT_NAMES
from orthoglide_ros.core.settings import load_parameters, settings_from_values
from orthoglide_ros.bag.metadata import METADATA_NAME, run_metadata

STORE = get_typestore(Stores.ROS2_JAZZY)
T0_NS = 1_700_000_000_000_000_000
TOPIC_TYPES = {
    '/setpoint': 'geometry_msgs/msg/PointStamped',
    '/cartesian_reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    '/joint_reference': 'trajectory_msgs/msg/JointTrajectory',
    '/joint_command': 'trajectory_msgs/msg/JointTrajectory',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/speed_scale': 'std_msgs/msg/Float64',
    '/guard_status': 'diagnostic_msgs/msg/DiagnosticStatus',
    '/driver_status': 'diagnostic_msgs/msg/DiagnosticStatus',
}
DRIVER_STATUS_PERIOD = 0.1    # s


@dataclass(frozen=True)
class RunSpec:
    """A run of straight moves (start, end in m, duration in s) and the faults to inject."""

    moves: tuple[tuple[tuple[float, float, float], tuple[float, float, float], float], ...] = (
        ((0.0, 0.0, 0.0), (0.03, 0.02, -0.01), 0.4),
        ((0.03, 0.02, -0.01), (-0.02, 0.01, 0.02), 0.5),
    )
    rest: float = 0.2                 # s at rest before, between and after the moves
    sample_period: float = 0.001      # s
    chunk_samples: int = 10
    lead: float = 0.1                 # s a chunk arrives before its first sample
    joint_state_period: float = 0.002
    lag: float = 0.002                # s the measured actuators trail the command
    setpoint_latency: float = 0.05    # s from a setpoint to its motion
    following_offset: float = 0.0     # m added to measured actuator_y during the first move
    bend: float = 0.0                 # m sideways bulge of the Cartesian reference of move 1
    dropped_chunk: int | None = None  # index of a chunk lost mid-motion
    late_chunk: int | None = None     # index of a chunk that arrives 5 ms after its start
    fault_at: float | None = None     # s: an ERROR status on guard_status
    late_samples_at: float | None = None  # s: the driver counts 3 late samples from then
    parameters: dict = field(default_factory=dict)   # overrides of the stored parameters


def smoothstep(tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """s(tau) = 35 t^4 - 84 t^5 + 70 t^6 - 20 t^7 and its first three derivatives in tau."""
    s = tau ** 4 * (35 - 84 * tau + 70 * tau ** 2 - 20 * tau ** 3)
    s1 = tau ** 3 * (140 - 420 * tau + 420 * tau ** 2 - 140 * tau ** 3)
    s2 = tau ** 2 * (420 - 1680 * tau + 2100 * tau ** 2 - 840 * tau ** 3)
    s3 = tau * (840 - 5040 * tau + 8400 * tau ** 2 - 5880 * tau ** 3)
    return s, s1, s2, s3


def timeline(spec: RunSpec, leg_length: float) -> dict[str, np.ndarray]:
    """Sampled Cartesian and actuator signals of the whole run, and the motion index of each sample."""
    period = spec.sample_period
    pieces = {k: [] for k in ('p', 'v', 'a', 'j', 'motion')}
    for index, (start, end, duration) in enumerate(spec.moves):
        start, end = np.array(start), np.array(end)
        count = int(round(duration / period))
        tau = np.arange(count + 1) / count
        s, s1, s2, s3 = smoothstep(tau)
        delta = end - start
        pieces['p'].append(start + s[:, None] * delta)
        pieces['v'].append(s1[:, None] * delta / duration)
        pieces['a'].append(s2[:, None] * delta / duration ** 2)
        pieces['j'].append(s3[:, None] * delta / duration ** 3)
        if index == 0 and spec.bend:
            sideways = np.cross(delta, [0.0, 0.0, 1.0])
            sideways /= np.linalg.norm(sideways)
            pieces['p'][-1] = pieces['p'][-1] + (np.sin(np.pi * tau) * spec.bend)[:, None] * sideways
        pieces['motion'].append(np.full(count + 1, index))
    rest_count = int(round(spec.rest / period))
    signals, time, cursor = {k: [] for k in pieces}, [], 0
    for index in range(len(spec.moves)):
        time.append(cursor + rest_count + np.arange(len(pieces['motion'][index])))
        cursor = time[-1][-1]
        for key in pieces:
            signals[key].append(pieces[key][index])
    result = {key: np.concatenate(values) for key, values in signals.items()}
    result['t_ns'] = T0_NS + np.concatenate(time) * int(round(period * 1e9))
    rho, rho1, rho2, _ = actuator_derivatives(result['p'], result['v'], result['a'], result['j'], leg_length)
    result.update(rho=rho, rho1=rho1, rho2=rho2)
    return result


def _stamp(ns: int):
    return STORE.types['builtin_interfaces/msg/Time'](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _header(ns: int, frame: str = ''):
    return STORE.types['std_msgs/msg/Header'](stamp=_stamp(ns), frame_id=frame)


def _duration(seconds: float):
    ns = int(round(seconds * 1e9))
    return STORE.types['builtin_interfaces/msg/Duration'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _vector(values) -> object:
    return STORE.types['geometry_msgs/msg/Vector3'](x=float(values[0]), y=float(values[1]), z=float(values[2]))


def joint_trajectory(stamp: int, offsets: np.ndarray, rho, rho1, rho2) -> object:
    types = STORE.types
    points = [types['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=np.array(p), velocities=np.array(v), accelerations=np.array(a),
        effort=np.zeros(0), time_from_start=_duration(t)) for t, p, v, a in zip(offsets, rho, rho1, rho2)]
    return types['trajectory_msgs/msg/JointTrajectory'](header=_header(stamp), joint_names=list(JOINT_NAMES),
                                                        points=points)


def cartesian_trajectory(stamp: int, offsets: np.ndarray, p, v, a, frame: str) -> object:
    types = STORE.types
    quaternion = types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)
    twist = types['geometry_msgs/msg/Twist']
    points = [types['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=[types['geometry_msgs/msg/Transform'](translation=_vector(pi), rotation=quaternion)],
        velocities=[twist(linear=_vector(vi), angular=_vector((0, 0, 0)))],
        accelerations=[twist(linear=_vector(ai), angular=_vector((0, 0, 0)))],
        time_from_start=_duration(t)) for t, pi, vi, ai in zip(offsets, p, v, a)]
    return types['trajectory_msgs/msg/MultiDOFJointTrajectory'](header=_header(stamp, frame),
                                                                joint_names=['tool'], points=points)


def serialize(message: object, type_name: str) -> bytes:
    return bytes(STORE.serialize_cdr(message, type_name))


def write_run(path: Path, spec: RunSpec = RunSpec(), repeat: int = 1) -> Path:
    """Write the run (``repeat`` times back to back) to ``path``; returns ``path``."""
    parameters = dict(load_parameters())
    parameters.update(spec.parameters)
    machine = settings_from_values(parameters, 'the synthetic run').machine
    leg_length, frame = machine.leg_length, machine.frame_id
    signals = timeline(spec, leg_length)
    messages: list[tuple[int, str, bytes]] = []
    span = int(signals['t_ns'][-1] - signals['t_ns'][0]) + int(spec.rest * 1e9) * 2
    for copy in range(repeat):
        shift = copy * span
        messages += _run_messages(spec, signals, shift, frame)
    messages.sort(key=lambda item: item[0])
    with BagWriter(path, chunk_interval=3600.0) as writer:
        writer.add_metadata(METADATA_NAME, run_metadata(parameters, '/recorder'))
        channels = {topic: writer.add_channel(topic, type_name, full_definition(type_name),
                                              [QosProfile(depth=200)]).id
                    for topic, type_name in TOPIC_TYPES.items()}
        for log_time, topic, data in messages:
            writer.write(channels[topic], log_time, data)
    return path


def _run_messages(spec: RunSpec, signals: dict[str, np.ndarray], shift: int, frame: str
                  ) -> list[tuple[int, str, bytes]]:
    t_ns = signals['t_ns'] + shift
    out: list[tuple[int, str, bytes]] = []
    status = STORE.types['diagnostic_msgs/msg/DiagnosticStatus']
    key_value = STORE.types['diagnostic_msgs/msg/KeyValue']
    out.append((t_ns[0] - int(spec.rest * 1e9) // 2, '/guard_status', serialize(status(
        level=0, name='/guard', message='ok', hardware_id='orthoglide',
        values=[key_value(key='state', value='ready')]), 'diagnostic_msgs/msg/DiagnosticStatus')))
    out.append((t_ns[0] - int(spec.rest * 1e9) // 2, '/speed_scale', serialize(
        STORE.types['std_msgs/msg/Float64'](data=1.0), 'std_msgs/msg/Float64')))
    chunk_index = 0
    for motion in range(len(spec.moves)):
        indices = np.flatnonzero(signals['motion'] == motion)
        first = int(t_ns[indices[0]])
        out.append((first - int(spec.setpoint_latency * 1e9), '/setpoint', serialize(
            STORE.types['geometry_msgs/msg/PointStamped'](header=_header(first, frame),
                                                          point=STORE.types['geometry_msgs/msg/Point'](
                                                              x=spec.moves[motion][1][0], y=spec.moves[motion][1][1],
                                                              z=spec.moves[motion][1][2])),
            'geometry_msgs/msg/PointStamped')))
        for begin in range(0, len(indices), spec.chunk_samples):
            block = indices[begin:begin + spec.chunk_samples]
            stamp = int(t_ns[block[0]])
            offsets = (t_ns[block] - stamp) * 1e-9
            arrival = stamp - int(spec.lead * 1e9)
            if chunk_index == spec.late_chunk:
                arrival = stamp + 5_000_000
            if chunk_index != spec.dropped_chunk:
                joint = serialize(joint_trajectory(stamp, offsets, signals['rho'][block], signals['rho1'][block],
                                                   signals['rho2'][block]), 'trajectory_msgs/msg/JointTrajectory')
                out.append((arrival, '/joint_reference', joint))
                out.append((arrival + 200_000, '/joint_command', joint))
                out.append((arrival - 200_000, '/cartesian_reference', serialize(cartesian_trajectory(
                    stamp, offsets, signals['p'][block], signals['v'][block], signals['a'][block], frame),
                    'trajectory_msgs/msg/MultiDOFJointTrajectory')))
            chunk_index += 1
    # joint_states over the whole span, the command delayed by the lag
    step = int(round(spec.joint_state_period * 1e9))
    stamps = np.arange(t_ns[0] - int(spec.rest * 1e9), t_ns[-1] + int(spec.rest * 1e9), step)
    sample_times = stamps - int(spec.lag * 1e9)
    positions = np.stack([np.interp(sample_times, t_ns, signals['rho'][:, i]) for i in range(3)], axis=1)
    velocities = np.stack([np.interp(sample_times, t_ns, signals['rho1'][:, i]) for i in range(3)], axis=1)
    if spec.following_offset:
        first_motion = signals['motion'] == 0
        window = (stamps >= t_ns[first_motion][0]) & (stamps <= t_ns[first_motion][-1])
        positions[window, 1] += spec.following_offset
    joint_state = STORE.types['sensor_msgs/msg/JointState']
    for stamp, p, v in zip(stamps, positions, velocities):
        out.append((int(stamp) + 500_000, '/joint_states', serialize(joint_state(
            header=_header(int(stamp)), name=list(JOINT_NAMES), position=p, velocity=v,
            effort=np.zeros(0)), 'sensor_msgs/msg/JointState')))
    for at in np.arange(-spec.rest / 2, (t_ns[-1] - t_ns[0]) * 1e-9 + spec.rest, DRIVER_STATUS_PERIOD):
        late = 3 if spec.late_samples_at is not None and at >= spec.late_samples_at else 0
        out.append((t_ns[0] + int(at * 1e9), '/driver_status', serialize(status(
            level=0, name='/driver', message='operation', hardware_id='orthoglide',
            values=[key_value(key='state', value='operation'),
                    key_value(key='late_samples', value=str(late))]),
            'diagnostic_msgs/msg/DiagnosticStatus')))
    if spec.fault_at is not None:
        out.append((t_ns[0] + int(spec.fault_at * 1e9), '/guard_status', serialize(status(
            level=2, name='/guard', message='halted', hardware_id='orthoglide',
            values=[key_value(key='state', value='halted'), key_value(key='reason', value='kappa 7.9 > 7.5')]),
            'diagnostic_msgs/msg/DiagnosticStatus')))
    return out


def with_changes(spec: RunSpec = RunSpec(), **changes) -> RunSpec:
    return replace(spec, **changes)
