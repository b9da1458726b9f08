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
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

BIN_DIR = Path(sys.executable).parent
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


class NodeProcess:
    """A node executable running as its own process."""

    def __init__(self, executable: str, arguments: list[str], env: dict[str, str], log_dir: Path,
                 name: str | None = None) -> None:
        self.name = name or executable
        self.log_path = log_dir / f'{self.name}.log'
        self._log = open(self.log_path, 'wb')
        self.process = subprocess.Popen([str(BIN_DIR / executable), *arguments], env=env,
                                        stdout=self._log, stderr=subprocess.STDOUT,
                                        start_new_session=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.poll() is None

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT, wait for a clean exit; returns the exit code (kills after ``timeout``)."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        self._log.close()
        return self.process.returncode

    def terminate(self, timeout: float = 15.0) -> int:
        """SIGTERM, wait; returns the exit code."""
        if self.alive():
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        return self.process.returncode

    def kill(self) -> None:
        """SIGKILL the process group (the way an upstream node dies in the fault tests)."""
        if self.alive():
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(10)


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


class Inbox:
    """Messages received on one subscription, thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._messages: list[Any] = []

    def append(self, message: Any) -> None:
        with self._lock:
            self._messages.append(message)

    @property
    def messages(self) -> list[Any]:
        with self._lock:
            return list(self._messages)

    def clear(self) -> None:
        with self._lock:
            self._messages.clear()

    def wait_for(self, predicate: Callable[[list[Any]], T], timeout: float, what: str) -> T:
        return wait_until(lambda: predicate(self.messages), timeout, what)

    def latest(self, timeout: float = 10.0, what: str = 'a message') -> Any:
        return self.wait_for(lambda ms: ms[-1] if ms else None, timeout, what)


class RosClient:
    """The test's own rclpy node on the lease's domain, spun in a background thread."""

    def __init__(self, lease: DomainLease, name: str = 'test_client') -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = Context()
        rclpy.init(context=self.context, domain_id=lease.domain_id)
        self.node = Node(name, context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us at teardown
                if self.context.ok():
                    raise

    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile | int = 100,
                  raw: bool = False) -> Inbox:
        inbox = Inbox()
        self.node.create_subscription(msg_type, topic, inbox.append, qos, raw=raw)
        return inbox

    def publisher(self, msg_type: type, topic: str, qos: QoSProfile | int = 10):
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 20.0) -> None:
        wait_until(lambda: publisher.get_subscription_count() >= count, timeout,
                   f'{count} subscriber(s) on {publisher.topic_name}')

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 20.0) -> None:
        wait_until(lambda: self.node.count_publishers(topic) >= count, timeout,
                   f'{count} publisher(s) on {topic}')

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 20.0) -> Any:
        """Call a service once it is available; returns the response."""
        client = self.node.create_client(srv_type, name)
        try:
            wait_until(client.service_is_ready, timeout, f'service {name}')
            future = client.call_async(request)
            wait_until(future.done, timeout, f'response of {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.context.try_shutdown()
        self._thread.join(5.0)
        self._executor.shutdown()
        self.node.destroy_node()
