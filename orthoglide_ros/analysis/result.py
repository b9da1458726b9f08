"""One check's verdict: what the run checker and the program checks both return."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class CheckResult:
    """One verdict. ``passed`` is None when the bag has no data for the check."""

    name: str
    passed: bool | None
    detail: str
    value: float | None = None
    limit: float | None = None
    unit: str = ''
    when: float | None = None
    violations: int = 0

    @property
    def status(self) -> str:
        return {True: 'pass', False: 'FAIL', None: 'n/a'}[self.passed]
