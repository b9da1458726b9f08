"""Subcommands ``program check`` (the whole-program check of a G-code file, before any motion)
and ``program run`` (run it through a running suite, with live progress).

check: exit 0 runnable, 1 a valid program that fails a machine check (the first offending line
and where), 2 unreadable or refused by the interpreter (``file:line: reason``).
run: exit 0 done, 1 refused by the machine check or aborted, 2 unreadable or refused by the
interpreter. Ctrl-C = feed hold (Enter resumes), a second Ctrl-C = abort; at M0/M1 or a
single-block stop, Enter resumes.
"""
from __future__ import annotations

import argparse
import contextlib
import select
import signal
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from orthoglide_ros.cli.common import EXIT_CHECK_FAILED, EXIT_OK, emit, settings_from_args
from orthoglide_ros.cli.kinematics import _finite
from orthoglide_ros.core.errors import ProgramError
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.program.check import CheckReport, ProgramCheckSettings, check_program
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.settings import InterpreterSettings


def register(subparsers: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    program = subparsers.add_parser('program', help='part programs (G-code)')
    actions = program.add_subparsers(dest='action', required=True, metavar='ACTION',
                                     parser_class=type(program))
    check = actions.add_parser('check', parents=[parent], help='check a program against the '
                               'machine: workspace, psi/kappa, feeds, extents, cycle time')
    check.add_argument('file', metavar='FILE', help='the G-code program')
    check.add_argument('--offset', nargs=3, type=_finite, metavar=('X', 'Y', 'Z'),
                       help='where the program origin lies in orthoglide_base, m (sets G54)')
    check.set_defaults(handler=_check)
    run = actions.add_parser('run', parents=[parent], help='run a program through a running '
                             'suite (orthoglide bringup): live line, %%, time left; Ctrl-C holds, '
                             'a second Ctrl-C aborts')
    run.add_argument('file', metavar='FILE', help='the G-code program')
    run.add_argument('--offset', nargs=3, type=_finite, metavar=('X', 'Y', 'Z'),
                     help='where the program origin lies in orthoglide_base, m (sets G54 of the '
                          'trajectory node)')
    run.add_argument('--from', dest='from_line', type=int, default=0, metavar='N',
                     help='start at line N (the machine first retracts, crosses, goes down)')
    run.add_argument('--timeout', type=float, default=3600.0, metavar='S',
                     help='give up after this many seconds (default 3600)')
    run.set_defaults(handler=_run)


def read_program(path: str) -> str:
    """The text of a program file; ProgramError (line 0, or the line of a bad byte)."""
    try:
        data = Path(path).read_bytes()
    except OSError as error:
        raise ProgramError(path, 0, f'cannot read ({error.strerror})') from None
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b'\n') + 1
        raise ProgramError(path, line, 'not a text file (invalid UTF-8)') from None


def _check(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    machine = MachineDescription.from_settings(settings)
    program_settings = InterpreterSettings.from_settings(settings)
    if args.offset is not None:
        program_settings = program_settings.with_offset(np.array(args.offset))
    program = interpret(read_program(args.file), args.file, program_settings)
    report = check_program(program, ProgramCheckSettings.from_settings(machine, settings),
                           progress=_progress_bar() if sys.stderr.isatty() else None)
    if sys.stderr.isatty():
        print('\r' + ' ' * 60 + '\r', end='', file=sys.stderr)
    emit(args, _data(report, machine.max_feed_velocity), _text(report, machine.max_feed_velocity))
    return EXIT_OK if report.ok else EXIT_CHECK_FAILED


def _progress_bar():
    started = time.monotonic()

    def show(fraction: float) -> None:
        if time.monotonic() - started < 0.5:
            return      # short programs: no bar
        filled = int(round(30 * fraction))
        print(f'\rplanning [{"#" * filled}{"." * (30 - filled)}] {100 * fraction:5.1f} %',
              end='', file=sys.stderr, flush=True)
    return show


def _mm(values: np.ndarray) -> list[float]:
    return [round(float(v) * 1e3, 6) for v in values]


def _data(report: CheckReport, machine_feed: float) -> dict[str, Any]:
    failure = report.failure
    return {
        'file': report.program.file,
        'runnable': report.ok,
        'failure': None if failure is None else {
            'line': failure.source.line, 'block': failure.source.text, 'rule': failure.rule,
            'reason': failure.reason,
            'point': None if failure.point is None else [float(v) for v in failure.point]},
        'extent_min': [float(v) for v in report.extent_min],
        'extent_max': [float(v) for v in report.extent_max],
        'feed_length': report.feed_length,
        'rapid_length': report.rapid_length,
        'max_feed': report.max_feed,
        'machine_max_feed': machine_feed,
        'cycle_time': report.cycle_time,
        'nominal_feed_time': report.nominal_feed_time,
        'dwell_time': report.dwell_time,
        'stops': report.stops,
        'commands': report.commands,
        'end_line': None if report.program.end is None else report.program.end.line,
        'warnings': list(report.warnings),
    }


def _text(report: CheckReport, machine_feed: float) -> str:
    lines = [f'{report.program.file}: ' + ('runnable' if report.ok else f'NOT runnable: '
                                          f'{report.failure}')]
    if report.failure is not None and report.failure.point is not None:
        lines.append(f'  where      ({", ".join(f"{v:.3f}" for v in _mm(report.failure.point))}) mm '
                     f'in orthoglide_base')
    if report.program.motions:
        extents = ', '.join(f'{axis} [{low:.3f}, {high:.3f}]' for axis, low, high in
                            zip('XYZ', _mm(report.extent_min), _mm(report.extent_max)))
        lines.append(f'  extents    {extents} mm (machine frame, rapids included)')
    lines.append(f'  lengths    feed {report.feed_length * 1e3:.3f} mm, rapid '
                 f'{report.rapid_length * 1e3:.3f} mm')
    lines.append(f'  feed       largest programmed {report.max_feed * 60e3:.6g} mm/min '
                 f'({report.max_feed:.4g} m/s); machine {machine_feed:.4g} m/s')
    if report.cycle_time is not None:
        lines.append(f'  cycle time {report.cycle_time:.2f} s (planner estimate; at the '
                     f'programmed feeds alone {report.nominal_feed_time:.2f} s), dwell '
                     f'{report.dwell_time:.2f} s, {report.stops} program stop(s) not counted')
    lines.extend(f'  warning    {warning}' for warning in report.warnings)
    return '\n'.join(lines)


def _run(args: argparse.Namespace) -> int:
    text = read_program(args.file)
    settings = InterpreterSettings.from_settings(settings_from_args(args))
    if args.offset is not None:
        settings = settings.with_offset(np.array(args.offset))
    interpret(text, args.file, settings)      # unreadable or refused: exit 2 before any motion
    from orthoglide_ros.tools.suite import SuiteClient
    client = SuiteClient()
    control = _Control()
    try:
        if args.offset is not None:
            client.set_work_offset(args.offset)
        loaded = client.load_program(args.file, text, timeout=120.0)
        if loaded.get('state') == 'refused':
            emit(args, {'file': args.file, 'state': 'refused', 'reason': loaded.get('reason', '')},
                 f'{args.file}: refused: {loaded.get("reason", "")}')
            return EXIT_CHECK_FAILED
        print(f'{args.file}: loaded, estimated cycle time {float(loaded["estimate"]):.1f} s',
              file=sys.stderr)
        with control.installed():
            final = client.run_program(args.from_line, args.timeout, control.watch)
    finally:
        client.close()
    print(file=sys.stderr)
    data = {'file': args.file, **{key: final.get(key, '') for key in (
        'state', 'reason', 'line', 'text', 'elapsed', 'estimate', 'warning')}}
    emit(args, data, f'{args.file}: {final.get("state")} at line {final.get("line")} after '
         f'{float(final.get("elapsed", 0.0)):.2f} s (estimate {float(final.get("estimate", 0.0)):.2f} s)'
         + (f': {final["reason"]}' if final.get('reason') else ''))
    return EXIT_OK if final.get('state') == 'done' else EXIT_CHECK_FAILED


class _Control:
    """What the user asks while a program runs: Ctrl-C (hold, then abort), Enter (resume); and
    the live progress line on stderr."""

    def __init__(self) -> None:
        self._interrupts = 0
        self._acted = 0

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        """Ctrl-C counted instead of raising KeyboardInterrupt, while the program runs."""
        previous = signal.signal(signal.SIGINT, self._interrupt)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)

    def _interrupt(self, *_: Any) -> None:
        self._interrupts += 1

    def watch(self, values: dict[str, str]) -> str | None:
        state = values.get('state', '')
        if 'progress' in values:
            progress = 100.0 * float(values['progress'])
            line = (f'\r{state:8s} line {values.get("line", ""):>5s}  {progress:5.1f} %  time left '
                    f'{float(values.get("remaining", 0.0)):7.1f} s  {values.get("reason", "")[:40]:40s}')
            print(line, end='', file=sys.stderr, flush=True)
        if self._interrupts > self._acted:
            self._acted = self._interrupts
            return 'abort' if self._interrupts >= 2 else 'hold'
        if state in ('held', 'stopped') and _enter_pressed():
            return 'resume'
        return None


def _enter_pressed() -> bool:
    """A line typed on an interactive stdin (no wait)."""
    if not sys.stdin.isatty():
        return False
    ready, _, _ = select.select([sys.stdin], [], [], 0.0)
    if ready:
        sys.stdin.readline()
        return True
    return False
