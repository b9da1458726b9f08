"""How a node process ends on Ctrl-C or SIGTERM (nodes/common.stop_on_signals, as run() spins):
the signal asks the spin loop to stop and raises nothing in the main thread, wherever it is.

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
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future
    from orthoglide_ros.nodes.common import SuiteNode, stop_on_signals

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor()
    stopping = stop_on_signals(executor)
    node = SuiteNode('signal_probe')
    ticks = []
    node.create_timer(0.001, lambda: ticks.append(Future()))
    executor.add_node(node)
    signal_at = time.monotonic() + 0.3
    threading.Timer(0.3, os.kill, (os.getpid(), getattr(signal, sys.argv[1]))).start()
    deadline = time.monotonic() + 10.0
    built = 0
    try:
        # Futures built in a tight loop (where a KeyboardInterrupt used to land), then the
        # spin loop of nodes.common.run until the signal asks it to stop.
        while time.monotonic() < signal_at - 0.1:
            Future()
            built += 1
        while not stopping.is_set() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=1.0)
            Future()
    except BaseException as error:
        print(f'raised {type(error).__name__} after {built} futures', flush=True)
        sys.exit(1)
    node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown()
    print('stopped' if stopping.is_set() and len(ticks) > 10 else 'still running', flush=True)
''')


@pytest.mark.parametrize('signame', ['SIGINT', 'SIGTERM'])
def test_a_signal_stops_the_spin_and_raises_nothing(signame: str, ros_domain: DomainLease) -> None:
    assert hasattr(signal, signame)
    done = subprocess.run([sys.executable, '-c', _PROBE, signame], capture_output=True,
                          text=True, timeout=60, env=ros_domain.environment())
    assert (done.returncode, done.stdout.strip()) == (0, 'stopped'), done.stdout + done.stderr
    assert 'Traceback' not in done.stderr, done.stderr
