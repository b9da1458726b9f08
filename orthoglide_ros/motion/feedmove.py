"""A dense path run by the path engine, as one move on the planner's timeline (pure).

:class:`FeedMove` places a :class:`~orthoglide_ros.motion.pathfeed.PathFeed` on the sample grid
from sample ``start`` (its local sample 0, at rest at the path's first point) and gives the
timeline what it asks of a :class:`~orthoglide_ros.motion.moves.Move`: states at sample indices,
the end, the final position. It owns the rule of which engine takes a path
(:func:`suits_engine`, docs/planning.md "Which engine takes a path") and the guard check of the
fitted curve (:func:`check_curve`).
"""
from __future__ import annotations

import copy
import math
from typing import Callable

import numpy as np

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.motion.moves import States
from orthoglide_ros.motion.pathfeed import PathFeed
from orthoglide_ros.motion.pathfit import FittedPath
from orthoglide_ros.motion.verify import Verifier

# A path goes to the path engine when its fitted runs hold at least this many smooth turning
# vertices per run on average: a dense contour with few corners. Sparse polylines (every corner
# an exact stop of the fit), paths with frequent corners (a pocket's passes after a helical
# entry: the demo program, 16.17 s with the engine, 15.58 s without) and straight runs of
# collinear vertices stay with the chord-piece engine, which blends corners within the
# junction tolerance where the engine stops, and merges collinear chords.
SMOOTH_VERTICES_PER_RUN = 40
_TURN = 1e-6        # rad: a vertex whose chords turn by less counts as collinear
KEPT = 10.0         # s of samples kept before the re-plan window


def suits_engine(path: FittedPath) -> bool:
    """Does the path engine take this fitted path (dense and curved) rather than the chord
    pieces?"""
    chords = np.diff(path.vertices, axis=0)
    lengths = np.linalg.norm(chords, axis=1)
    cosine = np.sum(chords[:-1] * chords[1:], axis=1) / (lengths[:-1] * lengths[1:])
    turning = np.arccos(np.clip(cosine, -1.0, 1.0)) > _TURN
    smooth = turning & ~np.isin(np.arange(1, len(path.vertices) - 1), path.stops)
    return int(np.count_nonzero(smooth)) >= SMOOTH_VERTICES_PER_RUN * (len(path.stops) - 1)


def check_curve(verifier: Verifier, path: FittedPath) -> None:
    """The guard rules on the fitted curve at the guard's step (every sample of the engine lies
    on it); PlanningError with the guard's reason when it leaves the allowed region."""
    end = float(path.stop_w[-1])
    count = max(2, int(math.ceil(end / verifier.guard.segment_check_step)) + 1)
    verdict = verifier.guard_verdict(path.at(np.linspace(0.0, end, count))[0])
    if not verdict.ok:
        raise PlanningError(f'the smoothed path would leave the allowed region: {verdict.reason}')


class FeedMove:
    """The path engine's motion from sample ``start`` on (a move of the timeline).

    ``end`` is the last sample once the feed has produced it (at rest), else one past what is
    produced so far (more is coming); :meth:`prepare` produces ahead. ``stopping``: a stop, not
    a hold, so the rest of the path is not kept.
    """

    piece = None        # not a chord-piece move (the re-planner's path re-times do not apply)
    lead = 0.0

    def __init__(self, feed: PathFeed, start: int) -> None:
        self.feed = feed
        self.start = start
        self.origin = feed.path.vertices[0].copy()
        self.stopping = False
        self.changed_at = start     # the sample the last change took effect at

    # --- what the timeline asks of a move -----------------------------------------------------
    @property
    def end(self) -> int:
        return self.start + self.feed.produced - (1 if self.feed.finished else 0)

    @property
    def final(self) -> FloatArray:
        """Where the motion ends at rest: the path's end, or where a hold or stop stops."""
        return self.feed.final.copy()

    @property
    def displacement(self) -> FloatArray:
        return self.final - self.origin

    @property
    def target(self) -> FloatArray:
        """Where the queued motion ends: the path's end (after a stop: where it stops)."""
        return self.final if self.stopping else self.feed.path.vertices[-1].copy()

    def states(self, indices: np.ndarray) -> States:
        """The states at sample ``indices`` (before ``start``: at rest at the path's start;
        before the samples kept, :data:`KEPT` s back: the oldest kept one, for progress
        displays only, as no re-plan reaches back that far)."""
        local = np.asarray(indices) - self.start
        p, v, a, j = self.feed.states(np.maximum(local, self.feed.first_kept))
        before = local < 0
        if np.any(before):
            p[before] = self.origin
            for x in (v, a, j):
                x[before] = 0.0
        return States(p, v, a, j)

    # --- producing and changing ---------------------------------------------------------------
    def prepare(self, until: int, window: int) -> None:
        """Produce up to sample ``until``, and forget the samples more than ``window`` before
        it and :data:`KEPT` s (no re-plan reaches back that far; progress displays ask for the
        clock's sample). Raises PlanningError when the feed fails."""
        self.feed.produce(until - self.start)
        self.feed.forget(until - window - int(round(KEPT / self.feed.sample_period))
                         - self.start)

    def change(self, change: Callable[[PathFeed, int], None], at: int, ahead: int) -> None:
        """Apply ``change(feed, local index)`` from sample ``at`` and produce ``ahead`` samples
        from there; refused (PlanningError), the feed is as it was."""
        kept = copy.deepcopy(self.feed)
        try:
            change(self.feed, at - self.start)
            self.feed.produce(at + ahead - self.start)
        except PlanningError:
            self.feed = kept
            raise
        self.changed_at = at

    def remaining(self, index: int) -> tuple[list[FloatArray], list[float]]:
        """The vertices not yet passed at the produced sample ``index``, and the speed cap of
        the chord ending at each (inf for none): what the chord-piece engine takes over."""
        first = self.feed.vertex_after(index - self.start)
        vertices = self.feed.path.vertices
        caps = self.feed.chord_caps
        chord_caps = ([math.inf] * (len(vertices) - first) if caps is None
                      else [float(c) for c in caps[first - 1:]])
        return [v.copy() for v in vertices[first:]], chord_caps
