"""The planner with the path engine (motion.feedmove, trajectory.path_engine): which paths it
takes, how much faster they run than with the chord pieces, hold / resume / stop / speed
changes along the fitted curve, and the stops when the engine refuses, with the limits,
continuity and the path tolerance on every sample."""
from __future__ import annotations

import numpy as np
import pytest

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.geometry import Polyline
from orthoglide_ros.motion.feedmove import (CAPPED_BOUND_RATIO, ENGINE_BOUND_RATIO, bound_ratio,
                                            check_curve, chord_time, crawls, suits_engine)
from orthoglide_ros.motion.pathfeed import PathFeed, PathSettings, plan_path
from orthoglide_ros.motion.pathfit import fit_path
from orthoglide_ros.motion.verify import Verifier
from support.reference import distance_to_polyline
from test_planner import (GUARD, MACHINE, SETTINGS, START, assert_at_rest, assert_continuous,
                          assert_limits, circle, demo_wave, drain, planner)

TOLERANCE = SETTINGS.junction_tolerance
START_POINT = np.zeros(3)


def tight_circle() -> np.ndarray:
    """Two turns of a 20 mm circle of 1 mm chords: the full speed leaves little acceleration
    for braking (the case that refused holds before the braking cap)."""
    one = circle(0.02, 0.001)
    return np.vstack([one, one[1:]])


def dense_circle() -> np.ndarray:
    return circle(0.04, 0.04 * 2.0 * np.pi / 3000)


def check_stream(p: np.ndarray, v: np.ndarray, a: np.ndarray, start: np.ndarray,
                 vertices: np.ndarray) -> None:
    """Limits, continuity, within the tolerance of the polyline from ``start``."""
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    assert np.max(distance_to_polyline(p, np.vstack([start, vertices]))) <= TOLERANCE + 1e-12


def test_dense_contours_go_to_the_engine_and_sparse_polylines_do_not() -> None:
    """The rule of which engine takes a path: dense curved runs yes; a square, a straight
    line of collinear points and a coarse polygon (every corner an exact stop) no."""
    wave = demo_wave()
    assert suits_engine(fit_path(dense_circle(), TOLERANCE))
    assert suits_engine(fit_path(wave, TOLERANCE))
    square = np.array([[0, 0, 0], [0.02, 0, 0], [0.02, 0.02, 0], [0, 0.02, 0], [0, 0, 0.0]])
    line = np.linspace([0, 0, 0], [0.05, 0.01, 0], 200)
    polygon = circle(0.02, 0.0105)
    for points in (square, line, polygon):
        assert not suits_engine(fit_path(points, TOLERANCE))


def test_the_engine_runs_dense_curves_far_faster_than_the_chord_pieces() -> None:
    """Motion time (in samples, deterministic) through the planner with and without the path
    engine: the engine takes well under 0.6 of the chord pieces' time (bench_path: about 0.4),
    every sample within the limits and the tolerance, at rest at the end."""
    wave = demo_wave()
    for start, vertices in ((np.zeros(3), dense_circle()), (np.zeros(3), tight_circle()),
                            (wave[0], wave[1:])):
        samples = {}
        for engine in (True, False):
            plan = planner(path_engine=engine)
            plan.reset(start)
            plan.follow(vertices, START)
            _, p, v, a = drain(plan).arrays()
            check_stream(p, v, a, start, vertices)
            assert_at_rest(p, v, a, vertices[-1])
            assert plan.fault is None
            samples[engine] = len(p)
        assert samples[True] < 0.6 * samples[False], samples


def test_a_dense_path_whose_feed_would_crawl_goes_to_the_chord_pieces() -> None:
    """A 20 mm circle of 0.08 mm chords with its coordinates rounded to 1 um (G-code with three
    decimals in mm), at a path tolerance of 2 um: too tight to thin (pathfit), so the fit
    follows the rounding, whose third derivative caps the feed's turn-jerk speed. Its lower
    bound is then over ENGINE_BOUND_RATIO times the chords' time: the chord pieces take it, as
    without the engine, faster than the feed would (1.46 s, 2.88 s); the exact circle at the
    junction tolerance stays on the engine."""
    exact = np.vstack([START_POINT, circle(0.02, 0.00008)])
    rounded = np.round(exact / 1e-6) * 1e-6
    for points, tolerance, on_engine in ((exact, TOLERANCE, True), (rounded, 2e-6, False)):
        settings = PathSettings(tolerance=tolerance)
        feed = PathFeed(MACHINE, points, settings)
        ratio = feed.lower_bound() / chord_time(MACHINE, points, np.full(len(points) - 1, np.inf),
                                                1.0)
        assert (ratio <= ENGINE_BOUND_RATIO) == on_engine, ratio
        samples = {}
        for engine in (True, False):
            plan = planner(path_engine=engine)
            plan.reset(points[0])
            plan.follow(points[1:], START, tolerance=tolerance)
            _, p, v, a = drain(plan).arrays()
            check_stream(p, v, a, points[0], points[1:])
            samples[engine] = len(p)
        feed_alone = sum(len(part.p) for part in plan_path(MACHINE, points, settings))
        if on_engine:
            assert samples[True] < 0.6 * samples[False] and samples[True] <= feed_alone + 1
        else:
            assert samples[True] == samples[False] < 0.6 * feed_alone, (samples, feed_alone)


def test_crawls_skips_chord_time_only_where_the_rule_would_not_hold() -> None:
    """feedmove.crawls, the rule above without chord_time when the bound is within the ratio
    of the path's length at the feed limit: chord_time is never below that (no chord runs
    faster than the feed limit), and crawls answers as the rule does, on random curves with
    and without caps at random overrides and on the campaign curve below (the rule holds)."""
    from orthoglide_ros.tools.jobs import random_curve
    rng = np.random.default_rng(20261224)
    cases = []
    for k in range(8):
        points = random_curve(MACHINE.workspace, rng)
        caps = (rng.uniform(0.02, 3.0, len(points) - 1) if k % 2
                else np.full(len(points) - 1, np.inf))
        cases.append((points, caps, float(rng.uniform(0.3, 2.0))))
    capped = np.random.default_rng(20010009)
    points = random_curve(MACHINE.workspace, capped)
    capped.choice([1e-5, 1e-4])         # the tolerance the campaign draws next
    cases.append((points, capped.uniform(0.02, 1.0, len(points) - 1), 1.0))
    answers = []
    for points, caps, override in cases:
        line = Polyline(points)
        floor = line.along[-1] / (MACHINE.max_feed_velocity * min(1.0, override))
        chords = chord_time(MACHINE, line, caps, override)
        assert chords >= floor * (1.0 - 1e-12), (chords, floor)
        feed = PathFeed(MACHINE, line, PathSettings(tolerance=1e-4, feed_override=override), caps)
        rule = feed.lower_bound() > bound_ratio(caps) * chords
        assert crawls(feed, MACHINE, line, caps, override) == rule
        answers.append(rule)
    assert answers[-1] and not all(answers)


def test_a_curve_with_a_speed_cap_on_every_chord_goes_to_the_chord_pieces() -> None:
    """A campaign curve (bench_random_paths' draw of seed 20010009: uneven chords, a random
    cap of 0.02-1 m/s on each) whose runs the fit cannot thin (the cap changes at every
    vertex): its feed's lower bound is 5-10x its chords' time, where the feed was slower than
    the chord pieces on nearly all such campaign curves (feedmove.CAPPED_BOUND_RATIO). The
    chord pieces take it (3.47 s; the feed alone 6.5 s)."""
    from orthoglide_ros.tools.jobs import random_curve
    rng = np.random.default_rng(20010009)
    points = random_curve(MACHINE.workspace, rng)
    tolerance = float(rng.choice([1e-5, 1e-4]))
    caps = rng.uniform(0.02, 1.0, len(points) - 1)
    settings = PathSettings(tolerance=tolerance)
    ratio = PathFeed(MACHINE, points, settings, caps).lower_bound() / chord_time(
        MACHINE, points, caps, 1.0)
    assert bound_ratio(caps) == CAPPED_BOUND_RATIO < ratio < ENGINE_BOUND_RATIO, ratio
    plan = planner()
    plan.reset(points[0])
    plan.follow(points[1:], START, speeds=caps, tolerance=tolerance)
    _, p, v, a = drain(plan).arrays()
    check_stream(p, v, a, points[0], points[1:])
    assert plan.engine_paths == 0
    feed_alone = sum(len(part.p) for part in plan_path(MACHINE, points, settings, caps))
    assert len(p) < 0.7 * feed_alone, (len(p), feed_alone)


@pytest.mark.parametrize('vertices', [dense_circle()[:2500], tight_circle()[:-30]],
                         ids=['r40', 'r20'])
def test_holds_from_full_speed_stop_on_the_curve_and_resumes_finish_it(vertices) -> None:
    """Holds at many moments (up to 250 ms back from what was sent), resumed at rest or
    100 ms later while still braking: the braking stays on the curve within the limits and
    the tolerance, the hold stops before the end, the resume reaches it."""
    for delay in range(60, 700, 80):
        for resume_after in (100, None):
            plan = planner()
            plan.follow(vertices, START)
            stream = drain(plan, samples=delay)
            if plan.state != 'moving':
                break
            plan.hold(plan.next_index - 200)
            assert plan.state == 'holding'
            drain(plan, stream, samples=resume_after)
            if resume_after is None:
                _, p, v, a = stream.arrays()
                assert not np.any(v[-1]) and not np.any(a[-1])
                assert np.linalg.norm(p[-1] - vertices[-1]) > 1e-3, 'the hold did not stop early'
            plan.resume(plan.next_index + 5)
            assert plan.state == 'moving'
            _, p, v, a = drain(plan, stream).arrays()
            assert plan.fault is None, plan.fault
            check_stream(p, v, a, np.zeros(3), vertices)
            assert_at_rest(p, v, a, vertices[-1])


def test_a_stop_brakes_on_the_curve_and_drops_the_rest() -> None:
    plan = planner()
    vertices = tight_circle()[:-30]
    plan.follow(vertices, START)
    stream = drain(plan, samples=300)
    plan.stop(plan.next_index - 100)
    _, p, v, a = drain(plan, stream).arrays()
    check_stream(p, v, a, np.zeros(3), vertices)
    assert not np.any(v[-1]) and not np.any(a[-1])
    assert plan.state == 'idle' and plan.target is None
    assert np.linalg.norm(p[-1] - vertices[-1]) > 1e-3
    with pytest.raises(PlanningError, match='not holding'):
        plan.resume(plan.next_index)


def test_speed_changes_along_the_curve_stay_on_it_and_within_the_limits() -> None:
    """Feed override down and up and the guard's speed scale through 0 (a hold) and back."""
    plan = planner()
    vertices = tight_circle()
    plan.follow(vertices, START)
    stream = drain(plan, samples=200)
    for change, value in (('feed', 0.3), ('scale', 0.0), ('scale', 1.0), ('feed', 1.5),
                          ('feed', 1.0)):
        at = plan.next_index - 150
        if change == 'feed':
            plan.set_feed_override(value, at)
        else:
            plan.set_speed_scale(value, at)
        drain(plan, stream, samples=150)
    _, p, v, a = drain(plan, stream).arrays()
    assert plan.fault is None, plan.fault
    check_stream(p, v, a, np.zeros(3), vertices)
    assert_at_rest(p, v, a, vertices[-1])


def test_a_hold_the_engine_refuses_stops_off_the_curve_and_resumes_by_the_chord_pieces(
        monkeypatch) -> None:
    """When the feed refuses a hold at every try, a jerk-limited 3-DoF stop takes over (it may
    leave the curve: within the limits, continuous); the resume goes back to where the
    braking began and on through the vertices not yet passed, to the end."""
    plan = planner()
    vertices = dense_circle()
    plan.follow(vertices, START)
    stream = drain(plan, samples=200)

    def refuse(self, at: int) -> None:
        raise PlanningError('refused by the test')
    with monkeypatch.context() as patch:
        patch.setattr(PathFeed, 'hold', refuse)
        plan.hold(plan.next_index - 10)
    assert plan.state == 'holding'
    drain(plan, stream)
    plan.resume(plan.next_index + 5)
    _, p, v, a = drain(plan, stream).arrays()
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    assert_at_rest(p, v, a, vertices[-1])


def failing_feed(monkeypatch, times: int) -> tuple:
    """A planner on three turns of the dense circle whose feed fails its next ``times``
    windows (not a hold's) after the first 100 samples (forced): the planner, the path and the
    stream so far."""
    plan = planner()
    turn = dense_circle()
    vertices = np.vstack([turn, turn, turn])
    plan.follow(vertices, START)
    stream = drain(plan, samples=100)
    step = PathFeed._step
    failures: list[int] = []

    def fail(self) -> None:
        if not self._holding and len(failures) < times:
            failures.append(self.produced)
            raise PlanningError('forced by the test')
        step(self)
    with monkeypatch.context() as patch:
        patch.setattr(PathFeed, '_step', fail)
        drain(plan, stream, samples=400)
    assert len(failures) == times
    return plan, vertices, stream


def test_a_window_the_feed_cannot_plan_is_planned_again_from_the_first_sample_not_sent(
        monkeypatch) -> None:
    """A window ahead that the feed cannot plan (forced here once; on random curves: a sample
    whose average reaches back before the window, seeds 20001671 and 20002287): the feed is
    planned again from the first sample not sent (it is produced a re-plan window ahead) and
    goes on along its curve, no stop, no hand-over."""
    plan, vertices, stream = failing_feed(monkeypatch, 1)
    _, p, v, a = drain(plan, stream).arrays()
    assert plan.fault is None, plan.fault
    assert plan.engine_replans == 1 and plan.engine_handovers[0] == 0
    check_stream(p, v, a, np.zeros(3), vertices)
    assert_at_rest(p, v, a, vertices[-1])
    # No stop on the way: the tool is at rest only at the start and the end.
    speed = np.linalg.norm(v, axis=1)
    moving = np.flatnonzero(speed > 1e-6)
    assert np.all(speed[moving[0]:moving[-1]] > 1e-6)


def test_a_path_whose_first_replan_window_fails_goes_to_the_chord_pieces(monkeypatch) -> None:
    """The engine takes a path only once it has planned it a re-plan window ahead: a window
    failing before that (forced: the second) sends the path to the chord pieces from rest, as
    if the engine had not been asked. (Planned a window ahead only with its second chunk, to
    send the first one a window sooner, campaign seeds 20010104, 20010208, 20010280,
    20010500 and 20010662 stopped on their curves right after the start and handed over.)"""
    vertices = dense_circle()
    produced: list[int] = []
    step = PathFeed._step

    def fail(self) -> None:
        produced.append(self.produced)
        if len(produced) == 2:
            raise PlanningError('forced by the test')
        step(self)
    plan = planner()
    with monkeypatch.context() as patch:
        patch.setattr(PathFeed, '_step', fail)
        plan.follow(vertices, START)
    assert len(produced) == 2 and 0 < produced[1] < SETTINGS.window_samples, produced
    _, p, v, a = drain(plan).arrays()
    assert plan.fault is None, plan.fault
    assert plan.engine_paths == 0 and plan.engine_handovers[0] == 0
    check_stream(p, v, a, np.zeros(3), vertices)
    assert_at_rest(p, v, a, vertices[-1])


def test_an_uneven_chord_in_a_dense_circle_stays_on_the_engine() -> None:
    """Three turns of the dense circle with one vertex skipped after each turn (a chord twice
    as long): its spans' third derivative is far above the grid's, which sees none of them
    (chords of 0.084 mm, grid 0.5 mm). The envelope caps the turn jerk on those spans too:
    without that the samples there ran at 20x the jerk limit, the windows failed and the feed
    handed over (2.34 s). Now within every limit, on the curve to the end, no hand-over."""
    plan = planner()
    turn = dense_circle()
    vertices = np.vstack([turn, turn[1:], turn[1:]])
    plan.follow(vertices, START)
    _, p, v, a = drain(plan).arrays()
    assert plan.fault is None, plan.fault
    assert plan.engine_paths == 1 and plan.engine_handovers[0] == 0
    check_stream(p, v, a, np.zeros(3), vertices)
    assert_at_rest(p, v, a, vertices[-1])
    # The even three turns take 0.99 s.
    assert len(p) * SETTINGS.sample_period < 1.5


def test_a_window_the_feed_cannot_plan_again_stops_on_the_curve_and_the_chord_pieces_finish(
        monkeypatch) -> None:
    """A window ahead that the feed cannot plan, nor plan again from the first sample not sent
    (forced here): the feed stops on its curve from there, then the chord pieces take the
    rest of the path from there, to its end, without a fault; the planner counts the
    hand-over."""
    plan, vertices, stream = failing_feed(monkeypatch, 2)
    _, p, v, a = drain(plan, stream).arrays()
    assert plan.fault is None, plan.fault
    assert plan.engine_handovers == (1, 'forced by the test')
    check_stream(p, v, a, np.zeros(3), vertices)
    assert_at_rest(p, v, a, vertices[-1])
    assert plan.state == 'idle'


def test_a_feed_that_fails_while_sampling_stops_with_a_fault(monkeypatch) -> None:
    """The engine failing beyond what a change produced and refusing the stop on its curve as
    well (forced here): a jerk-limited stop from the first sample not sent, the path dropped,
    the fault said."""
    plan = planner()
    turn = dense_circle()
    vertices = np.vstack([turn, turn, turn])
    plan.follow(vertices, START)
    stream = drain(plan, samples=100)

    def fail(self) -> None:
        raise PlanningError('forced by the test')
    with monkeypatch.context() as patch:
        patch.setattr(PathFeed, '_step', fail)
        drain(plan, stream, samples=400)
    _, p, v, a = drain(plan, stream).arrays()
    assert 'forced by the test' in plan.fault
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    assert not np.any(v[-1]) and not np.any(a[-1])
    assert plan.state == 'idle'


def test_the_guard_rules_check_the_smoothed_curve() -> None:
    """check_curve: the fitted curve of the demo wave passes; one pushed out of the cube is
    refused with the guard's reason (the planner then keeps the path to the chord pieces)."""
    verifier = Verifier(MACHINE, GUARD, SETTINGS.jerk_tolerance)
    wave = demo_wave()
    check_curve(verifier, fit_path(wave, TOLERANCE))
    outside = wave + np.array([MACHINE.workspace.side, 0.0, 0.0])
    with pytest.raises(PlanningError, match='smoothed path'):
        check_curve(verifier, fit_path(outside, TOLERANCE))


def bulging_arc() -> np.ndarray:
    """1 mm chords of a 10 mm circle whose top reaches 9 um beyond the cube's +x face, with
    no vertex near it: every vertex and chord is inside (by 3.5 um and more), the fitted curve
    (~6 um inside the circle) is not, between the guard step's points (1 mm apart)."""
    radius, top = 0.01, float(MACHINE.workspace.cube_max)
    step = 2.0 * np.arcsin(0.0005 / radius)
    angles = (np.arange(-30, 31) + 0.5) * step
    centre = np.array([top - radius + 9e-6, 0.0, 0.0])
    return centre + radius * np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)],
                                      axis=1)


def test_a_curve_bulging_out_of_the_cube_between_the_checks_is_found() -> None:
    """check_curve checks the workspace cube exactly (each span within its control points'
    hull, else at its coordinates' extrema): the arc's curve leaves the cube between the
    guard step's points and is refused; the planner then runs the path on the chord pieces,
    every sample inside the cube (before, the engine took it: the curve reached 2.7 um and
    its samples 1.2 um beyond the face, past the guard's 1 um tolerance: a guard halt)."""
    arc = bulging_arc()
    cube = MACHINE.workspace
    assert np.all(cube.contains(arc, -3e-6))
    path = fit_path(arc, TOLERANCE)
    assert suits_engine(path)
    dense = path.evaluate(np.linspace(0.0, path.end, 100001))[0]
    assert not np.all(cube.contains(dense, GUARD.cube_tolerance))
    with pytest.raises(PlanningError, match='outside the workspace cube'):
        check_curve(Verifier(MACHINE, GUARD, SETTINGS.jerk_tolerance), path)
    plan = planner()
    plan.reset(arc[0])
    plan.follow(arc[1:], START)
    _, p, v, a = drain(plan).arrays()
    check_stream(p, v, a, arc[0], arc[1:])
    assert np.all(cube.contains(p, GUARD.cube_tolerance))


def test_a_path_the_fit_refuses_goes_to_the_chord_pieces() -> None:
    """Repeated points (no two distinct ones for the fit): the chord pieces take the path, as
    without the engine (here: at rest already, nothing moves)."""
    plan = planner()
    plan.follow(np.zeros((5, 3)), START)
    assert plan.sample(20) is None or plan.state != 'moving'
    assert np.array_equal(plan.rest_position, np.zeros(3))
