"""Re-record bags/reference_run.mcap, the small bag of a real run that the tests check.

    .venv/bin/python test/support/make_reference_bag.py

Runs the live pipeline (driver, guard, kinematics, trajectory, recorder) on an isolated DDS
domain, moves through reference_run.TARGETS, and keeps the bag only if the checker passes.
"""
from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from support.reference_run import record_reference_run  # noqa: E402
from support.ros import DomainLease, Launcher, RosClient  # noqa: E402

DESTINATION = Path(__file__).resolve().parent.parent.parent / 'bags' / 'reference_run.mcap'


def main() -> int:
    lease = DomainLease()
    work = Path(tempfile.mkdtemp(prefix='orthoglide_reference_'))
    launcher = Launcher(lease, work)
    client = RosClient(lease, 'reference_recorder')
    try:
        bag = record_reference_run(launcher, client, work / 'reference_run.mcap')
    finally:
        client.close()
        launcher.shutdown()
        lease.release()
    shutil.copy(bag, DESTINATION)
    print(f'{DESTINATION} ({DESTINATION.stat().st_size / 1e3:.0f} kB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
