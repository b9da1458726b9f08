"""How a node process ends on Ctrl-C or SIGTERM (nodes/common.init_stopping_on_signals): the
signal shuts the context down and raises nothing in the main thread, wherever it is.

A KeyboardInterrupt raised mid-bytecode can land inside rclpy's Future.__init__ and leave a
half-built Task that prints a traceback at exit; so the test sends the signal while the main
thread builds Futures in a tight loop and requires that no exception reaches it. Each case runs
in a process of its own (real rclpy, the test's own domain)."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

from support.ros import DomainLease

_PROBE = textwrap.dedent('''
    import os, signal, sys, threading, time
    from rclpy.task import Future
    from orthoglide_ros.nodes.common import init_stopping_on_signals

    context = init_stopping_on_signals([])
    threading.Timer(0.2, os.kill, (os.getpid(), getattr(signal, sys.argv[1]))).start()
    deadline = time.monotonic() + 10.0
    built = 0
    try:
        while context.ok() and time.monotonic() < deadline:
            Future()
            built += 1
    except BaseException as error:
        print(f'raised {type(error).__name__} after {built} futures', flush=True)
        sys.exit(1)
    print('shut down' if not context.ok() else 'still up', flush=True)
''')


@pytest.mark.parametrize('signame', ['SIGINT', 'SIGTERM'])
def test_a_signal_shuts_the_context_down_and_raises_nothing(signame: str,
                                                            ros_domain: DomainLease) -> None:
    assert hasattr(signal, signame)
    done = subprocess.run([sys.executable, '-c', _PROBE, signame], capture_output=True,
                          text=True, timeout=60, env=ros_domain.environment())
    assert (done.returncode, done.stdout.strip()) == (0, 'shut down'), done.stdout + done.stderr
    assert 'Traceback' not in done.stderr, done.stderr
