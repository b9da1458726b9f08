"""Helpers of the node tests: status key/values and waits on them, and priming a node's input -> output path."""
from __future__ import annotations

import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticStatus

from orthoglide_ros.core.errors import SuiteError
from support.ros import Inbox


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """The key/values of a DiagnosticStatus as a dict."""
    return {item.key: item.value for item in status.values}


def newest_status_where(predicate: Callable[[dict[str, str]], bool]
                        ) -> Callable[[list[DiagnosticStatus]], dict[str, str] | None]:
    """For Inbox.wait_for: the key/values of the newest status kept that satisfies
    ``predicate``, or None."""
    def check(messages: list[DiagnosticStatus]) -> dict[str, str] | None:
        for message in reversed(messages):
            found = status_values(message)
            if predicate(found):
                return found
        return None
    return check


def prime(publish: Callable[[], Any], inbox: Inbox, timeout: float = 30.0) -> None:
    """Publish (again every second) until ``inbox`` receives something: both ends of the path
    through the node under test have discovered each other, so no later message is lost."""
    deadline = time.monotonic() + timeout
    while not inbox.messages:
        if time.monotonic() > deadline:
            raise AssertionError(f'no output after {timeout} s of priming')
        publish()
        try:
            inbox.wait_for(bool, 1.0, 'the priming message to come through')
        except SuiteError:      # not through yet: publish again
            continue
