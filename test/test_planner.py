"""The pure planner: limits on every sample, straightness, continuity, paths, hold/resume/stop."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from orthoglide_ros.errors import PlanningError
from orthoglide_ros.guard import GuardLimits
from orthoglide_ros.machine import MachineDescription, load_machine, load_parameters
from orthoglide_ros.planner import Planner, PlannerSettings
from support.reference import ReferenceStream, actuator_ratios, distance_to_polyline, jump_sizes

MACHINE = load_machine()
VALUES = load_parameters()
GUARD = GuardLimits.from_parameters(MACHINE, VALUES)
SETTINGS = PlannerSettings.from_parameters(VALUES)
DT = SETTINGS.sample_period
CHUNK = 20
START = 1_000          # first sample index of every test motion


def planner(machine: MachineDescription = MACHINE, **changes) -> Planner:
    result = Planner(machine, GUARD, replace(SETTINGS, **changes))
    result.reset(np.zeros(3))
    return result


def drain(plan: Planner, stream: ReferenceStream | None = None,
          samples: int | None = None) -> ReferenceStream:
    """Sample chunks until the motion ends (or ``samples`` more have been produced)."""
    stream = stream or ReferenceStream(SETTINGS.period_ns)
    stop_at = None if samples is None else plan.next_index + samples
    while stop_at is None or plan.next_index < stop_at:
        chunk = plan.sample(CHUNK)
        if chunk is None:
            plan.advance(plan.next_index)   # the clock reaches the last sample: motion over
            break
        stream.add(chunk)
    return stream


def assert_limits(p: np.ndarray, v: np.ndarray, a: np.ndarray, machine: MachineDescription = MACHINE
                  ) -> tuple[float, float, float]:
    """Actuator v, a within limits on every sample; jerk (forward difference) within tolerance."""
    ratios = actuator_ratios(machine, p, v, a, DT)
    assert ratios[0] <= 1.0 + 1e-9, f'actuator velocity at {ratios[0]:.6f} of its limit'
    assert ratios[1] <= 1.0 + 1e-9, f'actuator acceleration at {ratios[1]:.6f} of its limit'
    # The forward difference averages the jerk over a period; it may catch a little of a
    # jerk between samples, which the planner does not check: 5 % on top of the tolerance.
    assert ratios[2] <= 1.0 + SETTINGS.jerk_tolerance + 0.05, f'actuator jerk at {ratios[2]:.4f}'
    return ratios


def assert_continuous(p: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
    """No jump in p, v or a: each step is what a bounded jerk allows."""
    jerk = 2.0 * MACHINE.max_feed_jerk * (1.0 + SETTINGS.jerk_tolerance)
    dp, dv, da = jump_sizes(p, v, a, DT)
    assert dp <= jerk * DT ** 3 / 6 + 1e-12, f'position jumps by {dp}'
    assert dv <= jerk * DT ** 2 / 2 + 1e-12, f'velocity jumps by {dv}'
    assert da <= jerk * DT + 1e-9, f'acceleration jumps by {da}'


def assert_at_rest(p: np.ndarray, v: np.ndarray, a: np.ndarray, target: np.ndarray) -> None:
    assert np.allclose(p[-1], target, atol=1e-9), f'ends at {p[-1]}, not at {target}'
    assert not np.any(v[-1]) and not np.any(a[-1]), 'the last sample is not exactly at rest'


def random_points(rng: np.random.Generator, count: int, margin: float = 0.002) -> np.ndarray:
    cube = MACHINE.workspace
    return rng.uniform(cube.cube_min + margin, cube.cube_max - margin, (count, 3))


def test_random_moves_keep_limits_are_straight_and_arrive() -> None:
    rng = np.random.default_rng(3)
    plan = planner()
    worst = np.zeros(3)
    for start, target in zip(random_points(rng, 120), random_points(rng, 120)):
        plan.reset(start)
        plan.move_to(target, plan.next_index + 5)
        _, p, v, a = drain(plan).arrays()
        worst = np.maximum(worst, assert_limits(p, v, a))
        assert_continuous(p, v, a)
        assert_at_rest(p, v, a, target)
        assert np.max(distance_to_polyline(p, np.stack([start, target]))) < 1e-9
        assert plan.state == 'idle'
    # The planner uses the machine: some actuator runs close to its velocity or acceleration limit.
    assert max(worst[0], worst[1]) > 0.9


def test_a_move_starts_with_a_sample_at_rest_and_ends_with_one() -> None:
    plan = planner()
    target = np.array([0.05, -0.04, 0.03])
    plan.move_to(target, START)
    stream = drain(plan)
    first = stream.chunks[0]
    assert first.stamp_ns == START * SETTINGS.period_ns
    assert np.allclose(first.positions[0], 0.0) and np.allclose(first.velocities[0], 0.0)
    _, p, v, a = stream.arrays()
    assert_at_rest(p, v, a, target)
    assert plan.sample(CHUNK) is None, 'the stream must stop after the sample at rest'
    assert np.allclose(plan.position, target)


def test_limits_hold_on_a_machine_with_unequal_actuators() -> None:
    machine = MachineDescription.from_parameters({
        **VALUES, 'limits.max_actuator_velocity': [0.3, 1.5, 0.8],
        'limits.max_actuator_acceleration': [5.0, 20.0, 9.0],
        'limits.max_actuator_jerk': [300.0, 2000.0, 700.0]})
    rng = np.random.default_rng(8)
    plan = planner(machine)
    for start, target in zip(random_points(rng, 40), random_points(rng, 40)):
        plan.reset(start)
        plan.move_to(target, plan.next_index + 5)
        _, p, v, a = drain(plan).arrays()
        assert_limits(p, v, a, machine)
        assert_at_rest(p, v, a, target)


def test_random_paths_blend_within_tolerance_and_keep_limits() -> None:
    rng = np.random.default_rng(5)
    plan = planner()
    blended = 0
    for _ in range(40):
        start = random_points(rng, 1)[0]
        vertices = random_points(rng, int(rng.integers(2, 7)))
        plan.reset(start)
        plan.follow(vertices, plan.next_index + 5)
        _, p, v, a = drain(plan).arrays()
        assert_limits(p, v, a)
        assert_continuous(p, v, a)
        assert_at_rest(p, v, a, vertices[-1])
        polyline = np.vstack([start, vertices])
        assert np.max(distance_to_polyline(p, polyline)) <= SETTINGS.junction_tolerance + 1e-12
        # Corners are blended: the tool does not stop at most vertices.
        speeds_at_vertices = [np.linalg.norm(v[np.argmin(np.linalg.norm(p - vertex, axis=1))])
                              for vertex in vertices[:-1]]
        blended += sum(speed > 1e-3 for speed in speeds_at_vertices)
    assert blended > 0


def test_exact_stop_rests_at_every_vertex_on_straight_segments() -> None:
    plan = planner(exact_stop=True)
    vertices = np.array([[0.05, 0.0, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.04]])
    plan.follow(vertices, START)
    _, p, v, a = drain(plan).arrays()
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) < 1e-9
    for vertex in vertices:
        at_vertex = np.linalg.norm(p - vertex, axis=1) < 1e-12
        assert at_vertex.any() and np.all(np.linalg.norm(v[at_vertex], axis=1) < 1e-12)
    assert_limits(p, v, a)


def test_collinear_short_segments_merge_and_run_fast() -> None:
    """1000 segments of 0.1 mm on a line move like one long move, not like 1000 stops."""
    plan = planner()
    vertices = np.linspace([0.0, 0.0, 0.0], [0.08, 0.0, 0.0], 1001)[1:]
    plan.follow(vertices, START)
    _, p, v, a = drain(plan).arrays()
    single = planner()
    single.move_to(vertices[-1], START)
    _, p_single, _, _ = drain(single).arrays()
    assert len(p) <= 1.05 * len(p_single)
    assert_at_rest(p, v, a, vertices[-1])


def test_thousands_of_short_segments_are_planned_faster_than_they_run() -> None:
    angles = np.linspace(0.0, 2.0 * np.pi, 3001)[1:]
    radius = 0.04
    vertices = np.stack([radius * np.cos(angles) - radius, radius * np.sin(angles),
                         np.zeros_like(angles)], axis=1)
    plan = planner()
    plan.follow(vertices, START)
    began = time.process_time()
    stream = drain(plan)
    compute = time.process_time() - began
    _, p, v, a = stream.arrays()
    motion = len(p) * DT
    assert compute < motion, f'{compute:.2f} s of CPU to plan {motion:.2f} s of motion'
    assert max(len(chunk) for chunk in stream.chunks[:-1]) == CHUNK
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) \
        <= SETTINGS.junction_tolerance + 1e-12


def test_replan_mid_motion_is_continuous_and_reaches_the_new_target() -> None:
    rng = np.random.default_rng(11)
    plan = planner()
    for _ in range(25):
        first, second = random_points(rng, 2)
        plan.reset(random_points(rng, 1)[0])
        plan.move_to(first, plan.next_index + 5)
        stream = drain(plan, samples=int(rng.integers(30, 150)))
        # Replace samples already produced, as the node does (re-plan delay < lead time).
        plan.move_to(second, plan.next_index - int(rng.integers(0, 80)))
        _, p, v, a = drain(plan, stream).arrays()
        assert_continuous(p, v, a)
        assert_limits(p, v, a)
        assert_at_rest(p, v, a, second)


def test_replan_along_the_same_line_stays_straight() -> None:
    plan = planner()
    target = np.array([0.08, 0.04, -0.06])
    plan.move_to(target * 0.5, START)
    stream = drain(plan, samples=60)
    plan.move_to(target, plan.next_index - 40)
    _, p, v, a = drain(plan, stream).arrays()
    assert np.max(distance_to_polyline(p, np.stack([np.zeros(3), target]))) < 1e-9
    assert_at_rest(p, v, a, target)


def test_hold_stops_on_the_line_and_resume_arrives() -> None:
    plan = planner()
    target = np.array([-0.1, 0.06, 0.05])
    plan.move_to(target, START)
    stream = drain(plan, samples=80)
    plan.hold(plan.next_index - 30)
    assert plan.state == 'holding'
    drain(plan, stream)
    _, p, v, a = stream.arrays()
    assert np.allclose(v[-1], 0.0) and np.allclose(a[-1], 0.0)
    held_at = p[-1]
    assert 0.0 < np.linalg.norm(held_at) < np.linalg.norm(target) - 1e-3
    assert np.max(distance_to_polyline(p, np.stack([np.zeros(3), target]))) < 1e-9
    assert plan.state == 'holding' and plan.sample(CHUNK) is None
    plan.resume(plan.next_index + 5)
    assert plan.state == 'moving'
    _, p, v, a = drain(plan, stream).arrays()
    assert_at_rest(p, v, a, target)
    assert_continuous(p, v, a)
    assert_limits(p, v, a)
    assert np.max(distance_to_polyline(p, np.stack([np.zeros(3), target]))) < 1e-9


@pytest.mark.parametrize('command', ['resume', 'setpoint'])
def test_a_motion_after_the_stream_ended_at_rest_starts_at_the_command_index(command: str) -> None:
    """The sample after the last one at rest may be due within milliseconds: a resume (or a new
    setpoint before the clock reached the end) must start at ``at``, the whole replan delay
    ahead, not right after the rest sample (the guard refused such a chunk as stale)."""
    plan = planner()
    target = np.array([-0.1, 0.06, 0.05])
    plan.move_to(target, START)
    stream = drain(plan, samples=80)
    if command == 'resume':
        plan.hold(plan.next_index - 30)
    while (chunk := plan.sample(CHUNK)) is not None:
        stream.add(chunk)
    ended_at = plan.next_index
    at = ended_at + 150
    if command == 'resume':
        plan.resume(at)
    else:
        plan.move_to(np.zeros(3), at)
    first = plan.sample(CHUNK)
    assert first.stamp_ns == at * SETTINGS.period_ns
    stream.add(first)
    _, p, v, a = drain(plan, stream).arrays()
    assert_continuous(p, v, a)
    assert_limits(p, v, a)
    assert_at_rest(p, v, a, target if command == 'resume' else np.zeros(3))


def test_a_reset_while_held_at_rest_drops_the_held_motion() -> None:
    """After a guard halt the planner holds (speed scale 0) while the machine stopped elsewhere:
    a re-synchronisation then starts from the measured point, and nothing of the hold resumes."""
    plan = planner()
    target = np.array([-0.1, 0.06, 0.05])
    plan.move_to(target, START)
    stream = drain(plan, samples=80)
    plan.set_speed_scale(0.0, plan.next_index - 30)
    with pytest.raises(PlanningError, match='while moving'):
        plan.reset(np.zeros(3))            # still braking: the stream has not ended at rest
    while (chunk := plan.sample(CHUNK)) is not None:
        stream.add(chunk)
    assert plan.state == 'holding' and plan.rest_position is not None
    measured = stream.last[0] + np.array([0.004, 0.0, 0.0])
    plan.reset(measured)
    assert plan.state == 'idle' and np.allclose(plan.rest_position, measured)
    plan.set_speed_scale(1.0, plan.next_index + 200)
    assert plan.state == 'idle' and plan.sample(CHUNK) is None


def test_hold_during_a_path_keeps_the_rest_of_the_path() -> None:
    plan = planner()
    vertices = np.array([[0.05, 0.0, 0.0], [0.05, 0.05, 0.0], [0.0, 0.05, 0.05]])
    plan.follow(vertices, START)
    stream = drain(plan, samples=150)
    plan.hold(plan.next_index - 20)
    drain(plan, stream)
    plan.resume(plan.next_index + 5)
    _, p, v, a = drain(plan, stream).arrays()
    assert_at_rest(p, v, a, vertices[-1])
    assert_continuous(p, v, a)
    assert_limits(p, v, a)
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) \
        <= SETTINGS.junction_tolerance + 1e-12


def test_stop_drops_the_queue() -> None:
    plan = planner()
    vertices = np.array([[0.05, 0.0, 0.0], [0.05, 0.05, 0.0], [0.0, 0.05, 0.05]])
    plan.follow(vertices, START)
    stream = drain(plan, samples=50)
    plan.stop(plan.next_index - 20)
    _, p, v, a = drain(plan, stream).arrays()
    assert plan.state == 'idle' and plan.target is None
    assert np.allclose(v[-1], 0.0) and np.linalg.norm(p[-1] - vertices[0]) > 1e-3
    assert_continuous(p, v, a)
    with pytest.raises(PlanningError, match='not holding'):
        plan.resume(plan.next_index)


def test_feed_override_slows_down_smoothly_within_limits() -> None:
    cube = MACHINE.workspace
    start, target = np.full(3, cube.cube_min + 0.002), np.full(3, cube.cube_max - 0.002)
    cruise = {}
    for override in (0.4, 0.2):
        plan = planner()
        plan.reset(start)
        plan.move_to(target, START)
        stream = drain(plan, samples=200)
        plan.set_feed_override(override, plan.next_index - 20)
        _, p, v, a = drain(plan, stream).arrays()
        assert_continuous(p, v, a)
        assert_limits(p, v, a)
        assert_at_rest(p, v, a, target)
        assert np.max(distance_to_polyline(p, np.stack([start, target]))) < 1e-9
        cruise[override] = np.max(np.linalg.norm(v[400:], axis=1))
    # The override scales the velocity of what is left of the move.
    assert cruise[0.2] == pytest.approx(0.5 * cruise[0.4], rel=0.01)


def test_feed_override_above_one_never_exceeds_the_actuators() -> None:
    plan = planner(feed_override=2.0)
    plan.move_to(np.array([-0.14, 0.09, -0.1]), START)
    _, p, v, a = drain(plan).arrays()
    assert_limits(p, v, a)


def test_speed_scale_zero_holds_and_back_resumes() -> None:
    plan = planner()
    target = np.array([0.0, -0.12, 0.07])
    plan.move_to(target, START)
    stream = drain(plan, samples=70)
    plan.set_speed_scale(0.0, plan.next_index - 10)
    assert plan.state == 'holding'
    drain(plan, stream)
    assert plan.sample(CHUNK) is None
    with pytest.raises(PlanningError, match='speed factor'):
        plan.move_to(np.zeros(3), plan.next_index)
    plan.set_speed_scale(1.0, plan.next_index + 3)
    assert plan.state == 'moving'
    _, p, v, a = drain(plan, stream).arrays()
    assert_at_rest(p, v, a, target)
    assert_continuous(p, v, a)


def test_a_user_hold_survives_a_speed_scale_change() -> None:
    plan = planner()
    plan.move_to(np.array([0.06, 0.0, 0.0]), START)
    drain(plan, samples=40)
    plan.hold(plan.next_index)
    plan.set_speed_scale(0.5, plan.next_index)
    assert plan.state == 'holding'


@pytest.mark.parametrize('points, reason', [
    ([[np.nan, 0.0, 0.0]], 'NaN or Inf'),
    ([[0.0, np.inf, 0.0]], 'NaN or Inf'),
    ([[0.12, 0.0, 0.0]], 'outside the workspace'),
    ([[0.5, 0.0, 0.0]], 'out of reach'),
    ([[0.01, 0.0, 0.0], [0.0, -0.3, 0.0]], 'segment 1'),
    ([], 'empty'),
    ([[0.0, 0.0]], '3 coordinates'),
])
def test_invalid_targets_are_refused_and_nothing_moves(points: list, reason: str) -> None:
    plan = planner()
    with pytest.raises(PlanningError, match=reason):
        plan.follow(np.array(points, dtype=np.float64), START)
    assert plan.state == 'idle' and plan.sample(CHUNK) is None


def test_oversized_path_is_refused() -> None:
    plan = planner(max_path_segments=10)
    with pytest.raises(PlanningError, match='max_path_segments'):
        plan.follow(np.zeros((11, 3)) + 0.01, START)


@pytest.mark.parametrize('refused', [np.array([0.0, 0.0, 0.3]), np.array([0.03, 0.0, 0.092])])
def test_refused_target_during_motion_keeps_the_motion_and_its_path(refused: np.ndarray) -> None:
    """Refused at validation (outside the cube) or by the checks of the curved re-plan."""
    plan = planner()
    vertices = np.array([[0.0, 0.0, 0.09], [0.05, 0.0, 0.09], [0.05, 0.05, 0.09]])
    plan.follow(vertices, START)
    stream = drain(plan, samples=100)
    with pytest.raises(PlanningError):
        plan.move_to(refused, plan.next_index - 10)
    _, p, v, a = drain(plan, stream).arrays()
    assert_at_rest(p, v, a, vertices[-1])
    assert_continuous(p, v, a)


def test_motion_needs_a_measured_state() -> None:
    plan = Planner(MACHINE, GUARD, SETTINGS)
    with pytest.raises(PlanningError, match='joint_states'):
        plan.move_to(np.zeros(3), START)


def test_reset_is_refused_while_moving() -> None:
    plan = planner()
    plan.move_to(np.array([0.02, 0.0, 0.0]), START)
    with pytest.raises(PlanningError, match='moving'):
        plan.reset(np.zeros(3))


def test_commands_still_act_on_a_motion_produced_but_not_yet_due() -> None:
    """The whole motion has been sent (lead time ahead) but the clock has not reached its end."""
    target = np.array([0.06, 0.06, 0.0])
    plan = planner()
    plan.move_to(target, START)
    stream = ReferenceStream(SETTINGS.period_ns)
    while (chunk := plan.sample(CHUNK)) is not None:
        stream.add(chunk)
    assert plan.state == 'moving'
    plan.advance(plan.next_index - 50)          # 50 ms before the end is due
    assert plan.state == 'moving'
    plan.stop(plan.next_index - 40)
    _, p, v, a = drain(plan, stream).arrays()
    assert plan.state == 'idle'
    assert np.linalg.norm(p[-1] - target) > 1e-6, 'the stop came too late to shorten the motion'
    assert not np.any(v[-1]) and not np.any(a[-1])
    assert_continuous(p, v, a)
    assert np.max(distance_to_polyline(p, np.stack([np.zeros(3), target]))) < 1e-9


def test_a_hold_at_rest_replaces_the_rest_of_the_stream_with_one_sample_at_rest() -> None:
    vertices = np.array([[0.03, 0.0, 0.0], [0.03, -0.1, 0.0]])
    dry = planner(exact_stop=True)
    dry.follow(vertices, START)
    indices, p, v, _ = drain(dry).arrays()
    corner = int(indices[np.argmin(np.linalg.norm(p - vertices[0], axis=1))])
    assert not np.any(v[corner - START])
    plan = planner(exact_stop=True)
    plan.follow(vertices, START)
    stream = drain(plan, samples=corner - START + 60)
    plan.hold(corner)
    _, p, v, a = drain(plan, stream).arrays()
    assert np.allclose(p[-1], vertices[0]) and not np.any(v[-1]) and not np.any(a[-1])
    assert max(stream.p) == corner, 'the samples after the corner were not replaced'
    plan.resume(plan.next_index)
    _, p, v, a = drain(plan, stream).arrays()
    assert_at_rest(p, v, a, vertices[-1])
