"""Start node executables as real processes on an isolated DDS domain and talk to them.

- ``DomainLease``: a ROS_DOMAIN_ID no other test run on this machine holds (file locks), with
  localhost-only discovery, so concurrent test runs never see each other.
- ``NodeProcess``: one executable from this venv's bin/, its output captured to a file; stopping
  it sends SIGINT and waits; the fixture kills whatever is left at teardown.
- ``RosClient``: an rclpy node of the test's own, in its own context on the same domain, spun in
  a background thread, with helpers that wait on conditions (never bare sleeps).
"""
from __future__ import annotations

import fcntl
import os
import random
import signal
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, TypeVar

from rclpy.qos import QoSProfile

from orthoglide_ros.tools.process import ChildProcess
from orthoglide_ros.tools.suite import Inbox, RosSession

__all__ = ['DomainLease', 'Inbox', 'Launcher', 'NodeProcess', 'RosClient', 'wait_until']
T = TypeVar('T')


class DomainLease:
    """Holds a ROS domain id (1..200) for as long as the lease lives, via an flock'ed file."""

    def __init__(self) -> None:
        lock_dir = Path(tempfile.gettempdir())
        candidates = list(range(1, 201))
        random.shuffle(candidates)
        for domain_id in candidates:
            handle = open(lock_dir / f'orthoglide_ros-domain-{domain_id}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id = domain_id
            self._handle = handle
            return
        raise RuntimeError('no free ROS domain id')

    def environment(self) -> dict[str, str]:
        """Environment for child processes: this domain, localhost-only discovery."""
        env = dict(os.environ)
        env.update(ROS_DOMAIN_ID=str(self.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   PYTHONUNBUFFERED='1', RMW_IMPLEMENTATION='rmw_fastrtps_cpp')
        env.pop('ROS_STATIC_PEERS', None)
        return env

    def release(self) -> None:
        self._handle.close()


class NodeProcess(ChildProcess):
    """A node executable running as its own process, its output in ``log_dir/<name>.log``."""

    def __init__(self, executable: str, arguments: list[str], env: dict[str, str], log_dir: Path,
                 name: str | None = None) -> None:
        super().__init__(executable, arguments, env, log_dir / f'{name or executable}.log', name)

    def terminate(self, timeout: float = 15.0) -> int:
        """SIGTERM, wait; returns the exit code."""
        return self.stop(timeout, signal.SIGTERM)


class Launcher:
    """Starts node processes on one domain and guarantees none outlives the test."""

    def __init__(self, lease: DomainLease, log_dir: Path) -> None:
        self.lease = lease
        self.log_dir = log_dir
        self.processes: list[NodeProcess] = []

    def start(self, executable: str, *arguments: str, name: str | None = None,
              ros_args: list[str] | None = None) -> NodeProcess:
        """Start ``executable``; ``ros_args`` go after --ros-args (e.g. ['-p', 'x:=1'])."""
        argv = list(arguments) + (['--ros-args', *ros_args] if ros_args else [])
        process = NodeProcess(executable, argv, self.lease.environment(), self.log_dir, name)
        self.processes.append(process)
        return process

    def shutdown(self) -> None:
        for process in self.processes:
            process.stop(timeout=10.0)
            process.kill()


def wait_until(predicate: Callable[[], T], timeout: float, what: str, period: float = 0.01) -> T:
    """Poll ``predicate`` until it returns something truthy; fail the test after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(period)


class RosClient(RosSession):
    """The test's own rclpy node on the lease's domain, spun in a background thread."""

    def __init__(self, lease: DomainLease, name: str = 'test_client') -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        super().__init__(name, lease.domain_id)

    def publisher(self, msg_type: type, topic: str, qos: QoSProfile | int = 10):
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 20.0) -> None:
        wait_until(lambda: publisher.get_subscription_count() >= count, timeout,
                   f'{count} subscriber(s) on {publisher.topic_name}')

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 20.0) -> None:
        wait_until(lambda: self.node.count_publishers(topic) >= count, timeout,
                   f'{count} publisher(s) on {topic}')
