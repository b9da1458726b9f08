"""Path benchmark: dense contours against the TOPP-RA bound on the analytic curve.

Each curve is programmed as chords (a polyline through points of the analytic curve) and run
through the engines; the bound is TOPP-RA (``toppra``) on the analytic curve itself, actuator
velocity and acceleration limits through the exact IK, no jerk limit, rest to rest: no
jerk-limited planner can be faster. The cornered wave (the demo's 3D contour) is bounded by
TOPP-RA on each of its four sides with a stop at every 90 degree corner: at a path tolerance of
0.01 mm a corner blend has a radius of 0.024 mm, which passes at most sqrt(a r) = 0.02 m/s, so
stopping there is what that tolerance allows to within a fraction of a millisecond. The
curves of chords under 0.1 mm also run with their coordinates rounded to 1 um, as a program
with three decimals in mm gives them (same bound).

The shipped demo program (programs/demo.ngc) runs as the job runner runs it: its planner calls
(:func:`orthoglide_ros.program.sequence.sequence`) one after the other from the home point. Its
bound is TOPP-RA on each piece between corners (chords turning by more than 20 degrees) along a
cubic spline through the piece's vertices (a line for two), rest to rest, with the tool's speed
within the programmed feed of each chord and the machine's feed limit. Its corners are blended
within G64 P0.1 (0.1 mm) by the planner, which a stop at each corner does not do: the bound is
then not strict there (a 90 degree blend of 0.1 mm passes at about sqrt(a r), 0.04-0.07 m/s),
so a ratio near 1 on this program is within the accuracy of its bound.

Engines:
- planner: :class:`orthoglide_ros.motion.planner.Planner` ``follow()`` (what the node runs);
- engine: :func:`orthoglide_ros.motion.pathfeed.plan_path` (the fitted curve and its feed).
Per curve: motion time / bound, the worst actuator v, a, j ratios over every 1 ms sample (jerk:
forward difference of the accelerations, as a receiver sees it), the largest distance of a
sample from the programmed polyline, and the CPU per second of motion.
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from scipy.interpolate import CubicSpline
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path as NavPath
from rclpy.serialization import serialize_message
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from bench.report import machine_line, table, toppra_duration
from orthoglide_ros.core.kinematics import actuator_derivatives, inverse_kinematics
from orthoglide_ros.core.machine import MachineDescription, load_machine
from orthoglide_ros.core.paths import demo_program_path
from orthoglide_ros.core.settings import Settings, load_settings
from orthoglide_ros.motion import pathfeed
from orthoglide_ros.motion.planner import Planner, PlannerSettings
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.sequence import PathRun, SequenceSettings, sequence
from orthoglide_ros.program.settings import InterpreterSettings
from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.nodes.common import COMMAND_QOS, INPUT_QOS, STATE_QOS
from orthoglide_ros.tools.jobs import pocket_job
from orthoglide_ros.tools.suite import status_value

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
from support.ros import DomainLease, Launcher, RosClient, wait_until  # noqa: E402

CHUNK = 20
TOLERANCE = 1e-5          # m, the path tolerance the engine is given
CORNER = math.radians(20.0)   # rad: the program's bound stops where its chords turn by more
ROUNDED = 1e-6            # m: coordinates as a G-code program writes them, 3 decimals in mm
DENSE = 1e-4              # m: curves of shorter mean chords run rounded too
BIG = 100_000             # segments of the time-to-first-sample path
TRIALS = 9                # of each time-to-first-sample figure (the median is reported)
Curve = Callable[[np.ndarray], np.ndarray]   # u in [0, 1] -> points (N, 3), m


def _circle(radius: float) -> Curve:
    return lambda u: np.stack([radius * np.cos(2 * np.pi * u) - radius,
                               radius * np.sin(2 * np.pi * u), np.zeros_like(u)], axis=1)


def _helix(radius: float, pitch: float, turns: float) -> Curve:
    return lambda u: np.stack([radius * np.cos(2 * np.pi * turns * u) - radius,
                               radius * np.sin(2 * np.pi * turns * u), -pitch * turns * u], axis=1)


def _lissajous(half: float) -> Curve:
    return lambda u: half * np.stack([np.sin(2 * np.pi * 3 * u), np.sin(2 * np.pi * 2 * u),
                                      np.sin(2 * np.pi * 5 * u)], axis=1)


def curves(machine: MachineDescription) -> list[tuple[str, list[Curve], int]]:
    """(name, analytic pieces each rest to rest in the bound, chords per piece)."""
    # The cube is not centred on the home point (the isotropic point): the Lissajous figure
    # about the home point spans 90 % of the nearer cube face.
    half = 0.9 * float(min(-machine.workspace.cube_min, machine.workspace.cube_max))
    helix_length = 3 * math.hypot(2 * np.pi * 0.015, 0.005)
    return [
        ('circle r 40 mm, 3000 chords', [_circle(0.04)], 3000),
        ('circle r 10 mm, 1 mm chords', [_circle(0.01)], int(round(2 * np.pi * 10))),
        ('helix r 15 mm, pitch 5 mm, 3 turns, 0.5 mm chords', [_helix(0.015, 0.005, 3)],
         int(round(helix_length / 0.0005))),
        ('3D Lissajous through the cube, 2000 chords', [_lissajous(half)], 2000),
        ('circle r 20 mm, 0.08 mm chords', [_circle(0.02)], int(round(2 * np.pi * 20 / 0.08))),
    ]


def wave_sides(machine: MachineDescription) -> tuple[np.ndarray, list[Curve]]:
    """The demo's 3D contour (1 mm chords, ``jobs.pocket_job``) and its four analytic sides."""
    contour = [s for s in pocket_job(machine.workspace) if s.name == '3D contour'][0].points
    span = machine.workspace.side
    middle = 0.5 * (machine.workspace.cube_min + machine.workspace.cube_max)
    half = np.array([0.21, 0.15]) * span          # as pocket_job: half + 0.01 span
    z0, amplitude, waves = middle + 0.07 * span, 0.02 * span, 4
    corners = middle + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * half
    lengths = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    perimeter = starts[-1]
    sides = []
    for k in range(4):
        def side(u: np.ndarray, k: int = k) -> np.ndarray:
            xy = corners[k] + np.outer(u, corners[k + 1] - corners[k])
            z = z0 + amplitude * np.sin(2 * np.pi * waves * (starts[k] + u * lengths[k]) / perimeter)
            return np.column_stack([xy, z])
        sides.append(side)
    return contour, sides


def toppra_bound(machine: MachineDescription, curve: Curve, points: int = 3000) -> float:
    """Time-optimal duration along the analytic curve, rest to rest, no jerk limit, s."""
    u = np.linspace(0.0, 1.0, points + 1)
    joints = inverse_kinematics(curve(u), machine.leg_length)
    return toppra_duration(machine, u, joints, 2001)


def ratios(machine: MachineDescription, p: np.ndarray, v: np.ndarray, a: np.ndarray,
           period: float) -> np.ndarray:
    """Worst actuator |v|, |a|, |j| (jerk: forward difference) as fractions of the limits."""
    j = np.vstack([np.diff(a, axis=0) / period, np.zeros((1, 3))])
    _, rho_v, rho_a, rho_j = actuator_derivatives(p, v, a, j, machine.leg_length)
    return np.array([np.max(np.abs(rho_v) / machine.max_actuator_velocity),
                     np.max(np.abs(rho_a) / machine.max_actuator_acceleration),
                     np.max(np.abs(rho_j) / machine.max_actuator_jerk)])


def deviation(polyline: np.ndarray, p: np.ndarray) -> float:
    """Largest distance of the samples p from the polyline, m (nearest of all chords)."""
    return float(np.max(closest_chords(polyline, p)[0]))


def closest_chords(polyline: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's distance to the nearest chord of the polyline (m) and that chord's index."""
    a, b = polyline[:-1], polyline[1:]
    d = b - a
    length2 = np.maximum(np.sum(d * d, axis=1), 1e-30)
    distances, chords = [], []
    for block in np.array_split(p, max(1, len(p) // 200)):
        t = np.clip(np.einsum('nk,mk->nm', block, d) - np.sum(a * d, axis=1), 0.0, length2) / length2
        closest = a[None] + t[..., None] * d[None]
        gaps = np.linalg.norm(block[:, None] - closest, axis=2)
        chords.append(np.argmin(gaps, axis=1))
        distances.append(gaps[np.arange(len(block)), chords[-1]])
    return np.concatenate(distances), np.concatenate(chords)


def run_planner(planner: Planner, vertices: np.ndarray, speeds: np.ndarray | None = None,
                tolerance: float | None = None, rapid: bool = False
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Samples (p, v, a) of Planner.follow through the polyline (with per-segment ``speeds``,
    a path ``tolerance`` and ``rapid``, as a program gives them), and the CPU it took (s)."""
    planner.reset(vertices[0])
    began = time.process_time()
    planner.follow(vertices[1:], planner.next_index + 1, speeds=speeds, rapid=rapid,
                   tolerance=tolerance)
    chunks = []
    while (chunk := planner.sample(CHUNK)) is not None:
        chunks.append(chunk)
    cpu = time.process_time() - began
    planner.advance(planner.next_index)
    p, v, a = (np.concatenate([getattr(c, name) for c in chunks])
               for name in ('positions', 'velocities', 'accelerations'))
    return p, v, a, cpu


def run_engine(machine: MachineDescription, vertices: np.ndarray, period: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Samples (p, v, a) of the path engine through the polyline, and the CPU it took (s)."""
    began = time.process_time()
    parts = list(pathfeed.plan_path(machine, vertices, pathfeed.PathSettings(
        tolerance=TOLERANCE, sample_period=period)))
    cpu = time.process_time() - began
    p, v, a = (np.concatenate([getattr(c, name) for c in parts]) for name in ('p', 'v', 'a'))
    return p, v, a, cpu


def demo_runs(loaded: Settings) -> list[PathRun]:
    """The shipped demo program's planner calls from the home point, as the job runner makes
    them (arcs as chords of 1 um)."""
    program = interpret(demo_program_path().read_text(), 'demo.ngc',
                        InterpreterSettings.from_settings(loaded), start=np.zeros(3))
    return [command for command in sequence(program, SequenceSettings.from_settings(loaded))
            if isinstance(command, PathRun)]


def corner_pieces(vertices: np.ndarray, caps: np.ndarray
                  ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The polyline cut at its corners (chords turning by more than CORNER): each piece's
    vertices and the speed caps of its chords."""
    chords = np.diff(vertices, axis=0)
    lengths = np.linalg.norm(chords, axis=1)
    cosine = np.sum(chords[:-1] * chords[1:], axis=1) / (lengths[:-1] * lengths[1:])
    cuts = [0, *(np.flatnonzero(cosine < math.cos(CORNER)) + 1).tolist(), len(vertices) - 1]
    for first, last in zip(cuts[:-1], cuts[1:]):
        yield vertices[first:last + 1], caps[first:last]


def piece_bound(machine: MachineDescription, vertices: np.ndarray, caps: np.ndarray) -> float:
    """TOPP-RA rest to rest along a smooth piece (a cubic spline through its vertices by chord
    length, the curve CAM chords stand for; a line for two), the tool's speed within the caps
    of its chords and the machine's feed limit, s."""
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(vertices, axis=0), axis=1))])
    at = np.linspace(0.0, knots[-1], 3001)
    dense = (CubicSpline(knots, vertices)(at) if len(vertices) > 2 else
             vertices[0] + np.outer(at / knots[-1], vertices[-1] - vertices[0]))
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    caps = np.minimum(caps, machine.max_feed_velocity)

    def feed(u: float) -> float:
        chord = np.searchsorted(knots, u * knots[-1], side='right') - 1
        return float(caps[min(max(chord, 0), len(caps) - 1)])
    return toppra_duration(machine, at / knots[-1], inverse_kinematics(dense, machine.leg_length),
                           2001, length=length, feed=feed)


def run_program(planner: Planner, runs: list[PathRun]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float]:
    """The runs through Planner.follow one after the other, as the job runner calls it: their
    samples (p, v, a), the motion time (s), the largest deviation from each run's polyline (m)
    and the CPU (s)."""
    parts, motion, worst, cpu = [], 0.0, 0.0, 0.0
    for run in runs:
        vertices = np.vstack([run.start, run.points])
        p, v, a, used = run_planner(planner, vertices, run.speeds, run.tolerance, run.rapid)
        parts.append((p, v, a))
        motion += (len(p) - 1) * planner.settings.sample_period
        worst, cpu = max(worst, deviation(vertices, p)), cpu + used
    p, v, a = (np.concatenate([part[k] for part in parts]) for k in range(3))
    return p, v, a, motion, worst, cpu


def program_bound(machine: MachineDescription, runs: list[PathRun]) -> float:
    """The sum over the runs' corner pieces of :func:`piece_bound`, s."""
    return sum(piece_bound(machine, vertices, caps) for run in runs
               for vertices, caps in corner_pieces(np.vstack([run.start, run.points]), run.speeds))


def big_circle() -> np.ndarray:
    """BIG + 1 vertices of circles of 20 mm radius, 3000 chords a turn, from the home point."""
    radius = 0.02
    angles = np.linspace(0.0, 2 * np.pi * BIG / 3000, BIG + 1)
    return np.stack([radius * np.cos(angles) - radius, radius * np.sin(angles),
                     np.zeros_like(angles)], axis=1)


def first_sample(machine: MachineDescription, make_planner: Callable[[], Planner],
                 period: float) -> tuple[list[float], list[float]]:
    """Wall times (s) from a 100,000-segment circle to its first 20 ms of samples, TRIALS of
    each after one to warm up: through a new planner, and through the engine alone."""
    vertices = big_circle()
    ours, engine = [], []
    for _ in range(TRIALS + 1):
        planner = make_planner()
        planner.reset(vertices[0])
        began = time.perf_counter()
        planner.follow(vertices[1:], planner.next_index + 1)
        planner.sample(CHUNK)
        ours.append(time.perf_counter() - began)
        began = time.perf_counter()
        next(iter(pathfeed.plan_path(machine, vertices, pathfeed.PathSettings(
            tolerance=TOLERANCE, sample_period=period))))
        engine.append(time.perf_counter() - began)
    return ours[1:], engine[1:]


def through_the_node(vertices: np.ndarray, trials: int = TRIALS
                     ) -> tuple[list[float], list[float]]:
    """Per trial (after one to warm up), s: from publishing a Path of ``vertices[1:]``
    (serialized beforehand: rclpy takes about a second to serialize 100,000 poses) to
    trajectory_node, to the first cartesian_reference chunk received here; and the node's own
    time from the path's reception to that chunk's publication (trajectory_status
    ``path_start_ms``). The installed node runs alone on a domain of its own and is told the
    tool is at ``vertices[0]``; after each trial it is stopped and re-synchronised there."""
    frame = load_machine().frame_id
    lease = DomainLease()
    launcher = Launcher(lease, Path(tempfile.mkdtemp(prefix='bench_path_')))
    client = RosClient(lease, 'bench_path')
    try:
        launcher.start('trajectory_node', ros_args=[
            '-p', f'trajectory.max_path_segments:={len(vertices)}'])
        tool = client.publisher(PointStamped, 'tool_state', STATE_QOS)
        path = client.publisher(NavPath, 'path', INPUT_QOS)
        reference = client.subscribe(MultiDOFJointTrajectory, 'cartesian_reference', COMMAND_QOS,
                                     raw=True)
        status = client.subscribe(DiagnosticStatus, 'trajectory_status', 100)
        for publisher in (tool, path):
            client.wait_for_subscribers(publisher, timeout=60.0)
        at_start = PointStamped()
        at_start.header.frame_id = frame
        at_start.point.x, at_start.point.y, at_start.point.z = map(float, vertices[0])
        message = NavPath()
        message.header.frame_id = frame
        for vertex in vertices[1:]:
            pose = PoseStamped()
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, vertex)
            message.poses.append(pose)
        data = serialize_message(message)
        times, inside = [], []
        for _ in range(trials + 1):
            def idle_at_start() -> bool:
                tool.publish(at_start)
                last = status.messages[-1] if status.messages else None
                measured = (status_value(last, 'measured') or 'nan nan nan') if last else 'nan'
                return (last is not None and status_value(last, 'state') == 'idle'
                        and np.allclose([float(x) for x in measured.split()], vertices[0],
                                        atol=2e-6))
            wait_until(idle_at_start, 60.0, 'trajectory_node idle at the start', period=0.05)
            count = len(reference.messages)
            began = time.monotonic()
            path.publish(data)
            wait_until(lambda: len(reference.messages) > count, 60.0, 'the first chunk',
                       period=0.001)
            times.append(time.monotonic() - began)
            wait_until(lambda: status.messages and status_value(status.messages[-1], 'state')
                       == 'moving', 60.0, 'the motion')
            inside.append(float(status_value(status.messages[-1], 'path_start_ms')) * 1e-3)
            client.call(Trigger, '/trajectory/stop', Trigger.Request())
            wait_until(lambda: status.messages and status_value(status.messages[-1], 'state')
                       == 'idle', 60.0, 'the stop')
            time.sleep(1.0)       # the stopped stream's last sample is due, the node settles
        return times[1:], inside[1:]
    finally:
        client.close()
        launcher.shutdown()
        lease.release()


def main() -> str:
    machine = load_machine()
    loaded = load_settings()
    settings = dataclasses.replace(PlannerSettings.from_settings(loaded.trajectory),
                                   max_path_segments=BIG + 1)
    period = settings.sample_period
    planner = Planner(machine, GuardLimits.from_settings(machine, loaded.guard), settings)
    cases = []
    for name, (curve,), chords in curves(machine):
        vertices = curve(np.linspace(0.0, 1.0, chords + 1))
        cases.append((name, vertices, toppra_bound(machine, curve)))
        if np.mean(np.linalg.norm(np.diff(vertices, axis=0), axis=1)) < DENSE:
            cases.append((f'{name}, rounded to 1 um', np.round(vertices / ROUNDED) * ROUNDED,
                          cases[-1][2]))
    contour, sides = wave_sides(machine)
    cases.append(('demo 3D wave, 90 deg corners, 1 mm chords', contour,
                  sum(toppra_bound(machine, side) for side in sides)))
    rows = []
    for name, vertices, bound in cases:
        for engine in ('planner', 'engine'):
            if engine == 'planner':
                p, v, a, cpu = run_planner(planner, vertices)
            else:
                p, v, a, cpu = run_engine(machine, vertices, period)
            motion = (len(p) - 1) * period
            worst = ratios(machine, p, v, a, period)
            rows.append([name, engine, motion, bound, motion / bound, *map(float, worst),
                         deviation(vertices, p) * 1e6, cpu / motion])
            print(rows[-1], flush=True)
    runs = demo_runs(loaded)
    p, v, a, motion, worst_deviation, cpu = run_program(planner, runs)
    bound = program_bound(machine, runs)
    rows.append(['demo program (programs/demo.ngc, G64 P0.1, F50-150 mm/s)', 'planner', motion,
                 bound, motion / bound, *map(float, ratios(machine, p, v, a, period)),
                 worst_deviation * 1e6, cpu / motion])
    print(rows[-1], flush=True)
    ours_first, engine_first = first_sample(
        machine, lambda: Planner(machine, GuardLimits.from_settings(machine, loaded.guard),
                                 settings), period)
    node_first, node_inside = through_the_node(big_circle())
    print('through the node', node_first, node_inside, flush=True)
    results = table(['curve', 'engine', 'motion s', 'TOPP-RA bound s', 'ratio', 'worst v/limit',
                     'worst a/limit', 'worst j/limit', 'max deviation um', 'CPU s per s'], rows)
    def spread(name: str, times: list[float]) -> list:
        return [name, *(float(x) * 1e3 for x in (np.median(times), np.min(times),
                                                  np.max(times)))]
    first = table(['100,000-segment circle, ms', f'median of {TRIALS}', 'min', 'max'], [
        spread('Planner.follow to its first 20 ms of samples', ours_first),
        spread('plan_path (the engine alone) to its first samples', engine_first),
        spread('trajectory_node: path received -> first chunk published', node_inside),
        spread('publish here -> first chunk received here', node_first),
    ])
    print(results, first, sep='\n\n')
    return '\n\n'.join([
        '## Dense paths against the TOPP-RA bound (`bench/bench_path.py`)',
        machine_line(),
        'Each curve starts at the home point, programmed as chords through points of the '
        'analytic curve ("rounded to 1 um": its coordinates rounded as in a program with three '
        'decimals in mm); the bound is TOPP-RA on the analytic curve (no jerk limit, rest to '
        'rest; the wave: its four sides with a stop at each corner; the demo program: each piece '
        'between its corners, rest to rest, within its programmed feeds, see the module '
        'docstring). `planner` is '
        '`Planner.follow` (junction_tolerance 0.1 mm); `engine` is `motion.pathfeed` '
        f'(tolerance {TOLERANCE * 1e3:g} mm). Ratios over every 1 ms sample through the exact '
        'IK derivatives (jerk: forward difference of the accelerations); deviation: largest '
        'distance of a sample from the programmed polyline. The 100,000-segment circle '
        '(circles of 20 mm radius, 3000 chords a turn): in this process through `Planner.follow` '
        'and `plan_path`, and published serialized to the installed trajectory_node, alone on a '
        'domain of its own: from its reception there to the first cartesian_reference chunk\'s '
        'publication (the node\'s trajectory_status `path_start_ms`), and from its publication '
        'here to that chunk\'s reception here (with the DDS transport of a 7.2 MB message).',
        results, first,
        f'Load average at the end of the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores '
        '(CPU figures are per process; the wall-clock first-sample times suffer from the load).',
    ])


if __name__ == '__main__':
    main()
