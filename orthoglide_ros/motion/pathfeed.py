"""The feed along a fitted path from the actuator limits: reachability passes, then a jerk filter.

Along the curve p(u) of :mod:`orthoglide_ros.motion.pathfit` (u the vertex count, not the arc
length: any monotone parameter will do), with rho' = d rho/du and rho'' from the exact IK
derivatives (``actuator_derivatives`` fed with dp/du, d2p/du2), x = u_dot^2 and y = u_ddot:

    rho_dot = rho' u_dot,   rho_ddot = rho' y + rho'' x,
    rho_dddot = rho' u_dddot + 3 rho'' u_dot u_ddot + rho''' u_dot^3.

Velocity and acceleration are linear in (y, x), so on a grid u_0 < u_1 < ... (about
``grid_step`` of arc length apart) TOPP-RA's reachability analysis (Pham & Pham 2018) is exact and
closed form for 3 actuators: each actuator's acceleration bound is a band
y in [c_k x - h_k, c_k x + h_k] (c_k = -rho''_k / rho'_k, h_k = a_k / |rho'_k|), the largest x
with a non-empty band and within the velocity limits is the velocity-limit curve, the backward
pass gives the largest x_i from which x_(i+1) stays controllable (x_i (1 + 2 du c_k) <=
K_(i+1) + 2 du h_k for every k, and x_i (1 + 2 du c_k) + 2 du h_k >= 0), the forward pass takes the largest y each step (constant
u_ddot between grid points, x_(i+1) = x_i + 2 du y). The passes run over a bounded look-ahead
window of ``window`` grid points that ends in a stop; its first ``commit`` points are kept and the
window slides (a longer window only enlarges the controllable sets, so the kept state stays
controllable). A window is checked for a filter window T beyond its kept points and the next one
starts with that plan there (upper bounds on its forward pass): the samples that average raw
accelerations from both sides of the junction are then the ones already checked.

Jerk. The time-optimal profile has bang-bang u_ddot. It is made jerk-limited by a moving average
of u(t) over T = 2 a / j (the largest actuator a / j ratio): u_f(t) = (1/T) int_(t-T)^t u, so
u_f_dot is the mean of u_dot, u_f_ddot = (u_dot(t) - u_dot(t - T)) / T and
u_f_dddot = (u_ddot(t) - u_ddot(t - T)) / T, at most 2 max|u_ddot| / T. The filter moves the tool
only along the same curve (u_f is monotone), so the geometry, and the tolerance, are untouched;
it adds T to the motion time (and a dwell of T at every exact stop, where the raw profile waits
so that the filtered one passes the corner at rest). The filtered samples are then checked
through the exact IK derivatives: a sample beyond a limit tightens the limits of the grid points
its moving average covered (velocity by the excess squared, acceleration by the excess, jerk by
both) and the window is planned again; only samples that passed are returned.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.geometry import Polyline
from orthoglide_ros.core.kinematics import FloatArray
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.motion.pathfit import distinct_caps, fit_path
from orthoglide_ros.motion.reachability import (
    Envelope, RawProfile, SpeedLimit, controllable, filtered, grid, passes, pieces, tighten, waits,
)

_ATTEMPTS = 16                    # re-plans of one window before giving up
# A window's plan slower than this many times its time at the untightened limit curve (plus
# a dwell of T per stop in it and _STALL_SLACK) has come to a standstill: tightenings that
# cannot fix a sample (one whose moving average reaches back before the window) compound
# until the feed crawls, and sampling a crawl would take minutes. The slowest windows that
# passed in 200 random curves (20010000-20010199) and the two that hand over took 1.7x.
_STALL_RATIO = 50.0
_STALL_SLACK = 0.5                # s
_CHECK_AHEAD = 60              # grid points checked beyond the kept ones, at least


@dataclass(frozen=True)
class PathSettings:
    """How a path is followed (SI units)."""

    tolerance: float = 1e-5          # m from the programmed polyline
    sample_period: float = 1e-3      # s between samples
    feed_override: float = 1.0       # scales the velocity limits
    jerk_tolerance: float = 0.05     # allowed relative jerk excess on a sample
    exact_stop: bool = False         # stop at every vertex (G61)
    grid_step: float = 5e-4          # m of arc length between grid points
    window: int = 400                # grid points of look-ahead
    commit: int = 150                # grid points kept per window


@dataclass(frozen=True)
class PathSamples:
    """Consecutive samples from sample index ``first``: p m, v m/s, a m/s^2, j m/s^3 (N, 3)."""

    first: int
    p: FloatArray
    v: FloatArray
    a: FloatArray
    j: FloatArray


class PathFeed:
    """The feed along one path, planned window by window from rest, and re-planned from a
    sample on: a hold (a stop as soon as the limits allow, on the path), a resume, a new feed
    override (docs/planning.md, "The path engine").

    Sample indices are local: sample n is at n * sample_period from the start at rest at the
    first point. A re-plan at sample s keeps every sample before s: the raw profile is kept up
    to the first grid point it leaves at or after s (the moving average at t depends on the raw
    profile up to t only), and planned again from there. ``history`` (s) is how far back from
    the last sample produced a re-plan may reach.
    """

    def __init__(self, machine: MachineDescription, points: FloatArray | Polyline,
                 settings: PathSettings, caps: FloatArray | None = None, history: float = 0.5
                 ) -> None:
        line = Polyline.of(points)
        programmed_caps = None  # the caps of the chords of path.programmed (None: none)
        if caps is not None:
            caps = np.asarray(caps, dtype=np.float64)
            if caps.shape != (len(line) - 1,) or not np.all(caps > 0.0):
                raise PlanningError(f'expected {len(line) - 1} speed caps > 0, got {caps.shape}')
            if np.any(np.isfinite(caps)):
                # The caps of the chords between distinct points: the one ending at each.
                programmed_caps = distinct_caps(line, caps)
            else:
                caps = None     # no cap on any chord: none to map (100,000 chords: ~2 ms)
        self._machine = machine
        self._settings = settings
        self.path = fit_path(line, settings.tolerance, settings.exact_stop, caps)
        # The caps of the chords of path.vertices (a thinned run's: the lowest it runs along).
        chord_caps = (None if programmed_caps is None
                      else self.path.programmed_chord_caps(programmed_caps))
        self._u, self._stop, on_grid = grid(self.path, settings.grid_step)
        self._programmed = self._stop.copy()        # the path's own stops
        self.programmed_caps = programmed_caps
        self._limit = SpeedLimit(machine, self.path, chord_caps)
        self._env = Envelope(machine, self.path, self._u, self._stop, on_grid)
        self._override = settings.feed_override
        self._checked_override = self._override     # the limits samples are checked against
        self._within_since = 0.0        # s: the raw profile is within the envelope since then
        self._env.set_speed(self._override, self._limit.around(self._u, self._override))
        self._window = 2.0 * float(np.max(machine.max_actuator_acceleration
                                          / machine.max_actuator_jerk))
        self._dt = settings.sample_period
        self._history = history
        self._end = len(self._u) - 1
        # s at the limit curve from the start to each grid point, at the override ``_free_at``
        # (at a lower override f the limit curve's times are at most _free_at / f as long)
        self._free = np.concatenate([[0.0], np.cumsum(self._limit_times())])
        self._free_at = self._override
        self._last = self._end          # the grid point the plan ends at (a hold's: earlier)
        self._raw, self._lo, self._x0, self._now, self._n = RawProfile(), 0, 0.0, 0.0, 0
        # The grid points passed so far: the time the raw profile leaves each, and its x there.
        self._leave = np.zeros(0)
        self._passed_x = np.zeros(0)
        self._arrival = 0.0             # when the raw profile arrived at the last grid point
        self._holding = False           # a hold's stop is in place (at self._last)
        self._raw_from = -math.inf      # s: the raw profile is kept from then on
        self._first = 0                 # local index of the first sample kept in the buffer
        # The last window's x beyond the grid point it kept, for a filter window T (the next
        # window's upper bounds there, :func:`passes`); None after a re-plan.
        self._carried: FloatArray | None = None
        # p, v, a, j (N, 3) and w (N,) of the samples kept
        self._buffer = tuple(np.zeros((0, 3)) for _ in range(4)) + (np.zeros(0),)
        self.finished = False   # every sample up to the end (at rest) has been produced

    # --- samples ------------------------------------------------------------------------------
    @property
    def produced(self) -> int:
        """How many samples (local 0 .. produced - 1) have been produced."""
        return self._n

    @property
    def final(self) -> FloatArray:
        """Where the plan ends at rest (m): the path's end, or where a hold stops."""
        return self.path.at(np.array([self._u[self._last]]))[0][0]

    def produce(self, until: int) -> None:
        """Plan until sample ``until`` (local) is produced, or the plan is finished."""
        while not self.finished and self._n <= until:
            self._step()

    def lower_bound(self) -> float:
        """s that no plan of this feed at its override beats: rest to rest along the grid at
        the largest speed the curve, the caps and the bands allow at each grid point (x at
        most the limit curve, u_ddot constant between grid points), and the filter's window
        T at every stop after the first (its dwell there, and at the end)."""
        return float(self._free_time(0, self._end)
                     + self._window * (np.count_nonzero(self._programmed) - 1))

    def _free_time(self, lo: int, hi: int) -> float:
        """s from grid point lo to hi at the untightened limit curve, at most, at the current
        override."""
        return float(self._free[hi] - self._free[lo]) * max(1.0, self._free_at / self._override)

    def _limit_times(self) -> FloatArray:
        """s of each grid step at the envelope's limit curve (u_ddot constant between points)."""
        root = np.sqrt(self._env.bands(0, self._end)[2])
        with np.errstate(divide='ignore'):
            return 2.0 * np.diff(self._u) / (root[:-1] + root[1:])

    def states(self, local: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """p, v, a, j at local sample indices (produced and still kept; beyond the end of a
        finished plan: at rest at its end)."""
        if len(local) and not self.finished:
            self.produce(int(np.max(local)))
        rows = np.clip(local - self._first, 0, len(self._buffer[0]) - 1)
        if np.any(local < self._first):
            raise PlanningError('a re-plan reached back before the samples kept')
        out = [x[rows] for x in self._buffer[:4]]
        after = local >= self._n
        if np.any(after):
            out[0][after] = self._buffer[0][-1]
            for x in out[1:]:
                x[after] = 0.0
        return out[0], out[1], out[2], out[3]

    def programmed_after(self, local: int) -> int:
        """The index in ``path.programmed`` of the first programmed point not yet passed at
        the produced sample ``local`` (its place on the curve, by length along the polyline)."""
        w = self._buffer[4][min(max(local - self._first, 0), len(self._buffer[4]) - 1)]
        return self.path.programmed_after(float(self.path.chord_of(np.array([w]))[0]))

    @property
    def first_kept(self) -> int:
        """The local index of the oldest sample kept (:meth:`forget`)."""
        return self._first

    @property
    def sample_period(self) -> float:
        return self._dt

    def forget(self, before: int) -> None:
        """Samples before local ``before`` will not be asked for again."""
        drop = min(before, self._n - 1) - self._first
        if drop > 4096:
            self._buffer = tuple(x[drop:] for x in self._buffer)
            self._first += drop

    # --- re-plans -----------------------------------------------------------------------------
    def hold(self, at: int) -> None:
        """Stop on the path as soon as the limits allow from sample ``at`` on (or at the first
        stop of the path before that point); the rest of the path is kept for :meth:`resume`."""
        self._cut(at)
        self._holding = True
        self._last = self._end
        self._move_hold_stop()

    def resume(self, at: int) -> None:
        """Go on along the rest of the path after a hold, from sample ``at`` on."""
        held = self._last
        self._cut(at)
        self._env.brake[self._lo:] = np.inf      # the hold's softer braking is over
        self._stop[held] = self._programmed[held]
        self._last = self._end
        self._holding = False
        if self._lo == held and self._x0 == 0.0:
            # At rest there: leave no sooner than ``at`` (and, at a corner of the path, only
            # once the filtered tool has come to rest on it).
            leave = max(at * self._dt, self._now)
            if self._programmed[held]:
                leave = max(leave, self._arrival + self._window)
            if leave > self._now:
                self._raw = self._raw.extended(np.array([self._now]), self._u[held:held + 1],
                                               np.zeros(1), np.zeros(1), leave)
                self._now = leave
        self.finished = self.finished and self._lo >= self._last

    def replan(self, at: int) -> None:
        """Plan again from sample ``at`` on, within the limits as they are: a window further
        on failed, and a plan from before it can begin the braking it needs sooner."""
        self._cut(at)

    def set_override(self, override: float, at: int) -> None:
        """A new feed override (the speed factor, > 0) from sample ``at`` on. When it is
        lower, the samples are checked against the higher one until the feed is back within
        the new envelope (the tool slows down as fast as the limits allow)."""
        self._cut(at)
        previous = self._override
        self._override = override
        self._env.set_speed(override, self._limit.around(self._u, override))
        self._checked_override = max(previous, override)
        self._within_since = math.inf

    def _cut(self, at: int) -> None:
        """Keep the raw profile up to the first grid point passed at or after sample ``at``
        (or up to what is planned when it has passed none since), drop the samples after it."""
        if at * self._dt < self._raw_from + 2 * self._window:
            raise PlanningError('a re-plan reached back before the samples kept')
        passed = int(np.searchsorted(self._leave, at * self._dt - 1e-12, side='left'))
        if passed < len(self._leave):
            self._raw = self._raw.cut(float(self._leave[passed]))
            self._lo, self._x0 = passed, float(self._passed_x[passed])
            self._now = float(self._leave[passed])
            self._leave, self._passed_x = self._leave[:passed], self._passed_x[:passed]
        self._carried = None
        first_changed = min(self._n, math.ceil(self._now / self._dt - 1e-9))
        if first_changed < self._first:
            raise PlanningError('a re-plan reached back before the samples kept')
        if first_changed < self._n:
            self._buffer = tuple(x[:first_changed - self._first] for x in self._buffer)
            self._n = first_changed
            self.finished = False

    def _move_hold_stop(self) -> None:
        """Put the stop of a hold at the nearest grid point from which the frontier's x is
        controllable (the backward pass from a stop there reaches it: the hardest braking the
        bands allow), found by doubling then bisection; only ever further on (the bands shrink
        as samples are checked)."""
        lo, x0 = self._lo, self._x0 * (1.0 + 1e-9)
        held = self._stop[self._last]
        self._stop[self._last] = self._programmed[self._last]     # not in the way of the search

        def fits(stop: int) -> bool:
            # The hardest braking from x0 lands where the tool can still brake to the stop
            # (above a tightened velocity cap the forward pass brakes as hard as it can).
            if stop >= self._end:
                return True
            reach, c, h = controllable(self._env, lo, stop, capped=False)
            slowest = x0 + self._env.du2[lo] * float(np.max(c[0] * x0 - h[0]))
            # (within rounding: a frontier already braking its hardest for a stop of the path
            # lies exactly on the boundary)
            return slowest <= reach[1] * (1.0 + 1e-8)
        stop = lo
        if x0 > 0.0:
            low, step = lo, 4
            while not fits(min(lo + step, self._end)):
                low, step = lo + step, 2 * step
            high = min(lo + step, self._end)
            while high - low > 1:
                middle = (low + high) // 2
                low, high = (low, middle) if fits(middle) else (middle, high)
            stop = high
        # Never next to a stop of the path (two grid points at rest in a row make a step of
        # no speed): there instead, where the tool stops anyway.
        if stop < self._end and self._programmed[stop + 1]:
            stop += 1
        elif stop - 1 >= lo and self._programmed[stop - 1]:
            stop -= 1
        if stop > self._last or self._last == self._end:
            self._last = stop
        else:
            self._stop[self._last] = held
        self._stop[self._last] = True

    # --- planning -----------------------------------------------------------------------------
    def _step(self) -> None:
        """Plan the next window (or, at the end, the filter's settling) and produce its samples."""
        settings, env, u = self._settings, self._env, self._u
        dt, window, lo, n = self._dt, self._window, self._lo, self._n
        if self._holding:
            self._move_hold_stop()
        last = self._last
        if lo >= last:
            upto = math.ceil((self._now + window) / dt - 1e-9)
            self._emit(*self._samples(self._raw, np.arange(n, upto + 1) * dt)[0])
            self.finished = True
            return
        hi = min(lo + settings.window, last)
        keep = hi if hi == last else lo + settings.commit
        # Back within the current envelope, for a whole filter window (the samples average the
        # raw profile over the window before them): checked against the current override.
        if self._x0 > float(env.bands(lo, lo)[2][0]) * (1.0 + 1e-9):
            self._within_since = math.inf
        else:
            self._within_since = min(self._within_since, self._now)
            if self._now >= self._within_since + window:
                self._checked_override = self._override
        kept = env.save(lo, lo + settings.window)
        for _ in range(_ATTEMPTS):
            x = passes(env, lo, hi, self._x0, self._carried)
            t0, u0, v0, a0, end, starts = pieces(u[lo:keep + 1], x[:keep - lo + 1],
                                                  waits(self._stop, lo, keep, last), self._now,
                                                  window)
            trial = self._raw.extended(t0, u0, v0, a0, end)
            upto = (math.ceil((end + window) / dt - 1e-9) if keep == last
                    else math.ceil(end / dt) - 1)
            self._check_pace(lo, keep, end, kept)
            times = np.arange(n, upto + 1) * dt
            # Checked beyond what is kept (with the rest of this window's plan) for at least a
            # filter window T, so that a sample whose average reaches into the kept part can
            # still change it; the next window starts with that plan for T (``carried``).
            ahead, carry = self._ahead(x, lo, keep, hi, last)
            if ahead > keep:
                more = pieces(u[lo:ahead + 1], x[:ahead - lo + 1],
                               waits(self._stop, lo, ahead, last), self._now, window)[:5]
                checked = np.arange(n, math.ceil(more[4] / dt)) * dt
                longer = self._raw.extended(*more)
            else:
                checked, longer = times, trial
            samples, worst = self._samples(longer, checked)
            if worst is None:
                break
            frontier = env.eta_x[lo], env.eta_a[lo]
            tighten(env, u, longer, checked, window, worst, lo, hi,
                    braking=self._holding or self._checked_override > self._override)
            if self._holding:
                # The braking begins at the frontier's given x: its own bands stay as they
                # were (narrower ones could leave it no braking at all), the later ones shrink
                # and may need a longer braking: plan the window to its stop.
                env.eta_x[lo], env.eta_a[lo] = frontier
                self._move_hold_stop()
                last = self._last
                hi = min(lo + settings.window, last)
                keep = hi if hi == last else lo + settings.commit
        else:
            env.restore(kept)
            raise PlanningError(f'the path could not be planned within the limits near '
                                f'{u[lo]:.4f} m along it')
        self._raw_from = max(self._raw_from, n * dt - self._history - 2 * window)
        self._raw = trial.trimmed(self._raw_from)
        self._leave = np.concatenate([self._leave, starts])
        self._passed_x = np.concatenate([self._passed_x, x[:keep - lo]])
        self._lo, self._x0, self._now = keep, float(x[keep - lo]), end
        self._carried = x[keep - lo + 1:carry - lo + 1] if carry > keep else None
        if keep == last:
            self._arrival = end
        self._emit(*(s[:len(times)] for s in samples))
        self.finished = keep == last

    def _check_pace(self, lo: int, keep: int, end: float, kept: tuple) -> None:
        """PlanningError when the plan from grid point ``lo`` to ``keep``, ending at ``end`` s,
        crawls (_STALL_RATIO); the envelope is restored to ``kept`` (:meth:`Envelope.save`)
        first."""
        free = self._free_time(lo, keep)
        dwells = self._window * np.count_nonzero(self._stop[lo + 1:keep + 1])
        if end - self._now > _STALL_RATIO * free + dwells + _STALL_SLACK:
            self._env.restore(kept)
            raise PlanningError(f'the feed came to a standstill {self._u[lo]:.4f} m along the '
                                f'path ({end - self._now:.1f} s for {free:.3f} s at its limits)')

    def _ahead(self, x: FloatArray, lo: int, keep: int, hi: int, last: int) -> tuple[int, int]:
        """The last grid points to check and to carry beyond ``keep``: the next window
        carries x up to the first point the raw profile leaves a filter window T (plus a
        sample) after it leaves ``keep`` (never the window's own end stop), so the samples
        whose average reaches back before ``keep`` are the ones checked here; the check
        reaches a point further (and at least ``_CHECK_AHEAD`` points)."""
        if keep >= hi:
            return keep, keep
        leave = pieces(self._u[lo:hi + 1], x, waits(self._stop, lo, hi, last), self._now,
                       self._window)[5]
        after = leave[keep - lo:] - leave[keep - lo]
        carry = min(keep + int(np.searchsorted(after, self._window + self._dt)), hi - 1)
        return min(max(keep + _CHECK_AHEAD, carry + 1), hi), carry

    def _samples(self, raw: RawProfile, times: FloatArray
                 ) -> tuple[tuple[FloatArray, ...], tuple[np.ndarray, FloatArray] | None]:
        if not len(times):
            return tuple(np.zeros((0, 3)) for _ in range(4)) + (np.zeros(0),), None
        return filtered(self.path, raw, times, self._window, self._dt, self._machine,
                         self._limit, self._checked_override,
                         self._machine.max_actuator_jerk * (1.0 + self._settings.jerk_tolerance))

    def _emit(self, p: FloatArray, v: FloatArray, a: FloatArray, j: FloatArray, w: FloatArray
              ) -> None:
        self._buffer = tuple(np.concatenate([old, new])
                             for old, new in zip(self._buffer, (p, v, a, j, w)))
        self._n += len(p)


def plan_path(machine: MachineDescription, points: FloatArray, settings: PathSettings,
              caps: FloatArray | None = None) -> Iterator[PathSamples]:
    """Samples of the motion through ``points`` (N, 3) m, rest to rest, window by window.

    ``caps`` (N - 1,) m/s: the programmed speed on each chord (points[i] to points[i + 1]) at
    an override of 1, inf for none; the override scales them, the feed limit
    ``max_feed_velocity`` bounds them. Every sample is within the actuator velocity and
    acceleration limits and within (1 + jerk_tolerance) of the jerk limit, within the speed
    caps, and on the fitted curve (within ``tolerance`` of the polyline). Raises
    PlanningError when a window cannot be made to pass.
    """
    feed = PathFeed(machine, points, settings, caps)
    while not feed.finished:
        first = feed.produced
        feed.produce(first)
        feed.forget(first)
        if feed.produced > first:
            yield PathSamples(first, *(x.copy() for x in
                                       feed.states(np.arange(first, feed.produced))))
