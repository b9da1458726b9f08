"""``orthoglide bringup`` starts the suite as separate processes and shuts it down cleanly; the
launch file for a full ROS 2 install starts the same node set."""
from __future__ import annotations

import ast
import re
import signal
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from orthoglide_ros.core.paths import share_directory
from orthoglide_ros.nodes import SUITE
from support.ros import wait_until

REPOSITORY = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_bringup_comes_up_homed_and_stops_cleanly(launcher, tmp_path: Path, signum: int) -> None:
    bag, logs = tmp_path / 'run.mcap', tmp_path / 'logs'
    bringup = launcher.start('orthoglide', 'bringup', '--bag', str(bag), '--log-dir', str(logs),
                             name='bringup')
    wait_until(lambda: 'ready; Ctrl-C to stop' in bringup.output() or not bringup.alive(), 120.0,
               'bringup to report ready')
    assert bringup.alive(), bringup.output()
    assert 'driver homed, in operation' in bringup.output()
    assert bringup.stop(timeout=60.0, signum=signum) == 0, bringup.output()
    stopped = re.search(r'stopped: (.*)', bringup.output()).group(1)
    assert stopped.count('exit 0') == len(SUITE), stopped
    for log in logs.glob('*.log'):
        assert 'Traceback' not in log.read_text(), log
    with AnyReader([bag]) as reader:                         # finalised, readable by rosbags
        topics = {connection.topic for connection in reader.connections}
        decoded = sum(1 for connection, _, data in reader.messages()
                      if reader.deserialize(data, connection.msgtype) is not None)
    assert {'/joint_states', '/driver_status', '/trajectory_status'} <= topics
    assert decoded > 100


def test_bringup_refuses_a_bad_configuration_before_starting_anything(launcher, tmp_path: Path) -> None:
    config = tmp_path / 'bad.yaml'
    config.write_text('/**:\n  ros__parameters:\n    machine:\n      leg_length: -1.0\n')
    bringup = launcher.start('orthoglide', 'bringup', '--config', str(config), name='bad_bringup')
    wait_until(lambda: not bringup.alive(), 30.0, 'bringup to exit')
    assert bringup.process.returncode == 2
    assert 'machine.leg_length' in bringup.output() and 'Traceback' not in bringup.output()


def test_the_launch_file_starts_the_suite_node_set() -> None:
    """Parsed, not run (launch_ros is not installable here): it starts one Node per entry of
    SUITE, the list `orthoglide bringup` starts, and every executable is an entry point."""
    source = (REPOSITORY / 'launch' / 'orthoglide.launch.py').read_text()
    tree = ast.parse(source)
    imported = [alias.name for node in tree.body if isinstance(node, ast.ImportFrom)
                and node.module == 'orthoglide_ros.nodes' for alias in node.names]
    assert imported == ['SUITE']
    loops = [node for node in ast.walk(tree) if isinstance(node, ast.comprehension)]
    assert [ast.unparse(loop.iter) for loop in loops] == ['SUITE']
    assert ast.unparse(loops[0].target) == '(executable, name)'
    entry_points = (REPOSITORY / 'setup.py').read_text()
    for executable, _ in SUITE:
        assert f"'{executable} = orthoglide_ros.nodes." in entry_points
    assert (share_directory() / 'launch' / 'orthoglide.launch.py').is_file() or \
        (REPOSITORY / 'launch' / 'orthoglide.launch.py').is_file()
