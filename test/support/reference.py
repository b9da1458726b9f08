"""What a receiver of a reference stream holds, and the checks every reference must pass.

``ReferenceStream`` applies the contract of docs/interfaces.md: samples at exact times on a grid;
a chunk that starts at or before the last buffered sample replaces the buffered samples from its
start on; a gap is allowed only after a sample at rest (the stream pauses between motions).
"""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.kinematics import actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription


class ReferenceStream:
    """Samples by absolute index n (time n * period_ns); later chunks replace from their start."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.p: dict[int, np.ndarray] = {}
        self.v: dict[int, np.ndarray] = {}
        self.a: dict[int, np.ndarray] = {}
        self.chunks: list[TrajectoryChunk] = []
        self.replacements = 0

    def add(self, chunk: TrajectoryChunk) -> None:
        first = chunk.stamp_ns // self.period_ns
        assert chunk.stamp_ns == first * self.period_ns, 'stamp off the sample grid'
        assert np.all(np.diff(chunk.times_ns) == self.period_ns), 'samples not at exact times'
        if self.p:
            last = max(self.p)
            at_rest = not np.any(self.v[last]) and not np.any(self.a[last])
            assert first <= last + 1 or at_rest, 'gap between chunks during a motion'
            if first <= last:
                self.replacements += 1
            for table in (self.p, self.v, self.a):
                for index in [i for i in table if i >= first]:
                    del table[index]
        for offset in range(len(chunk)):
            self.p[first + offset] = chunk.positions[offset]
            self.v[first + offset] = chunk.velocities[offset]
            self.a[first + offset] = chunk.accelerations[offset]
        self.chunks.append(chunk)

    @property
    def last(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if not self.p:
            return None
        index = max(self.p)
        return self.p[index], self.v[index], self.a[index]

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sample indices and p, v, a in time order (pauses at rest are closed up)."""
        indices = np.array(sorted(self.p))
        return (indices, np.array([self.p[i] for i in indices]),
                np.array([self.v[i] for i in indices]), np.array([self.a[i] for i in indices]))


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
