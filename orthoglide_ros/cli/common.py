"""What every subcommand module shares: exit codes, the common options, the settings and the
machine they select, and the output (text or --json)."""
from __future__ import annotations

import argparse
import json
from typing import Any, Callable, NoReturn

from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import Settings, load_settings

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2

Handler = Callable[[argparse.Namespace], int]


class _NegativeNumber:
    """Matches an argument that is a negative number in any notation ``float`` accepts.

    argparse decides whether ``-x`` is an option or a value with its private
    ``_negative_number_matcher`` (Python < 3.13: ``-1`` and ``-1.5`` only), so ``-1e-3`` or
    ``-.5E+2`` were taken for unknown options and the positional went missing. No subcommand has
    an option that looks like a number, so every such argument is a value; ``-inf`` and ``-nan``
    too, so that the argument's type refuses them with its own reason.
    """

    @staticmethod
    def match(text: str) -> bool:
        if not text.startswith('-'):
            return False
        try:
            float(text)
        except ValueError:
            return False
        return True


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit code 2 (no usage dump), negative numbers as values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NegativeNumber()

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


def machine_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """--L and --psi-bounds as parameter overrides (the loader checks them against the schema)."""
    overrides: dict[str, Any] = {}
    if args.leg_length is not None:
        overrides['machine.leg_length'] = args.leg_length
    if args.psi_bounds is not None:
        overrides['machine.psi_min'], overrides['machine.psi_max'] = args.psi_bounds
    return overrides


def settings_from_args(args: argparse.Namespace) -> Settings:
    """The settings the options select (validated; ConfigError names the key)."""
    return load_settings(args.config, machine_overrides(args))


def machine_from_args(args: argparse.Namespace) -> MachineDescription:
    """The machine description the options select (validated; ConfigError names the key)."""
    return MachineDescription.from_settings(settings_from_args(args))


def add_command(subparsers: argparse._SubParsersAction, parent: argparse.ArgumentParser,
                name: str, handler: Handler, help: str, description: str) -> argparse.ArgumentParser:
    """A subcommand with the common options that runs ``handler``."""
    command = subparsers.add_parser(name, parents=[parent], help=help, description=description)
    command.set_defaults(handler=handler)
    return command


def emit(args: argparse.Namespace, data: dict[str, Any], text: str) -> None:
    """Print ``data`` as JSON with --json, else the human-readable ``text``."""
    print(json.dumps(data, indent=2) if args.json else text)
