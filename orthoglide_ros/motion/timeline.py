"""The reference on the sample grid: the chain of planned moves, what is sent, sampling (pure).

Times are integer sample indices n on an absolute grid: sample n is executed at
n * sample_period (ns since the clock's epoch). The reference at n is the first move's origin
plus every move's displacement by then (a move ends at rest relative to the next one's start:
the chain is continuous in position, velocity and acceleration, docs/planning.md).
"""
from __future__ import annotations

import numpy as np

from orthoglide_ros.core.chunk import TrajectoryChunk
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.motion.moves import Move, States, ruckig_trajectory
from orthoglide_ros.motion.types import CartesianLimits


def rest_move(start: int, position: FloatArray, dt: float) -> Move:
    """A move of no duration: the reference stays at ``position`` from ``start`` on."""
    limits = CartesianLimits(1.0, 1.0, 1.0)
    trajectory = ruckig_trajectory(1, ([0.0], [0.0], [0.0]), limits, np.array([0.0]))
    return Move(start, position.copy(), np.array([[1.0], [0.0], [0.0]]), trajectory,
                position.copy(), limits, dt)


class Timeline:
    """The planned moves, the next sample index to produce, and the rest position when idle.

    ``window`` (samples) is how far back a re-plan may replace samples already produced.
    """

    def __init__(self, period_ns: int, window: int) -> None:
        self.period_ns = period_ns
        self.dt = period_ns * 1e-9
        self.window = window
        self.position: FloatArray | None = None     # reference position while idle
        self._moves: list[Move] = []
        self._next = 0                              # next sample index to produce
        self._ended = False     # the last sample (at rest) of the moves has been produced

    # --- what is planned and sent -------------------------------------------------------------
    @property
    def moves(self) -> list[Move]:
        """The planned moves in order (read only: change them through :meth:`replace`)."""
        return self._moves

    @property
    def next_index(self) -> int:
        return self._next

    @property
    def ended(self) -> bool:
        """Has the last sample (at rest) of the moves been produced?"""
        return self._ended

    @property
    def end(self) -> int:
        """The sample index of the last move's end (the moves must not be empty)."""
        return self._moves[-1].end

    @property
    def final(self) -> FloatArray:
        """Where the last move ends (m; the moves must not be empty)."""
        return self._moves[-1].final.copy()

    def remaining_time(self, now: int) -> float:
        """Time from sample ``now`` until the planned moves end, s."""
        return max(0, self._moves[-1].end - now) * self.dt if self._moves else 0.0

    def rest_position(self) -> FloatArray | None:
        """Where the stream produced so far rests (m): idle, or held or done at rest; else None."""
        if not self._moves:
            return None if self.position is None else self.position.copy()
        return self.final if self._ended else None

    # --- changing the plan --------------------------------------------------------------------
    def replace(self, moves: list[Move], start: int, restart: bool = False) -> None:
        """The plan becomes ``moves``, re-planned from sample ``start``: the next sample is
        ``start`` (``restart``: also later than the next one, after a stream that ended at rest)
        or the next one if that comes first."""
        self._moves = moves
        self._next = start if restart else min(self._next, start)
        self._ended = False

    def append(self, move: Move) -> None:
        self._moves.append(move)

    def truncate(self, count: int) -> None:
        """Keep the first ``count`` moves."""
        del self._moves[count:]

    def clear(self) -> None:
        """No moves: idle at :attr:`position`."""
        self._moves = []
        self._ended = False

    def abandon(self) -> None:
        """No moves, the rest position where they ended."""
        if self._moves and self.position is not None:
            self.position = self._moves[-1].final.copy()
        self.clear()

    def finish_at(self, start: int, position: FloatArray) -> None:
        """At rest at ``start`` with nothing to do: the stream ends with a sample there.

        Samples already produced after ``start`` are replaced by that one sample at rest, unless
        the motion has already ended at rest by then.
        """
        if not self._moves:
            self.position = position.copy()
            return
        if self._ended and start >= self._moves[-1].end:
            return
        self.replace([rest_move(start, position, self.dt)], start)

    # --- where and when -----------------------------------------------------------------------
    def start_index(self, at: int) -> int:
        """Where a change takes effect: ``at``, but within the samples not too long produced."""
        if not self._moves or (self._ended and at >= self._moves[-1].end):
            # The stream has ended at rest (held or done) by ``at``: the change starts at ``at``,
            # never sooner, so that it gets the whole replan delay downstream (the sample after
            # the rest one could be due within milliseconds).
            return max(at, self._next)
        # Not before the first move kept: earlier samples belong to a motion no longer known
        # (a hold that ended before a resume).
        start = max(min(at, self._next), self._next - self.window, self._moves[0].start)
        # Prefer a single active move (collinear state, straight re-plan) over a blend.
        for previous, move in zip(self._moves, self._moves[1:]):
            if move.start <= start < previous.end and previous.end <= self._next:
                start = previous.end
        return start

    def active_move(self, index: int) -> Move | None:
        """The move the reference is on at ``index`` (the last one begun by then)."""
        started = [move for move in self._moves if move.start <= index]
        return started[-1] if started else None

    def states(self, indices: np.ndarray) -> States:
        """The reference at ``indices``: chain origin plus every move's displacement."""
        total = self._moves[0].states(indices)      # fresh arrays: summed in place
        p, v, a, j = total.p, total.v, total.a, total.j
        first, last = int(indices[0]), int(indices[-1])
        for move in self._moves[1:]:
            if move.start > last:
                continue      # not begun: no displacement
            if move.end <= first:
                p += move.displacement
                continue
            states = move.states(indices)
            p += states.p - move.origin
            v += states.v
            a += states.a
            j += states.j
        return total

    def state_at(self, index: int) -> States:
        """The reference at one sample (at rest at :attr:`position` when idle)."""
        if not self._moves:
            zero = np.zeros((1, 3))
            return States(self.position[np.newaxis, :].copy(), zero, zero, zero)
        return self.states(np.array([index]))

    # --- sampling -----------------------------------------------------------------------------
    def sample(self, count: int, chain_ends: bool) -> TrajectoryChunk:
        """The next ``count`` samples; ``chain_ends``: the moves are all there is, so the chunk
        stops at the last one's end (its sample at rest). The moves must not be empty."""
        until = self._next + count - 1
        last = min(until, self._moves[-1].end) if chain_ends else until
        indices = np.arange(self._next, last + 1)
        states = self.states(indices)
        chunk = TrajectoryChunk(stamp_ns=self._next * self.period_ns,
                                time_from_start=(indices - self._next) * self.dt,
                                positions=states.p, velocities=states.v, accelerations=states.a)
        self._next = last + 1
        self._ended = chain_ends and last == self._moves[-1].end
        self._prune()
        return chunk

    def advance(self, now: int) -> None:
        """The clock is at sample ``now``: once the last sample sent is due, the motion is over."""
        if self._ended and now >= self._next - 1:
            self.position = self._moves[-1].final
            self.clear()

    def _prune(self) -> None:
        """Drop moves over long enough ago that no re-plan can reach back to them."""
        while len(self._moves) > 1 and self._moves[0].end < self._next - self.window - 1:
            self._moves.pop(0)
