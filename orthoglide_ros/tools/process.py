"""Child processes of node executables: started in their own session, stopped like ``ros2 launch``;
and the CPU priority of this process.

Used by ``orthoglide bringup`` / ``orthoglide demo`` and by the test fixture: SIGINT asks a node
to shut down cleanly (its ``main`` returns 0), SIGKILL of the process group is the last resort.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Mapping, Sequence

BIN_DIR = Path(sys.executable).parent


class ChildProcess:
    """One executable from this environment's bin/ running as its own process (and session)."""

    def __init__(self, executable: str, arguments: Sequence[str], env: Mapping[str, str],
                 log_path: Path | None = None, name: str | None = None,
                 prefix: Sequence[str] = ()) -> None:
        """``prefix`` runs the executable through another command (e.g. ``ip netns exec NS``)
        that must exec it, so that the process group stays the node's."""
        self.name = name or executable
        self.log_path = log_path
        self._log: IO[bytes] | None = open(log_path, 'wb') if log_path is not None else None
        self.process = subprocess.Popen(
            [*prefix, str(BIN_DIR / executable), *arguments], env=dict(env),
            stdout=self._log if self._log else subprocess.DEVNULL, stderr=subprocess.STDOUT,
            start_new_session=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def returncode(self) -> int | None:
        return self.process.poll()

    def alive(self) -> bool:
        return self.process.poll() is None

    def output(self) -> str:
        """What the process printed so far (empty without a log file)."""
        if self.log_path is None:
            return ''
        if self._log is not None:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def send_signal(self, signum: int) -> None:
        if self.alive():
            self.process.send_signal(signum)

    def wait(self, timeout: float) -> int | None:
        """Wait up to ``timeout`` s; the exit code, or None if it is still running."""
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 15.0, signum: int = signal.SIGINT) -> int:
        """Ask for a clean exit (SIGINT by default), kill after ``timeout`` s; the exit code."""
        self.send_signal(signum)
        if self.wait(timeout) is None:
            self.kill()
        self.close_log()
        return self.process.returncode

    def kill(self) -> None:
        """SIGKILL the whole process group."""
        if self.alive():
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(10)

    def close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None


def lower_priority(increment: int) -> None:
    """Add ``increment`` to the nice value of every thread of this process (Linux).

    Linux keeps a nice value per thread, and threads inherit it only when they are created:
    ``os.nice`` after rclpy has started its DDS threads would leave those at the old priority.
    """
    if increment <= 0:
        return
    for thread in os.listdir('/proc/self/task'):
        tid = int(thread)
        try:
            os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + increment)
        except ProcessLookupError:
            pass    # a thread that has just ended


def set_realtime_priority(priority: int) -> None:
    """Run every thread of this process under SCHED_FIFO (Linux): the calling thread (and the
    threads it starts later) at ``priority`` (1-98), the threads that exist already (rclpy's
    DDS threads, started with the context and the node) one above it.

    The DDS threads only receive, queue and wake; one above, they take a message as it comes,
    however long the node's own Python thread computes (two threads of equal SCHED_FIFO
    priority on one core wait for each other).

    Raises PermissionError without the privilege (root, CAP_SYS_NICE or an rtprio limit).
    The kernel's real-time throttling (95 % of each second by default) still leaves the CPU to
    the rest of the machine should a node ever spin.
    """
    caller = threading.get_native_id()
    for thread in os.listdir('/proc/self/task'):
        tid = int(thread)
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO,
                                  os.sched_param(priority if tid == caller else priority + 1))
        except ProcessLookupError:
            pass    # a thread that has just ended
