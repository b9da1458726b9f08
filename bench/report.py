"""Shared pieces of the benchmarks: the machine line, tables, and docs/performance.md sections."""
from __future__ import annotations

import os
import platform
import re
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

PERFORMANCE_DOC = Path(__file__).resolve().parent.parent / 'docs' / 'performance.md'


def machine_line() -> str:
    """Where and when a benchmark ran: CPU model, cores, Python, date."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return (f'{model}, {os.cpu_count()} cores, Python {platform.python_version()}, '
            f'{time.strftime("%Y-%m-%d")}')


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A Markdown table (also readable as printed text)."""
    def cell(value: object) -> str:
        return f'{value:.4g}' if isinstance(value, float) else str(value)
    lines = ['| ' + ' | '.join(headers) + ' |', '|' + '---|' * len(headers)]
    lines += ['| ' + ' | '.join(cell(v) for v in row) + ' |' for row in rows]
    return '\n'.join(lines)


def update_performance_doc(name: str, body: str) -> None:
    """Replace (or append) the section of benchmark ``name`` in docs/performance.md."""
    start, end = f'<!-- bench:{name} -->', f'<!-- /bench:{name} -->'
    section = f'{start}\n{body.strip()}\n{end}'
    text = PERFORMANCE_DOC.read_text() if PERFORMANCE_DOC.exists() else '# Performance\n'
    pattern = re.compile(re.escape(start) + '.*?' + re.escape(end), re.S)
    text = pattern.sub(lambda _: section, text) if pattern.search(text) else text.rstrip() + '\n\n' + section + '\n'
    PERFORMANCE_DOC.write_text(text)


def toppra_duration(machine, u, joints, gridpoints: int, length: np.ndarray | None = None,
                    feed: Callable[[float], float] | None = None) -> float:
    """Time-optimal duration, s, of the joint path ``joints`` (sampled at ``u`` in [0, 1]) under
    the actuator velocity and acceleration limits, rest to rest, no jerk limit (TOPP-RA): the
    bound no jerk-limited planner can beat.

    With ``length`` (the arc length at ``u``, m) and ``feed`` (u -> the speed cap there, m/s),
    the tool's speed along the path is capped too (a program's feed): the arc length is a
    fourth coordinate of the path whose velocity limit is the cap (no acceleration limit)."""
    import toppra            # here: only the benchmarks that compare against the bound need it
    import toppra.algorithm
    import toppra.constraint
    velocity = np.stack([-machine.max_actuator_velocity, machine.max_actuator_velocity], axis=1)
    acceleration = np.stack([-machine.max_actuator_acceleration, machine.max_actuator_acceleration],
                            axis=1)
    if feed is None:
        path = toppra.SplineInterpolator(u, joints)
        speed = toppra.constraint.JointVelocityConstraint(velocity)
    else:
        path = toppra.SplineInterpolator(u, np.column_stack([joints, length]))
        acceleration = np.vstack([acceleration, [[-1e9, 1e9]]])

        def limits(at: float) -> np.ndarray:
            cap = feed(float(at))
            return np.vstack([velocity, [[-cap, cap]]])
        speed = toppra.constraint.JointVelocityConstraintVarying(limits)
    constraints = [speed, toppra.constraint.JointAccelerationConstraint(acceleration)]
    solver = toppra.algorithm.TOPPRA(constraints, path, gridpoints=np.linspace(0.0, 1.0, gridpoints),
                                     parametrizer='ParametrizeConstAccel')
    return float(solver.compute_trajectory(0.0, 0.0).duration)
