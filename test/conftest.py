"""Shared fixtures (an isolated DDS domain, a process launcher, the test's own ROS client) and the
test layers: every test is marked after its folder, ``unit`` (pure, no DDS), ``node`` (one node
as a process) or ``system`` (the whole suite), so ``./run test -m unit`` is the edit loop."""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest

from support.ros import DomainLease, Launcher, RosClient


LAYERS = ('unit', 'node', 'system')


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Marks each test with the layer its folder names (test/unit, test/node, test/system)."""
    for item in items:
        layer = Path(str(item.fspath)).parent.name
        if layer not in LAYERS:
            raise pytest.UsageError(f'{item.nodeid}: a test belongs in test/unit, test/node or test/system')
        item.add_marker(getattr(pytest.mark, layer))


@pytest.fixture
def ros_domain() -> Iterator[DomainLease]:
    """A ROS_DOMAIN_ID of this test's own, localhost-only discovery."""
    lease = DomainLease()
    yield lease
    lease.release()


@pytest.fixture
def launcher(ros_domain: DomainLease, tmp_path: Path) -> Iterator[Launcher]:
    """Starts node executables as processes; every one is stopped (or killed) at teardown."""
    launch = Launcher(ros_domain, tmp_path)
    yield launch
    launch.shutdown()


@pytest.fixture
def ros_client(ros_domain: DomainLease) -> Iterator[RosClient]:
    client = RosClient(ros_domain)
    yield client
    client.close()
