"""Part programs through the whole suite as real processes (recorder, driver, guard,
kinematics, trajectory), driven as `orthoglide program run` does (SuiteClient).

One suite for the module: a refused program moves nothing; a program with a dwell and an M0
runs with a feed hold and an M0 resume; the measured run takes the check's cycle-time
estimate within 5 %; single block and abort mid-program; the bag then checks clean against
the programs (`orthoglide check BAG`).
"""
from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from orthoglide_ros.core.kinematics import forward_kinematics
from orthoglide_ros.tools.process import BIN_DIR
from support.running_suite import (
    L, NODES, TIMEOUT, RunningSuite, driver_positions, is_driver_state, stamp_s,
)
from support.ros import wait_until

MOTION = 1e-6          # m: the tool has left a point / reached it
# m: the tool has left its rest position / settled at it, in the timed run. The encoder counts
# 1 um steps per actuator: through the kinematics a resting tool reads up to ~1 um off the
# programmed point and can flip between two neighbouring readings, which a 1 um band from the
# programmed end counted as motion (seconds after the end, and only sometimes).
AT_REST = 2e-6
# The timed run's own joint_states record: deep enough (20 s at 500 Hz) that none is lost while
# this process is busy (the suite-wide subscription keeps 50 and lost up to 0.8 s at a time on
# the loaded 2-core machine, which moves the first motion and the end by as much).
RECORD_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=10000)
RECORD_GAP = 0.01      # s: the longest gap accepted next to the first and the last motion

PROGRAM = """%
(system test: arcs, modal lines, a dwell, M0)
G21 G17 G90 G94 G54
G0 X-20 Y-20 Z5
G1 Z-5 F1200
X20 F3000
G3 X20 Y20 I0 J20
G4 P0.5
M0
G1 X-20 Y20
Y-20
G0 Z5
M2
%
"""


def newest(running: RunningSuite) -> dict[str, str]:
    status = running.client.program_status.newest()
    return {} if status is None else {kv.key: kv.value for kv in status.values}


def wait_program(running: RunningSuite, what: str, **expected: str) -> dict[str, str]:
    """The first program_status received since the last clear with ``expected`` values."""
    def match(messages: list) -> dict[str, str] | None:
        for message in messages:
            values = {kv.key: kv.value for kv in message.values}
            if all(values.get(key) == value for key, value in expected.items()):
                return values
        return None
    return running.client.program_status.wait_for(match, TIMEOUT, what)


def newest_stamp(raw: list[bytes]) -> float:
    """The stamp (s) of the newest driver joint_states among ``raw`` messages (-inf: none)."""
    for data in reversed(raw[-20:]):
        message = deserialize_message(data, JointState)
        if is_driver_state(message):
            return stamp_s(message.header.stamp)
    return -np.inf


def no_job(running: RunningSuite) -> None:
    """No job left active by a test before (so that each test stands on its own)."""
    if newest(running).get('state') in ('running', 'held', 'stopped'):
        running.client.program_call('program/abort')
        running.wait_at_rest()


def call(running: RunningSuite, service: str) -> None:
    answer = running.client.program_call(service)
    assert answer.success, f'{service}: {answer.message}'


def single_block(running: RunningSuite, on: bool) -> None:
    answer = running.client.call(SetBool, 'trajectory/program/single_block', SetBool.Request(data=on))
    assert answer.success


def test_a_refused_program_moves_nothing_and_names_the_line(running: RunningSuite) -> None:
    before = running.wait_at_rest()
    count = len(running.joint_states.messages)
    status = running.client.load_program('far.ngc', 'G21 G90\nG0 X0 Y0 Z0\nG1 X400 F600\nM2\n',
                                         TIMEOUT)
    assert status['state'] == 'refused' and status['reason'].startswith('far.ngc:3: '), status
    answer = running.client.program_call('program/start')
    assert not answer.success and 'no program loaded' in answer.message
    wait_until(lambda: len(running.joint_states.messages) > count + 500, TIMEOUT, 'joint_states')
    assert np.array_equal(running.actuators(), before), 'the machine moved'


def test_a_program_with_a_hold_a_dwell_and_an_m0(running: RunningSuite) -> None:
    no_job(running)
    loaded = running.client.load_program('system.ngc', PROGRAM, TIMEOUT)
    assert loaded['state'] == 'loaded', loaded
    running.client.program_status.clear()
    call(running, 'program/start')
    wait_program(running, 'running on the arc', state='running', line='7')
    call(running, 'hold')
    wait_program(running, 'held', state='held')
    held = forward_kinematics(running.wait_at_rest(), L)
    assert held[2] == pytest.approx(-0.005, abs=2e-4) and held[0] > 0.019   # on the arc
    call(running, 'resume')
    stopped = wait_program(running, 'the M0', state='stopped', reason='M0')
    assert stopped['line'] == '9'
    at_m0 = forward_kinematics(running.wait_at_rest(), L)
    assert np.allclose(at_m0, [0.02, 0.02, -0.005], atol=2e-4)
    time.sleep(1.0)
    assert np.allclose(forward_kinematics(running.actuators(), L), at_m0, atol=1e-5)
    call(running, 'resume')
    done = wait_program(running, 'done', state='done')
    assert done['line'] == '13' and done['progress'] == '1.0000'
    end = forward_kinematics(running.wait_at_rest(), L)
    assert np.allclose(end, [-0.02, -0.02, 0.005], atol=2e-4)


def test_the_run_takes_the_estimated_cycle_time(running: RunningSuite) -> None:
    """Measured (joint_states) from the first motion to rest at the end, against the check.

    Both ends are taken against where the tool was measured at rest (before the start, after
    the end), not against the programmed point: the reference follows the check's plan sample
    for sample, runs chained without a gap; what is left is the servo settling."""
    no_job(running)
    text = PROGRAM.replace('M0\n', '').replace('G4 P0.5\n', '')
    record = running.client.subscribe(JointState, 'joint_states', RECORD_QOS, raw=True, keep=20000,
                                      polled=True)
    wait_until(lambda: len(record.messages) > 50, TIMEOUT, 'the timed run\'s joint_states record')
    start = forward_kinematics(running.wait_at_rest(), L)
    loaded = running.client.load_program('timed.ngc', text, TIMEOUT)
    estimate = float(loaded['estimate'])
    record.clear()
    running.client.program_status.clear()
    call(running, 'program/start')
    wait_program(running, 'done', state='done')
    running.wait_at_rest()
    # The record and the joint_states the rest is judged on are drained by separate polls:
    # the record may not yet hold the sample the rest was seen on.
    caught_up = stamp_s(running.measured(1)[-1].header.stamp)
    wait_until(lambda: newest_stamp(record.messages) >= caught_up, TIMEOUT,
               'the timed run\'s record to catch up with the rest')
    messages = [m for m in (deserialize_message(data, JointState) for data in record.messages)
                if is_driver_state(m)]
    tool = forward_kinematics(np.array([driver_positions(m) for m in messages]), L)
    times = np.array([stamp_s(m.header.stamp) for m in messages])
    rest = tool[-1]
    assert np.allclose(rest, [-0.02, -0.02, 0.005], atol=2e-4), rest
    moved = np.flatnonzero(np.linalg.norm(tool - start, axis=1) > AT_REST)
    away = np.flatnonzero(np.linalg.norm(tool - rest, axis=1) > AT_REST)
    assert moved.size and away.size, (f'no motion in the record ({len(times)} joint_states over '
                                      f'{times[-1] - times[0]:.3f} s)' if len(times) else 'no record')
    first, last = moved[0], away[-1]
    assert first > 0 and last < len(times) - 1, 'the record does not span the run'
    # The measured time is only as sharp as the record around the first and the last motion
    # (a stall of this process may lose joint_states mid-run, which does not move either end).
    gaps = (times[first] - times[first - 1], times[last + 1] - times[last])
    assert max(gaps) < RECORD_GAP, f'joint_states lost at the start or end of the run {gaps}'
    measured = times[last] - times[first]
    assert measured == pytest.approx(estimate, rel=0.05), (measured, estimate)


def test_single_block_and_abort_mid_program(running: RunningSuite) -> None:
    no_job(running)
    text = 'G21 G90\nG1 X-20 Y-20 Z0 F3000\nX20\nY20\nX-20\nY-20\nM2\n'
    running.client.load_program('blocks.ngc', text, TIMEOUT)
    running.client.program_status.clear()
    single_block(running, True)
    call(running, 'program/start')
    wait_program(running, 'the stop after line 2', state='stopped', line='2', reason='single block')
    assert np.allclose(forward_kinematics(running.wait_at_rest(), L), [-0.02, -0.02, 0.0], atol=2e-4)
    running.client.program_status.clear()
    call(running, 'resume')
    wait_program(running, 'the stop after line 3', state='stopped', line='3', reason='single block')
    assert np.allclose(forward_kinematics(running.wait_at_rest(), L), [0.02, -0.02, 0.0], atol=2e-4)
    running.client.program_status.clear()
    call(running, 'resume')
    wait_program(running, 'running line 4', state='running', line='4')
    wait_until(lambda: running.tool()[1] > -0.015, TIMEOUT, 'the tool under way on line 4')
    call(running, 'program/abort')
    aborted = wait_program(running, 'aborted', state='aborted')
    assert aborted['line'] == '4'
    stop = forward_kinematics(running.wait_at_rest(), L)
    assert stop[0] == pytest.approx(0.02, abs=2e-4) and -0.02 < stop[1] < 0.02
    single_block(running, False)


def test_the_bag_checks_clean_against_the_programs(running: RunningSuite) -> None:
    codes = running.close()
    assert codes == {name: 0 for name in codes} and set(codes) == set(NODES), codes
    for name, text in running.logs().items():
        assert 'Traceback' not in text, f'{name}:\n{text[-3000:]}'
    checked = subprocess.run([str(BIN_DIR / 'orthoglide'), 'check', '--json', str(running.bag)],
                             capture_output=True, text=True, timeout=300)
    report = json.loads(checked.stdout)
    checks = {check['name']: check for check in report['checks']}
    names = [name for name in checks if name.startswith('program ')]
    assert any(name.endswith('commanded path') for name in names), names
    for name in names:
        assert checks[name]['passed'] is not False, checks[name]
    assert checks['program system.ngc (job 1): dwell']['passed'] is True
    assert checks['program system.ngc (job 1): M0/M1']['passed'] is True
    failed = [check for check in report['checks'] if check['passed'] is False]
    assert checked.returncode == 0, json.dumps(failed, indent=1)[-4000:] + checked.stderr
