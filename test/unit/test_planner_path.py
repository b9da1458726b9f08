"""The path engine (motion.pathfit, motion.pathfeed): tolerance, limits and continuity on every
sample of dense and random curves, exact stops at sharp corners, the feed override."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import actuator_derivatives
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.motion.pathfeed import PathSettings, plan_path
from orthoglide_ros.motion.pathfit import fit_path
from orthoglide_ros.tools import jobs
from orthoglide_ros.tools.jobs import pocket_job
from support.programs import segment_distances
from support.reference import actuator_ratios, distance_to_polyline, jump_sizes

MACHINE = load_machine()
SETTINGS = PathSettings()
DT = SETTINGS.sample_period


def run(points: np.ndarray, settings: PathSettings = SETTINGS
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All samples (p, v, a, j) of the engine's motion through ``points``, contiguous."""
    parts = list(plan_path(MACHINE, points, settings))
    assert [part.first for part in parts] == list(np.cumsum([0] + [len(x.p) for x in parts])[:-1])
    return tuple(np.concatenate([getattr(x, name) for x in parts]) for name in 'pvaj')


def check(points: np.ndarray, settings: PathSettings = SETTINGS, speed: float = 1.0
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run and check every sample: actuator v, a within the limits (times ``speed`` for the
    velocity), instantaneous jerk within the tolerance, no jump, within the path tolerance,
    rest to rest from the first to the last point."""
    p, v, a, j = run(points, settings)
    assert_samples(p, v, a, j, points, settings, speed)
    assert np.allclose(p[0], points[0], atol=1e-12) and np.allclose(p[-1], points[-1], atol=1e-9)
    for state in (v, a):
        assert np.allclose(state[[0, -1]], 0.0, atol=1e-12)
    return p, v, a


def assert_samples(p: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray,
                   points: np.ndarray, settings: PathSettings, speed: float = 1.0) -> None:
    """Every sample: actuator v, a within the limits (times ``speed`` for the velocity), jerk
    within the tolerance (instantaneous and forward difference), no jump, within the path
    tolerance of the polyline ``points``."""
    _, rv, ra, rj = actuator_derivatives(p, v, a, j, MACHINE.leg_length)
    assert np.max(np.abs(rv) / (MACHINE.max_actuator_velocity * speed)) <= 1.0 + 1e-9
    assert np.max(np.abs(ra) / MACHINE.max_actuator_acceleration) <= 1.0 + 1e-9
    assert np.max(np.abs(rj) / MACHINE.max_actuator_jerk) <= 1.0 + settings.jerk_tolerance + 1e-9
    # What a receiver sees (forward difference): 5 % on top, as for the planner.
    assert actuator_ratios(MACHINE, p, v, a, DT)[2] <= 1.0 + settings.jerk_tolerance + 0.05
    # The jerk between samples can exceed the sampled one a little: a factor 2 (as the planner's
    # continuity check) still shows any jump, which is orders of magnitude larger.
    jerk = 2.0 * float(np.max(np.linalg.norm(j, axis=1)))
    dp, dv, da = jump_sizes(p, v, a, DT)
    assert dp <= jerk * DT ** 3 / 6 + 1e-12 and dv <= jerk * DT ** 2 / 2 + 1e-12
    assert da <= jerk * DT + 1e-9
    assert np.max(distance_to_polyline(p, points)) <= settings.tolerance * (1 + 1e-9)


def circle(radius: float, chords: int, turns: float = 1.0) -> np.ndarray:
    angles = np.linspace(0.0, 2 * np.pi * turns, chords + 1)
    return np.stack([radius * np.cos(angles) - radius, radius * np.sin(angles),
                     np.zeros_like(angles)], axis=1)


def random_curve(rng: np.random.Generator) -> np.ndarray:
    """A random curve in the workspace cube (tools.jobs.random_curve)."""
    return jobs.random_curve(MACHINE.workspace, rng)


def test_fit_stays_within_the_tolerance_between_vertices() -> None:
    rng = np.random.default_rng(7)
    for tolerance in (1e-6, 1e-5, 1e-4):
        points = random_curve(rng)
        path = fit_path(points, tolerance)
        u = np.linspace(0.0, path.end, 20 * len(points))
        assert np.max(distance_to_polyline(path.evaluate(u)[0], points)) <= tolerance
        # Stops are exactly at their vertices, and a run's curve leaves a stop forward.
        p, d1, _, _ = path.evaluate(path.stops[:-1].astype(float))
        assert np.allclose(p, path.vertices[path.stops[:-1]], atol=1e-15)
        chords = path.vertices[path.stops[:-1] + 1] - path.vertices[path.stops[:-1]]
        assert np.all(np.sum(d1 * chords, axis=1) > 0.0)


def test_a_dense_circle_is_fast_and_keeps_every_limit() -> None:
    p, v, _ = check(circle(0.04, 3000))
    # TOPP-RA bound on the analytic circle, rest to rest, no jerk limit: 0.345 s (bench_path);
    # the chord-piece planner took 0.93 s.
    assert (len(p) - 1) * DT < 1.3 * 0.345


@pytest.mark.parametrize("seed", range(8))
def test_random_curves_keep_limits_tolerance_and_continuity(seed: int) -> None:
    check(random_curve(np.random.default_rng(100 + seed)))


@pytest.mark.parametrize("seed", [20006959, 20007350, 20008027])
def test_a_window_starts_with_the_plan_its_predecessor_checked(seed: int) -> None:
    """Campaign curves (bench_random_paths' draw: the curve, the tolerance, per-chord caps for
    odd seeds) whose feed, on a grid of a few um, once stopped: a sample just after a window's
    kept part averages a raw acceleration kept before it, and the new window's own plan there
    (a later stop, so a different one) took it past the jerk limit whatever the tightening.
    The window now starts with the plan checked for a filter window beyond the kept part."""
    rng = np.random.default_rng(seed)
    points = random_curve(rng)
    settings = PathSettings(tolerance=float(rng.choice([1e-5, 1e-4])))
    caps = rng.uniform(0.02, 1.0, len(points) - 1) if seed % 2 else None
    parts = list(plan_path(MACHINE, points, settings, caps))
    p, v, a, j = (np.concatenate([getattr(x, name) for x in parts]) for name in 'pvaj')
    assert_samples(p, v, a, j, points, settings)
    assert np.allclose(p[-1], points[-1], atol=1e-9)
    assert np.allclose(v[-1], 0.0, atol=1e-12) and np.allclose(a[-1], 0.0, atol=1e-12)


def test_sharp_corners_are_exact_stops() -> None:
    square = np.array([[0, 0, 0], [0.03, 0, 0], [0.03, 0.03, 0], [0, 0.03, 0.01]], dtype=float)
    dense = np.vstack([np.linspace(a, b, 31)[:-1] for a, b in zip(square[:-1], square[1:])]
                      + [square[-1:]])
    path = fit_path(dense, 1e-5)
    assert {0, 30, 60, 90} <= set(path.stops.tolist())
    p, v, _ = check(dense)
    # Between the stops the straight chords stay exactly straight, and each corner is passed at
    # rest: the slowest sample near a corner is nearly still.
    assert np.max(distance_to_polyline(p, square)) <= 1e-12
    for corner in square[1:-1]:
        near = np.linalg.norm(p - corner, axis=1) < 1e-4
        assert np.min(np.linalg.norm(v[near], axis=1)) < 0.01


def test_demo_wave_keeps_limits_and_tolerance() -> None:
    contour = [s for s in pocket_job(MACHINE.workspace) if s.name == '3D contour'][0].points
    p, _, _ = check(contour)
    # TOPP-RA bound with a stop at each corner: 0.597 s (bench_path); planner: 1.41 s.
    assert (len(p) - 1) * DT < 1.5 * 0.597


def test_exact_stop_stops_at_every_vertex() -> None:
    points = circle(0.01, 8, turns=0.5)
    path = fit_path(points, 1e-5, exact_stop=True)
    assert path.stops.tolist() == list(range(len(points)))
    p, v, _ = check(points, PathSettings(exact_stop=True))
    assert np.max(distance_to_polyline(p, points)) <= 1e-12


def test_feed_override_scales_the_velocity_limits() -> None:
    points = np.linspace([-0.05, -0.05, -0.05], [0.05, 0.05, 0.05], 300)   # velocity-bound
    fast = len(check(points)[0])
    slow = len(check(points, PathSettings(feed_override=0.5), speed=0.5)[0])
    assert slow > 1.2 * fast


def test_bad_input_is_refused() -> None:
    with pytest.raises(PlanningError):
        list(plan_path(MACHINE, np.zeros((3, 3)), SETTINGS))
    with pytest.raises(PlanningError):
        fit_path(circle(0.01, 10), 0.0)


def assert_within_chord_caps(p: np.ndarray, v: np.ndarray, points: np.ndarray, caps: np.ndarray,
                             override: float) -> np.ndarray:
    """Every sample's speed within the cap (x override, within the feed limit) of the chord it
    is closest to; returns each sample's speed as a fraction of that cap."""
    allowed = np.minimum(np.minimum(caps * override, MACHINE.max_feed_velocity),
                         MACHINE.max_feed_velocity * override)
    closest = np.argmin(segment_distances(p, points), axis=1)
    ratio = np.linalg.norm(v, axis=1) / allowed[closest]
    assert np.max(ratio) <= 1.0 + 1e-9, f'{np.max(ratio):.6f} of the cap of chord ' \
        f'{closest[int(np.argmax(ratio))]}'
    return ratio


@pytest.mark.parametrize("seed", range(4))
def test_random_curves_keep_per_chord_speed_caps(seed: int) -> None:
    """Programmed feeds per chord (blocks of random caps, some far below what the curve
    allows): every sample within the cap of its chord, the actuator limits and the tolerance,
    at overrides below and above 1 (above 1 raises the caps, never the actuator limits)."""
    rng = np.random.default_rng(300 + seed)
    points = random_curve(rng)[:400]
    edges = np.sort(rng.choice(np.arange(1, len(points) - 1), 3, replace=False))
    caps = np.repeat(rng.uniform(0.01, 0.6, 4), np.diff(np.concatenate([[0], edges,
                                                                         [len(points) - 1]])))
    caps[rng.random(len(caps)) < 0.01] = np.inf
    for override in (0.5, 2.0):
        settings = PathSettings(feed_override=override)
        parts = list(plan_path(MACHINE, points, settings, caps))
        p, v, a, j = (np.concatenate([getattr(x, name) for x in parts]) for name in 'pvaj')
        _, rv, ra, _ = actuator_derivatives(p, v, a, j, MACHINE.leg_length)
        assert np.max(np.abs(rv) / (MACHINE.max_actuator_velocity * min(override, 1.0))) \
            <= 1.0 + 1e-9
        assert np.max(np.abs(ra) / MACHINE.max_actuator_acceleration) <= 1.0 + 1e-9
        assert np.max(distance_to_polyline(p, points)) <= settings.tolerance * (1 + 1e-9)
        assert_within_chord_caps(p, v, points, caps, override)


def test_a_slow_chord_between_grid_points_is_kept_and_caps_are_reached() -> None:
    """A capped chord much shorter than the feed's grid step (0.1 mm chords, 0.5 mm grid) is
    kept; a cap is a feed, not a vague bound: the long capped stretch cruises at it."""
    points = np.linspace([-0.03, 0.0, 0.0], [0.03, 0.0, 0.0], 601)
    caps = np.full(600, np.inf)
    caps[300] = 0.02
    caps[350:] = 0.05
    for override in (0.5, 1.0):
        parts = list(plan_path(MACHINE, points, PathSettings(feed_override=override), caps))
        p, v = (np.concatenate([getattr(x, name) for x in parts]) for name in 'pv')
        ratio = assert_within_chord_caps(p, v, points, caps, override)
        assert np.max(ratio[p[:, 0] > 0.01]) > 0.99


def test_bad_caps_are_refused() -> None:
    points = circle(0.01, 10)
    for caps in (np.ones(5), np.zeros(10), np.full(10, np.nan)):
        with pytest.raises(PlanningError):
            list(plan_path(MACHINE, points, SETTINGS, caps))


def checked_until_refused(points: np.ndarray, path_settings: PathSettings,
                          caps: np.ndarray | None) -> tuple[np.ndarray, ...] | None:
    """Every sample the engine returns for ``points``, or None when it refused part of the path
    (PlanningError): then the samples returned before the refusal are checked on their own."""
    parts = []
    try:
        for part in plan_path(MACHINE, points, path_settings, caps):
            parts.append(part)
    except PlanningError:
        pass
    else:
        return tuple(np.concatenate([getattr(x, name) for x in parts]) for name in 'pvaj')
    if parts:
        p, v, a, j = (np.concatenate([getattr(x, name) for x in parts]) for name in 'pvaj')
        _, rv, ra, _ = actuator_derivatives(p, v, a, j, MACHINE.leg_length)
        assert np.max(np.abs(rv) / MACHINE.max_actuator_velocity) <= 1.0 + 1e-9
        assert np.max(np.abs(ra) / MACHINE.max_actuator_acceleration) <= 1.0 + 1e-9
        assert np.max(distance_to_polyline(p, points)) <= path_settings.tolerance * (1 + 1e-9)
    return None


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 32 - 1), tolerance=st.sampled_from([1e-6, 1e-5, 1e-4]),
       override=st.sampled_from([0.5, 1.0, 2.0]), capped=st.booleans())
def test_random_curves_any_tolerance_override_and_caps(seed: int, tolerance: float,
                                                       override: float, capped: bool) -> None:
    """Random curves (hypothesis): at any tolerance, override and with or without per-chord
    caps, every sample within the actuator limits (velocity x the override below 1), the
    jerk tolerance, continuous, within the tolerance, rest to rest; or the engine refuses (a
    window it cannot make pass) and what it returned before is within the limits."""
    rng = np.random.default_rng(seed)
    points = random_curve(rng)
    caps = rng.uniform(0.02, 1.0, len(points) - 1) if capped else None
    path_settings = PathSettings(tolerance=tolerance, feed_override=override)
    samples = checked_until_refused(points, path_settings, caps)
    if samples is None:
        return
    p, v, a, j = samples
    assert_samples(p, v, a, j, points, path_settings, min(override, 1.0))
    assert np.allclose(p[0], points[0], atol=1e-12) and np.allclose(p[-1], points[-1], atol=1e-9)
    assert np.allclose(v[[0, -1]], 0.0, atol=1e-12) and np.allclose(a[[0, -1]], 0.0, atol=1e-12)
    if caps is not None:
        assert_within_chord_caps(p, v, points, caps, override)


def test_the_fit_checks_its_spans_in_blocks_with_the_same_result(monkeypatch) -> None:
    """fit_path's span check runs over blocks of spans: the stops it finds (and so the curve)
    do not depend on the block size."""
    import orthoglide_ros.motion.pathfit as pathfit
    from orthoglide_ros.tools.jobs import random_curve
    machine = load_machine()
    curves = [random_curve(machine.workspace, np.random.default_rng(seed)) for seed in range(6)]
    fits = [fit_path(points, tolerance) for points in curves for tolerance in (1e-4, 1e-6)]
    monkeypatch.setattr(pathfit, '_SPAN_BLOCK', 5)
    blocked = [fit_path(points, tolerance) for points in curves for tolerance in (1e-4, 1e-6)]
    for a, b in zip(fits, blocked):
        np.testing.assert_array_equal(a.stops, b.stops)
        np.testing.assert_array_equal(a.control, b.control)
    assert max(len(fit.stops) for fit in fits) > 10        # the check did find failing spans


def test_a_crawling_window_is_refused_and_leaves_the_envelope_as_it_found_it(monkeypatch
                                                                                 ) -> None:
    """A window whose plan is far slower than its limit curve allows is a standstill (the
    tightenings compounding on a sample they cannot fix): refused before it is sampled, and
    the tightenings of its attempts are undone, so that the hold that follows plans on the
    envelope the window started with."""
    import orthoglide_ros.motion.pathfeed as pathfeed
    feed = pathfeed.PathFeed(MACHINE, circle(0.04, 3000), SETTINGS)
    feed.produce(0)
    env = feed._env
    before = env.eta_x.copy(), env.eta_a.copy(), env.brake.copy()
    env_lo = feed._lo
    # Every attempt's tightening compounds at the window's points: a sample the window cannot fix.
    monkeypatch.setattr(pathfeed, 'filtered', lambda *args: (
        (np.zeros((0, 3)),) * 4 + (np.zeros(0),), (np.array([0]), np.array([[1.0, 1.0, 30.0]]))))
    with pytest.raises(PlanningError, match='standstill'):
        feed.produce(feed.produced)
    assert feed._lo == env_lo
    for now, then in zip((env.eta_x, env.eta_a, env.brake), before):
        np.testing.assert_array_equal(now, then)


def rounded_circle() -> np.ndarray:
    """The 3000-chord circle of 40 mm with its coordinates rounded to 1 um, as a program with
    three decimals in mm gives them."""
    return np.round(circle(0.04, 3000) / 1e-6) * 1e-6


def test_a_dense_run_is_thinned_on_its_polyline_within_half_the_tolerance() -> None:
    """fit_path thins a dense run to evenly spaced points on the programmed polyline: every
    programmed point within half the tolerance of the new chords, the curve within the
    tolerance of the programmed polyline, the lengths along it increasing and the programmed
    points kept for a hand-over; a run of long chords stays as programmed."""
    points = rounded_circle()
    for tolerance in (1e-4, 1e-5):
        path = fit_path(points, tolerance)
        assert 20 < len(path.vertices) < len(points) / 2
        np.testing.assert_array_equal(path.programmed, points)
        assert np.max(distance_to_polyline(path.vertices, points)) < 1e-12      # on it
        assert np.max(distance_to_polyline(points, path.vertices)) <= 0.5 * tolerance
        chords = np.linalg.norm(np.diff(path.vertices, axis=0), axis=1)
        assert np.ptp(chords[1:-1]) < 1e-3 * np.mean(chords)                    # even
        assert np.all(np.diff(path.arc) > 0.0) and path.arc[-1] == pytest.approx(
            np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)), rel=1e-12)
        u = np.linspace(0.0, path.end, 20 * len(path.vertices))
        assert np.max(distance_to_polyline(path.evaluate(u)[0], points)) <= tolerance
        after = [path.programmed_after(x) for x in np.linspace(0.0, path.end, 50)]
        assert after[0] == 1 and after[-1] == len(points) - 1 and np.all(np.diff(after) >= 0)
    coarse = circle(0.01, 63)          # 1 mm chords on 10 mm: too curved to thin at 0.01 mm
    np.testing.assert_array_equal(fit_path(coarse, 1e-5).vertices, coarse)


def test_the_thinning_takes_the_longest_spacing_that_keeps_every_point_close() -> None:
    """pathfit._thinned tries each spacing on every 16th programmed point first: it still
    takes the longest spacing of its sequence (2 mm, 0.7x shorter each time) whose polyline
    keeps every programmed point within the allowed distance of its point at the same length,
    as a search over every point computed another way (np.interp) finds, on the rounded
    circle and a campaign curve at both tolerances."""
    import orthoglide_ros.motion.pathfit as pathfit
    rng = np.random.default_rng(20010003)
    for points in (rounded_circle(), jobs.random_curve(MACHINE.workspace, rng)):
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0),
                                                                axis=1))])
        median = float(np.median(np.diff(along)))
        for allowed in (5e-6, 5e-5):
            expected, spacing = None, min(pathfit._THIN_LONGEST, along[-1])
            while expected is None and spacing >= pathfit._THIN_FACTOR * median:
                at = np.linspace(0.0, along[-1], int(np.ceil(along[-1] / spacing)) + 1)
                new = np.stack([np.interp(at, along, points[:, k]) for k in range(3)], axis=1)
                mine = np.stack([np.interp(along, at, new[:, k]) for k in range(3)], axis=1)
                far = float(np.max(np.linalg.norm(points - mine, axis=1)))
                if far <= allowed:
                    expected = (len(at), far)
                spacing *= pathfit._THIN_SHRINK
            thinned, _, deviation = pathfit._thinned(points, along, allowed)
            if expected is None:
                assert thinned is points and deviation == 0.0
            else:
                assert len(thinned) == expected[0]
                assert deviation == pytest.approx(expected[1], abs=1e-12)


def test_a_thinned_chord_keeps_the_lowest_cap_it_runs_along() -> None:
    points = np.linspace([0.0, 0.0, 0.0], [0.02, 0.0, 0.0], 401) + np.stack(
        [np.zeros(401), 1e-4 * np.sin(np.linspace(0.0, np.pi, 401)), np.zeros(401)], axis=1)
    caps = np.full(400, 0.5)
    caps[123] = 0.05
    path = fit_path(points, 1e-4)
    assert len(path.vertices) < 100
    thinned = path.programmed_chord_caps(caps)
    slow = np.flatnonzero(thinned < 0.5)
    assert thinned.min() == 0.05 and len(slow) <= 2
    assert path.arc[slow[0]] <= path.programmed_arc[123] + 1e-12
    assert path.arc[slow[-1] + 1] >= path.programmed_arc[124] - 1e-12


def test_a_run_is_thinned_only_between_changes_of_cap() -> None:
    """Given the caps, the points where the cap changes stay vertices: the slow chord keeps its
    own length instead of slowing a thinned chord of up to 2 mm either side."""
    points = np.linspace([0.0, 0.0, 0.0], [0.02, 0.0, 0.0], 401) + np.stack(
        [np.zeros(401), 1e-4 * np.sin(np.linspace(0.0, np.pi, 401)), np.zeros(401)], axis=1)
    caps = np.full(400, 0.5)
    caps[123] = 0.05
    path = fit_path(points, 1e-4, caps=caps)
    assert len(path.vertices) < 100
    for k in (123, 124):
        assert np.min(np.linalg.norm(path.vertices - points[k], axis=1)) < 1e-15
    thinned = path.programmed_chord_caps(caps)
    slow = np.flatnonzero(thinned < 0.5)
    assert len(slow) == 1 and thinned[slow[0]] == 0.05
    assert path.arc[slow[0]] == pytest.approx(path.programmed_arc[123], abs=1e-15)
    assert path.arc[slow[0] + 1] == pytest.approx(path.programmed_arc[124], abs=1e-15)
    u = np.linspace(0.0, path.end, 20 * len(path.vertices))
    assert np.max(distance_to_polyline(path.evaluate(u)[0], points)) <= 1e-4


def test_a_rounded_dense_circle_runs_as_fast_as_the_exact_one() -> None:
    """Rounding to 1 um made the feed crawl on the programmed points (5.2 s, 15x the bound);
    thinned, at 0.01 mm, it takes 1.2x the exact circle's time (0.468 s, 0.386 s), every limit
    and the tolerance kept."""
    p, _, _ = check(rounded_circle())
    exact, _, _ = check(circle(0.04, 3000))
    assert len(p) <= 1.3 * len(exact)
