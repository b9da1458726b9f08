"""What a receiver of a reference stream holds, and the checks every reference must pass.

``ReferenceStream`` applies the contract of docs/interfaces.md: samples at exact times on a grid;
a chunk that starts at or before the last buffered sample replaces the buffered samples from its
start on; a gap is allowed only after a sample at rest (the stream pauses between motions).
"""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.chunk import ChunkBuffer, TrajectoryChunk
from orthoglide_ros.core.kinematics import actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription


class ReferenceStream:
    """Samples by absolute index n (time n * period_ns), held in the receivers' ChunkBuffer."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.buffer = ChunkBuffer()
        self.chunks: list[TrajectoryChunk] = []
        self.replacements = 0

    def add(self, chunk: TrajectoryChunk) -> None:
        first = chunk.stamp_ns // self.period_ns
        assert chunk.stamp_ns == first * self.period_ns, 'stamp off the sample grid'
        assert np.all(np.diff(chunk.times_ns) == self.period_ns), 'samples not at exact times'
        end_ns = self.buffer.end_ns
        if end_ns is not None:
            assert chunk.stamp_ns <= end_ns + self.period_ns or self.buffer.end_at_rest(), \
                'gap between chunks during a motion'
        if self.buffer.add_chunk(chunk):
            self.replacements += 1
        self.chunks.append(chunk)

    @property
    def last_index(self) -> int | None:
        end_ns = self.buffer.end_ns
        return None if end_ns is None else end_ns // self.period_ns

    @property
    def last(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if not len(self.buffer):
            return None
        return self.buffer.positions[-1], self.buffer.velocities[-1], self.buffer.accelerations[-1]

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sample indices and p, v, a in time order (pauses at rest are closed up)."""
        buffer = self.buffer
        return (buffer.times_ns // self.period_ns, buffer.positions, buffer.velocities,
                buffer.accelerations)


def actuator_ratios(machine: MachineDescription, p: np.ndarray, v: np.ndarray, a: np.ndarray,
                    period: float) -> tuple[float, float, float]:
    """Worst |rho_dot|, |rho_ddot|, |rho_dddot| over samples as a fraction of the limits.

    The exact IK derivatives (actuator_derivatives) at every sample; the Cartesian jerk is the
    forward difference of the accelerations (the average jerk over each period).
    """
    j = np.vstack([np.diff(a, axis=0) / period, np.zeros((1, 3))])
    _, rho_v, rho_a, rho_j = actuator_derivatives(p, v, a, j, machine.leg_length)
    return (float(np.max(np.abs(rho_v) / machine.max_actuator_velocity)),
            float(np.max(np.abs(rho_a) / machine.max_actuator_acceleration)),
            float(np.max(np.abs(rho_j) / machine.max_actuator_jerk)))


def jump_sizes(p: np.ndarray, v: np.ndarray, a: np.ndarray, period: float
               ) -> tuple[float, float, float]:
    """Largest deviation of each step from a constant-acceleration step: |dp|, |dv|, |da|.

    With a jerk bounded by J these stay below J T^3 / 6, J T^2 / 2 and J T; a jump in p, v or a
    shows as a much larger value.
    """
    dp = p[1:] - p[:-1] - v[:-1] * period - a[:-1] * period ** 2 / 2
    dv = v[1:] - v[:-1] - a[:-1] * period
    da = a[1:] - a[:-1]
    return tuple(float(np.max(np.linalg.norm(d, axis=1), initial=0.0)) for d in (dp, dv, da))


def distance_to_polyline(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 3) to the polyline through ``vertices`` (M, 3), m."""
    best = np.full(len(points), np.inf)
    for start, end in zip(vertices[:-1], vertices[1:]):
        span = end - start
        fraction = np.clip((points - start) @ span / (span @ span), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - start - np.outer(fraction, span), axis=1))
    return best
