"""The demo job's CPU per node (issue 16: at most 80 % of one core on average).

The suite (orthoglide_ros.tools.suite: the five nodes as processes, default config, recorder on)
runs on an isolated domain; this process homes it, then loads and runs the shipped program
(programs/demo.ngc, as ``orthoglide demo`` does) RUNS times, following its program_status as
the CLI does. CPU per node from /proc/<pid>/stat (utime + stime) from the start of each run to
its end, in % of one core (200 % = both cores); the table gives each node's median over the
runs and the runs' totals.

Baseline, in the same run: the bare rclpy process publishing JointState from a 500 Hz executor
timer (bench_idle's), the one stream the suite cannot do without.

    ./run bench demo                                    # writes docs/performance.md
    .venv/bin/python -m bench.bench_demo                # prints only
"""
from __future__ import annotations

import os
import statistics
import time

from bench.bench_idle import baseline, cpu_rows, homed_suite
from bench.bench_pipeline import _cpu_seconds
from bench.report import machine_line, table
from orthoglide_ros.core.paths import demo_program_path

RUNS = 3
BASELINE_WINDOWS = 3
BASELINE_WINDOW_S = 10.0
GOAL_PERCENT = 80.0      # issue 16: the demo job, on average, at most this much of one core


def demo_runs(runs: int) -> tuple[list[dict[str, float]], list[float]]:
    """Per run of the demo program: % of one core per node, and the program's time (s)."""
    program = demo_program_path()
    text = program.read_text()
    with homed_suite('bench_demo-', keep_client=True) as (suite, client):
        pids = {name: process.pid for name, process in suite.processes.items()}
        shares, elapsed = [], []
        for _ in range(runs):
            loaded = client.load_program(program.name, text, 120.0)
            if loaded.get('state') != 'loaded':
                raise RuntimeError(f'the demo program was refused: {loaded.get("reason")}')
            before = {name: _cpu_seconds(pid) for name, pid in pids.items()}
            began = time.monotonic()
            final = client.run_program(0, 600.0, lambda values: None)
            wall = time.monotonic() - began
            if final.get('state') != 'done':
                raise RuntimeError(f'the demo program ended {final.get("state")}: '
                                   f'{final.get("reason", "")}')
            shares.append({name: (_cpu_seconds(pid) - before[name]) / wall * 100
                           for name, pid in pids.items()})
            elapsed.append(float(final['elapsed']))
        return shares, elapsed


def main(runs: int = RUNS) -> str:
    load = os.getloadavg()[0]
    shares, elapsed = demo_runs(runs)
    floor = baseline(BASELINE_WINDOWS, BASELINE_WINDOW_S)
    totals = [sum(run.values()) for run in shares]
    result = table(['process', 'median % of a core', 'min', 'max'], cpu_rows(shares, floor))
    summary = (f'Demo job / baseline: {statistics.median(totals) / statistics.median(floor):.3g}; '
               f'against the {GOAL_PERCENT:g} % goal: '
               f'{statistics.median(totals) / GOAL_PERCENT:.3g}. The program took '
               f'{min(elapsed):.2f}-{max(elapsed):.2f} s per run. 1-min load average at the '
               f'start: {load:.2f}.')
    print(result, summary, sep='\n\n')
    return '\n\n'.join([
        '## The demo job\'s CPU (bench/bench_demo.py)',
        machine_line(),
        f'The five nodes as processes (default config, recorder on), homed; the shipped program '
        f'(programs/demo.ngc) loaded and run {runs} times through the job runner, as '
        '`orthoglide demo` runs it, with this process following its program_status. CPU per '
        'process from /proc (utime + stime) from each run\'s start to its end, in % of one core. '
        f'Baseline in the same run: a bare rclpy process publishing JointState from a 500 Hz '
        f'executor timer, alone on its own domain ({BASELINE_WINDOWS} windows of '
        f'{BASELINE_WINDOW_S:g} s).',
        result, summary,
    ])


if __name__ == '__main__':
    main()
