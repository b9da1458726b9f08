"""Record run A through the live pipeline, replay its setpoints into a fresh pipeline while
recording run B, and compare the actuator trajectories of A and B (issue 6)."""
from __future__ import annotations

from pathlib import Path

from orthoglide_ros.bag import BagReader
from orthoglide_ros.analysis.checker import check_run
from orthoglide_ros.analysis.run_data import load_run
from support.reference_run import (compare_actuator_trajectories, record_reference_run,
                                   replay_into_fresh_pipeline)
from support.ros import DomainLease, Launcher, RosClient


def test_replayed_setpoints_reproduce_the_actuator_trajectories(launcher, ros_client,
                                                                 tmp_path: Path) -> None:
    bag_a = record_reference_run(launcher, ros_client, tmp_path / 'a.mcap')
    launcher.shutdown()     # run A's nodes would share the two cores with run B's
    # A fresh pipeline: another domain, new processes, nothing shared with run A.
    lease = DomainLease()
    fresh = Launcher(lease, tmp_path / 'b_logs')
    (tmp_path / 'b_logs').mkdir()
    client = RosClient(lease, 'replay_test')
    try:
        bag_b = replay_into_fresh_pipeline(fresh, client, bag_a, tmp_path / 'b.mcap')
    finally:
        client.close()
        fresh.shutdown()
        lease.release()
    with BagReader(bag_b) as reader:
        report = check_run(load_run(reader))
    assert report.passed, report.table()
    # Each motion starts from rest at the previous target, so B repeats A to rounding error.
    assert compare_actuator_trajectories(bag_a, bag_b) < 1e-9
