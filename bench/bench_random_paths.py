"""Random-curve campaign: what the node runs (``Planner.follow``) on random toolpaths, every
sample checked.

Curves from :func:`orthoglide_ros.tools.jobs.random_curve` (random harmonics in the cube, uneven
chords, sometimes a straight run to a corner), at a path tolerance of 0.01 or 0.1 mm, every
other one with random per-segment speed caps of 0.02-1 m/s (a program's F). Per curve: the worst
actuator v, a (limit: 1) and j (forward difference; limit: 1 + jerk_tolerance, plus 5 % for
what the difference catches between samples, as the planner tests), the largest distance from
the polyline (limit: the tolerance), the speed against the caps of its nearest chord and the
chords either side, rest at the last point, no fault (a path abandoned), and whether the
path engine took it. A refusal (PlanningError) is counted, never a violation.
``ORTHOGLIDE_RANDOM_CURVES`` sets the count (default 1000), spread over the cores, and
``ORTHOGLIDE_RANDOM_FIRST`` the first seed (default 20000000): a long campaign can run in parts.
"""
from __future__ import annotations

import multiprocessing
import os
import time

import numpy as np

from bench.bench_path import closest_chords, ratios, run_planner
from bench.report import machine_line, table
from orthoglide_ros.core.errors import PlanningError
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.motion.planner import Planner, PlannerSettings
from orthoglide_ros.safety.rules import GuardLimits
from orthoglide_ros.tools.jobs import random_curve

SEED = 20_000_000


def one_curve(seed: int) -> tuple[int, str, bool, float]:
    """Run curve ``seed``: (seed, 'ok' / 'ok, N window(s) planned again' (a window the feed
    could not plan, planned again from the first sample not sent) / 'refused: ...' /
    'VIOLATION: ...' / 'handed over: ...' (within every check, but the path engine stopped on
    the curve and the chord pieces finished it), on the engine, motion s)."""
    machine = load_machine()
    loaded = load_settings()
    settings = PlannerSettings.from_settings(loaded.trajectory)
    planner = Planner(machine, GuardLimits.from_settings(machine, loaded.guard), settings)
    rng = np.random.default_rng(seed)
    points = random_curve(machine.workspace, rng)
    tolerance = float(rng.choice([1e-5, 1e-4]))
    speeds = rng.uniform(0.02, 1.0, len(points) - 1) if seed % 2 else None
    try:
        p, v, a, _ = run_planner(planner, points, speeds, tolerance)
        fault = planner.fault
    except PlanningError as error:
        return seed, f'refused: {error}', False, 0.0
    engine = planner.engine_paths > 0
    worst = ratios(machine, p, v, a, settings.sample_period)
    problems = []
    if worst[0] > 1.0 + 1e-9 or worst[1] > 1.0 + 1e-9:
        problems.append(f'actuator v/a at {worst[0]:.6f}/{worst[1]:.6f}')
    if worst[2] > 1.0 + settings.jerk_tolerance + 0.05:
        problems.append(f'actuator jerk at {worst[2]:.4f}')
    off, chord = closest_chords(points, p)
    if np.max(off) > tolerance + 1e-12:
        problems.append(f'{np.max(off) * 1e6:.3f} um from the polyline')
    if not (np.allclose(p[-1], points[-1], atol=1e-9) and not np.any(v[-1]) and not np.any(a[-1])):
        problems.append('not at rest at the last point')
    if fault is not None:
        problems.append(f'fault: {fault}')
    handovers, reason = planner.engine_handovers
    if speeds is not None:
        # Each sample within the feed limit and the largest cap of its nearest chord and the
        # chords either side (near a vertex a sample may lie closest to the next chord).
        last = len(speeds) - 1
        allowed = np.minimum(np.maximum.reduce([speeds[np.clip(chord + k, 0, last)]
                                                for k in (-1, 0, 1)]),
                             machine.max_feed_velocity)
        fast = np.linalg.norm(v, axis=1) / allowed
        if np.max(fast) > 1.0 + 1e-6:
            problems.append(f'speed at {np.max(fast):.4f} of its cap')
    verdict = ('VIOLATION: ' + '; '.join(problems) if problems
               else f'handed over: {reason}' if handovers else 'ok')
    if verdict == 'ok' and planner.engine_replans:
        verdict = f'ok, {planner.engine_replans} window(s) planned again'
    return seed, verdict, engine, (len(p) - 1) * settings.sample_period


def main() -> str:
    count = int(os.environ.get('ORTHOGLIDE_RANDOM_CURVES', '1000'))
    first = int(os.environ.get('ORTHOGLIDE_RANDOM_FIRST', str(SEED)))
    began = time.monotonic()
    results = []
    with multiprocessing.Pool(os.cpu_count()) as pool:
        # One line per curve as it finishes, so that a campaign cut short still says what ran.
        for result in pool.imap_unordered(one_curve, range(first, first + count), chunksize=4):
            results.append(result)
            print(*result, flush=True)
    wall = time.monotonic() - began
    violations = [r for r in results if r[1].startswith('VIOLATION')]
    refusals = [r for r in results if r[1].startswith('refused')]
    handed = [r for r in results if r[1].startswith('handed over')]
    replanned = sum(1 for r in results if r[1].startswith('ok, '))
    on_engine = sum(1 for r in results if r[2])
    rows = [[count, on_engine, len(violations), len(refusals), replanned, len(handed),
             float(sum(r[3] for r in results)), wall]]
    result = table(['curves', 'on the path engine', 'violations', 'refusals',
                    'windows planned again', 'engine hand-overs', 'motion s (all)', 'wall s'],
                   rows)
    listed = '; '.join(f'{seed} ({"engine" if engine else "chords"}): {verdict}'
                       for seed, verdict, engine, _ in (violations + refusals + handed)[:10])
    print(result)
    return '\n\n'.join([
        '## Random-curve campaign (`bench/bench_random_paths.py`)', machine_line(),
        f'Seeds {first} to {first + count - 1} through `Planner.follow`, every sample checked '
        '(actuator v and a within the limits, jerk within the tolerance + 5 %, within the path '
        'tolerance of 0.01 or 0.1 mm, every other curve with random per-segment speed caps).',
        result] + ([f'Violations, refusals and hand-overs (first 10): {listed}.']
                   if listed else []))


if __name__ == '__main__':
    print(main())
