"""Reachability along a fitted path: the grid, the velocity-limit curve and acceleration bands,
the backward and forward passes, the raw profile, the moving-average samples (pure).

The primitives of :mod:`orthoglide_ros.motion.pathfeed` (its docstring gives the method):
with x = w_dot^2 and y = w_ddot on a grid of the curve parameter w, each actuator's
acceleration bound is a band y in [c x - h, c x + h]; :func:`controllable` is TOPP-RA's backward pass,
:func:`passes` adds the forward one, :class:`RawProfile` holds the resulting constant-w_ddot
profile and :func:`filtered` its moving average, checked sample by sample.
"""
from __future__ import annotations

import math

import numpy as np

from orthoglide_ros.core.geometry import row_dots, row_norms
from orthoglide_ros.core.kinematics import FloatArray, actuator_derivatives
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.motion.pathfit import FittedPath

_VELOCITY_MARGIN = 0.995 ** 2     # initial scale of the velocity-limit curve x
_ACCELERATION_MARGIN = 0.97       # initial scale of the acceleration bands
_TIGHTEN = 1.02                   # extra tightening beyond a sample's excess
_TINY = 1e-12
_SPEED_CHANGE = 0.1             # largest relative change of |dp/du| over a grid step
_JERK_SHARE = 0.8              # of the jerk limit the turn jerk may take at a steady speed
_HIDDEN_THIRD = 1.5             # a span's |d3p/dw3| over this times the grid's is capped too
_BRAKE_FLOOR = 0.1             # a braking's |w_ddot| cap stays above this share of the bands


Derivatives = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def grid(path: FittedPath, step: float) -> tuple[FloatArray, np.ndarray, Derivatives]:
    """Grid values of w about ``step`` apart (w is about the arc length); a mask of the stops;
    p and its derivatives in w there (:meth:`FittedPath.at`, for the :class:`Envelope`)."""
    origin = path.stop_w
    parts = [np.linspace(a, b, max(2, int(math.ceil((b - a) / step))) + 1)[:-1]
             for a, b in zip(origin[:-1], origin[1:])]
    w = np.concatenate(parts + [origin[-1:]])
    # Where the parameter speed |dp/dw| changes fast, a step is split so that it changes by at
    # most _SPEED_CHANGE per step: x_(i+1) = x_i + 2 dw y is a first-order step of a profile
    # that must change with |dp/dw|, and overshoots (to a standstill) when the step is too long.
    for _ in range(2):
        at = path.at(w)
        d1, d2 = at[1], at[2]
        rate = np.abs(row_dots(d1, d2)) / np.maximum(row_dots(d1, d1), _TINY)
        pieces = np.ceil(np.diff(w) * np.maximum(rate[:-1], rate[1:]) / _SPEED_CHANGE)
        pieces = np.clip(pieces, 1, 64).astype(np.int64)
        if np.all(pieces == 1):
            return w, np.isin(w, origin), at
        fractions = np.concatenate([np.arange(m) / m for m in pieces])
        w = np.concatenate([np.repeat(w[:-1], pieces) + fractions * np.repeat(np.diff(w), pieces),
                            origin[-1:]])
    return w, np.isin(w, origin), path.at(w)


class RawProfile:
    """The unfiltered profile u(t): pieces of constant u_ddot, kept from ``keep`` s on."""

    def __init__(self) -> None:
        # start time s, u, u_dot, u_ddot, integral of u before the piece; a piece runs until the
        # next one starts; the last one (at rest or not) runs on at its acceleration.
        self.t = np.array([-1e9, 0.0])
        self.u = np.zeros(2)
        self.v = np.zeros(2)
        self.acc = np.zeros(2)
        self.area = np.zeros(2)

    def extended(self, t0: FloatArray, u0: FloatArray, v0: FloatArray, acc: FloatArray,
                 end: float) -> 'RawProfile':
        """This profile with pieces appended from its last piece's start (replacing it)."""
        out = RawProfile.__new__(RawProfile)
        t = np.concatenate([self.t[:-1], t0, [end]])
        u = np.concatenate([self.u[:-1], u0, [0.0]])
        v = np.concatenate([self.v[:-1], v0, [0.0]])
        a = np.concatenate([self.acc[:-1], acc, [0.0]])
        dt = np.diff(t[-len(t0) - 2:])
        last = slice(len(t) - len(t0) - 2, len(t) - 1)
        ends_u = u[last] + v[last] * dt + 0.5 * a[last] * dt ** 2
        u[-1] = ends_u[-1]
        segment_area = u[last] * dt + 0.5 * v[last] * dt ** 2 + a[last] * dt ** 3 / 6.0
        area = np.concatenate([self.area[:-1], np.zeros(len(t0) + 1)])
        area[last.start + 1:] = area[last.start] + np.cumsum(segment_area)
        out.t, out.u, out.v, out.acc, out.area = t, u, v, a, area
        return out

    def cut(self, at: float) -> 'RawProfile':
        """This profile up to ``at`` s (the pieces from then on dropped, to be extended)."""
        kept = int(np.searchsorted(self.t, at, side='left'))
        u, _, _, area = self.at(np.array([at]))
        out = RawProfile.__new__(RawProfile)
        out.t = np.concatenate([self.t[:kept], [at]])
        out.u = np.concatenate([self.u[:kept], u])
        out.v = np.concatenate([self.v[:kept], [0.0]])
        out.acc = np.concatenate([self.acc[:kept], [0.0]])
        out.area = np.concatenate([self.area[:kept], area])
        return out

    def trimmed(self, before: float) -> 'RawProfile':
        """Drop the pieces that end before ``before`` s (keep one piece at rest before them)."""
        first = min(int(np.searchsorted(self.t, before, side='right')) - 2, len(self.t) - 2)
        if first <= 1:
            return self
        out = RawProfile.__new__(RawProfile)
        out.t = np.concatenate([[-1e9], self.t[first:]])
        out.u = np.concatenate([[self.u[first]], self.u[first:]])
        out.v = np.concatenate([[0.0], self.v[first:]])
        out.acc = np.concatenate([[0.0], self.acc[first:]])
        out.area = np.concatenate([[self.area[first]], self.area[first:]])
        return out

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """u, u_dot, u_ddot and the integral of u at times t."""
        i = np.searchsorted(self.t, t, side='right') - 1
        tau = t - self.t[i]
        u0, v0, a0 = self.u[i], self.v[i], self.acc[i]
        u = u0 + v0 * tau + 0.5 * a0 * tau ** 2
        area = self.area[i] + u0 * tau + 0.5 * v0 * tau ** 2 + a0 * tau ** 3 / 6.0
        return u, v0 + a0 * tau, a0, area


def allowed_speed(feed: float, caps: FloatArray, override: float) -> FloatArray:
    """Speed caps (m/s) at an override: within the feed limit ``feed``, which the override
    scales too (an override above 1 raises the caps, never the feed limit)."""
    return np.minimum(np.minimum(caps * override, feed), feed * override)


class SpeedLimit:
    """The Cartesian speed allowed along the path at a feed override, m/s: the feed limit
    ``max_feed_velocity`` times the override, and each chord's programmed cap times the
    override (never past the feed limit). On the span of chord i the cap is the lower of
    chord i's and that of the neighbour on the nearer side (the fitted curve runs between the
    vertices and the chord middles, so a point near a vertex is as close to the chord after it
    as to its own).
    """

    def __init__(self, machine: MachineDescription, path: FittedPath, caps: FloatArray | None
                 ) -> None:
        self._path = path
        self._feed = machine.max_feed_velocity
        self._caps = None
        if caps is not None and np.any(np.isfinite(caps)):
            self._caps = caps
            # A sparse table of range minima over the chords: level k holds the minimum of
            # 2^k consecutive chords from each index.
            self._table = [caps]
            while 2 ** len(self._table) <= len(caps):
                last, width = self._table[-1], 2 ** (len(self._table) - 1)
                self._table.append(np.minimum(last[:-width], last[width:]))

    def at(self, w: FloatArray, override: float) -> FloatArray:
        """The allowed speed at each w (a sample's place on the curve)."""
        if self._caps is None:
            return np.full(len(w), self._feed * override)
        u = self._path.chord_of(w)
        last = len(self._caps) - 1
        chord = np.clip(np.floor(u).astype(np.int64), 0, last)
        side = np.clip(np.where(u - chord < 0.5, chord - 1, chord + 1), 0, last)
        return allowed_speed(self._feed, np.minimum(self._caps[chord], self._caps[side]), override)

    def around(self, w: FloatArray, override: float) -> FloatArray:
        """The allowed speed at each grid point w_i: the lowest over the chords that the
        curve from w_(i-1) to w_(i+1) touches (a short capped chord between grid points
        counts)."""
        if self._caps is None:
            return np.full(len(w), self._feed * override)
        u = self._path.chord_of(w)
        last = len(self._caps) - 1
        before = np.concatenate([u[:1], u[:-1]])
        after = np.concatenate([u[1:], u[-1:]])
        first = np.clip(np.floor(before - 0.5).astype(np.int64), 0, last)
        final = np.clip(np.floor(after + 0.5).astype(np.int64), 0, last)
        level = np.floor(np.log2(final - first + 1)).astype(np.int64)
        lowest = np.empty(len(w))
        for k in np.unique(level):
            here = level == k
            table, width = self._table[k], 2 ** k
            lowest[here] = np.minimum(table[first[here]], table[final[here] - width + 1])
        return allowed_speed(self._feed, lowest, override)


def _turn_jerk_cap(machine: MachineDescription, r3: FloatArray) -> FloatArray:
    """The largest x at which the turn jerk rho''' u_dot^3 (r3: (N, 3) rho''' per unit of w^3)
    stays within _JERK_SHARE of the jerk limits."""
    return np.min((_JERK_SHARE * machine.max_actuator_jerk
                   / np.maximum(np.abs(r3), _TINY)) ** (2.0 / 3.0), axis=1)


def _span_turn_jerk(machine: MachineDescription, path: FittedPath, w: FloatArray,
                    d3: FloatArray) -> FloatArray:
    """The turn-jerk cap on x at each grid point w_i from the spans between w_(i-1) and w_(i+1)
    whose third derivative (constant on a cubic span) is over _HIDDEN_THIRD times the larger
    of the grid's ``d3`` (N, 3) either side: on chords shorter than the grid step most spans
    hold no grid point, and one uneven chord of a dense circle gives its spans a third
    derivative that the grid misses; its samples then ran at 20x the jerk limit, which no
    tightening near a window's start fixes. Each such span is capped at its middle."""
    cap = np.full(len(w), np.inf)
    thirds = path.span_thirds()
    span = np.clip(np.floor(path.chord_of(w)).astype(np.int64), 0, len(thirds) - 1)
    grid = row_norms(d3)
    # The grid interval each span lies in (the last one starting at or before it).
    interval = np.clip(np.searchsorted(span, np.arange(len(thirds)), side='right') - 1,
                       0, len(w) - 2)
    level = np.maximum(grid[interval], grid[interval + 1])
    hidden = np.flatnonzero(thirds > _HIDDEN_THIRD * level)
    if hidden.size:
        p, d1, d2, d3s = path.at(path.w_of(hidden + 0.5))
        x = _turn_jerk_cap(machine, actuator_derivatives(p, d1, d2, d3s, machine.leg_length)[3])
        np.minimum.at(cap, interval[hidden], x)
        np.minimum.at(cap, interval[hidden] + 1, x)
    return cap


class Envelope:
    """Per grid point: rho', rho'' (per u), the feed cap on x, and the tightening factors.

    ``at``: p and its derivatives at the grid points u (:func:`grid`)."""

    def __init__(self, machine: MachineDescription, path: FittedPath, u: FloatArray,
                 stop: np.ndarray, at: Derivatives) -> None:
        p, d1, d2, d3 = at
        _, r1, r2, r3 = actuator_derivatives(p, d1, d2, d3, machine.leg_length)
        self._machine = machine
        self.du2 = 2.0 * np.diff(u)
        self.stop = stop
        self.amax = machine.max_actuator_acceleration
        absr1 = np.abs(r1)
        self._flat = absr1 < _TINY
        flat = self._flat
        self.slope = np.where(flat, 0.0, -r2 / np.where(flat, 1.0, r1))
        self.inverse = np.where(flat, 0.0, 1.0 / np.where(flat, 1.0, absr1))   # 1/|rho'_k|
        self._speed = row_norms(d1)
        x_flat = np.where(flat, self.amax / np.maximum(np.abs(r2), _TINY), np.inf)
        # At a steady speed the jerk is rho''' u_dot^3: the turn jerk of the curve caps x too,
        # at the grid points and on every span between them (:func:`_span_turn_jerk`).
        x_jerk = np.minimum(_turn_jerk_cap(machine, r3), _span_turn_jerk(machine, path, u, d3))
        self._x_shape = np.minimum(np.min(x_flat, axis=1), x_jerk)
        self.eta_x = np.full(len(u), _VELOCITY_MARGIN)
        self.eta_a = np.full(len(u), _ACCELERATION_MARGIN)
        # A cap on |w_ddot| per grid point (a fourth band, slope 0): none until a braking's
        # jerk needs it (:func:`tighten`).
        self.brake = np.full(len(u), np.inf)
        self.narrowest = np.min(np.where(flat, np.inf, self.amax * self.inverse), axis=1)
        self.vmax = machine.max_actuator_velocity
        self.x_fixed = self._x_shape

    def save(self, lo: int, hi: int) -> tuple[int, FloatArray, FloatArray, FloatArray]:
        """The tightening at grid points lo..hi, for :meth:`restore` (a window that failed
        leaves the envelope as it found it: its tightenings could not make it pass)."""
        part = slice(lo, hi + 1)
        return lo, self.eta_x[part].copy(), self.eta_a[part].copy(), self.brake[part].copy()

    def restore(self, saved: tuple[int, FloatArray, FloatArray, FloatArray]) -> None:
        lo, eta_x, eta_a, brake = saved
        part = slice(lo, lo + len(eta_x))
        self.eta_x[part], self.eta_a[part], self.brake[part] = eta_x, eta_a, brake

    def set_speed(self, feed_override: float, speed_limit: FloatArray) -> None:
        """The x-only bounds at a feed override: the actuator velocity limits (an override
        above 1 raises the Cartesian feed caps only, never these), the Cartesian feed caps
        ``speed_limit`` (m/s per grid point), actuators with rho' = 0, the turn jerk."""
        flat = self._flat
        self.vmax = self._machine.max_actuator_velocity * min(feed_override, 1.0)
        x_cap = np.min((self.vmax * self.inverse) ** 2, axis=1, initial=np.inf,
                       where=~flat) if np.any(~flat) else np.full(len(self._speed), np.inf)
        x_cap = np.minimum(x_cap, (speed_limit / np.maximum(self._speed, _TINY)) ** 2)
        self.x_fixed = np.minimum(x_cap, self._x_shape)

    def bands(self, lo: int, hi: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """slope c_k, half-width h_k of the y band, and the largest x, for points lo..hi."""
        half = self.amax * self.inverse[lo:hi + 1] * self.eta_a[lo:hi + 1, None]
        half = np.where(self.inverse[lo:hi + 1] > 0.0, half, np.inf)
        half = np.concatenate([half, self.brake[lo:hi + 1, None]], axis=1)
        slope = np.concatenate([self.slope[lo:hi + 1], np.zeros((hi + 1 - lo, 1))], axis=1)
        x = self.x_fixed[lo:hi + 1]
        # Bands k and m overlap while x (c_k - c_m) <= h_k + h_m: each pair once (the order
        # with c_k > c_m is the one that binds).
        for k in range(4):
            for m in range(k + 1, 4):
                gap = np.abs(slope[:, k] - slope[:, m])
                with np.errstate(invalid='ignore', divide='ignore'):
                    bound = np.where(gap > _TINY, (half[:, k] + half[:, m]) / gap, np.inf)
                x = np.minimum(x, bound)
        x = np.where(self.stop[lo:hi + 1], 0.0, x * self.eta_x[lo:hi + 1])
        return slope, half, x


def controllable(env: Envelope, lo: int, hi: int, capped: bool = True
                 ) -> tuple[list[float], FloatArray, FloatArray]:
    """The backward pass (stop at ``hi``): the largest controllable x at points lo..hi (not
    ``capped``: the largest x from which the tool can still brake to the stops, whatever the
    velocity-limit curve); and the bands' slopes and half-widths there, (n, 4) each.

    From point i + 1 to i each band k gives x_i <= (K_(i+1) + 2 du h_k) / (1 + 2 du c_k) where
    the denominator is positive (the slowest step must not overshoot K_(i+1)), and
    x_i <= 2 du h_k / -(1 + 2 du c_k) where it is negative (the fastest must not fall below
    0). Those are affine in K_(i+1): their coefficients are computed for the whole window at
    once, and the loop only takes the smallest (a band without a bound gets 1 and inf)."""
    slope, half, xmax = env.bands(lo, hi)
    if not capped:
        xmax = np.where(env.stop[lo:hi + 1], 0.0, np.inf)
    d = env.du2[lo:hi, None]
    den = 1.0 + d * slope[:-1]
    growing = den > 0.0
    with np.errstate(divide='ignore', invalid='ignore'):
        safe = np.where(den == 0.0, 1.0, den)
        gain = np.where(growing, 1.0 / safe, 1.0)
        offset = np.where(growing, d * half[:-1] / safe, np.inf)
        floor = np.where(den < 0.0, d * half[:-1] / -safe, np.inf)
    cap = np.minimum(xmax[:-1], np.min(floor, axis=1)).tolist()
    g0, g1, g2, g3 = gain.T.tolist()
    o0, o1, o2, o3 = offset.T.tolist()
    reach = [0.0] * (hi - lo + 1)
    x = 0.0
    for i in range(hi - lo - 1, -1, -1):
        x = min(cap[i], g0[i] * x + o0[i], g1[i] * x + o1[i], g2[i] * x + o2[i],
                g3[i] * x + o3[i])
        if x < 0.0:
            x = 0.0
        reach[i] = x
    return reach, slope, half


def passes(env: Envelope, lo: int, hi: int, x0: float, carried: FloatArray | None = None
           ) -> FloatArray:
    """Backward (stop at ``hi``) then forward (from x0 at ``lo``) pass: x at points lo..hi.

    ``carried``: upper bounds on x at points lo + 1, lo + 2, ... (the previous window's plan
    beyond what it kept, :class:`orthoglide_ros.motion.pathfeed.PathFeed`); the forward pass
    never goes above them, nor brakes beyond the bands to stay below them. A step from x with
    u_ddot in band k reaches x + 2 du (c_k x +- h_k) = (1 + 2 du c_k) x +- 2 du h_k: the
    coefficients for the whole window at once, the loop takes the extremes."""
    reach, slope, half = controllable(env, lo, hi)
    count = hi - lo + 1
    d = env.du2[lo:hi, None]
    e0, e1, e2, e3 = (1.0 + d * slope[:-1]).T.tolist()
    f0, f1, f2, f3 = (d * half[:-1]).T.tolist()
    bound = np.array(reach[1:])
    if carried is not None:
        limit = carried[:count - 1]
        bound[:len(limit)] = np.minimum(bound[:len(limit)], limit)
    stops = env.stop[lo + 1:hi + 1].tolist()
    out = [0.0] * count
    out[0] = x = x0
    for i, b in enumerate(bound.tolist()):
        fastest = min(e0[i] * x + f0[i], e1[i] * x + f1[i], e2[i] * x + f2[i], e3[i] * x + f3[i])
        slowest = max(e0[i] * x - f0[i], e1[i] * x - f1[i], e2[i] * x - f2[i], e3[i] * x - f3[i])
        # The largest x that stays controllable, never braking beyond the bands (after a
        # tightening the kept state may lie above the new controllable set).
        x = max(min(fastest, b), slowest) if slowest <= fastest else b
        x = 0.0 if stops[i] else max(x, _TINY)
        out[i + 1] = x
    return np.array(out)


def pieces(u: FloatArray, x: FloatArray, waits: np.ndarray, start: float, dwell: float
            ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float, FloatArray]:
    """Constant-u_ddot pieces between grid points, and a dwell after each point of ``waits``
    (the interior stops, mask of u[1:]): t0, u0, v0, acc, the end time, s, and the time the
    profile leaves each grid point but the last."""
    v = np.sqrt(x)
    du = np.diff(u)
    duration = 2.0 * du / np.maximum(v[:-1] + v[1:], _TINY)
    acc = (x[1:] - x[:-1]) / (2.0 * du)
    extra = np.where(waits, dwell, 0.0)
    starts = start + np.concatenate([[0.0], np.cumsum(duration + extra)[:-1]])
    t0 = np.concatenate([starts, starts[waits] + duration[waits]])
    u0 = np.concatenate([u[:-1], u[1:][waits]])
    v0 = np.concatenate([v[:-1], np.zeros(int(waits.sum()))])
    a0 = np.concatenate([acc, np.zeros(int(waits.sum()))])
    order = np.argsort(t0, kind='stable')
    end = float(starts[-1] + duration[-1] + extra[-1]) if len(starts) else start
    return t0[order], u0[order], v0[order], a0[order], end, starts


def waits(stop: np.ndarray, lo: int, hi: int, last: int) -> np.ndarray:
    """The interior stops among grid points lo + 1..hi (the path's end has no dwell)."""
    waits = stop[lo + 1:hi + 1].copy()
    waits[-1] &= hi != last
    return waits


def filtered(path: FittedPath, raw: RawProfile, times: FloatArray, window: float, dt: float,
              machine: MachineDescription, limit: SpeedLimit, override: float, jmax: FloatArray
              ) -> tuple[tuple[FloatArray, ...], tuple[np.ndarray, FloatArray] | None]:
    """The moving-average samples at ``times`` (p, v, a, j and the place w on the curve); None
    or (violating samples, their excess).

    The velocity counted is the larger of the actuators' (times ``override`` when below 1) and
    the Cartesian speed against its cap (``limit`` at ``override``); the jerk the larger of the instantaneous one and the forward difference
    of the accelerations from the sample before (what a receiver sees, which catches a jerk
    pulse between samples)."""
    times = np.concatenate([[times[0] - dt], times])    # the one before, for the difference
    u1, v1, a1, area1 = raw.at(times)
    u0, v0, a0, area0 = raw.at(times - window)
    uf = np.clip((area1 - area0) / window, 0.0, path.stop_w[-1])
    uf1, uf2, uf3 = (u1 - u0) / window, (v1 - v0) / window, (a1 - a0) / window
    p, d1, d2, d3 = path.at(uf)
    v = d1 * uf1[:, None]
    a = d2 * (uf1 ** 2)[:, None] + d1 * uf2[:, None]
    j = d3 * (uf1 ** 3)[:, None] + 3.0 * d2 * (uf1 * uf2)[:, None] + d1 * uf3[:, None]
    _, rv, ra, rj = actuator_derivatives(p, v, a, j, machine.leg_length)
    # What a receiver sees of the jerk: the forward difference of the accelerations.
    seen = actuator_derivatives(p[1:], v[1:], a[1:], np.diff(a, axis=0) / dt,
                                machine.leg_length)[3]
    p, v, a, j, rv, ra, rj = (x[1:] for x in (p, v, a, j, rv, ra, rj))
    vmax = machine.max_actuator_velocity * min(override, 1.0)
    speed = row_norms(v) / limit.at(uf[1:], override)
    excess = np.stack([np.maximum(np.max(np.abs(rv) / vmax, axis=1), speed),
                       np.max(np.abs(ra) / machine.max_actuator_acceleration, axis=1),
                       np.max(np.maximum(np.abs(rj), np.abs(seen)) / jmax, axis=1)], axis=1)
    bad = np.nonzero(np.any(excess > 1.0, axis=1))[0]
    return (p, v, a, j, uf[1:]), (None if bad.size == 0 else (bad, excess[bad]))


def tighten(env: Envelope, u: FloatArray, raw: RawProfile, times: FloatArray, window: float,
             worst: tuple[np.ndarray, FloatArray], lo: int, hi: int, braking: bool = False
             ) -> None:
    """Scale the limits of the grid points each violating sample's average covered.

    ``braking`` (towards a hold's stop): an acceleration or jerk excess caps |w_ddot| there
    instead (a softer braking) and leaves the speed cap and the bands alone: on a curve at full speed those
    leave no room below the speed being braked from, and a braking could not follow them."""
    bad, excess = worst
    begin = raw.at(times[bad] - window)[0]
    finish = raw.at(times[bad])[0]
    first = np.clip(np.searchsorted(u, begin, side='right') - 2, lo, hi)
    after = np.clip(np.searchsorted(u, finish, side='left') + 2, lo, hi)
    rv, ra, rj = (np.maximum(excess[:, k], 1.0) for k in range(3))
    if braking:
        scale_x = 1.0 / (rv ** 2 * _TIGHTEN)
        scale_a = np.ones(len(bad))
        cap = np.abs(raw.at(times[bad])[2]) / (np.maximum(ra, rj) * _TIGHTEN)
    else:
        scale_x = 1.0 / (np.maximum(rv ** 2, rj ** (2.0 / 3.0)) * _TIGHTEN)
        scale_a = 1.0 / (np.maximum(ra, rj) * _TIGHTEN)
        cap = np.full(len(bad), np.inf)
    fx, fa = np.ones(len(u)), np.ones(len(u))
    for k in range(len(first)):
        segment = slice(int(first[k]), int(after[k]) + 1)
        fx[segment] = np.minimum(fx[segment], scale_x[k])
        fa[segment] = np.minimum(fa[segment], scale_a[k])
        env.brake[segment] = np.maximum(np.minimum(env.brake[segment], cap[k]),
                                        _BRAKE_FLOOR * env.narrowest[segment])
    env.eta_x *= fx
    env.eta_a *= fa
