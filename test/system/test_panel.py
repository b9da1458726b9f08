"""The operator panel in a real browser (Debian's headless chromium, Playwright) against the live
suite: buttons move the machine (seen in joint_states), a feed hold holds, an alarm shows up,
one page holds control and the others are refused."""
from __future__ import annotations

import json
import re
import urllib.error
import urllib.request
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from websockets.sync.client import connect

from support.panel import browser_context, free_port, start_panel
from support.ros import wait_until
from support.running_suite import RunningSuite

TIMEOUT_MS = 30_000


@pytest.fixture(scope='module')
def panel(running: RunningSuite) -> Iterator[str]:
    process, url = start_panel(running.lease.environment(), running.directory)
    yield url
    assert process.stop(15.0) == 0, process.output()
    assert 'Traceback' not in process.output(), process.output()


@pytest.fixture(scope='module')
def page(panel: str, tmp_path_factory: pytest.TempPathFactory):
    for context in browser_context(tmp_path_factory.mktemp('chromium-profile')):
        page = context.new_page()
        page.set_default_timeout(TIMEOUT_MS)
        errors: list[str] = []
        page.on('pageerror', lambda error: errors.append(str(error)))
        page.goto(panel)
        page.wait_for_selector('#connection.good')
        page.click('#take-control')
        page.wait_for_selector('#control-state.good')
        yield page
        assert errors == []


def test_a_step_jog_from_the_page_moves_the_machine(running: RunningSuite, page) -> None:
    start = running.tool()
    page.check('input[name="jog-mode"][value="step"]')
    page.select_option('#jog-step', '0.001')
    page.click('button.jog[data-axis="0"][data-dir="1"]')
    running.wait_arrived(start + [1e-3, 0.0, 0.0])
    page.click('button.jog[data-axis="2"][data-dir="-1"]')
    running.wait_arrived(start + [1e-3, 0.0, -1e-3])
    # The DRO shows where the machine is (mm, three decimals): within the encoder's 1 um step
    # and the last digit's rounding of the measured position. At rest the tool reads flip
    # between neighbouring encoder steps, so each look compares with a fresh measurement.
    running.wait_at_rest()
    wait_until(lambda: abs(float(page.inner_text('#tool-2')) - running.tool()[2] * 1e3) <= 0.0025,
               TIMEOUT_MS / 1e3, 'the DRO showing the measured z')


def test_feed_hold_and_resume_from_the_page(running: RunningSuite, page) -> None:
    running.set_feed_override(0.002)     # 10 mm take 4 s: time to hold on the way
    try:
        start = running.tool()
        page.check('input[name="jog-mode"][value="step"]')
        page.select_option('#jog-step', '0.01')
        running.client.status['trajectory'].clear()      # 'moving' from this step, not before
        page.click('button.jog[data-axis="1"][data-dir="1"]')
        running.wait_status('trajectory', lambda v: v['state'] == 'moving', 'the step jog moving')
        page.click('button[data-cmd="hold"]')
        running.wait_status('trajectory', lambda v: v['state'] == 'holding', 'the feed hold')
        held = running.wait_at_rest()
        assert np.linalg.norm(running.tool() - start) < 9e-3        # stopped short of the step
        page.wait_for_selector('#state-trajectory:has-text("holding")')
        page.click('button[data-cmd="resume"]')
        running.set_feed_override(1.0)
        running.wait_arrived(start + [0.0, 1e-2, 0.0])
        assert not np.allclose(held, running.actuators())
    finally:
        running.set_feed_override(1.0)


def test_another_page_is_read_only_and_its_commands_are_refused(running: RunningSuite,
                                                                page, panel: str) -> None:
    other = page.context.new_page()
    other.goto(panel)
    other.wait_for_selector('#connection.good')
    assert other.inner_text('#control-state') == 'read-only'
    assert other.is_disabled('#take-control')

    # A client of its own (the sync websockets client: Playwright's loop runs in this thread).
    url = panel.replace('http://', 'ws://').rstrip('/') + '/ws'
    with connect(url) as socket:
        assert json.loads(socket.recv(timeout=10))['type'] == 'hello'
        socket.send(json.dumps({'id': 1, 'cmd': 'home'}))
        while (refused := json.loads(socket.recv(timeout=10)))['type'] != 'reply':
            pass
    assert refused['ok'] is False and 'read-only' in refused['message']
    other.close()
    page.bring_to_front()     # a page left in the background gets no animation frames


def test_a_refusal_shows_as_an_alarm_with_the_nodes_reason(running: RunningSuite, page) -> None:
    page.click('button[data-cmd="resume"]')            # nothing is held: the node refuses
    alarm = page.wait_for_selector('#events li.alarm:has-text("resume:")')
    assert 'not holding' in alarm.inner_text()
    assert 'refused' in page.inner_text('#last-reply')


def _jogging(running: RunningSuite, start: np.ndarray) -> bool:
    return (running.status('trajectory')['state'] == 'jogging'
            and np.linalg.norm(running.tool() - start) > 1e-3)


def test_releasing_a_held_jog_button_stops_the_machine(running: RunningSuite, page) -> None:
    page.check('input[name="jog-mode"][value="continuous"]')
    page.fill('#jog-speed', '10')                                # mm/s
    button = page.locator('button.jog[data-axis="0"][data-dir="1"]')
    start = running.tool()
    button.hover()
    page.mouse.down()
    wait_until(lambda: _jogging(running, start), 30.0, 'the tool jogging along +x')
    page.mouse.up()
    stopped = running.wait_at_rest()
    running.wait_status('trajectory', lambda v: v['state'] == 'idle', 'the jog over')
    moved = running.tool() - start
    assert moved[0] > 1e-3 and abs(moved[1]) < 1e-4 and abs(moved[2]) < 1e-4
    assert np.allclose(running.actuators(), stopped, atol=1e-6)     # still at rest


def test_a_page_losing_focus_stops_its_jog(running: RunningSuite, page) -> None:
    button = page.locator('button.jog[data-axis="0"][data-dir="-1"]')
    start = running.tool()
    button.hover()
    page.mouse.down()
    wait_until(lambda: _jogging(running, start), 30.0, 'the tool jogging along -x')
    page.evaluate('window.dispatchEvent(new Event("blur"))')     # the button is still held
    running.wait_at_rest()
    running.wait_status('trajectory', lambda v: v['state'] == 'idle', 'the jog over')
    page.mouse.up()


def test_a_program_is_checked_previewed_run_held_resumed_and_aborted(
        running: RunningSuite, page, panel: str, tmp_path: Path) -> None:
    bad = tmp_path / 'outside.ngc'
    bad.write_text('G21 G90\nG1 X1 F600\nG1 X500 F600\n')
    page.set_input_files('#program-file', str(bad))
    page.wait_for_selector('#program-check.alarm:has-text("not runnable")')
    assert page.inner_text('#program-lines li.offending') == 'G1 X500 F600'

    good = tmp_path / 'square.ngc'
    good.write_text('G21 G90 G94\nG1 X10 F120\nG1 Y10\nG1 X0\nG1 Y0\nM2\n')  # 2 mm/s
    page.set_input_files('#program-file', str(good))
    page.wait_for_selector('#program-check:has-text("square.ngc: runnable")')
    # The preview comes with the program's lines, not with the check's status: it may follow.
    # Four points at least: the start and the square's corners, less a move of no length (the
    # jogs before may leave the tool at X10, where the first move is none).
    try:
        page.wait_for_function('Number(document.getElementById("view3d").dataset.previewPoints) >= 4',
                               polling=100)
    except PlaywrightTimeout:
        raise AssertionError(f'no preview on the page ({page_program(page)}); the panel has '
                             f'{panel_program(panel)}') from None
    start = running.tool()
    page.click('button[data-cmd="program_run"]')
    page.wait_for_selector('#program-time:has-text("running")')
    page.wait_for_selector('#program-lines li.current')
    wait_until(lambda: np.linalg.norm(running.tool() - start) > 1e-3, 30.0, 'the program moving')
    page.click('button[data-cmd="program_hold"]')
    page.wait_for_selector('#program-time:has-text("held")')
    held = running.wait_at_rest()
    page.click('button[data-cmd="program_resume"]')
    page.wait_for_selector('#program-time:has-text("running")')
    wait_until(lambda: np.linalg.norm(running.actuators() - held) > 1e-4, 30.0, 'moving again')
    page.click('button[data-cmd="program_abort"]')
    page.wait_for_selector('#program-time:has-text("aborted")')
    running.wait_at_rest()
    alarm = page.wait_for_selector('#events li.alarm:has-text("program: aborted")')
    assert alarm is not None


def page_program(page) -> str:
    """What the page shows of the loaded program (for a failure's message)."""
    return page.evaluate('`${document.getElementById("view3d").dataset.previewPoints} preview '
                         'points, ${document.getElementById("program-lines").children.length} lines`')


def panel_program(panel: str) -> str:
    """What the panel sends a new page of the loaded program (for a failure's message)."""
    with connect(panel.replace('http://', 'ws://').rstrip('/') + '/ws') as socket:
        while (message := json.loads(socket.recv(timeout=10)))['type'] != 'program':
            if message['type'] == 'state':
                return 'no program'
    return f'{message["name"]}: {len(message["preview"])} preview points, version {message["version"]}'


def test_a_jog_is_refused_while_a_program_waits_at_m0(running: RunningSuite, page,
                                                     tmp_path: Path) -> None:
    program = tmp_path / 'pause.ngc'
    program.write_text('G21 G90\nG1 X2 F600\nM0\nG1 X0\nM2\n')
    page.set_input_files('#program-file', str(program))
    page.wait_for_selector('#program-check:has-text("pause.ngc: runnable")')
    page.click('button[data-cmd="program_run"]')
    page.wait_for_selector('#program-time:has-text("stopped")')
    at_m0 = running.wait_at_rest()
    page.check('input[name="jog-mode"][value="continuous"]')
    page.locator('button.jog[data-axis="1"][data-dir="1"]').hover()
    page.mouse.down()
    page.wait_for_selector('#events li.alarm:has-text("jog: a program is running")')
    page.mouse.up()
    assert np.allclose(running.wait_at_rest(), at_m0, atol=1e-6)
    page.click('button[data-cmd="program_resume"]')
    page.wait_for_selector('#program-time:has-text("done")')


def test_an_mdi_line_moves_the_machine(running: RunningSuite, page) -> None:
    page.fill('#mdi', 'G1 X2 Y-1 Z0.5 F1200')
    page.click('#mdi-send')
    running.wait_arrived([2e-3, -1e-3, 0.5e-3])


def test_quick_stop_raises_an_alarm_and_enable_recovers(running: RunningSuite, page) -> None:
    page.click('#quick-stop')
    running.wait_status('driver', lambda v: v['state'] in ('quick_stop', 'enabled'),
                        'the driver quick stop')
    page.wait_for_selector('#events li.alarm:has-text("panel: quick_stop")')
    page.click('button[data-cmd="enable"]')
    running.wait_status('driver', lambda v: v['state'] == 'operation', 'the driver back in operation')
    page.wait_for_selector('#state-driver:has-text("operation")')
    start = running.tool()
    page.check('input[name="jog-mode"][value="step"]')
    page.select_option('#jog-step', '0.001')
    page.click('button.jog[data-axis="0"][data-dir="-1"]')
    running.wait_arrived(start - [1e-3, 0.0, 0.0])


def test_the_panel_refuses_a_page_without_the_token_when_bound_elsewhere(running: RunningSuite,
                                                                         tmp_path: Path) -> None:
    process, url = start_panel(running.lease.environment(), tmp_path, '--host', '0.0.0.0')
    try:
        assert '?token=' in url
        local = url.replace('0.0.0.0', '127.0.0.1')
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(local.split('?')[0], timeout=10)
        assert refused.value.code == 403
        with urllib.request.urlopen(local, timeout=10) as answer:
            assert b'Orthoglide operator panel' in answer.read()
    finally:
        assert process.stop(15.0) == 0, process.output()
    wait_until(lambda: not process.alive(), 10.0, 'the second panel to exit')


def test_bringup_with_panel_and_foxglove_prints_both_urls_and_stops_cleanly(launcher,
                                                                            tmp_path: Path) -> None:
    bringup = launcher.start('orthoglide', 'bringup', '--no-record', '--log-dir', str(tmp_path),
                             '--panel', '--panel-port', '0',
                             '--foxglove', '--foxglove-port', str(free_port()), name='bringup')
    wait_until(lambda: 'ready; Ctrl-C to stop' in bringup.output() or not bringup.alive(), 180.0,
               'bringup to report ready')
    output = bringup.output()
    assert bringup.alive(), output
    panel_url = re.search(r'panel: (http://127\.0\.0\.1:\d+/)', output).group(1)
    foxglove_url = re.search(r'Foxglove: (ws://127\.0\.0\.1:\d+)', output).group(1)
    with urllib.request.urlopen(panel_url, timeout=10) as answer:
        assert b'Orthoglide operator panel' in answer.read()
    with connect(foxglove_url, subprotocols=['foxglove.sdk.v1']) as socket:
        assert json.loads(socket.recv(timeout=10))['op'] == 'serverInfo'
    assert bringup.stop(timeout=60.0) == 0, bringup.output()
    assert re.search(r'stopped: (.*)', bringup.output()).group(1).count('exit 0') == 4
    for log in ('panel.log', 'foxglove.log'):
        assert 'Traceback' not in (tmp_path / log).read_text()
