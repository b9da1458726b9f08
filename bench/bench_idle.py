"""The idle suite's CPU per node (issue 16's 40 % of one core): homed, recording, nothing moving.

The suite (orthoglide_ros.tools.suite: the five nodes as processes, default config, recorder on)
runs on an isolated domain; this process homes it and then closes its own client, so that no
outside subscriber adds to the nodes' work. CPU per process from /proc/<pid>/stat (utime +
stime) over ROUNDS windows of WINDOW_S each, in % of one core (200 % = both cores); the table
gives each node's median and the windows' totals.

Baseline, in the same run: a bare rclpy process that publishes JointState from a 500 Hz executor
timer (bench_driver's baseline publisher, alone on a domain of its own), the simplest way to
publish the one stream the suite cannot do without.

    ./run bench idle                                    # writes docs/performance.md
    .venv/bin/python -m bench.bench_idle                # prints only
"""
from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from bench.bench_pipeline import _cpu_shares
from bench.report import machine_line, table
from orthoglide_ros.core.paths import default_config_path
from orthoglide_ros.tools.process import ChildProcess
from orthoglide_ros.tools.suite import Suite, SuiteClient

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
from support.ros import DomainLease  # noqa: E402

ROUNDS = 5
WINDOW_S = 10.0
SETTLE_S = 3.0           # after homing, before the first window
GOAL_PERCENT = 40.0      # issue 16: the idle suite, recording, at most this much of one core


@contextmanager
def homed_suite(prefix: str, keep_client: bool) -> Iterator[tuple[Suite, SuiteClient | None]]:
    """The suite on a domain of its own, up, enabled and homed, recording; with this process's
    client (``keep_client``; else closed once homed: no outside subscriber). RuntimeError when
    a node died meanwhile."""
    lease = DomainLease()
    log_dir = Path(tempfile.mkdtemp(prefix=prefix))
    suite = Suite(log_dir=log_dir, config=default_config_path(), bag=log_dir / 'run.mcap',
                  env=lease.environment())
    try:
        suite.start()
        client: SuiteClient | None = SuiteClient(lease.domain_id)
        try:
            client.wait_for_nodes(suite.names(), 60.0, suite.dead)
            client.enable_and_home(120.0)
            if not keep_client:
                client.close()
                client = None
            yield suite, client
        finally:
            if client is not None:
                client.close()
        if suite.dead():
            raise RuntimeError(f'node died during the benchmark: {", ".join(suite.dead())}')
    finally:
        suite.stop()
        lease.release()


def cpu_rows(samples: list[dict[str, float]], floor: list[float]) -> list[tuple]:
    """Table rows: each process's median, min and max % of a core over ``samples``, their
    totals, and the baseline's ``floor``."""
    totals = [sum(sample.values()) for sample in samples]
    rows = [(name, statistics.median(s[name] for s in samples), min(s[name] for s in samples),
             max(s[name] for s in samples)) for name in samples[0]]
    rows.append(('all suite nodes', statistics.median(totals), min(totals), max(totals)))
    rows.append(('bare 500 Hz JointState timer publisher (baseline)', statistics.median(floor),
                 min(floor), max(floor)))
    return rows


def idle_suite(rounds: int, window_s: float) -> list[dict[str, float]]:
    """Per window, % of one core per node of the idle suite."""
    with homed_suite('bench_idle-', keep_client=False) as (suite, _):
        time.sleep(SETTLE_S)
        pids = {name: process.pid for name, process in suite.processes.items()}
        return [_cpu_shares(pids, window_s) for _ in range(rounds)]


def baseline(rounds: int, window_s: float) -> list[float]:
    """Per window, % of one core of the bare 500 Hz JointState publisher."""
    lease = DomainLease()
    log_dir = Path(tempfile.mkdtemp(prefix='bench_idle_baseline-'))
    process = ChildProcess('python', ['-m', 'bench.bench_driver', '--baseline-publisher'],
                           lease.environment(), log_dir / 'baseline.log', 'baseline')
    try:
        time.sleep(SETTLE_S)
        return [_cpu_shares({'baseline': process.pid}, window_s)['baseline'] for _ in range(rounds)]
    finally:
        process.stop(10.0)
        lease.release()


def main(rounds: int = ROUNDS, window_s: float = WINDOW_S) -> str:
    load = os.getloadavg()[0]
    windows = idle_suite(rounds, window_s)
    floor = baseline(rounds, window_s)
    totals = [sum(window.values()) for window in windows]
    cpu_table = table(['process', 'median % of a core', 'min', 'max'], cpu_rows(windows, floor))
    ratio = statistics.median(totals) / statistics.median(floor)
    summary = (f'Idle suite / baseline: {ratio:.2f}; the idle suite against the {GOAL_PERCENT:g} % '
               f'goal: {statistics.median(totals) / GOAL_PERCENT:.2f}. 1-min load average at the '
               f'start: {load:.2f}.')
    print(cpu_table, summary, sep='\n\n', flush=True)
    return '\n\n'.join([
        '## Idle suite CPU (bench/bench_idle.py)', machine_line(),
        f'The five nodes as processes (default config, recorder on), homed and resting, no outside '
        f'subscriber; {rounds} windows of {window_s:g} s, CPU per process from /proc (utime + '
        'stime) in % of one core. Baseline in the same run: a bare rclpy process publishing '
        'JointState from a 500 Hz executor timer, alone on its own domain.',
        cpu_table, summary])


if __name__ == '__main__':
    main()
