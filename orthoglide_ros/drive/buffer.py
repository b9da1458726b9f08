"""The drive's command buffer (pure): buffered joint_command samples and the reference
between them (cubic Hermite on position and velocity, linear in acceleration); past the last
sample the axes hold it if it is at rest, else its acceleration is taken away at the jerk limit
and they run on at the velocity reached."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from orthoglide_ros.core.chunk import ChunkBuffer, TrajectoryChunk, at_rest
from orthoglide_ros.core.kinematics import FloatArray


@dataclass(frozen=True)
class Reference:
    """Reference position, velocity and acceleration of the three axes (m, m/s, m/s^2)."""

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray

    @classmethod
    def rest(cls, position: FloatArray) -> 'Reference':
        return cls(np.array(position, dtype=np.float64), np.zeros(3), np.zeros(3))

    @cached_property
    def at_rest(self) -> bool:
        return at_rest(self.velocity, self.acceleration)

    @cached_property
    def held(self) -> 'Reference':
        """This position at rest: one object for every step that holds it (the drive then
        knows an unchanged reference by identity)."""
        if not (self.velocity.any() or self.acceleration.any()):
            return self
        return Reference.rest(self.position)

    def shifted(self, offset: FloatArray) -> 'Reference':
        return Reference(self.position + offset, self.velocity, self.acceleration)


def hermite(t0_ns: int, left: Reference, t1_ns: int, right: Reference, t_ns: int) -> Reference:
    """Cubic Hermite on (position, velocity) between two samples, linear in acceleration."""
    h = (t1_ns - t0_ns) * 1e-9
    s = (t_ns - t0_ns) / (t1_ns - t0_ns)
    s2, s3 = s * s, s * s * s
    position = ((2 * s3 - 3 * s2 + 1) * left.position + (s3 - 2 * s2 + s) * h * left.velocity
                + (3 * s2 - 2 * s3) * right.position + (s3 - s2) * h * right.velocity)
    velocity = ((6 * s2 - 6 * s) * (left.position - right.position) / h
                + (3 * s2 - 4 * s + 1) * left.velocity + (3 * s2 - 2 * s) * right.velocity)
    acceleration = left.acceleration + s * (right.acceleration - left.acceleration)
    return Reference(position, velocity, acceleration)


class CommandBuffer:
    """Future command samples (a ChunkBuffer, absolute times in ns) and the last one consumed.

    ``jerk`` (m/s^3 per axis) is how fast the acceleration of the last sample is taken away
    when the samples run out mid-motion.
    """

    def __init__(self, jerk: FloatArray) -> None:
        self._jerk = np.asarray(jerk, dtype=np.float64)   # m/s^3 per axis
        self._samples = ChunkBuffer()
        self.reset(0, Reference.rest(np.zeros(3)))

    def reset(self, time_ns: int, hold: Reference) -> None:
        """Empty the buffer; the axes hold ``hold`` (the last 'sample') from ``time_ns``."""
        self._samples.clear()
        self.last_time_ns = time_ns
        self.last = hold

    def __len__(self) -> int:
        return len(self._samples)

    @property
    def end_ns(self) -> int:
        """Time of the last buffered sample (or of the last consumed one when empty)."""
        end = self._samples.end_ns
        return self.last_time_ns if end is None else end

    def submit(self, chunk: TrajectoryChunk, now_ns: int) -> int:
        """Buffer ``chunk``: it replaces buffered samples from its first sample on.

        Samples at or before ``now_ns`` (the last simulated step) can no longer be executed:
        they are dropped and their number returned (late samples). The buffer holds no sample
        at or before ``now_ns`` before the chunk comes (consumed ones are dropped).
        """
        self._samples.add_chunk(chunk)
        self._samples.drop_before(now_ns + 1)
        return int(np.count_nonzero(chunk.times_ns <= now_ns))

    def _sample(self, rows: FloatArray, index: int) -> Reference:
        row = rows[index]
        return Reference(row[0:3], row[3:6], row[6:9])

    def reference(self, time_ns: int, current_ns: int, current: Reference) -> tuple[Reference, bool]:
        """The reference at ``time_ns`` and whether it came from samples (False: extrapolated).

        Between samples: Hermite from the latest sample at or before ``time_ns`` (or from the
        current reference) to the first one after. Past the end: hold the last sample if it is
        at rest, else take its acceleration away at the jerk limit and run on at the velocity
        reached (a step of the acceleration would jolt the servo, and the watchdog's stop
        that follows starts from there). Consumed samples are dropped.
        """
        if not self._samples:
            return self._past_the_end(time_ns)
        times, rows = self._samples.times_ns, self._samples.rows
        index = int(np.searchsorted(times, time_ns, side='left'))
        if index > 0:
            self.last_time_ns, self.last = int(times[index - 1]), self._sample(rows, index - 1)
        if index < times.shape[0]:
            right_ns, right = int(times[index]), self._sample(rows, index)
            if right_ns == time_ns:
                reference = right
                self.last_time_ns, self.last = right_ns, right
            elif index > 0:
                reference = hermite(self.last_time_ns, self.last, right_ns, right, time_ns)
            else:
                reference = hermite(current_ns, current, right_ns, right, time_ns)
            self._samples.drop_before(time_ns + 1 if right_ns == time_ns else time_ns)
            return reference, True
        self._samples.drop_before(time_ns)
        return self._past_the_end(time_ns)

    def _past_the_end(self, time_ns: int) -> tuple[Reference, bool]:
        """Past the last sample: its hold, or the run-on at the velocity reached (False)."""
        if self.last.at_rest:
            return self.last.held, True
        elapsed = (time_ns - self.last_time_ns) * 1e-9
        last = self.last
        sign = np.sign(last.acceleration)
        ramp = np.minimum(elapsed, np.abs(last.acceleration) / self._jerk)   # s, per axis
        velocity = last.velocity + last.acceleration * ramp - sign * self._jerk * ramp ** 2 / 2
        position = (last.position + last.velocity * ramp + last.acceleration * ramp ** 2 / 2
                    - sign * self._jerk * ramp ** 3 / 6 + velocity * (elapsed - ramp))
        acceleration = np.where(ramp < elapsed, 0.0, last.acceleration - sign * self._jerk * ramp)
        return Reference(position, velocity, acceleration), False
