"""The pure jog: actuator limits on every sample, the cube's faces, continuity, the stop."""
from __future__ import annotations

import numpy as np
import pytest

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.motion.jog import FACE_MARGIN, Jog, jog_limits
from support.reference import ReferenceStream, actuator_ratios, jump_sizes

MACHINE = load_machine()
TRAJECTORY = load_settings().trajectory
PERIOD = TRAJECTORY.sample_period
PERIOD_NS = int(round(PERIOD * 1e9))
SPEED = TRAJECTORY.jog_speed
LIMITS = jog_limits(MACHINE, SPEED)
CUBE = MACHINE.workspace
START = 1_000


def run(jog: Jog, steps: list[tuple[float, np.ndarray]], chunk: int = 20) -> ReferenceStream:
    """Command each (duration s, velocity) in turn, sampling ``chunk`` at a time; then stop
    and sample until the jog ends."""
    stream = ReferenceStream(PERIOD_NS)
    for duration, velocity in steps:
        jog.command(velocity)
        for _ in range(max(1, int(round(duration / (chunk * PERIOD))))):
            piece = jog.sample(chunk)
            if piece is None:
                break
            stream.add(piece)
    jog.command(np.zeros(3))
    while (piece := jog.sample(chunk)) is not None:
        stream.add(piece)
        assert len(stream.buffer) < 10 ** 6, 'the jog never ended'
    return stream


def assert_jog_ok(stream: ReferenceStream) -> np.ndarray:
    """Within the actuator limits (jerk: forward difference, 5 % for the discretisation),
    inside the cube, jerk-limited, starting and ending at rest; returns the positions."""
    _, p, v, a = stream.arrays()
    ratios = actuator_ratios(MACHINE, p, v, a, PERIOD)
    assert ratios[0] <= 1.0 and ratios[1] <= 1.0 and ratios[2] <= 1.0 + TRAJECTORY.jerk_tolerance, ratios
    assert np.all(np.abs(v) <= LIMITS.velocity + 1e-12)
    assert np.all(np.abs(a) <= LIMITS.acceleration + 1e-9)
    assert np.all(p >= CUBE.cube_min) and np.all(p <= CUBE.cube_max), 'a sample left the cube'
    dp, dv, da = jump_sizes(p, v, a, PERIOD)
    jerk = np.sqrt(3.0) * LIMITS.jerk * 1.0001
    assert dp <= jerk * PERIOD ** 3 / 6 + 1e-15 and dv <= jerk * PERIOD ** 2 / 2 + 1e-12
    assert da <= jerk * PERIOD + 1e-9
    assert not np.any(v[0]) and not np.any(a[0]) and not np.any(v[-1]) and not np.any(a[-1])
    return p


def test_limits_keep_every_actuator_within_its_limits() -> None:
    assert 0.0 < LIMITS.velocity <= SPEED
    assert LIMITS.acceleration > 1.0 and LIMITS.jerk > 50.0     # usable, not degenerate


def test_jog_follows_the_velocity_and_stops_at_rest() -> None:
    jog = Jog(MACHINE, LIMITS, np.zeros(3), START, PERIOD_NS)
    stream = run(jog, [(0.5, np.array([0.03, -0.02, 0.01]))])
    p = assert_jog_ok(stream)
    _, _, v, _ = stream.arrays()
    assert np.allclose(v[400], [0.03, -0.02, 0.01])      # at the wanted speed after the ramp
    assert jog.ended and jog.sample(20) is None
    assert stream.arrays()[0].min() == START
    assert np.allclose(jog.position, p[-1])


def test_a_command_beyond_the_jog_speed_is_clipped() -> None:
    jog = Jog(MACHINE, LIMITS, np.zeros(3), START, PERIOD_NS)
    stream = run(jog, [(0.3, np.array([1.0, -1.0, 0.0]))])
    assert_jog_ok(stream)
    _, _, v, _ = stream.arrays()
    assert np.isclose(np.max(np.abs(v[:, 0])), LIMITS.velocity)


@pytest.mark.parametrize('axis', range(3))
@pytest.mark.parametrize('sign', (1.0, -1.0))
def test_the_tool_stops_at_a_face_and_never_crosses_it(axis: int, sign: float) -> None:
    start = np.array([0.01, -0.02, 0.015])
    velocity = np.zeros(3)
    velocity[axis] = sign * SPEED
    velocity[(axis + 1) % 3] = 0.3 * SPEED    # a second axis moving along the face
    jog = Jog(MACHINE, LIMITS, start, START, PERIOD_NS)
    side = CUBE.cube_max - CUBE.cube_min
    stream = run(jog, [(side / SPEED + 1.0, velocity)])
    p = assert_jog_ok(stream)
    face = CUBE.cube_max if sign > 0 else CUBE.cube_min
    # It reached the face (within a step at full speed), then pushed into it without moving.
    closest = np.min(np.abs(p[:, axis] - face))
    assert FACE_MARGIN <= closest <= FACE_MARGIN + LIMITS.velocity * PERIOD + 1e-9
    assert np.all(sign * (face - p[:, axis]) >= FACE_MARGIN - 1e-12)


def test_jogging_away_from_a_face_works_and_into_it_does_nothing() -> None:
    at_face = np.array([CUBE.cube_max - FACE_MARGIN, 0.0, 0.0])
    jog = Jog(MACHINE, LIMITS, at_face, START, PERIOD_NS)
    assert not np.any(jog.blocked(np.array([SPEED, 0.0, 0.0])))
    stream = run(jog, [(0.2, np.array([SPEED, 0.0, 0.0]))])
    _, p, _, _ = stream.arrays()
    assert np.allclose(p, at_face)                      # blocked: one sample at rest, ended
    jog = Jog(MACHINE, LIMITS, at_face, START, PERIOD_NS)
    p = assert_jog_ok(run(jog, [(0.2, np.array([-SPEED, 0.0, 0.0]))]))
    assert p[-1, 0] < at_face[0] - 1e-3


def test_random_commands_near_the_corners_stay_inside_and_within_the_limits() -> None:
    rng = np.random.default_rng(20261216)
    for corner in CUBE.corners[::3]:
        start = corner + np.sign(-corner) * 0.004      # 4 mm inside a corner
        steps = [(float(rng.uniform(0.005, 0.15)), rng.uniform(-1.5, 1.5, 3) * SPEED)
                 for _ in range(30)]
        jog = Jog(MACHINE, LIMITS, start, START, PERIOD_NS)
        assert_jog_ok(run(jog, steps, chunk=int(rng.integers(1, 40))))


def test_a_bad_velocity_is_refused() -> None:
    jog = Jog(MACHINE, LIMITS, np.zeros(3), START, PERIOD_NS)
    with pytest.raises(PlanningError):
        jog.command(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(PlanningError):
        jog.command(np.zeros(2))
