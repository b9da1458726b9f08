"""The ``orthoglide`` command line: one console script, one module of subcommands per topic.

Every subcommand takes ``--json`` (machine-readable output, keys in docs/cli.md), ``--config
FILE`` (another machine description) and the overrides ``--L`` and ``--psi-bounds MIN MAX``.
Exit codes: 0 ok, 1 a check failed, 2 bad input (one line on stderr, no traceback).
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable, NoReturn, Sequence

from orthoglide_ros.core.errors import OrthoglideError
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.paths import ensure_ament_prefix_path
from orthoglide_ros.core.settings import Settings, load_settings

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2

Handler = Callable[[argparse.Namespace], int]


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit code 2 (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: {message}\n')


def common_options() -> argparse.ArgumentParser:
    """The options every subcommand shares (a parent parser)."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument('--json', action='store_true', help='machine-readable output (docs/cli.md)')
    parent.add_argument('--config', metavar='FILE',
                        help='machine description (ROS parameter file); default: the shipped '
                             'config/orthoglide.yaml')
    parent.add_argument('--L', dest='leg_length', type=float, metavar='METRES',
                        help='override machine.leg_length')
    parent.add_argument('--psi-bounds', nargs=2, type=float, metavar=('MIN', 'MAX'),
                        help='override machine.psi_min and machine.psi_max')
    return parent


def settings_from_args(args: argparse.Namespace) -> Settings:
    """The settings the options select (validated; ConfigError names the key)."""
    overrides: dict[str, Any] = {}
    if args.leg_length is not None:
        overrides['machine.leg_length'] = args.leg_length
    if args.psi_bounds is not None:
        overrides['machine.psi_min'], overrides['machine.psi_max'] = args.psi_bounds
    return load_settings(args.config, overrides)


def machine_from_args(args: argparse.Namespace) -> MachineDescription:
    """The machine description the options select (validated; ConfigError names the key)."""
    return MachineDescription.from_settings(settings_from_args(args))


def emit(args: argparse.Namespace, data: dict[str, Any], text: str) -> None:
    """Print ``data`` as JSON with --json, else the human-readable ``text``."""
    print(json.dumps(data, indent=2) if args.json else text)


def build_parser() -> argparse.ArgumentParser:
    from orthoglide_ros.cli import bag, kinematics, suite  # one module per group of subcommands
    parser = _Parser(prog='orthoglide', description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                       parser_class=_Parser)
    parent = common_options()
    for module in (kinematics, bag, suite):
        module.register(subparsers, parent)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    ensure_ament_prefix_path()
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except OrthoglideError as error:
        print(f'orthoglide {args.command}: {error}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
