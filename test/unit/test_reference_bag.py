"""bags/reference_run.mcap, a real run of the pipeline (test/support/make_reference_bag.py):
read by an independent reader, and the checker passes on it from the bag alone."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader

from orthoglide_ros.bag import BagReader
from orthoglide_ros.analysis.checker import motion_segments
from orthoglide_ros.analysis.run_data import load_run
from support.reference_run import TARGETS

BAG = Path(__file__).resolve().parents[2] / 'bags' / 'reference_run.mcap'


def test_the_reference_bag_is_small_and_every_message_decodes_with_rosbags() -> None:
    assert BAG.stat().st_size < 2_000_000
    with AnyReader([BAG]) as reader:
        count = sum(1 for connection, _, data in reader.messages()
                    if reader.deserialize(data, connection.msgtype) is not None)
        assert count == reader.message_count > 1000


def test_the_checker_passes_on_the_reference_bag() -> None:
    completed = subprocess.run([str(Path(sys.executable).parent / 'orthoglide'), 'check', str(BAG),
                                '--json'], capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr
    report = json.loads(completed.stdout)
    assert report['passed'] and report['machine_source'].startswith('the bag')


def test_the_reference_run_holds_one_motion_per_target() -> None:
    with BagReader(BAG) as reader:
        run = load_run(reader)
    stream = run.streams['joint_command']
    assert len(motion_segments(stream, run.settings.check.rest_speed)) == len(TARGETS)
    assert len(run.setpoints) == len(TARGETS)
