"""Two hosts: the driver in one network namespace, the rest of the suite and the job client in
another, DDS over UDP across a veth pair the test creates (test/support/netns.py; needs root).

A module of its own so that no other suite runs on the machine meanwhile (the fault campaign's
suite is module-scoped): two suites on two cores made chunks late.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from orthoglide_ros.tools.process import BIN_DIR
from support.netns import TwoHosts

TWO_HOST_JOB = Path(__file__).resolve().parents[1] / 'support' / 'two_host_job.py'


@pytest.mark.skipif(os.geteuid() != 0, reason='network namespaces need root')
def test_two_hosts_demo_job_with_the_driver_across_udp(tmp_path: Path) -> None:
    """The driver in one network namespace, the rest of the suite and the job client in the
    other, DDS over UDP across a veth pair: the demo job arrives, every node exits 0, and the
    checker passes on the bag."""
    bag = tmp_path / 'two_hosts.mcap'
    with TwoHosts() as hosts:
        profile_a = hosts.dds_profile(hosts.host_a, tmp_path / 'host_a.xml')
        profile_b = hosts.dds_profile(hosts.host_b, tmp_path / 'host_b.xml')
        job = subprocess.run(
            hosts.command(hosts.host_a, [sys.executable, str(TWO_HOST_JOB), hosts.host_b, str(bag),
                                         str(tmp_path / 'logs'), str(profile_a), str(profile_b)]),
            capture_output=True, text=True, timeout=400)
    logs = {path.name: path.read_text() for path in (tmp_path / 'logs').glob('*.log')}
    assert job.returncode == 0, job.stdout + job.stderr[-3000:] + logs.get('driver.log', '')[-2000:]
    assert job.stdout.count('arrived') == 5, job.stdout
    for name, text in logs.items():
        assert 'Traceback' not in text, f'{name}:\n{text[-3000:]}'
    checked = subprocess.run([str(BIN_DIR / 'orthoglide'), 'check', str(bag)],
                             capture_output=True, text=True, timeout=300)
    assert checked.returncode == 0, checked.stdout + checked.stderr
