"""The ``orthoglide`` command line: one console script, one module of subcommands per topic.

Every subcommand takes ``--json`` (machine-readable output, keys in docs/cli.md), ``--config
FILE`` (another machine description) and the overrides ``--L`` and ``--psi-bounds MIN MAX``.
Exit codes: 0 ok, 1 a check failed, 2 bad input (one line on stderr, no traceback).
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from orthoglide_ros.cli import bag, kinematics, panel, program, suite  # one module per group
from orthoglide_ros.cli.common import EXIT_BAD_INPUT, Handler, Parser, common_options
from orthoglide_ros.core.errors import OrthoglideError
from orthoglide_ros.core.paths import ensure_ament_prefix_path


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog='orthoglide', description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                       parser_class=Parser)
    parent = common_options()
    for module in (kinematics, bag, suite, program, panel):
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
