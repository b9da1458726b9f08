"""Per-segment speed caps (programmed feeds) and the rapid override in the pure planner.

Every sample of a capped path stays within the cap of the segment it is on (times the feed
override, never past the machine's feed limit) and within the actuator limits; a rapid is scaled
by the rapid override only.
"""
from __future__ import annotations

import numpy as np
import pytest

from orthoglide_ros.core.errors import PlanningError
from test_planner import (
    CHUNK, MACHINE, START, assert_at_rest, assert_continuous, assert_limits, drain,
    follow_checked, planner, random_points,
)
from support.programs import segment_distances
from support.reference import distance_to_polyline


def assert_within_caps(p: np.ndarray, v: np.ndarray, polyline: np.ndarray, caps: np.ndarray,
                       override: float) -> np.ndarray:
    """Every sample's speed within the cap (x override, within the feed limit) of the segment it
    is closest to; a blend keeps the lower of its two caps, so this holds on blends too. Returns
    each sample's speed as a fraction of that cap."""
    allowed = np.minimum(caps * override, MACHINE.max_feed_velocity)
    closest = np.argmin(segment_distances(p, polyline), axis=1)
    ratio = np.linalg.norm(v, axis=1) / allowed[closest]
    worst = int(np.argmax(ratio))
    assert ratio[worst] <= 1.0 + 1e-9, (
        f'sample {worst} at {ratio[worst]:.6f} of the cap of segment {closest[worst]}')
    return ratio


def run_capped(vertices: np.ndarray, caps: np.ndarray, start: np.ndarray, override: float = 1.0,
               exact_stop: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return follow_checked(planner(feed_override=override, exact_stop=exact_stop), start,
                          vertices, speeds=caps)


@pytest.mark.parametrize('exact_stop', [False, True])
def test_random_capped_paths_keep_every_cap_and_the_actuator_limits(exact_stop: bool) -> None:
    rng = np.random.default_rng(14)
    for _ in range(12 if not exact_stop else 6):
        points = random_points(rng, 7)
        caps = rng.uniform(0.02, 1.5, len(points) - 1)
        for override in (0.5, 1.0, 2.0):
            p, v, _ = run_capped(points[1:], caps, points[0], override, exact_stop)
            assert_within_caps(p, v, points, caps, override)


def test_a_long_capped_segment_cruises_at_its_cap() -> None:
    """The cap is a feed, not a vague bound: a long straight segment reaches it."""
    cube = MACHINE.workspace
    start, end = np.full(3, cube.cube_min + 0.01), np.full(3, cube.cube_max - 0.01)
    for cap, override in ((0.05, 1.0), (0.05, 0.5), (0.05, 2.0), (0.4, 2.0)):
        p, v, _ = run_capped(end[np.newaxis, :], np.array([cap]), start, override)
        ratio = assert_within_caps(p, v, np.stack([start, end]), np.array([cap]), override)
        assert np.max(ratio) > 0.999, f'cruises at {np.max(ratio):.4f} of the cap'


def test_the_machine_wins_over_a_cap_above_what_it_can_do() -> None:
    """A cap x override above the actuators' speed along the line: as fast as uncapped."""
    cube = MACHINE.workspace
    start, end = np.full(3, cube.cube_min + 0.01), np.full(3, cube.cube_max - 0.01)
    _, v, _ = run_capped(end[np.newaxis, :], np.array([1.5]), start, 2.0)
    plan = planner(feed_override=2.0)
    plan.reset(start)
    plan.move_to(end, START)
    _, _, free, _ = drain(plan).arrays()
    fastest = np.max(np.linalg.norm(free, axis=1))
    assert fastest < 1.5 * 2.0
    assert np.max(np.linalg.norm(v, axis=1)) == pytest.approx(fastest, rel=1e-3)


def test_a_slow_segment_between_fast_ones_is_slow_all_along() -> None:
    cube = MACHINE.workspace
    low, high = cube.cube_min + 0.01, cube.cube_max - 0.01
    start = np.array([low, low, 0.0])
    vertices = np.array([[0.0, low, 0.0], [0.0, high, 0.0], [high, high, 0.0]])
    caps = np.array([1.0, 0.01, 1.0])
    p, v, _ = run_capped(vertices, caps, start)
    ratio = assert_within_caps(p, v, np.vstack([start, vertices]), caps, 1.0)
    assert np.max(ratio) > 0.999


def test_a_feed_override_change_and_a_hold_mid_path_keep_the_caps() -> None:
    rng = np.random.default_rng(3)
    points = random_points(rng, 9)
    caps = rng.uniform(0.05, 0.8, len(points) - 1)
    plan = planner()
    plan.reset(points[0])
    plan.follow(points[1:], START, speeds=caps)
    stream = drain(plan, samples=300)
    plan.set_feed_override(1.8, plan.next_index - 20)
    drain(plan, stream, samples=300)
    plan.hold(plan.next_index - 20)
    drain(plan, stream)
    plan.resume(plan.next_index + 5)
    _, p, v, a = drain(plan, stream).arrays()
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    assert_at_rest(p, v, a, points[-1])
    # Within the caps at the larger of the two overrides (1.8) everywhere.
    assert_within_caps(p, v, points, caps, 1.8)


def test_a_rapid_follows_the_rapid_override_not_the_feed_override() -> None:
    cube = MACHINE.workspace
    start, end = np.full(3, cube.cube_min + 0.01), np.full(3, cube.cube_max - 0.01)

    def cruise(feed: float, rapid: float | None) -> float:
        plan = planner(feed_override=feed, rapid_override=1.0 if rapid is None else rapid)
        plan.reset(start)
        plan.move_to(end, START, rapid=rapid is not None)
        _, p, v, a = drain(plan).arrays()
        assert_limits(p, v, a)
        return float(np.max(np.linalg.norm(v, axis=1)))
    full = cruise(1.0, None)
    assert cruise(0.3, 1.0) == pytest.approx(full, rel=1e-3)
    half = cruise(1.0, 0.5)
    assert 0.97 * 0.5 * full <= half <= 0.5 * full * (1 + 1e-6)
    # A live rapid override change re-plans a rapid exactly as a feed override change re-plans
    # a feed move; a feed override change does not touch a rapid.
    profiles = []
    for rapid in (True, False):
        plan = planner()
        plan.reset(start)
        plan.move_to(end, START, rapid=rapid)
        stream = drain(plan, samples=100)
        if rapid:
            plan.set_feed_override(0.2, plan.next_index - 10)
            plan.set_rapid_override(0.25, plan.next_index - 10)
        else:
            plan.set_rapid_override(0.2, plan.next_index - 10)
            plan.set_feed_override(0.25, plan.next_index - 10)
        _, p, v, a = drain(plan, stream).arrays()
        assert_continuous(p, v, a)
        assert_at_rest(p, v, a, end)
        profiles.append(np.linalg.norm(v, axis=1))
    assert len(profiles[0]) == len(profiles[1])
    assert np.allclose(profiles[0], profiles[1], atol=1e-12)
    assert np.max(profiles[0][-300:]) < 0.3 * full


def test_a_zero_rapid_override_refuses_a_rapid_but_not_a_feed() -> None:
    plan = planner(rapid_override=0.0)
    target = np.array([0.0, 0.05, 0.0])
    with pytest.raises(PlanningError, match='rapid override'):
        plan.move_to(target, START, rapid=True)
    assert plan.state == 'idle'
    plan.move_to(target, START, speed=0.1)
    assert plan.sample(CHUNK) is not None


@pytest.mark.parametrize('speeds, reason', [
    ([0.1], '1 speeds for 2 points'),
    ([0.1, 0.0], 'must be > 0'),
    ([0.1, -1.0], 'must be > 0'),
    ([0.1, float('nan')], 'must be > 0'),
])
def test_invalid_speed_caps_are_refused_and_nothing_moves(speeds: list, reason: str) -> None:
    plan = planner()
    with pytest.raises(PlanningError, match=reason):
        plan.follow([np.array([0.0, 0.02, 0.0]), np.array([0.02, 0.02, 0.0])], START, speeds)
    assert plan.state == 'idle' and plan.sample(CHUNK) is None


def test_a_path_tolerance_given_with_the_path_bounds_its_corners() -> None:
    rng = np.random.default_rng(5)
    points = random_points(rng, 8)
    deviation = {}
    for tolerance in (2e-5, 4e-4):
        plan = planner()
        plan.reset(points[0])
        plan.follow(points[1:], START, tolerance=tolerance)
        _, p, v, a = drain(plan).arrays()
        assert_limits(p, v, a)
        deviation[tolerance] = float(np.max(distance_to_polyline(p, points)))
        assert deviation[tolerance] <= tolerance + 1e-12
    assert deviation[2e-5] < deviation[4e-4]
    with pytest.raises(PlanningError, match='tolerance'):
        planner().follow(points[1:], START, tolerance=0.0)


def test_position_at_follows_the_reference() -> None:
    plan = planner()
    target = np.array([0.0, 0.05, 0.0])
    plan.move_to(target, START)
    stream = drain(plan, samples=200)
    index = stream.last_index
    assert np.array_equal(plan.position_at(index), stream.last[0])
    drain(plan, stream)
    assert np.allclose(plan.position_at(plan.next_index + 100), target, atol=1e-12)
