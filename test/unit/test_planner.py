"""The pure planner: limits on every sample, straightness, continuity, paths, hold/resume/stop."""
from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.kinematics import conditioning
from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.tools.jobs import pocket_job
from orthoglide_ros.core.machine import MachineDescription, load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.motion.pathtimer import PathTimer
from orthoglide_ros.motion.planner import Planner, PlannerSettings
from support.reference import ReferenceStream, actuator_ratios, distance_to_polyline, jump_sizes

MACHINE = load_machine()
LOADED = load_settings()
GUARD = GuardLimits.from_settings(MACHINE, LOADED.guard)
SETTINGS = PlannerSettings.from_settings(LOADED.trajectory)
DT = SETTINGS.sample_period
CHUNK = 20
START = 1_000          # first sample index of every test motion


def planner(machine: MachineDescription = MACHINE, **changes) -> Planner:
    result = Planner(machine, GUARD, replace(SETTINGS, **changes))
    result.reset(np.zeros(3))
    return result


def follow_checked(plan: Planner, start: np.ndarray, vertices: np.ndarray,
                   speeds: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Follow ``vertices`` (with per-segment feed caps ``speeds``) from rest at ``start`` to the
    end and check the samples: limits, continuity, at rest at the last vertex, within the
    junction tolerance of the polyline."""
    plan.reset(start)
    plan.follow(vertices, plan.next_index + 5, speeds=speeds)
    _, p, v, a = drain(plan).arrays()
    assert_limits(p, v, a)
    assert_continuous(p, v, a)
    assert_at_rest(p, v, a, vertices[-1])
    polyline = np.vstack([start, vertices])
    assert np.max(distance_to_polyline(p, polyline)) <= SETTINGS.junction_tolerance + 1e-12
    return p, v, a


def drain_starting_at(plan: Planner, stream: ReferenceStream, at: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The next chunk starts exactly at sample ``at``; the motion drained from there is checked
    continuous and within the limits. The samples of the whole stream."""
    first = plan.sample(CHUNK)
    assert first.stamp_ns == at * SETTINGS.period_ns
    stream.add(first)
    _, p, v, a = drain(plan, stream).arrays()
    assert_continuous(p, v, a)
    assert_limits(p, v, a)
    return p, v, a


def demo_wave() -> np.ndarray:
    """The demo job's 3D wave contour, a polyline of short segments."""
    return next(job.points for job in pocket_job(MACHINE.workspace) if job.name == '3D contour')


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
    machine = MachineDescription.from_settings(load_settings(overrides={
        'limits.max_actuator_velocity': [0.3, 1.5, 0.8],
        'limits.max_actuator_acceleration': [5.0, 20.0, 9.0],
        'limits.max_actuator_jerk': [300.0, 2000.0, 700.0]}))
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
        p, v, a = follow_checked(plan, start, vertices)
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


def test_thousands_of_short_segments_stream_in_chunks_within_the_limits() -> None:
    """(What planning them costs is bench/planner_calls.py's, never a test's: shared machine.)"""
    angles = np.linspace(0.0, 2.0 * np.pi, 3001)[1:]
    radius = 0.04
    vertices = np.stack([radius * np.cos(angles) - radius, radius * np.sin(angles),
                         np.zeros_like(angles)], axis=1)
    plan = planner()
    plan.follow(vertices, START)
    stream = drain(plan)
    _, p, v, a = stream.arrays()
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
    p, v, a = drain_starting_at(plan, stream, at)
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


def held_on_a_path() -> tuple[Planner, ReferenceStream, np.ndarray]:
    """A 3-vertex path held part-way, its braking produced up to the sample at rest."""
    vertices = np.array([[0.05, 0.0, 0.0], [0.05, 0.05, 0.0], [0.0, 0.05, 0.05]])
    plan = planner()
    plan.follow(vertices, START)
    stream = drain(plan, samples=150)
    plan.hold(plan.next_index - 20)
    while (chunk := plan.sample(CHUNK)) is not None:
        stream.add(chunk)
    return plan, stream, vertices


@pytest.mark.parametrize('due', [False, True])
def test_a_resume_after_a_hold_on_a_path_starts_at_the_command_index(due: bool) -> None:
    """As test_a_motion_after_the_stream_ended_at_rest_starts_at_the_command_index, with path
    pieces left ahead of the held point; ``due``: the clock has passed
    the hold's rest sample (the moves are over, only the pieces ahead are kept). A reset
    there drops them."""
    plan, stream, vertices = held_on_a_path()
    if due:
        plan.advance(plan.next_index + 10)
    assert plan.state == 'holding' and plan.rest_position is not None
    at = plan.next_index + 150
    plan.resume(at)
    p, v, a = drain_starting_at(plan, stream, at)
    assert_at_rest(p, v, a, vertices[-1])
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) \
        <= SETTINGS.junction_tolerance + 1e-12


def test_a_reset_while_held_on_a_path_drops_the_pieces_ahead() -> None:
    plan, stream, vertices = held_on_a_path()
    plan.reset(stream.last[0])
    assert plan.state == 'idle' and plan.target is None
    with pytest.raises(PlanningError, match='not holding'):
        plan.resume(plan.next_index + 200)


def test_abandon_drops_the_motion_and_the_path_at_once() -> None:
    """The guard's halt: nothing more is sent, and the next command starts from rest."""
    vertices = np.array([[0.05, 0.0, 0.0], [0.05, 0.05, 0.0], [0.0, 0.05, 0.05]])
    plan = planner()
    plan.follow(vertices, START)
    drain(plan, samples=150)
    plan.abandon()
    assert plan.state == 'idle' and plan.target is None and plan.sample(CHUNK) is None
    measured = plan.rest_position + np.array([0.001, 0.0, 0.0])
    plan.reset(measured)
    plan.move_to(np.zeros(3), plan.next_index + 200)
    _, p, v, a = drain(plan).arrays()
    assert np.allclose(p[0], measured) and np.allclose(v[0], 0.0)
    assert_continuous(p, v, a)
    assert_at_rest(p, v, a, np.zeros(3))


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


def test_a_dense_path_is_checked_at_the_guard_step_and_the_cube_at_every_vertex() -> None:
    """On chords shorter than the guard's step the rules other than the cube are checked one
    point per step of length (the guard's spacing on a segment); the cube at every vertex.
    A dense line (0.04 mm chords) leaving the cube is refused at the segment of its first
    vertex outside; one crossing a kappa limit (lowered for the test) within a step of where
    it crosses; nothing moves."""
    chords = 5000
    line = np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 0.2], chords + 1)[1:]
    outside = int(np.argmax(~MACHINE.workspace.contains(line, GUARD.cube_tolerance)))
    plan = planner()
    with pytest.raises(PlanningError, match=f'segment {outside} refused: .* outside the workspace'):
        plan.follow(line, START)
    assert plan.state == 'idle' and plan.sample(CHUNK) is None
    inside = line[:outside - 10]
    kappa = conditioning(inside, MACHINE.leg_length).kappa
    limit = float(np.median(kappa))
    crossing = int(np.argmax(kappa > limit))
    plan = Planner(MACHINE, replace(GUARD, slow_kappa=0.5 * (1.0 + limit), halt_kappa=limit),
                   SETTINGS)
    plan.reset(np.zeros(3))
    with pytest.raises(PlanningError, match='kappa') as refusal:
        plan.follow(inside, START)
    segment = int(re.search(r'segment (\d+)', str(refusal.value)).group(1))
    per_step = GUARD.segment_check_step / 4e-5
    assert crossing - 1 <= segment <= crossing + per_step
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
    with pytest.raises(PlanningError, match='no measured state yet'):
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
    assert stream.last_index == corner, 'the samples after the corner were not replaced'
    plan.resume(plan.next_index)
    _, p, v, a = drain(plan, stream).arrays()
    assert_at_rest(p, v, a, vertices[-1])


# --- paths with corner blends at non-zero junction speeds ------------------------------------
def circle(radius: float, step: float, centre: np.ndarray = np.zeros(3)) -> np.ndarray:
    """A closed circle in the x-y plane through ``centre``, in segments of about ``step`` (m)."""
    count = int(round(2.0 * np.pi * radius / step))
    angles = np.linspace(0.0, 2.0 * np.pi, count + 1)[1:]
    return centre + np.stack([radius * np.cos(angles) - radius, radius * np.sin(angles),
                              np.zeros_like(angles)], axis=1)


def mean_speed(p: np.ndarray) -> float:
    """Path length over motion time, m/s."""
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) / (len(p) * DT))


def test_hundreds_of_random_paths_keep_limits_tolerance_and_continuity() -> None:
    """Sharp corners, dense wavy curves and short zigzags: limits on every sample, within the
    junction tolerance of the polyline, continuous, and most corners passed moving."""
    rng = np.random.default_rng(21)
    plan = planner()
    passed_moving = corners = 0
    for trial in range(200):
        start = random_points(rng, 1, margin=0.045)[0]
        kind = trial % 3
        if kind == 0:       # a few long segments with arbitrary corners
            vertices = random_points(rng, int(rng.integers(2, 6)), margin=0.01)
        elif kind == 1:     # a dense 3D curve of ~1 mm segments
            count = int(rng.integers(20, 60))
            phase = np.linspace(0.0, rng.uniform(1.0, 6.0), count)
            amplitude = rng.uniform(0.003, 0.02, 3)
            vertices = start + amplitude * np.stack([np.sin(phase), np.cos(1.3 * phase) - 1.0,
                                                     np.sin(0.7 * phase)], axis=1)[1:]
        else:               # short random zigzag (0.5 to 5 mm)
            steps = rng.normal(size=(int(rng.integers(3, 12)), 3))
            steps *= rng.uniform(5e-4, 5e-3, (len(steps), 1)) / np.linalg.norm(steps, axis=1)[:, None]
            vertices = start + np.cumsum(steps, axis=0)
        p, v, a = follow_checked(plan, start, vertices)
        if kind == 0:
            for vertex in vertices[:-1]:
                corners += 1
                passed_moving += np.linalg.norm(v[np.argmin(np.linalg.norm(p - vertex, axis=1))]) > 1e-3
    assert passed_moving > 0.8 * corners


def test_a_sharp_right_angle_is_passed_moving_within_the_tolerance() -> None:
    vertices = np.array([[0.06, 0.0, 0.0], [0.06, 0.06, 0.0]])
    plan = planner()
    plan.follow(vertices, START)
    _, p, v, a = drain(plan).arrays()
    at_corner = np.argmin(np.linalg.norm(p - vertices[0], axis=1))
    assert np.linalg.norm(v[at_corner]) > 0.01
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) \
        <= SETTINGS.junction_tolerance + 1e-12
    assert_limits(p, v, a)
    assert_continuous(p, v, a)


def test_dense_circle_and_demo_wave_run_much_faster_than_stopping_at_every_vertex() -> None:
    """A 20 mm circle of 1 mm segments and the demo's 3D wave contour (pocket_job)."""
    wave = demo_wave()
    for start, vertices, least in ((np.zeros(3), circle(0.02, 0.001), 0.17),
                                   (wave[0], wave[1:], 0.2)):
        speeds = {}
        for exact_stop in (False, True):
            plan = planner(exact_stop=exact_stop)
            plan.reset(start)
            plan.follow(vertices, START)
            _, p, v, a = drain(plan).arrays()
            assert_limits(p, v, a)
            speeds[exact_stop] = mean_speed(p)
        # Before the look-ahead (superposed rest-to-rest chords): 0.10 and 0.14 m/s.
        assert speeds[False] > least
        assert speeds[False] > 4.0 * speeds[True]


def test_a_long_dense_path_gives_its_first_chunk_at_once_and_runs_to_its_end() -> None:
    """The first sample() after follow() returns a chunk (how long it takes is measured in
    bench/bench_path.py and bench/planner_calls.py, not asserted here)."""
    vertices = circle(0.04, 0.04 * 2.0 * np.pi / 3000)
    plan = planner()
    plan.follow(vertices, START)
    first = plan.sample(CHUNK)
    assert first is not None
    stream = ReferenceStream(SETTINGS.period_ns)
    stream.add(first)
    _, p, v, a = drain(plan, stream).arrays()
    assert_at_rest(p, v, a, vertices[-1])


def node_like_run(paths: list[np.ndarray], start: np.ndarray) -> float:
    """Feed the planner as the node and the demo feed it (bench/planner_calls.py times the same
    calls): each path once the previous one has ended, at now + replan delay; on each 10 ms tick
    advance(now), then sample until the reference is lead_time + stall_margin ahead. No fault
    on the way; returns the seconds of motion."""
    plan = Planner(MACHINE, GUARD, SETTINGS)
    plan.reset(start)
    period = SETTINGS.period_ns
    trajectory = LOADED.trajectory
    tick = int(0.5 * trajectory.chunk_duration * 1e9)
    ahead = int((trajectory.lead_time + trajectory.stall_margin) * 1e9)
    delay = int(round(trajectory.replan_delay * 1e9 / period))
    motion, now = 0.0, 10 ** 9
    for points in paths:
        plan.follow(points, now // period + delay)
        produced = 0
        while plan.state != 'idle':
            now += tick
            plan.advance(now // period)
            while plan.next_index * period <= now + ahead:
                chunk = plan.sample(CHUNK)
                if chunk is None:
                    break
                produced += len(chunk.positions)
            assert plan.fault is None, plan.fault
        assert produced > 0
        motion += produced * DT
    return motion


def test_node_like_runs_of_the_demo_job_and_a_dense_circle_end_without_fault() -> None:
    """The calls as the node makes them (its cost per call, the targets of docs/planning.md
    "Cost per call", is bench/planner_calls.py's: never a timed assertion on a shared machine)."""
    job = pocket_job(MACHINE.workspace)
    cases = (([segment.points for segment in job], np.zeros(3)),
             ([job[3].points[1:]], job[3].points[0]),
             ([circle(0.04, 0.04 * 2.0 * np.pi / 3000)], np.zeros(3)))
    for paths, start in cases:
        assert node_like_run(paths, start) > 0.1


def test_a_chord_refused_by_the_guard_falls_back_to_the_programmed_vertex(monkeypatch) -> None:
    """Merged chords are guard-checked per batch of segments; one that fails undoes the batch,
    which is cut again chord by chord, the failing chord replaced by the programmed vertex
    (here a guard that refuses the straight line y = 0 in the middle of a shallow bump)."""
    import orthoglide_ros.motion.verify as verify_module
    real = verify_module.check_positions

    def banned(points: np.ndarray) -> np.ndarray:
        points = np.atleast_2d(points)
        return (np.abs(points[:, 1]) < 1e-6) & (points[:, 0] > 0.003) & (points[:, 0] < 0.007)

    def guard(machine, limits, points):
        verdict = real(machine, limits, points)
        hits = np.flatnonzero(banned(points))
        if verdict.ok and hits.size:
            return replace(verdict, ok=False, rule='test', index=int(hits[0]), reason='test band')
        return verdict
    monkeypatch.setattr(verify_module, 'check_positions', guard)
    x = np.arange(1, 11) * 0.001
    bump = np.stack([x, 4e-5 * np.sin(np.pi * x / 0.01), np.zeros_like(x)], axis=1)
    # Two corners first: the bump's chords are cut in a batch, not with the first move.
    vertices = np.vstack([[[-0.002, 0.002, 0.0], [0.0005, 0.0, 0.0]], bump])
    plan = planner()
    plan.follow(vertices, START)
    _, p, v, a = drain(plan).arrays()
    assert plan.fault is None
    assert not banned(p).any()
    assert_at_rest(p, v, a, vertices[-1])
    assert_limits(p, v, a)
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) \
        <= SETTINGS.junction_tolerance + 1e-12


def test_hold_and_resume_inside_blends_stay_on_the_path() -> None:
    """Holds at many moments of a dense curve run by the chord pieces: braking follows the
    blends, resume continues."""
    vertices = circle(0.02, 0.001)[:60]
    polyline = np.vstack([np.zeros(3), vertices])
    for delay in (37, 81, 143, 205):
        plan = planner(path_engine=False)
        plan.follow(vertices, START)
        stream = drain(plan, samples=delay)
        plan.hold(plan.next_index - 20)
        drain(plan, stream)
        _, p, v, a = stream.arrays()
        assert not np.any(v[-1]) and not np.any(a[-1])
        assert np.linalg.norm(p[-1] - vertices[-1]) > 1e-3, 'the hold did not stop early'
        plan.resume(plan.next_index + 5)
        _, p, v, a = drain(plan, stream).arrays()
        assert_at_rest(p, v, a, vertices[-1])
        assert_continuous(p, v, a)
        assert_limits(p, v, a)
        assert np.max(distance_to_polyline(p, polyline)) <= SETTINGS.junction_tolerance + 1e-12


# Before the re-plans from inside a piece, 1.5 and the return to 1.0 were refused on the wave
# ("no speed profile ...").
@pytest.mark.parametrize('path, overrides', [
    ('circle', ((0.3, 100), (1.5, 120), (0.0, 200), (1.0, None))),
    ('wave', ((0.5, 150), (1.5, 150), (0.3, 150), (1.0, None))),
])
def test_feed_override_changes_on_a_dense_path_are_continuous_and_on_it(
        path: str, overrides: tuple[tuple[float, int | None], ...]) -> None:
    polyline = np.vstack([np.zeros(3), circle(0.02, 0.001)]) if path == 'circle' else demo_wave()
    plan = planner()
    plan.reset(polyline[0])
    plan.follow(polyline[1:], START)
    stream = drain(plan, samples=150 if path == 'circle' else 200)
    for override, samples in overrides:
        plan.set_feed_override(override, plan.next_index - 20)
        drain(plan, stream, samples=samples)
    _, p, v, a = stream.arrays()
    assert_at_rest(p, v, a, polyline[-1])
    assert_continuous(p, v, a)
    assert_limits(p, v, a)
    assert np.max(distance_to_polyline(p, polyline)) <= SETTINGS.junction_tolerance + 1e-12


def test_stop_inside_a_dense_curve_brakes_on_the_path_and_drops_it() -> None:
    vertices = circle(0.02, 0.001)
    plan = planner()
    plan.follow(vertices, START)
    stream = drain(plan, samples=120)
    plan.stop(plan.next_index - 15)
    _, p, v, a = drain(plan, stream).arrays()
    assert plan.state == 'idle' and plan.target is None
    assert not np.any(v[-1]) and not np.any(a[-1])
    assert_continuous(p, v, a)
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) \
        <= SETTINGS.junction_tolerance + 1e-12


def test_exact_stop_rests_at_every_vertex_of_a_dense_curve() -> None:
    vertices = circle(0.02, 0.002)[:12]
    plan = planner(exact_stop=True)
    plan.follow(vertices, START)
    _, p, v, a = drain(plan).arrays()
    for vertex in vertices:
        at_vertex = np.linalg.norm(p - vertex, axis=1) < 1e-12
        assert at_vertex.any() and np.all(np.linalg.norm(v[at_vertex], axis=1) < 1e-12)
    assert np.max(distance_to_polyline(p, np.vstack([np.zeros(3), vertices]))) < 1e-9


def test_the_incremental_backward_pass_gives_the_full_passes_first_junction_speed() -> None:
    """lookahead.first_junction_speed (backward speeds kept on the pieces, recomputed from the
    end only until they repeat) equals boundary_speeds(...)[0] over the whole window, as the
    window grows at its end and is consumed at its front."""
    from collections import deque

    from orthoglide_ros.motion.lookahead import (
        Line, PathPiece, boundary_speeds, first_junction_speed,
    )
    from orthoglide_ros.motion.types import CartesianLimits
    rng = np.random.default_rng(5)

    def piece() -> PathPiece:
        made = PathPiece(Line(np.zeros(3), np.array([1.0, 0.0, 0.0]), float(rng.uniform(1e-4, 0.01))),
                         np.zeros(3), bool(rng.random() < 0.05))
        made.limits[1.0] = CartesianLimits(float(rng.uniform(0.05, 1.0)), float(rng.uniform(1.0, 20.0)),
                                           float(rng.uniform(100.0, 2000.0)))
        return made
    window = deque(piece() for _ in range(3))
    entry = 0.0
    for _ in range(400):
        for _ in range(int(rng.integers(0, 4))):
            window.append(piece())
        first = replace(window[0].limits[1.0], velocity=window[0].limits[1.0].velocity
                        * float(rng.choice([1.0, 1.3])))
        expected = boundary_speeds(entry, list(window), [first] + [p.limits[1.0] for p in list(window)[1:]])[0]
        got = first_junction_speed(entry, window, first, lambda p: p.limits[1.0], 1.0)
        assert got == expected
        entry = got
        window.popleft()
        if len(window) < 2:
            window.extend(piece() for _ in range(3))
        if rng.random() < 0.2:      # a re-plan: the first pieces cut again (fresh objects)
            for index in range(min(int(rng.integers(1, 4)), len(window) - 1)):
                fresh = window[index].cut(0.0)
                fresh.limits[1.0] = window[index].limits[1.0]
                window[index] = fresh


def test_a_refused_resume_keeps_holding_without_a_jump(monkeypatch) -> None:
    """A resume the planner cannot plan (here: every piece refused) is refused and the tool
    stays held where it stopped (before: the state became 'moving' and the stream jumped by
    centimetres). The chord pieces' resume (the path engine's: test_planner_feed)."""
    plan = planner(path_engine=False)
    plan.follow(circle(0.04, 0.04 * 2.0 * np.pi / 3000), START)
    stream = drain(plan, samples=200)
    plan.hold(plan.next_index - 1)
    drain(plan, stream, samples=100)

    def refuse(*args, **kwargs):
        raise PlanningError('no speed profile within the actuator limits along a path piece')
    with monkeypatch.context() as patch:
        patch.setattr(PathTimer, 'commit_piece', refuse)
        with pytest.raises(PlanningError):
            plan.resume(plan.next_index)
    assert plan.state == 'holding'
    drain(plan, stream)
    _, p, v, a = stream.arrays()
    assert not np.any(v[-1]) and not np.any(a[-1])
    assert_continuous(p, v, a)
    assert_limits(p, v, a)


def test_resume_during_the_braking_of_a_hold_on_a_dense_curve() -> None:
    """Hold, then resume 100 ms later while still braking, at many moments of the
    3000-segment circle. Before: refused in most holds ("no speed profile ...": the rest of
    the piece was re-timed as if the braking's deceleration were zero). The chord pieces (the
    path engine: test_planner_feed)."""
    vertices = circle(0.04, 0.04 * 2.0 * np.pi / 3000)
    polyline = np.vstack([np.zeros(3), vertices])
    for delay in range(150, 900, 150):
        plan = planner(path_engine=False)
        plan.follow(vertices, START)
        stream = drain(plan, samples=delay)
        plan.hold(plan.next_index - 1)
        drain(plan, stream, samples=100)
        plan.resume(plan.next_index)
        assert plan.state == 'moving'
        _, p, v, a = drain(plan, stream).arrays()
        assert plan.fault is None
        assert_at_rest(p, v, a, vertices[-1])
        assert_continuous(p, v, a)
        assert_limits(p, v, a)
        assert np.max(distance_to_polyline(p, polyline)) <= SETTINGS.junction_tolerance + 1e-12


def test_random_holds_resumes_and_speed_changes_on_dense_paths_stay_continuous() -> None:
    """Random sequences of hold, resume, speed scale and feed override changes, each taking
    effect up to the re-plan window back, on the demo's 3D wave, a 20 mm circle of 1 mm
    segments and the 3000-segment circle. Before: centimetre jumps after refused commands, an
    uncaught RuckigError, refused resumes and speed changes ("no speed profile ..."). Now: no
    exception but PlanningError, only 'not holding' / 'not moving' refusals, no command costly,
    and the whole stream continuous, within the limits, on the path, ending at rest at its
    end."""
    wave = demo_wave()
    cases = ((wave[0], wave[1:]), (np.zeros(3), circle(0.02, 0.001)),
             (np.zeros(3), circle(0.04, 0.04 * 2.0 * np.pi / 3000)))
    window = int(round(SETTINGS.replan_window / DT))
    rng = np.random.default_rng(17)
    refusals: set[str] = set()
    for trial in range(24):
        start, vertices = cases[trial % len(cases)]
        plan = planner()
        plan.reset(start)
        plan.follow(vertices, START)
        stream = drain(plan, samples=int(rng.integers(20, 300)))
        for _ in range(6):
            at = plan.next_index - int(rng.integers(0, window))
            command = int(rng.integers(4))
            try:
                if command == 0:
                    plan.hold(at)
                elif command == 1:
                    plan.resume(at)
                elif command == 2:
                    plan.set_speed_scale(float(rng.choice([0.0, 0.3, 0.7, 1.0])), at)
                else:
                    plan.set_feed_override(float(rng.uniform(0.2, 2.0)), at)
            except PlanningError as error:
                refusals.add(str(error))
            drain(plan, stream, samples=int(rng.integers(20, 300)))
            if plan.state == 'idle':
                break
        plan.set_feed_override(1.0, plan.next_index)
        plan.set_speed_scale(1.0, plan.next_index)
        if plan.state == 'holding':
            plan.resume(plan.next_index)
        _, p, v, a = drain(plan, stream).arrays()
        assert plan.fault is None, plan.fault
        assert_at_rest(p, v, a, vertices[-1])
        assert_continuous(p, v, a)
        assert_limits(p, v, a)
        assert np.max(distance_to_polyline(p, np.vstack([start, vertices]))) \
            <= SETTINGS.junction_tolerance + 1e-12
    assert refusals <= {'not holding', 'not moving'}, refusals
