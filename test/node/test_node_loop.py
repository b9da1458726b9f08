"""SuiteNode's loops (nodes/common.NodeLoop): a node's fast periodic work runs in a thread of
its own, never at the same time as an executor callback, and an error in it ends the spin like
an error in a callback. In this process on the test's own domain and context (real rclpy)."""
from __future__ import annotations

import threading
import time
from typing import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Int32

from orthoglide_ros.core.errors import ConfigError
from orthoglide_ros.nodes.common import SuiteNode
from support.ros import DomainLease


@pytest.fixture
def context(ros_domain: DomainLease) -> Iterator[Context]:
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    yield context
    context.try_shutdown()


def spin_until(executor: SingleThreadedExecutor, done, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, 'timed out'
        executor.spin_once(timeout_sec=0.01)


def test_a_loop_and_the_callbacks_never_overlap(context: Context) -> None:
    node = SuiteNode('loop_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    inside = threading.Lock()
    overlaps, calls = [], {'loop': 0, 'timer': 0, 'message': 0}

    def work(what: str) -> None:
        if not inside.acquire(blocking=False):
            overlaps.append(what)
            return
        try:
            calls[what] += 1
            time.sleep(0.002)        # long enough for the other thread to try
        finally:
            inside.release()

    publisher = node.create_publisher(Int32, 'ticks', 10)
    node.create_subscription(Int32, 'ticks', lambda _: work('message'), 10)
    node.create_timer(0.003, lambda: (work('timer'), publisher.publish(Int32(data=1))))
    loop = node.create_loop(0.001, lambda: work('loop'), 'test')
    spin_until(executor, lambda: min(calls.values()) >= 50)
    loop.stop()
    node.destroy_node()
    assert overlaps == [], f'a loop ran during a callback: {overlaps[:5]}'


def test_an_error_in_a_loop_ends_the_spin(context: Context) -> None:
    node = SuiteNode('loop_error', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    calls = []

    def fail() -> None:
        calls.append(time.monotonic())
        if len(calls) == 3:
            raise ValueError('the third call fails')

    node.create_loop(0.005, fail, 'failing')
    with pytest.raises(ValueError, match='the third call fails'):
        spin_until(executor, lambda: False)
    time.sleep(0.05)
    assert len(calls) == 3, 'the loop went on after its error'
    node.destroy_node()


def test_a_period_change_applies_and_a_bad_one_is_refused(context: Context) -> None:
    node = SuiteNode('loop_period', context=context)
    calls = []
    loop = node.create_loop(0.5, lambda: calls.append(time.monotonic()), 'slow')
    with pytest.raises(ConfigError, match='positive'):
        loop.period = 0.0
    loop.period = 0.002
    deadline = time.monotonic() + 10.0
    while len(calls) < 20:       # 20 calls at 0.5 s would take 10 s
        assert time.monotonic() < deadline, f'{len(calls)} calls after the change to 2 ms'
        time.sleep(0.01)
    node.destroy_node()
    count = len(calls)
    time.sleep(0.05)
    assert len(calls) == count, 'the loop ran after the node was destroyed'
