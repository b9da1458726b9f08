"""Re-plans of the path engine (motion.pathfeed.PathFeed) from a moving state: hold, resume and
feed override along the path, with the limits, continuity and the tolerance on every sample."""
from __future__ import annotations

import numpy as np
import pytest

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.motion.pathfeed import PathFeed, PathSettings
from orthoglide_ros.tools.jobs import pocket_job
from test_planner_path import MACHINE, assert_samples, circle, random_curve

SETTINGS = PathSettings()


def all_samples(feed: PathFeed) -> tuple[np.ndarray, ...]:
    feed.produce(10 ** 9)
    return tuple(x.copy() for x in feed.states(np.arange(feed.produced)))


def check_samples(p: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray,
                  points: np.ndarray, speed: float = 1.0) -> None:
    """The checks of every sample (test_planner_path.assert_samples), and at rest at the end."""
    assert_samples(p, v, a, j, points, SETTINGS, speed)
    assert np.allclose(v[-1], 0.0, atol=1e-12) and np.allclose(a[-1], 0.0, atol=1e-12)


@pytest.mark.parametrize('moment', [30, 120, 200, 250])
def test_hold_stops_on_a_dense_curve_and_resume_finishes_it(moment: int) -> None:
    """A hold from full speed (up to 250 ms back from what was produced) stops on the curve
    within the limits; a resume later goes on to the path's end."""
    points = circle(0.04, 3000)
    feed = PathFeed(MACHINE, points, SETTINGS, history=0.3)
    feed.produce(moment + 250)
    feed.hold(moment)
    held = all_samples(feed)
    check_samples(*held, points)
    assert feed.finished and np.allclose(held[0][-1], feed.final, atol=1e-12)
    assert not np.allclose(feed.final, points[-1])
    resume_at = len(held[0]) + 50
    feed.resume(resume_at)
    p, v, a, j = all_samples(feed)
    check_samples(p, v, a, j, points)
    assert np.allclose(p[-1], points[-1], atol=1e-9)
    # The samples before the resume are those of the hold (then at rest until it).
    assert np.allclose(p[:len(held[0])], held[0], atol=1e-12)
    assert np.allclose(p[len(held[0]):resume_at], held[0][-1], atol=1e-15)


def test_resume_during_the_braking_and_hold_on_the_corners_of_the_demo_wave() -> None:
    """Holds at many moments of the demo's 3D wave (90 deg corners: exact stops), resumed while
    still braking or after: every sample within the limits and the tolerance, the end reached."""
    points = [s for s in pocket_job(MACHINE.workspace) if s.name == '3D contour'][0].points
    for moment in range(40, 700, 110):
        feed = PathFeed(MACHINE, points, SETTINGS)
        feed.produce(moment + 100)
        feed.hold(moment)
        feed.produce(moment + 60)
        feed.resume(moment + 40)
        p, v, a, j = all_samples(feed)
        check_samples(p, v, a, j, points)
        assert np.allclose(p[-1], points[-1], atol=1e-9)


def test_feed_override_changes_along_random_curves() -> None:
    """Lower and higher overrides at random moments: the tool slows down as fast as the limits
    allow (never beyond the actuators' limits), then keeps the lower factor's limits."""
    rng = np.random.default_rng(21)
    for _ in range(4):
        points = random_curve(rng)
        feed = PathFeed(MACHINE, points, SETTINGS)
        moment = 0
        for override in (0.4, 1.0, 0.2, 2.0):
            moment += int(rng.integers(40, 200))
            feed.produce(moment + 200)
            feed.set_override(override, moment)
        p, v, a, j = all_samples(feed)
        check_samples(p, v, a, j, points)
        assert np.allclose(p[-1], points[-1], atol=1e-9)


def test_a_slower_override_is_kept_once_reached() -> None:
    points = np.linspace([-0.05, -0.05, -0.05], [0.05, 0.05, 0.05], 300)   # velocity-bound
    feed = PathFeed(MACHINE, points, SETTINGS)
    feed.produce(200)
    feed.set_override(0.5, 60)
    p, v, a, j = all_samples(feed)
    check_samples(p[150:], v[150:], a[150:], j[150:], points, speed=0.5)


def test_a_replan_too_far_back_is_refused() -> None:
    """The raw profile is kept ``history`` back from what was produced: a re-plan before that
    is refused, not computed from a profile that is no longer there."""
    feed = PathFeed(MACHINE, circle(0.04, 3000), SETTINGS, history=0.05)
    feed.produce(10 ** 9)
    with pytest.raises(PlanningError):
        feed.hold(10)
    feed.hold(feed.produced - 50)
