"""Planner benchmark: move time against a naive derating and the TOPP-RA bound, worst actuator
ratios, planning latency, Ruckig calculation time and path throughput.

On a fixed set of random rest-to-rest moves in the workspace cube:
- ours: :class:`orthoglide_ros.motion.planner.Planner` (per-move limits from the Jacobian along the
  line, sampled check in actuator space, time-scaling to the tightest sample);
- naive: one Ruckig move along the same line with Cartesian limits derated by the workspace's
  worst velocity amplification (v, a, j = actuator limits x worst psi_min), the usual fixed
  Cartesian limit; its actuator ratios are measured too (it ignores the curvature terms);
- bound: TOPP-RA (``toppra``), time-optimal under the actuator velocity and acceleration limits
  along the same straight path with no jerk limit: no jerk-limited planner can be faster.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
from ruckig import InputParameter, Ruckig, Trajectory

from bench.report import machine_line, table, toppra_duration
from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.core.kinematics import actuator_derivatives, inverse_kinematics
from orthoglide_ros.core.machine import MachineDescription, load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.nodes.messages import cartesian_chunk_to_msg
from orthoglide_ros.motion.planner import Planner, PlannerSettings

MOVES = 200
SEED = 20261213
CHUNK = 20
PATH_SEGMENTS = 3000


def _ratios(machine: MachineDescription, p: np.ndarray, v: np.ndarray, a: np.ndarray,
            period: float) -> np.ndarray:
    """Worst actuator |v|, |a|, |j| (jerk: forward difference) as fractions of the limits."""
    j = np.vstack([np.diff(a, axis=0) / period, np.zeros((1, 3))])
    _, rho_v, rho_a, rho_j = actuator_derivatives(p, v, a, j, machine.leg_length)
    return np.array([np.max(np.abs(rho_v) / machine.max_actuator_velocity),
                     np.max(np.abs(rho_a) / machine.max_actuator_acceleration),
                     np.max(np.abs(rho_j) / machine.max_actuator_jerk)])


def _ours(planner: Planner, machine: MachineDescription, start: np.ndarray, target: np.ndarray
          ) -> tuple[float, float, np.ndarray]:
    """Move time (s), latency from command to the first message built (s), worst ratios."""
    planner.reset(start)
    began = time.perf_counter()
    planner.move_to(target, planner.next_index + 1)
    chunks = [planner.sample(CHUNK)]
    cartesian_chunk_to_msg(chunks[0], machine.frame_id)
    latency = time.perf_counter() - began
    while (chunk := planner.sample(CHUNK)) is not None:
        chunks.append(chunk)
    planner.advance(planner.next_index)
    p, v, a = (np.concatenate([getattr(c, name) for c in chunks])
               for name in ('positions', 'velocities', 'accelerations'))
    period = planner.settings.sample_period
    return (len(p) - 1) * period, latency, _ratios(machine, p, v, a, period)


def _naive(machine: MachineDescription, start: np.ndarray, target: np.ndarray, period: float
           ) -> tuple[float, np.ndarray]:
    psi = machine.workspace.worst_psi_min
    limits = (min(machine.max_feed_velocity, float(np.min(machine.max_actuator_velocity)) * psi),
              min(machine.max_feed_acceleration, float(np.min(machine.max_actuator_acceleration)) * psi),
              min(machine.max_feed_jerk, float(np.min(machine.max_actuator_jerk)) * psi))
    length = float(np.linalg.norm(target - start))
    parameters = InputParameter(1)
    parameters.current_position, parameters.target_position = [0.0], [length]
    parameters.max_velocity, parameters.max_acceleration, parameters.max_jerk = ([x] for x in limits)
    trajectory = Trajectory(1)
    Ruckig(1).calculate(parameters, trajectory)
    times = np.arange(0.0, trajectory.duration + period, period)
    sampled = np.array([[x[0] for x in trajectory.at_time(t)] for t in times])
    direction = (target - start) / length
    p = start + np.outer(sampled[:, 0], direction)
    v, a = np.outer(sampled[:, 1], direction), np.outer(sampled[:, 2], direction)
    return float(trajectory.duration), _ratios(machine, p, v, a, period)


def _toppra_bound(machine: MachineDescription, start: np.ndarray, target: np.ndarray) -> float:
    """Time-optimal duration along the line under actuator velocity/acceleration limits, s."""
    fractions = np.linspace(0.0, 1.0, 101)
    joints = inverse_kinematics(start + np.outer(fractions, target - start), machine.leg_length)
    return toppra_duration(machine, fractions, joints, 401)


def _ruckig_calculation_us(dofs: int, repeats: int = 2000) -> float:
    rng = np.random.default_rng(1)
    parameters = InputParameter(dofs)
    parameters.max_velocity, parameters.max_acceleration = [1.0] * dofs, [10.0] * dofs
    parameters.max_jerk = [1000.0] * dofs
    trajectory, generator = Trajectory(dofs), Ruckig(dofs)
    samples = []
    for _ in range(repeats):
        parameters.current_velocity = rng.uniform(-0.5, 0.5, dofs).tolist()
        parameters.target_position = rng.uniform(-0.1, 0.1, dofs).tolist()
        began = time.perf_counter()
        generator.calculate(parameters, trajectory)
        samples.append(time.perf_counter() - began)
    return float(np.median(samples) * 1e6)


def _path_throughput(planner: Planner) -> tuple[float, float]:
    """A 3000-segment circle: motion time (s) and CPU time to plan and sample it (s)."""
    angles = np.linspace(0.0, 2.0 * np.pi, PATH_SEGMENTS + 1)[1:]
    radius = 0.04
    vertices = np.stack([radius * np.cos(angles) - radius, radius * np.sin(angles),
                         np.zeros_like(angles)], axis=1)
    planner.reset(np.zeros(3))
    began = time.process_time()
    planner.follow(vertices, planner.next_index + 1)
    samples = 0
    while (chunk := planner.sample(CHUNK)) is not None:
        samples += len(chunk)
    planner.advance(planner.next_index)
    return samples * planner.settings.sample_period, time.process_time() - began


def main() -> str:
    machine = load_machine()
    loaded = load_settings()
    guard = GuardLimits.from_settings(machine, loaded.guard)
    settings = PlannerSettings.from_settings(loaded.trajectory)
    planner = Planner(machine, guard, settings)
    cube = machine.workspace
    rng = np.random.default_rng(SEED)
    starts = rng.uniform(cube.cube_min, cube.cube_max, (MOVES, 3))
    targets = rng.uniform(cube.cube_min, cube.cube_max, (MOVES, 3))
    ours, naive, bound, latency = [], [], [], []
    ours_ratios, naive_ratios = [], []
    for start, target in zip(starts, targets):
        duration, delay, ratios = _ours(planner, machine, start, target)
        ours.append(duration)
        latency.append(delay)
        ours_ratios.append(ratios)
        duration, ratios = _naive(machine, start, target, settings.sample_period)
        naive.append(duration)
        naive_ratios.append(ratios)
        bound.append(_toppra_bound(machine, start, target))
    ours, naive, bound = np.array(ours), np.array(naive), np.array(bound)
    worst_ours, worst_naive = np.max(ours_ratios, axis=0), np.max(naive_ratios, axis=0)
    motion, cpu = _path_throughput(planner)
    stopping = Planner(machine, guard, dataclasses.replace(settings, exact_stop=True))
    motion_stopping, _ = _path_throughput(stopping)
    ruckig_1, ruckig_3 = _ruckig_calculation_us(1), _ruckig_calculation_us(3)

    moves = table(['planner', 'total move time s', 'mean move s', 'vs ours', 'vs TOPP-RA bound',
                   'worst act. v/limit', 'worst act. a/limit', 'worst act. j/limit'], [
        ['ours', float(ours.sum()), float(ours.mean()), 1.0, float(ours.sum() / bound.sum()),
         *map(float, worst_ours)],
        ['naive (worst-psi derating)', float(naive.sum()), float(naive.mean()),
         float(naive.sum() / ours.sum()), float(naive.sum() / bound.sum()), *map(float, worst_naive)],
        ['TOPP-RA bound (no jerk limit)', float(bound.sum()), float(bound.mean()),
         float(bound.sum() / ours.sum()), 1.0, '', '', ''],
    ])
    per_move = table(['per move', 'p50', 'p90', 'max'], [
        ['ours / TOPP-RA bound', *map(float, np.percentile(ours / bound, [50, 90, 100]))],
        ['naive / ours', *map(float, np.percentile(naive / ours, [50, 90, 100]))],
    ])
    latency_ms = np.array(latency) * 1e3
    timing = table(['timing', 'value'], [
        ['command to first chunk message, p50 (ms)', float(np.percentile(latency_ms, 50))],
        ['command to first chunk message, p99 (ms)', float(np.percentile(latency_ms, 99))],
        ['Ruckig calculate, 1 DoF, p50 (us)', ruckig_1],
        ['Ruckig calculate, 3 DoF, p50 (us)', ruckig_3],
        [f'{PATH_SEGMENTS}-segment circle: motion time (s)', motion],
        [f'{PATH_SEGMENTS}-segment circle with exact_stop: motion time (s)', motion_stopping],
        ['exact stop / blended (merged chords + corner blends at junction speeds)', motion_stopping / motion],
        [f'{PATH_SEGMENTS}-segment circle: CPU to plan and sample it (s)', cpu],
        ['CPU / motion time (must stay < 1)', cpu / motion],
    ])
    print(moves, per_move, timing, sep='\n\n')
    return '\n\n'.join([
        '## Trajectory planner (`bench/bench_planner.py`)',
        machine_line(),
        f'{MOVES} random rest-to-rest moves in the workspace cube (seed {SEED}), default limits. '
        'Worst ratios over every 1 ms sample through the exact IK derivatives (jerk: forward '
        'difference of the accelerations). The naive planner ignores the curvature of the IK, so '
        'its ratios are not guaranteed either; the TOPP-RA bound has no jerk limit.',
        moves, per_move,
        'Latency is the in-process work of a setpoint callback (validation, planning, first '
        'chunk and its message); the DDS hop adds ~0.5 ms.',
        timing,
    ])


if __name__ == '__main__':
    main()
