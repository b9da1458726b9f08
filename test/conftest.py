"""Shared fixtures: an isolated DDS domain, a process launcher and the test's own ROS client."""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest

from support.ros import DomainLease, Launcher, RosClient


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
