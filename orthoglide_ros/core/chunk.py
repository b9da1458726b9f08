"""Time-stamped chunks of trajectory samples: the unit every reference stream carries.

A chunk holds N samples of a 3-vector signal with its first two derivatives: the tool point in
Cartesian space (cartesian_reference) or the three actuators (joint_reference, joint_command).
``stamp_ns`` is the time its first sample is meant to be executed; ``time_from_start`` the
offset of each sample from it (s). Consumers act on these times, never on arrival time.

Two rules of the stream contract (docs/interfaces.md, "Reference streams") live here and
nowhere else: a sample is at rest when its velocity and acceleration are zero within
:data:`AT_REST` (:func:`at_rest`), and a chunk that starts at or before the last buffered
sample replaces the buffered samples from its start (:class:`ChunkBuffer`, which the driver,
the guard, the offline checker and the tests all use).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orthoglide_ros.core.errors import MessageError
from orthoglide_ros.core.kinematics import FloatArray


@dataclass(frozen=True)
class TrajectoryChunk:
    """N samples: times (N,) s from ``stamp_ns``; positions, velocities, accelerations (N, 3)."""

    stamp_ns: int
    time_from_start: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray

    def __post_init__(self) -> None:
        count = self.time_from_start.shape
        if len(count) != 1 or count[0] == 0:
            raise MessageError('a chunk needs at least one sample')
        for name in ('positions', 'velocities', 'accelerations'):
            if getattr(self, name).shape != (count[0], 3):
                raise MessageError(f'{name} must have shape ({count[0]}, 3), '
                                   f'got {getattr(self, name).shape}')
        for name in ('time_from_start', 'positions', 'velocities', 'accelerations'):
            if not np.all(np.isfinite(getattr(self, name))):
                raise MessageError(f'{name} contains NaN or Inf '
                                   f'(sample {int(np.argwhere(~np.isfinite(getattr(self, name)))[0][0])})')
        if count[0] > 1 and not np.all(np.diff(self.time_from_start) > 0.0):
            raise MessageError('sample times are not strictly increasing '
                               f'(sample {int(np.argmax(np.diff(self.time_from_start) <= 0.0)) + 1})')

    def __len__(self) -> int:
        return int(self.time_from_start.shape[0])

    @property
    def times_ns(self) -> np.ndarray:
        """Absolute time of every sample, ns (int64)."""
        return self.stamp_ns + np.round(self.time_from_start * 1e9).astype(np.int64)

    @property
    def end_ns(self) -> int:
        """Absolute time of the last sample, ns."""
        return int(self.times_ns[-1])


# Velocity and acceleration below which a sample counts as at rest (m/s, m/s^2, per component):
# the kinematics maps a rest sample to exact zeros, so this only absorbs rounding.
AT_REST = 1e-9


def at_rest(velocity: FloatArray, acceleration: FloatArray) -> bool:
    """True when every component of ``velocity`` and ``acceleration`` is zero within AT_REST."""
    return bool(abs(velocity).max() <= AT_REST and abs(acceleration).max() <= AT_REST)


def chunk_rows(chunk: TrajectoryChunk) -> FloatArray:
    """The chunk's samples as rows [position, velocity, acceleration], shape (N, 9)."""
    return np.hstack([chunk.positions, chunk.velocities, chunk.accelerations])


class ChunkBuffer:
    """The samples a receiver of a reference stream holds, by absolute time (ns).

    The stream contract's rule: a chunk that starts at or before the last buffered sample
    replaces the buffered samples from its start on; a later one is appended. Samples are
    rows [position, velocity, acceleration] (9 columns). Chunks are kept as a list of pieces
    and joined only when read, so that rebuilding a long recorded stream costs linear time.
    """

    def __init__(self) -> None:
        self._pieces: list[tuple[np.ndarray, FloatArray]] = []   # (times (n,), rows (n, 9))

    def add(self, times_ns: np.ndarray, rows: FloatArray) -> bool:
        """Buffer samples at ``times_ns`` (increasing int64); True when it replaced any."""
        if times_ns.shape[0] == 0:
            return False
        first = int(times_ns[0])
        replaced = bool(self._pieces) and int(self._pieces[-1][0][-1]) >= first
        if replaced:
            while self._pieces and int(self._pieces[-1][0][0]) >= first:
                self._pieces.pop()
            if self._pieces:
                times, table = self._pieces[-1]
                keep = times < first
                self._pieces[-1] = (times[keep], table[keep])
        self._pieces.append((times_ns, rows))
        return replaced

    def add_chunk(self, chunk: TrajectoryChunk) -> bool:
        """Buffer a chunk's samples (the replacement rule); True when it replaced any."""
        return self.add(chunk.times_ns, chunk_rows(chunk))

    def drop_before(self, time_ns: int) -> None:
        """Forget the samples before ``time_ns`` (executed, or no longer executable)."""
        if not self._pieces:
            return
        times, rows = self._joined()
        start = int(np.searchsorted(times, time_ns, side='left'))
        if start:
            self._pieces = [(times[start:], rows[start:])] if start < times.shape[0] else []

    def clear(self) -> None:
        self._pieces = []

    def _joined(self) -> tuple[np.ndarray, FloatArray]:
        if len(self._pieces) != 1:
            if not self._pieces:
                return np.zeros(0, dtype=np.int64), np.zeros((0, 9))
            self._pieces = [(np.concatenate([piece[0] for piece in self._pieces]),
                             np.concatenate([piece[1] for piece in self._pieces]))]
        return self._pieces[0]

    def __len__(self) -> int:
        return sum(piece[0].shape[0] for piece in self._pieces)

    @property
    def times_ns(self) -> np.ndarray:
        """Time of every buffered sample, ns (int64, increasing)."""
        return self._joined()[0]

    @property
    def rows(self) -> FloatArray:
        """Every buffered sample as [position, velocity, acceleration], shape (N, 9)."""
        return self._joined()[1]

    @property
    def positions(self) -> FloatArray:
        return self.rows[:, 0:3]

    @property
    def velocities(self) -> FloatArray:
        return self.rows[:, 3:6]

    @property
    def accelerations(self) -> FloatArray:
        return self.rows[:, 6:9]

    @property
    def end_ns(self) -> int | None:
        """Time of the last buffered sample; None when empty."""
        return int(self._pieces[-1][0][-1]) if self._pieces else None

    def end_at_rest(self) -> bool:
        """True when empty or the last buffered sample is at rest."""
        if not self._pieces:
            return True
        last = self._pieces[-1][1][-1]
        return at_rest(last[3:6], last[6:9])
