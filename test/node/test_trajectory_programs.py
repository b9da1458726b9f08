"""trajectory_node as a real process: part programs loaded, run, held, stopped, refused.

The node alone (no driver): the test publishes tool_state at the isotropic point and reads
the reference stream, program_status and program_path over DDS (docs/interfaces.md, "Part
programs").
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from nav_msgs.msg import Path
from rclpy.qos import QoSProfile
from std_msgs.msg import String, UInt32
from std_srvs.srv import SetBool, Trigger

from orthoglide_ros.core.settings import load_settings
from orthoglide_ros.nodes.common import INPUT_QOS, STATUS_QOS
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.settings import InterpreterSettings
from support.programs import feed_ratios
from support.ros import Inbox, Launcher, RosClient, wait_until
from test_trajectory_node import (
    MACHINE, TIMEOUT, Rig, assert_motion_ok, start_rig, status_values,
)

STATUS_HISTORY = QoSProfile(reliability=STATUS_QOS.reliability, durability=STATUS_QOS.durability,
                            history=STATUS_QOS.history, depth=1000)

PROGRAM = """%
(node test)
G21 G90 G94
G0 X-10 Y-10 Z5
G1 Z0 F600
X10 F1800
G2 X10 Y10 I0 J10
M0
G1 X-10
G4 P0.2
G0 Z5
M2
%
"""


class Programs:
    """The program topics and services of the node under test."""

    def __init__(self, rig: Rig) -> None:
        client = rig.client
        self.rig = rig
        self.program = client.publisher(KeyValue, 'program', INPUT_QOS)
        self.mdi = client.publisher(String, 'mdi', INPUT_QOS)
        self.run_from = client.publisher(UInt32, 'program_run_from', INPUT_QOS)
        self.status: Inbox = client.subscribe(DiagnosticStatus, 'program_status', STATUS_HISTORY)
        self.path: Inbox = client.subscribe(Path, 'program_path', STATUS_QOS)
        for publisher in (self.program, self.mdi, self.run_from):
            client.wait_for_subscribers(publisher, timeout=TIMEOUT)
        self.services = {}
        for name, kind in (('program/start', Trigger), ('program/abort', Trigger),
                           ('program/single_block', SetBool), ('program/optional_stop', SetBool)):
            self.services[name] = client.node.create_client(kind, f'/trajectory/{name}')
            wait_until(self.services[name].service_is_ready, TIMEOUT, f'service {name}')
        self.wait('the first program status', state='idle')

    def load(self, name: str, text: str) -> None:
        self.program.publish(KeyValue(key=name, value=text))

    def call(self, name: str, data: bool | None = None):
        kind = Trigger if data is None else SetBool
        request = kind.Request() if data is None else SetBool.Request(data=data)
        future = self.services[name].call_async(request)
        wait_until(future.done, TIMEOUT, f'the response of {name}')
        return future.result()

    def mark(self) -> int:
        return len(self.status.messages)

    def wait(self, what: str, since: int = 0, **expected: str) -> dict[str, str]:
        def match(messages: list[DiagnosticStatus]) -> dict[str, str] | None:
            for message in messages[since:]:
                values = status_values(message)
                if all(values.get(key) == text for key, text in expected.items()):
                    return values
            return None
        return self.status.wait_for(match, TIMEOUT, what)


def settle(rig: Rig, position: np.ndarray) -> None:
    """The machine (no driver here) is where the reference rests: tool_state says so, else
    the node re-synchronises to the old measured position before the next command."""
    rig.publish_tool(position)
    rig.wait_measured(position)


def test_a_program_loads_runs_stops_at_m0_and_ends(launcher: Launcher, ros_client: RosClient) -> None:
    rig = start_rig(launcher, ros_client)
    programs = Programs(rig)
    since = programs.mark()
    programs.load('node.ngc', PROGRAM)
    loaded = programs.wait('loaded', since, state='loaded', loaded='node.ngc')
    assert float(loaded['estimate']) > 0.5
    preview = programs.path.wait_for(lambda m: m[-1] if m else None, TIMEOUT, 'program_path')
    points = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                       for p in preview.poses])
    assert preview.header.frame_id == MACHINE.frame_id
    assert np.allclose(points[0], 0.0) and np.allclose(points[-1], [-0.01, 0.01, 0.005])
    # The clockwise arc from X10 Y-10 to X10 Y10 about X10 Y0 passes X0 (chords within 1 um).
    arc = points[3:-2]
    assert abs(np.min(arc[:, 0])) < 2e-6 and np.max(arc[:, 0]) <= 0.01 + 1e-12
    since = programs.mark()
    assert programs.call('program/start').success
    stopped = programs.wait('the M0 stop', since, state='stopped')
    assert (stopped['line'], stopped['reason'], stopped['file']) == ('8', 'M0', 'node.ngc')
    rig.wait_at_rest_at(np.array([0.01, 0.01, 0.0]))
    settle(rig, np.array([0.01, 0.01, 0.0]))
    # Other motion commands are refused while a job is active; the node keeps going.
    before = rig.mark()
    rig.send_setpoint([0.0, 0.0, 0.0])
    refused = rig.wait_status('the setpoint refused', since=before, state='refused')
    assert 'a program is running' in refused['reason']
    assert rig.trigger('resume').success
    done = programs.wait('done', since, state='done')
    assert done['line'] == '12' and float(done['progress']) == 1.0
    stream = rig.wait_at_rest_at(np.array([-0.01, 0.01, 0.005]))
    p, v, _ = assert_motion_ok(stream)
    # The feed moves never exceed their F and reach it.
    ratio, feed = feed_ratios(p, v, interpret(PROGRAM, 'node.ngc', InterpreterSettings.from_settings(
        load_settings())), MACHINE)
    assert np.max(ratio) <= 1.0 + 1e-9 and np.max(ratio[feed]) > 0.99


def test_a_refused_program_moves_nothing_and_names_file_and_line(launcher: Launcher,
                                                                ros_client: RosClient) -> None:
    rig = start_rig(launcher, ros_client)
    programs = Programs(rig)
    since = programs.mark()
    programs.load('bad.ngc', 'G21\nG1 X500 F100\nM2\n')
    refused = programs.wait('refused', since, state='refused')
    assert refused['reason'].startswith('bad.ngc:2: '), refused['reason']
    since = programs.mark()
    programs.load('syntax.ngc', 'G1 X1 F100\nG1 X2 Q7\n')
    refused = programs.wait('refused', since, state='refused')
    assert refused['reason'].startswith('syntax.ngc:2: '), refused['reason']
    answer = programs.call('program/start')
    assert not answer.success and 'no program loaded' in answer.message
    since = programs.mark()
    programs.mdi.publish(String(data='G1 X900 F100'))
    programs.status.wait_for(lambda messages: any(
        status_values(m).get('reason', '').startswith('mdi: mdi:1: ') for m in messages[since:]),
        TIMEOUT, 'the MDI line refused with its line')
    rig.wait_status('still idle', state='idle')
    assert not rig.reference.messages, 'something moved'
    assert rig.process.alive()


def test_single_block_feed_hold_and_abort(launcher: Launcher, ros_client: RosClient) -> None:
    rig = start_rig(launcher, ros_client)
    programs = Programs(rig)
    text = 'G1 X20 F600\nY20\nX-20\nY0\nM2\n'
    since = programs.mark()
    programs.load('square.ngc', text)
    programs.wait('loaded', since, state='loaded')
    assert programs.call('program/single_block', True).success
    assert programs.call('program/start').success
    for line, corner in (('1', [0.02, 0.0, 0.0]), ('2', [0.02, 0.02, 0.0])):
        stopped = programs.wait(f'the single-block stop after line {line}', since,
                                state='stopped', line=line)
        assert (stopped['reason'], stopped['single_block']) == ('single block', 'true')
        rig.wait_at_rest_at(np.array(corner))
        settle(rig, np.array(corner))
        since = programs.mark()
        assert rig.trigger('resume').success
    assert programs.call('program/single_block', False).success
    programs.wait('running on line 3', since, state='running', line='3')
    assert rig.trigger('hold').success
    held = programs.wait('held', since, state='held')
    assert held['reason'] == 'feed hold'
    _, p, _, _ = rig.wait_at_rest().arrays()
    assert -0.02 < p[-1][0] < 0.02 and abs(p[-1][1] - 0.02) < 1e-9   # on line 3, at rest
    settle(rig, p[-1])
    assert rig.trigger('resume').success
    programs.wait('running again', since, state='running', reason='')
    answer = programs.call('program/abort')
    assert answer.success
    programs.wait('aborted', since, state='aborted')
    assert_motion_ok(rig.wait_at_rest())
    answer = programs.call('program/abort')
    assert not answer.success and 'no job' in answer.message
