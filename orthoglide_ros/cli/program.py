"""Subcommand ``program check``: the whole-program check of a G-code file, before any motion.

Exit 0: runnable. 1: a valid program that fails a machine check (the first offending line and
where). 2: unreadable or refused by the interpreter (``file:line: reason``).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from orthoglide_ros.cli import EXIT_CHECK_FAILED, EXIT_OK, emit, machine_from_args
from orthoglide_ros.cli.kinematics import _finite
from orthoglide_ros.core.errors import ProgramError
from orthoglide_ros.program.check import CheckReport, CheckSettings, check_program
from orthoglide_ros.program.interpreter import interpret
from orthoglide_ros.program.settings import ProgramSettings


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
    machine = machine_from_args(args)
    values = machine.parameters
    program_settings = ProgramSettings.from_parameters(values)
    if args.offset is not None:
        program_settings = program_settings.with_offset(np.array(args.offset))
    program = interpret(read_program(args.file), args.file, program_settings)
    report = check_program(program, CheckSettings.from_parameters(machine, values),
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
