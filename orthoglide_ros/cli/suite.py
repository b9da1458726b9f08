"""Subcommands ``bringup`` (the node suite, up until Ctrl-C) and ``demo`` (the main job).

Both start the five nodes as separate processes with the same parameter file, wait until they
are up, enable and home the driver; ``demo`` then runs a part program (default the shipped
programs/demo.ngc: the pocket job as G-code) through the suite, records it, and checks the bag
offline, the program's own checks included.
"""
from __future__ import annotations

import argparse
import re
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from orthoglide_ros.core.paths import default_config_path, foxglove_layout_path
from orthoglide_ros.cli.common import (
    EXIT_CHECK_FAILED, EXIT_OK, add_command, emit, machine_from_args, machine_overrides,
    settings_from_args,
)
from orthoglide_ros.cli.kinematics import _finite

STARTUP_TIMEOUT_S = 60.0


def _ros_args(args: argparse.Namespace) -> list[str]:
    """The command-line machine overrides (and a program offset) as -p arguments for every node."""
    overrides = [word for name, value in machine_overrides(args).items()
                 for word in ('-p', f'{name}:={value}')]
    if getattr(args, 'offset', None) is not None:
        overrides += ['-p', f'program.g54:=[{", ".join(repr(float(v)) for v in args.offset)}]']
    return overrides


def _start(args: argparse.Namespace, bag: Path | None, record: bool, log_dir: Path):
    """Start the suite and bring it to operation; returns (suite, client)."""
    from orthoglide_ros.tools.suite import Suite, SuiteClient
    suite = Suite(log_dir=log_dir, config=Path(args.config) if args.config else default_config_path(),
                  bag=bag, record=record, ros_args=_ros_args(args))
    suite.start()
    client = SuiteClient()
    try:
        _progress(args, f'started {", ".join(suite.names())} (logs in {log_dir})')
        client.wait_for_nodes(suite.names(), STARTUP_TIMEOUT_S, suite.dead)
        _progress(args, 'all nodes up; enabling and homing the driver')
        client.enable_and_home(STARTUP_TIMEOUT_S)
        _progress(args, 'driver homed, in operation')
    except BaseException:
        client.close()
        _stop(args, suite)
        raise
    return suite, client


def _stop(args: argparse.Namespace, suite: Any) -> dict[str, int]:
    codes = suite.stop()
    _progress(args, 'stopped: ' + ', '.join(f'{name} exit {code}' for name, code in codes.items()))
    return codes


def _progress(args: argparse.Namespace, line: str) -> None:
    """Progress goes to stderr, so that --json output on stdout stays parseable."""
    print(f'[orthoglide {args.command}] {line}', file=sys.stderr, flush=True)


def _start_viewer(executable: str, arguments: list[str], log: Path, ready: re.Pattern[str],
                  what: str) -> tuple[Any, str]:
    """Start the panel or the Foxglove node as a child process; (process, URL) once it
    printed ``ready`` (SuiteError if it exits or takes longer than STARTUP_TIMEOUT_S)."""
    import os
    from orthoglide_ros.tools.process import ChildProcess
    from orthoglide_ros.tools.suite import SuiteError
    process = ChildProcess(executable, arguments, dict(os.environ, PYTHONUNBUFFERED='1'), log, what)
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while (match := ready.search(process.output())) is None:
        if not process.alive() or time.monotonic() > deadline:
            why = (f'exit {process.returncode}' if not process.alive()
                   else f'not ready after {STARTUP_TIMEOUT_S:g} s')
            process.stop(5.0)
            raise SuiteError(f'the {what} did not start ({why}): {process.output().strip()[-300:]}')
        time.sleep(0.1)
    return process, match.group(1)


def _viewers(args: argparse.Namespace, log_dir: Path) -> list[Any]:
    """``--panel`` and ``--foxglove``: started after the suite is up, their URLs printed."""
    from orthoglide_ros.cli.panel import READY
    started = []
    try:
        if args.foxglove:
            ros_args = ['--ros-args', '--params-file', str(args.config or default_config_path()),
                        '-p', f'foxglove.port:={args.foxglove_port}', *_ros_args(args)]
            process, url = _start_viewer('foxglove_node', ros_args, log_dir / 'foxglove.log',
                                         re.compile(r'foxglove server ready at (\S+)'), 'Foxglove server')
            started.append(process)
            _progress(args, f'Foxglove: {url} (layout: {foxglove_layout_path()})')
        if args.panel:
            options = ['panel', '--port', str(args.panel_port)]
            if args.config:
                options += ['--config', args.config]
            process, url = _start_viewer('orthoglide', options, log_dir / 'panel.log',
                                         re.compile(re.escape(READY) + r'(\S+)'), 'panel')
            started.append(process)
            _progress(args, f'panel: {url}')
    except BaseException:
        for process in started:
            process.stop(10.0)
        raise
    return started


def _bringup(args: argparse.Namespace) -> int:
    machine_from_args(args)     # validate the configuration before starting anything
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    log_dir = Path(args.log_dir or tempfile.mkdtemp(prefix='orthoglide_bringup_'))
    suite, client = _start(args, Path(args.bag) if args.bag else None, not args.no_record, log_dir)
    viewers: list[Any] = []
    try:
        viewers = _viewers(args, log_dir)
        _progress(args, 'ready; Ctrl-C to stop')
        while not stop.wait(0.2):
            if suite.dead():
                _progress(args, f'node process exited: {", ".join(suite.dead())}; stopping')
                break
    finally:
        for viewer in viewers:
            viewer.stop(10.0)
        client.close()
        codes = _stop(args, suite)
    died = not stop.is_set()
    emit(args, {'exit_codes': codes, 'node_died': died}, '')
    return EXIT_OK if not died and all(code == 0 for code in codes.values()) else EXIT_CHECK_FAILED


def _demo(args: argparse.Namespace) -> int:
    from orthoglide_ros.bag import BagReader
    from orthoglide_ros.analysis.checker import check_run
    from orthoglide_ros.analysis.report import write_report
    from orthoglide_ros.analysis.run_data import load_run
    from orthoglide_ros.cli.program import read_program
    from orthoglide_ros.core.paths import demo_program_path
    from orthoglide_ros.program.interpreter import interpret
    from orthoglide_ros.program.settings import InterpreterSettings
    program = Path(args.program) if args.program else demo_program_path()
    text = read_program(str(program))
    settings = InterpreterSettings.from_settings(settings_from_args(args))
    if args.offset is not None:
        settings = settings.with_offset(np.array(args.offset))
    interpret(text, program.name, settings)     # refused: exit 2 before anything starts
    bag, report_dir = Path(args.bag).resolve(), Path(args.report).resolve()
    bag.parent.mkdir(parents=True, exist_ok=True)
    bag.unlink(missing_ok=True)
    started = time.monotonic()
    suite, client = _start(args, bag, True, report_dir / 'logs')
    try:
        final = client.load_program(program.name, text, timeout=120.0)
        if final.get('state') == 'refused':
            return _refused(args, program, final)
        loaded = final
        _progress(args, f'{program.name}: loaded, estimated cycle time '
                        f'{float(loaded["estimate"]):.1f} s')
        last = [None]

        def show(values: dict[str, str]) -> None:
            key = (values.get('state'), values.get('line'))
            if values and key != last[0] and values.get('line') not in (None, '0'):
                last[0] = key
                _progress(args, f'{values.get("state")} line {values.get("line")}: '
                                f'{values.get("text", "").strip()[:50]}  '
                                f'{100 * float(values.get("progress", 0)):.0f} %, '
                                f'{float(values.get("remaining", 0)):.1f} s left')
        final = client.run_program(0, 600.0, lambda values: show(values))
    finally:
        client.close()
        codes = _stop(args, suite)
    _progress(args, f'{program.name}: {final.get("state")} after {float(final["elapsed"]):.2f} s; '
                    f'checking {bag}')
    with BagReader(bag) as reader:
        run = load_run(reader)
    report = check_run(run)
    written = write_report(report, report_dir)
    data = {'bag': str(bag), 'report': str(written[0]), 'plots': [str(p) for p in written[1:]],
            'exit_codes': codes, 'program': str(program), 'job': final,
            'passed': report.passed, 'wall_time': time.monotonic() - started,
            'checks': report.to_json()}
    text = (report.table() + f'\n\nprogram  {program} ({final.get("state")}, '
            f'{float(final["elapsed"]):.2f} s, estimate {float(final["estimate"]):.2f} s)'
            f'\nbag      {bag}\nreport   {written[0]}\nwall time {data["wall_time"]:.1f} s')
    emit(args, data, text)
    clean = all(code == 0 for code in codes.values())
    return EXIT_OK if report.passed and clean and final.get('state') == 'done' else EXIT_CHECK_FAILED


def _refused(args: argparse.Namespace, program: Path, status: dict[str, str]) -> int:
    """The suite refused the program at load (its whole-program check): nothing ran."""
    emit(args, {'program': str(program), 'job': status, 'passed': False},
         f'{program}: refused: {status.get("reason", "")}')
    return EXIT_CHECK_FAILED


def register(subparsers: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    """Add ``bringup`` and ``demo`` to the ``orthoglide`` parser."""
    bringup = add_command(
        subparsers, parent, 'bringup', _bringup, help='start the node suite until Ctrl-C',
        description='Start trajectory, kinematics, guard, driver and recorder as separate '
                    'processes with one parameter file, wait until they are up, enable and home '
                    'the driver, and shut everything down cleanly on Ctrl-C or SIGTERM.')
    bringup.add_argument('--bag', metavar='PATH', help='recorder output (default bags/<prefix>_<time>.mcap)')
    bringup.add_argument('--no-record', action='store_true', help='do not start the recorder')
    bringup.add_argument('--log-dir', metavar='DIR', help='node logs (default a temporary directory)')
    bringup.add_argument('--panel', action='store_true',
                         help='also serve the operator panel on 127.0.0.1 (docs/panel.md); prints its URL')
    bringup.add_argument('--panel-port', type=int, default=8080, metavar='PORT',
                         help='the panel\'s port (default 8080; 0 picks a free one)')
    bringup.add_argument('--foxglove', action='store_true',
                         help='also start the live Foxglove server (foxglove_node); prints its URL')
    bringup.add_argument('--foxglove-port', type=int, default=8765, metavar='PORT',
                         help='the Foxglove server\'s port (default 8765; 0 picks a free one)')

    demo = add_command(
        subparsers, parent, 'demo', _demo,
        help='run a part program through the suite, record and check it',
        description='Bring the suite up, run a part program (default programs/demo.ngc: a '
                    'rectangular pocket with a helical entry and a 3D contour of many short '
                    'segments), record it, and check the bag against the machine and the program.')
    demo.add_argument('--program', metavar='FILE', help='the G-code program (default the shipped '
                      'programs/demo.ngc)')
    demo.add_argument('--offset', nargs=3, type=_finite, metavar=('X', 'Y', 'Z'),
                      help='where the program origin lies in orthoglide_base, m (sets G54)')
    demo.add_argument('--bag', default='bags/demo.mcap', metavar='PATH', help='the recording')
    demo.add_argument('--report', default='out/demo', metavar='DIR', help='report and plots')
