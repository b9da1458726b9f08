"""process.set_realtime_priority / lower_priority act on every thread of the process.

set_realtime_priority puts the threads that exist before the call (DDS's) one above the caller.

Each case runs in a child interpreter with a few extra threads started first (as rclpy's DDS
threads are before a node applies its priority), so the test's own process is untouched.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

CHILD = '''
import json, os, sys, threading
from orthoglide_ros.tools.process import lower_priority, set_realtime_priority
stop = threading.Event()
threads = [threading.Thread(target=stop.wait) for _ in range(3)]
for thread in threads:
    thread.start()
try:
    {call}
    error = None
except PermissionError as exc:
    error = str(exc)
tids = [int(t) for t in os.listdir('/proc/self/task')]
print(json.dumps({{'error': error, 'caller': tids.index(threading.get_native_id()),
                  'policies': [os.sched_getscheduler(t) for t in tids],
                  'priorities': [os.sched_getparam(t).sched_priority for t in tids],
                  'nice': [os.getpriority(os.PRIO_PROCESS, t) for t in tids]}}))
stop.set()
'''


REPOSITORY = Path(__file__).resolve().parents[2]


def run_child(call: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPOSITORY))     # this clone's orthoglide_ros
    result = subprocess.run([sys.executable, '-c', CHILD.format(call=call)], capture_output=True,
                            text=True, timeout=60, check=True, env=env)
    return json.loads(result.stdout)


def test_realtime_priority_reaches_every_thread_or_is_refused() -> None:
    seen = run_child('set_realtime_priority(7)')
    if seen['error'] is not None:       # no privilege: refused as a whole, nothing changed
        assert os.geteuid() != 0, seen
        assert set(seen['policies']) == {os.SCHED_OTHER}
        return
    assert len(seen['policies']) >= 4
    assert set(seen['policies']) == {os.SCHED_FIFO}
    priorities = seen['priorities']
    assert priorities.pop(seen['caller']) == 7
    assert set(priorities) == {8}


def test_lower_priority_adds_to_every_thread() -> None:
    base = run_child('pass')['nice']
    seen = run_child('lower_priority(3)')
    assert seen['error'] is None
    assert len(seen['nice']) >= 4
    assert seen['nice'] == [min(19, value + 3) for value in base]


@pytest.mark.parametrize('increment', [0, -2])
def test_lower_priority_never_raises_it(increment: int) -> None:
    base = run_child('pass')['nice']
    assert run_child(f'lower_priority({increment})')['nice'] == base


def _threads_after_numpy(preamble: str, env: dict[str, str]) -> tuple[str, int]:
    code = (preamble + "\nimport os, numpy\nnumpy.ones((300, 300)) @ numpy.ones((300, 300))\n"
            "print(os.environ.get('OPENBLAS_NUM_THREADS'), len(os.listdir('/proc/self/task')))")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, env=env, check=True)
    setting, threads = done.stdout.split()
    return setting, int(threads)


def test_node_processes_run_numpy_on_one_blas_thread() -> None:
    """Importing the node package (every node executable does, before numpy) leaves OpenBLAS
    no worker thread: one would run above the node's SCHED_FIFO priority and spin after a
    threaded product. A value the user set is kept."""
    env = {k: v for k, v in os.environ.items() if k != 'OPENBLAS_NUM_THREADS'}
    single = _threads_after_numpy('', {**env, 'OPENBLAS_NUM_THREADS': '1'})[1]
    assert _threads_after_numpy('import orthoglide_ros.nodes', env) == ('1', single)
    assert _threads_after_numpy('import orthoglide_ros.nodes',
                                {**env, 'OPENBLAS_NUM_THREADS': '2'})[0] == '2'
