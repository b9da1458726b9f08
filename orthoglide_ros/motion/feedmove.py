"""A dense path run by the path engine, as one move on the planner's timeline (pure).

:class:`FeedMove` places a :class:`~orthoglide_ros.motion.pathfeed.PathFeed` on the sample grid
from sample ``start`` (its local sample 0, at rest at the path's first point) and gives the
timeline what it asks of a :class:`~orthoglide_ros.motion.moves.Move`: states at sample indices,
the end, the final position. :class:`FeedRunner` is the planner's path-engine side: it starts a
feed, produces it ahead, applies holds, resumes and speed changes to it, and hands a failed one
over to the chord pieces. The module owns the rule of which engine takes a path
(:func:`suits_engine`, docs/planning.md "Which engine takes a path") and the guard check of the
fitted curve (:func:`check_curve`).
"""
from __future__ import annotations

import copy
import math
from typing import Callable

import numpy as np

from orthoglide_ros.core.chunk import AT_REST
from orthoglide_ros.core.errors import KinematicsError, PlanningError
from orthoglide_ros.core.geometry import Polyline
from orthoglide_ros.core.kinematics import FloatArray, actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.motion.builder import MoveBuilder
from orthoglide_ros.motion.moves import States
from orthoglide_ros.motion.pathfeed import PathFeed, PathSettings
from orthoglide_ros.motion.pathfit import FittedPath
from orthoglide_ros.motion.pathqueue import PathQueue
from orthoglide_ros.motion.pathtimer import PathTimer
from orthoglide_ros.motion.reachability import allowed_speed
from orthoglide_ros.motion.replan import Replanner
from orthoglide_ros.motion.timeline import Timeline
from orthoglide_ros.motion.verify import Verifier

# A path goes to the path engine when its fitted runs hold at least this many smooth turning
# vertices per run on average: a dense contour with few corners. Sparse polylines (every corner
# an exact stop of the fit), paths with frequent corners (a pocket's passes after a helical
# entry: the demo program, 16.17 s with the engine, 15.58 s without) and straight runs of
# collinear vertices stay with the chord-piece engine, which blends corners within the
# junction tolerance where the engine stops, and merges collinear chords.
SMOOTH_VERTICES_PER_RUN = 40
_TURN = 1e-6        # rad: a vertex whose chords turn by less counts as collinear
# ... unless its feed could not be this many times as fast as the chords at the actuators' speed
# (feed.lower_bound() against chord_time(), :func:`bound_ratio`). Measured on 30 dense paths
# before the thinning: above a ratio of 10 the feed was 4-12x slower than the chord pieces
# (chords of uneven length, coordinates rounded to 1 um on chords of 0.08 mm: noise the fit
# follows, its third derivative sets a crawling turn-jerk speed). On the 137 curves of 400
# (campaign seeds 20010000-20010399, with the thinning) that the engine took at 10: the
# uncapped ones 0.45-1.15x the pieces' time at any ratio, those whose speed cap changes from
# chord to chord (the fit thins no run across a change, so it follows their uneven chords)
# 0.84-1.19x at ratios 4-5 and 0.97-1.88x above 5 (nearly all slower): where caps bind, the
# pieces run close to the chords' time. The benchmark's curves, exact and rounded to 1 um, at
# 0.01 and 0.1 mm, lie at 1.2-4.3.
ENGINE_BOUND_RATIO = 10.0
CAPPED_BOUND_RATIO = 5.0
_CHORD_SAMPLES = 4096   # chords chord_time() looks at, at most
KEPT = 10.0         # s of samples kept before the re-plan window
_HISTORY = 2.0      # s: how far back of what the path engine produced a re-plan may reach,
                    # beyond the re-plan window (it produces ahead of what is sent)
_TRIES = 8          # a change the path engine refuses is tried this many times,
_TRY_STEP = 10      # samples later each time


def suits_engine(path: FittedPath) -> bool:
    """Does the path engine take this fitted path (dense and curved) rather than the chord
    pieces? Counted on the programmed points (a thinned run has fewer vertices than it was
    programmed with), the fit's stops mapped onto them by length along the polyline."""
    turning = path.turn < math.cos(_TURN)
    stopped = np.zeros(len(path.programmed), dtype=bool)
    stopped[np.searchsorted(path.programmed_arc, path.arc[path.stops])] = True
    smooth = turning & ~stopped[1:-1]
    return int(np.count_nonzero(smooth)) >= SMOOTH_VERTICES_PER_RUN * (len(path.stops) - 1)


def chord_time(machine: MachineDescription, points: FloatArray | Polyline, caps: FloatArray,
               override: float) -> float:
    """s through the polyline ``points`` along its chords, each at the speed the actuators'
    velocity limits allow in its direction at its middle (through J^-1), the feed limit and
    its cap (``caps`` per chord, inf for none) at ``override``: no acceleration, no corners,
    a rough lower bound of what the chord pieces take. Over at most _CHORD_SAMPLES chords
    spread along the path, scaled by the length (a long path: ~2 ms instead of ~70)."""
    line = Polyline.of(points)
    lengths = line.lengths
    chords = np.unique(np.linspace(0, len(lengths) - 1, min(len(lengths), _CHORD_SAMPLES))
                       .astype(np.int64))
    chords = chords[lengths[chords] > 0.0]
    if chords.size == 0:
        return 0.0
    step = line.chords[chords]
    direction = step / lengths[chords, None]
    zero = np.zeros_like(direction)
    _, rate, _, _ = actuator_derivatives(line.points[chords] + 0.5 * step, direction,
                                         zero, zero, machine.leg_length)
    speed = np.min(machine.max_actuator_velocity / np.maximum(np.abs(rate), 1e-12), axis=1)
    speed = np.minimum(speed, allowed_speed(machine.max_feed_velocity, caps[chords], override))
    return float(np.sum(lengths[chords] / speed) * line.along[-1] / np.sum(lengths[chords]))


def crawls(feed: PathFeed, machine: MachineDescription, points: Polyline, caps: FloatArray,
           override: float) -> bool:
    """Is the feed's lower bound over :func:`bound_ratio` times :func:`chord_time` (the chord
    pieces take the path)? No chord runs faster than the feed limit, so chord_time is at
    least the length at that speed: a bound within the ratio of that needs no chord_time
    (100,000 chords: ~2.5 ms)."""
    bound = feed.lower_bound() / bound_ratio(caps)
    floor = points.along[-1] / float(allowed_speed(machine.max_feed_velocity, np.inf, override))
    return bound > floor * (1.0 - 1e-9) and bound > chord_time(machine, points, caps, override)


def bound_ratio(caps: FloatArray) -> float:
    """The largest ratio of the feed's lower bound to :func:`chord_time` at which the path
    engine takes a path with these per-chord caps: CAPPED_BOUND_RATIO when the cap changes
    along the path, else ENGINE_BOUND_RATIO."""
    return CAPPED_BOUND_RATIO if np.any(caps[1:] != caps[:-1]) else ENGINE_BOUND_RATIO


def check_curve(verifier: Verifier, path: FittedPath) -> None:
    """The guard rules on the fitted curve (every sample of the engine lies on it); PlanningError
    with the guard's reason when it leaves the allowed region.

    The rules at the guard's step along the curve, and the workspace cube exactly: a span lies
    in the convex hull of its four control points (the B-spline basis is a partition of unity),
    so only spans with a control point outside the cube can leave it, and those are checked at
    their ends and at their coordinates' extrema (:meth:`FittedPath.farthest_parameters`). A
    curve through chords whose vertices are inside can bulge out between the step's points:
    without this the guard would halt the motion there."""
    end = float(path.stop_w[-1])
    count = max(2, int(math.ceil(end / verifier.guard.segment_check_step)) + 1)
    points = [path.at(np.linspace(0.0, end, count))[0]]
    cube, tolerance = verifier.machine.workspace, verifier.guard.cube_tolerance
    if not np.all(cube.contains(path.control, tolerance)):
        hull_out = ~cube.contains(path.span_controls(), tolerance).all(axis=1)
        points.append(path.evaluate(path.farthest_parameters(np.flatnonzero(hull_out)))[0])
    verdict = verifier.guard_verdict(np.concatenate(points))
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
        """The programmed points not yet passed at the produced sample ``index``, and the cap of
        the chord ending at each (inf for none): what the chord-piece engine takes over."""
        first = self.feed.programmed_after(index - self.start)
        vertices = self.feed.path.programmed
        caps = self.feed.programmed_caps
        chord_caps = ([math.inf] * (len(vertices) - first) if caps is None
                      else [float(c) for c in caps[first - 1:]])
        return [v.copy() for v in vertices[first:]], chord_caps


class FeedRunner:
    """The planner's path-engine side: the feed on the timeline, the held one, the failed one.

    ``held``: the feed held at rest once the timeline has run out (the rest of its path waits
    for a resume). ``after``: a feed that failed ahead and is stopping on its curve; once at
    rest, :meth:`hand_over` gives the vertices not yet passed to the chord pieces.
    """

    def __init__(self, timeline: Timeline, queue: PathQueue, builder: MoveBuilder,
                 replanner: Replanner, timer: PathTimer, verifier: Verifier,
                 speed_factor: Callable[[], float]) -> None:
        self._timeline = timeline
        self._queue = queue
        self._builder = builder
        self._replanner = replanner
        self._timer = timer
        self._verifier = verifier
        self._speed_factor = speed_factor
        self.held: FeedMove | None = None
        self.after: FeedMove | None = None
        # Feeds that failed a window ahead and stopped on their curve for the chord pieces to
        # finish (a dwell mid-contour a user should hear of), and the latest reason.
        self.handovers = 0
        self.handover_reason = ''
        self.replans = 0        # failed windows planned again from the first sample not sent
        self.started = 0        # paths the engine took

    def drop(self) -> None:
        self.held = self.after = None

    def start(self, start: int, points: Polyline, caps: FloatArray, replan_window: float,
              jerk_tolerance: float) -> FeedMove | None:
        """The path engine's motion through ``points`` (from the rest state at ``start``),
        prepared one re-plan window ahead, or None when the chord pieces take it: moving at
        ``start``, a path that is not a dense contour (:func:`suits_engine`), one whose feed
        could not be :func:`bound_ratio` times as fast as its chords (:func:`crawls`), or
        one the fit, the guard (:func:`check_curve`) or the windows of that first re-plan
        window refuse (a feed that fails there would otherwise stop on its curve right after
        its start and hand over)."""
        state = self._timeline.state_at(start)
        if (len(points) < 3 or np.linalg.norm(state.v) > AT_REST
                or np.linalg.norm(state.a) > AT_REST):
            return None
        settings = PathSettings(tolerance=self._queue.tolerance, sample_period=self._timeline.dt,
                                feed_override=self._speed_factor(),
                                jerk_tolerance=jerk_tolerance)
        try:
            feed = PathFeed(self._verifier.machine, points, settings, caps,
                            history=replan_window + _HISTORY)
            if not suits_engine(feed.path) or crawls(feed, self._verifier.machine, points, caps,
                                                     settings.feed_override):
                return None
            check_curve(self._verifier, feed.path)
            move = FeedMove(feed, start)
            move.prepare(start + self._timeline.window, self._timeline.window)
        except (PlanningError, KinematicsError):
            return None
        self.started += 1
        return move

    def current(self, holding: bool) -> FeedMove | None:
        """The path engine's motion: what the timeline holds, or the held one (at rest, the
        timeline is over but the rest of the path waits for a resume)."""
        moves = self._timeline.moves
        if len(moves) == 1 and isinstance(moves[0], FeedMove):
            return moves[0]
        return self.held if holding else None

    def prepare(self, feed: FeedMove, until: int) -> bool:
        """Produce the feed a re-plan window beyond ``until``; False when it failed and stopped
        off its curve.

        When a window ahead fails (the feed cannot plan it within the limits: typically a
        sample whose moving average reaches back before the window, which only an earlier
        braking fixes), the feed is planned again from the first sample not yet sent, up to a
        re-plan window before the failed one. When that fails too, the feed stops on its curve
        from there and the chord pieces take on the rest of the path once it is at rest
        (:meth:`hand_over`); when even that stop is refused, a jerk-limited 3-DoF stop drops
        the path and the timer's fault says why.
        """
        window = self._timeline.window
        try:
            feed.prepare(until + window, window)
            return True
        except PlanningError as error:
            start = max(self._timeline.next_index, feed.changed_at)
            try:
                feed.change(lambda engine, local: engine.replan(local), start, window)
                feed.prepare(until + window, window)
                self.replans += 1
                return True
            except PlanningError:
                pass
            try:
                self.change(feed, lambda engine, local: engine.hold(local), start)
                feed.prepare(until + window, window)
            except PlanningError:
                # From the first sample not sent, when the feed produced it (else its last).
                last = max(min(feed.start + feed.feed.produced - 1, start), feed.start)
                self.stop_off_path(feed, last, keep_queue=False)
                self.after = None
                self._timer.fault = f'path engine: {error}; stopped'
                return False
            feed.stopping = True
            self.held = None
            self.after = feed
            self.handovers += 1
            self.handover_reason = str(error)
            self._timeline.replace([feed], feed.changed_at)
            return True

    def hand_over(self) -> None:
        """A failed feed has come to rest on its curve: the chord pieces go on from there
        through the vertices not yet passed (a fault when they refuse)."""
        feed, self.after = self.after, None
        targets, caps = feed.remaining(feed.end)
        start = self._timeline.start_index(self._timeline.next_index)
        try:
            self._replanner.replan(start, targets, caps)
        except PlanningError as error:
            self._timer.fault = f'path engine handed over, then: {error}'

    def change(self, feed: FeedMove, change: Callable[[PathFeed, int], None], start: int) -> None:
        """A hold, resume or new speed of the feed from ``start`` (not before the last change),
        or from a little later when the feed refuses it there (a braking that begins later);
        PlanningError when it refuses every one, the feed as it was."""
        refusal = PlanningError('nothing to change')
        # Never before the last change (as a re-plan of the chord pieces never reaches back
        # before the move it started): the feed's state before it is another plan's.
        start = max(start, feed.changed_at)
        for tries in range(_TRIES):
            try:
                feed.change(change, start + tries * _TRY_STEP, self._timeline.window)
                return
            except PlanningError as error:
                refusal = error
        raise refusal

    def brake(self, feed: FeedMove, start: int, keep_queue: bool) -> None:
        """Stop on the curve as soon as the limits allow from ``start`` (a hold keeps the feed
        for a resume); off the curve when the feed refuses (:meth:`stop_off_path`)."""
        try:
            self.change(feed, lambda engine, local: engine.hold(local), start)
        except PlanningError:
            self.stop_off_path(feed, start, keep_queue)
            return
        feed.stopping = not keep_queue
        self.held = feed if keep_queue else None
        self._timeline.replace([feed], feed.changed_at)

    def resume(self, feed: FeedMove, start: int) -> None:
        """On from a hold at the current speed factor; PlanningError when refused."""
        factor = self._speed_factor()

        def resume(engine: PathFeed, local: int) -> None:
            engine.set_override(factor, local)
            engine.resume(local)
        self.change(feed, resume, start)
        self._timeline.replace([feed], feed.changed_at, restart=True)
        self.held = None

    def set_speed(self, feed: FeedMove, start: int, factor: float) -> None:
        """A new speed factor (> 0) from ``start``; PlanningError when refused."""
        self.change(feed, lambda engine, local: engine.set_override(factor, local), start)
        self._timeline.replace([feed], feed.changed_at)

    def stop_off_path(self, feed: FeedMove, start: int, keep_queue: bool) -> None:
        """A jerk-limited 3-DoF stop from the feed's state at ``start`` (it may leave the curve;
        guard-checked); a hold keeps the vertices not yet passed for a resume by the chord
        pieces (back to where the braking began, then on through them)."""
        targets, caps = feed.remaining(start)
        move = self._builder.free_move(start, self._timeline.state_at(start), None,
                                       self._speed_factor())
        self._timeline.replace([move], start, restart=True)
        self._queue.drop()
        self.held = None
        if keep_queue:
            self._queue.set_queue(targets, caps)
