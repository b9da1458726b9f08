"""The whole suite as real processes, once per test module (homing takes ~11 s): the modules of
this folder share it through the ``running`` fixture and leave it in operation for their next
test."""
from __future__ import annotations

from typing import Iterator

import pytest

from support.running_suite import RunningSuite


@pytest.fixture(scope='module')
def running(request: pytest.FixtureRequest,
            tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningSuite]:
    suite = RunningSuite(tmp_path_factory.mktemp(request.module.__name__.rsplit('.', 1)[-1]))
    yield suite
    suite.close()
