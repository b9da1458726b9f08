"""Subcommands ``check`` (the offline run checker), ``replay`` (play a bag into live nodes) and
``bag recover`` (a complete copy of a cut-off bag)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, TextIO

from orthoglide_ros.core.settings import read_parameter_file
from orthoglide_ros.cli.common import EXIT_CHECK_FAILED, EXIT_OK, emit, machine_overrides

_PROGRESS_MIN_BYTES = 8 << 20   # bags smaller than this check too fast for a bar to matter


class ProgressBar:
    """A one-line text bar on ``stream`` (stderr), redrawn when the whole percent changes."""

    def __init__(self, stream: TextIO, label: str, width: int = 40) -> None:
        self._stream, self._label, self._width = stream, label, width
        self._shown = -1

    def __call__(self, fraction: float) -> None:
        percent = int(min(1.0, max(0.0, fraction)) * 100)
        if percent == self._shown:
            return
        self._shown = percent
        filled = self._width * percent // 100
        self._stream.write(f'\r{self._label} [{"#" * filled}{"." * (self._width - filled)}] {percent:3d}%')
        if percent == 100:
            self._stream.write('\n')
        self._stream.flush()


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    """Machine values the user gives on the command line, on top of the bag's own."""
    overrides: dict[str, Any] = {}
    if args.config is not None:
        overrides.update(read_parameter_file(args.config))
    overrides.update(machine_overrides(args))
    return overrides


def _check(args: argparse.Namespace) -> int:
    from orthoglide_ros.bag import BagReader
    from orthoglide_ros.analysis.checker import check_run
    from orthoglide_ros.analysis.run_data import load_run
    path = Path(args.bag)
    with BagReader(path) as reader:
        show = sys.stderr.isatty() and reader.info.size >= _PROGRESS_MIN_BYTES
        progress = ProgressBar(sys.stderr, f'checking {path.name}') if show else None
        run = load_run(reader, _overrides(args), args.namespace, progress=progress)
    report = check_run(run)
    data = report.to_json()
    if args.report is not None:
        from orthoglide_ros.analysis.report import write_report   # matplotlib only when asked for
        data['report'] = [str(p) for p in write_report(report, Path(args.report))]
    text = report.table() + (f'\nreport   {data["report"][0]}' if 'report' in data else '')
    emit(args, data, text)
    return EXIT_OK if report.passed else EXIT_CHECK_FAILED


def _yaml_string(text: str) -> str:
    """A -p value that YAML reads back as this exact string."""
    return "'" + text.replace("'", "''") + "'"


def replay_arguments(args: argparse.Namespace) -> list[str]:
    """The replay_node command line (ROS parameters) for the ``replay`` options."""
    values = {
        'replay.bag': _yaml_string(str(Path(args.bag).resolve())),
        'replay.rate': repr(float(args.rate)),
        'replay.loop': 'true' if args.loop else 'false',
        'replay.topics': _yaml_string(' '.join(args.topics)),
        'replay.remap': _yaml_string(' '.join(args.remap)),
        'replay.start_offset': repr(float(args.start_offset)),
        'replay.clock': 'true' if args.clock else 'false',
        'replay.start_paused': 'true' if args.paused else 'false',
        'replay.restamp': 'false' if args.keep_stamps else 'true',
        'replay.delay': repr(float(args.delay)),
    }
    ros_args = ['--ros-args']
    if args.config is not None:
        ros_args += ['--params-file', args.config]
    for name, value in values.items():
        ros_args += ['-p', f'{name}:={value}']
    return ros_args


def _replay(args: argparse.Namespace) -> int:
    from orthoglide_ros.bag import BagReader
    with BagReader(args.bag):   # a bad bag is refused here, with exit code 2
        pass
    from orthoglide_ros.nodes.replay_node import main as replay_main   # rclpy only when replaying
    return replay_main(replay_arguments(args))


def _recover(args: argparse.Namespace) -> int:
    from orthoglide_ros.bag.recovery import recover
    result = recover(args.input, args.output)
    data = {'output': str(result.destination), 'messages': result.messages,
            'channels': result.channels, 'metadata': result.metadata,
            'attachments': result.attachments, 'lost_bytes': result.lost_bytes,
            'truncation': result.truncation}
    emit(args, data, result.summary())
    return EXIT_OK


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'{text!r} must be a positive number')
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f'{text!r} must be zero or positive')
    return value


def register(subparsers: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    """Add ``check``, ``replay`` and ``bag recover`` to the ``orthoglide`` parser."""
    check = subparsers.add_parser(
        'check', parents=[parent], help='verify a recorded run (exit 1 when a check fails)',
        description='Check a recorded bag against the machine description it holds: actuator '
                    'limits, psi/kappa, workspace, following/contour error, straightness, timing, '
                    'faults. --config/--L/--psi-bounds override the bag\'s description.')
    check.add_argument('bag', help='MCAP bag (recorder_node output)')
    check.add_argument('--report', metavar='DIR', help='write report.md and PNG plots to DIR')
    check.add_argument('--namespace', help='the suite\'s namespace in the bag (default: found)')
    check.set_defaults(handler=_check)

    replay = subparsers.add_parser(
        'replay', parents=[parent], help='publish a bag with its recorded timing and QoS',
        description='Replay a bag into live nodes (runs replay_node; ~/pause and ~/resume).')
    replay.add_argument('bag', help='MCAP bag')
    replay.add_argument('--rate', type=_positive, default=1.0, help='speed factor (default 1)')
    replay.add_argument('--loop', action='store_true', help='play again at the end')
    replay.add_argument('--topics', nargs='+', default=[], metavar='TOPIC', help='only these topics')
    replay.add_argument('--start-offset', type=_non_negative, default=0.0, metavar='SECONDS',
                        help='skip the first SECONDS of the bag')
    replay.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO', help='rename topics')
    replay.add_argument('--clock', action='store_true', help='publish /clock (for use_sim_time)')
    replay.add_argument('--paused', action='store_true', help='start paused; call ~/resume')
    replay.add_argument('--keep-stamps', action='store_true',
                        help='publish the recorded header stamps (default: moved onto the live '
                             'clock, so that replayed commands drive a live suite)')
    replay.add_argument('--delay', type=_non_negative, default=1.0, metavar='SECONDS',
                        help='wait for subscribers before playing (default 1 s)')
    replay.set_defaults(handler=_replay)

    bag = subparsers.add_parser('bag', help='bag tools: recover', description='Bag tools.')
    tools = bag.add_subparsers(dest='bag_command', required=True, metavar='TOOL',
                               parser_class=type(bag))
    recover = tools.add_parser(
        'recover', parents=[parent], help='a complete, indexed copy of a cut-off bag',
        description='Copy everything readable of a bag (e.g. one a killed recorder left, which '
                    'rosbags and the mcap library refuse) into a new, complete MCAP file: '
                    'schemas, channels, messages of every complete chunk, metadata (the machine '
                    'description), attachments, then indexes, statistics, summary and footer.')
    recover.add_argument('input', metavar='IN', help='the bag to recover')
    recover.add_argument('output', metavar='OUT', help='the new bag (must not exist)')
    recover.set_defaults(handler=_recover, command='bag recover')
