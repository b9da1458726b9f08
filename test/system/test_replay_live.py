"""The README's replay example, run as written against a live suite (issue 13, item 7).

The suite (the processes ``orthoglide bringup`` starts) records a part program's load, as the
demo's bag holds it, and a Path a client sent; stopping the recorder closes that bag, which
becomes ``bags/demo.mcap`` in a scratch directory. Once its stamps are older than
``trajectory.stamp_tolerance`` (what a demo bag of yesterday is), the README's command line
replays the program into the same suite, where it runs; the path replays too: the machine must
follow it again (joint_states) and the trajectory node must refuse nothing.
"""
from __future__ import annotations

import shlex
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from orthoglide_ros.tools.process import BIN_DIR
from support.running_suite import FRAME, SETTINGS, TIMEOUT, RunningSuite

README = Path(__file__).resolve().parents[2] / 'README.md'
PATH = np.array([[0.02, 0.0, 0.0], [0.02, 0.02, 0.0], [0.0, 0.02, 0.01]])   # m, from the origin
PROGRAM = 'G21 G90\nG1 X-10 Y5 F6000\nG1 Z-10\nM2\n'     # mm, from the origin (G54 there)
PROGRAM_END = np.array([-0.01, 0.005, -0.01])                 # m
PATH_REPLAY = ['replay', 'bags/demo.mcap', '--topics', 'path', '--rate', '1']
TOLERANCE = 5e-4    # m, the tool at the path's end (SuiteClient.run_path's default)


def readme_replay_command() -> list[str]:
    """The ``orthoglide replay`` line of the README's code block, split as a shell would."""
    lines = [line for line in README.read_text().splitlines()
             if line.startswith('.venv/bin/orthoglide replay ')]
    assert len(lines) == 1, lines
    return shlex.split(lines[0].split('#', 1)[0])


@pytest.fixture(scope='module')
def demo_directory(running: RunningSuite, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory holding bags/demo.mcap: a program loaded and a Path the suite ran, recorded,
    now stale."""
    running.move_to(np.zeros(3))
    recorded_at = time.time()
    assert running.client.load_program('replayed.ngc', PROGRAM, TIMEOUT)['state'] == 'loaded'
    running.client.run_path(PATH, FRAME, TIMEOUT)
    assert running.suite.processes['recorder'].stop() == 0     # the bag closed
    directory = tmp_path_factory.mktemp('demo')
    (directory / 'bags').mkdir()
    shutil.copy(running.bag, directory / 'bags' / 'demo.mcap')
    # A bag of yesterday: wait until the recorded stamp is beyond the trajectory node's tolerance.
    stale = 2.0 * SETTINGS.trajectory.stamp_tolerance
    time.sleep(max(0.0, recorded_at + stale - time.time()))
    return directory


def replay(running: RunningSuite, directory: Path, arguments: list[str]) -> str:
    """Run ``orthoglide ARGUMENTS`` in ``directory`` on the suite's domain; its stderr."""
    result = subprocess.run([str(BIN_DIR / 'orthoglide'), *arguments], cwd=directory,
                            env=running.lease.environment(), capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stderr


def test_readme_replay_example_loads_the_demo_program(running: RunningSuite,
                                                     demo_directory: Path) -> None:
    command = readme_replay_command()
    assert command[1:] == ['replay', 'bags/demo.mcap', '--topics', 'program']
    running.move_to(np.zeros(3))
    running.client.program_status.clear()
    replay(running, demo_directory, command[1:])
    def loaded(messages: list) -> bool:
        values = [{kv.key: kv.value for kv in status.values} for status in messages]
        return any(v.get('state') == 'loaded' and v.get('loaded') == 'replayed.ngc' for v in values)
    running.client.program_status.wait_for(loaded, TIMEOUT, 'the replayed program loaded')
    final = running.client.run_program(0, TIMEOUT, lambda values: None)
    assert final['state'] == 'done', final
    running.wait_arrived(PROGRAM_END, TIMEOUT, TOLERANCE)


def test_a_recorded_path_replays_into_the_live_suite(running: RunningSuite,
                                                    demo_directory: Path) -> None:
    running.move_to(np.zeros(3))
    before = running.actuators()
    assert 'header stamps moved onto the live clock' in replay(running, demo_directory, PATH_REPLAY)
    running.wait_arrived(PATH[-1], TIMEOUT, TOLERANCE)
    assert np.linalg.norm(running.actuators() - before) > 0.01     # m: the machine moved
    trajectory_log = running.logs()['trajectory.log']
    assert 'refused' not in trajectory_log, trajectory_log


def test_keep_stamps_replays_the_recorded_stamps_which_are_refused(running: RunningSuite,
                                                                   demo_directory: Path) -> None:
    """--keep-stamps (as ros2 bag play): the stale path is refused and nothing moves."""
    running.move_to(np.zeros(3))
    before = running.wait_at_rest()      # settled: the servo's last ~20 um after arriving
    stderr = replay(running, demo_directory, PATH_REPLAY + ['--keep-stamps'])
    assert 'header stamps moved' not in stderr
    refused = running.wait_status('trajectory', lambda v: v['reason'].startswith('path: stamp is'),
                                  'the stale path refused')
    assert 'off the clock' in refused['reason']
    running.wait_at_rest()
    assert np.linalg.norm(running.actuators() - before) < 1e-5     # m: a few encoder counts
