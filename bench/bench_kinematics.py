"""Vectorized closed-form IK, FK and psi against a generic numerical solver on the same points.

The baseline is what a generic PKM library does: scipy.optimize.root on the three leg
constraints |p - rho_i e_i| = L (IK: unknown rho; FK: unknown p), and psi from the singular
values of a finite-difference Jacobian of that numerical IK. The baseline runs on the first
points of the same set (it is ~10^4 times slower); throughput is reported per point.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.optimize import root

from bench.report import machine_line, table
from orthoglide_ros.core.kinematics import conditioning, forward_kinematics, inverse_kinematics
from orthoglide_ros.core.workspace import design_workspace

L = 0.31025
POINTS = 1_000_000
BASELINE_POINTS = 2_000
REPEATS = 3


def _best_time(function, *args) -> float:
    """Best of REPEATS wall-clock runs (s): the least disturbed by the shared machine."""
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        function(*args)
        times.append(time.perf_counter() - start)
    return min(times)


def _constraints(p: np.ndarray, rho: np.ndarray) -> np.ndarray:
    return np.sum((p - rho[:, np.newaxis] * np.eye(3)) ** 2, axis=1) - L ** 2


def numerical_ik(points: np.ndarray) -> np.ndarray:
    return np.array([root(lambda rho: _constraints(p, rho), np.full(3, L)).x for p in points])


def numerical_fk(actuators: np.ndarray) -> np.ndarray:
    return np.array([root(lambda p: _constraints(p, rho), np.zeros(3)).x for rho in actuators])


def numerical_psi(points: np.ndarray) -> np.ndarray:
    step = 1e-7
    psi = []
    for p in points:
        inverse = np.column_stack([(numerical_ik([p + step * e])[0] - numerical_ik([p - step * e])[0])
                                   / (2 * step) for e in np.eye(3)])
        psi.append(1.0 / np.linalg.svd(inverse, compute_uv=False)[::-1])
    return np.array(psi)


def main() -> str:
    design = design_workspace(L)
    points = np.random.default_rng(0).uniform(design.cube_min, design.cube_max, (POINTS, 3))
    actuators = inverse_kinematics(points, L)
    subset, subset_actuators = points[:BASELINE_POINTS], actuators[:BASELINE_POINTS]
    psi_subset = points[:BASELINE_POINTS // 10]

    # The baseline must agree with the closed forms, or the comparison means nothing.
    assert np.allclose(numerical_ik(subset[:50]), actuators[:50], atol=1e-9)
    assert np.allclose(numerical_fk(subset_actuators[:50]), subset[:50], atol=1e-9)
    assert np.allclose(numerical_psi(psi_subset[:20]), conditioning(psi_subset[:20], L).psi, atol=1e-5)

    rows = []
    for name, closed, closed_args, generic, generic_args in (
        ('IK', inverse_kinematics, (points, L), numerical_ik, (subset,)),
        ('FK', forward_kinematics, (actuators, L), numerical_fk, (subset_actuators,)),
        ('psi, kappa', conditioning, (points, L), numerical_psi, (psi_subset,)),
    ):
        closed_rate = len(closed_args[0]) / _best_time(closed, *closed_args)
        start = time.perf_counter()
        generic(*generic_args)
        generic_rate = len(generic_args[0]) / (time.perf_counter() - start)
        rows.append((name, f'{closed_rate:,.0f}', f'{generic_rate:,.0f}',
                     f'{closed_rate / generic_rate:,.0f}x'))
    headers = ('quantity', f'closed form, vectorized ({POINTS:,} points) [points/s]',
               'scipy.optimize.root per point [points/s]', 'ratio')
    result = table(headers, rows)
    print(result)
    return ('## Kinematics core (bench_kinematics)\n\n'
            f'Machine: {machine_line()}.\n\n' + result + '\n\n'
            f'Closed forms over {POINTS:,} random points of the workspace cube (best of {REPEATS}); '
            f'the generic baseline (scipy.optimize.root on the leg constraints, psi from a '
            f'finite-difference Jacobian of it) on the first {BASELINE_POINTS:,} of the same '
            f'points ({BASELINE_POINTS // 10:,} for psi), checked to agree before timing.')
