"""Subcommand ``panel``: the operator's browser panel against a running suite (docs/panel.md).

The panel is a client of the suite (same ROS_DOMAIN_ID and namespace); it binds 127.0.0.1 by
default. Any other address needs ``--host`` explicitly, and then every request needs the token
printed at start-up.
"""
from __future__ import annotations

import argparse
import sys

from orthoglide_ros.cli.common import EXIT_OK, add_command, machine_from_args

DEFAULT_PORT = 8080
READY = 'panel ready at '      # the line `orthoglide bringup --panel` waits for


def _panel(args: argparse.Namespace) -> int:
    from orthoglide_ros.panel.bridge import PanelBridge
    from orthoglide_ros.panel.model import is_loopback, new_token
    from orthoglide_ros.panel.server import serve
    machine = machine_from_args(args)
    token = None if is_loopback(args.host) else new_token()
    bridge = PanelBridge(machine, namespace=args.namespace)

    def ready(url: str) -> None:
        if token is not None:
            print(f'[orthoglide panel] listening on {args.host}, not only this machine: '
                  'every request needs the token in the URL', file=sys.stderr)
        print(f'[orthoglide panel] {READY}{url}', file=sys.stderr, flush=True)
    try:
        serve(bridge, args.host, args.port, token, ready)
    finally:
        bridge.close()
    return EXIT_OK


def register(subparsers: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    """Add ``panel`` to the ``orthoglide`` parser."""
    panel = add_command(
        subparsers, parent, 'panel', _panel, help='serve the operator panel for a running suite',
        description='Serve the browser panel (DRO, machine, jog, programs, alarms, live plot) '
                    'for the suite on this ROS_DOMAIN_ID until Ctrl-C.')
    panel.add_argument('--host', default='127.0.0.1',
                       help='address to bind (default 127.0.0.1; any other needs the printed token)')
    panel.add_argument('--port', type=int, default=DEFAULT_PORT,
                       help=f'TCP port (default {DEFAULT_PORT}; 0 picks a free one)')
    panel.add_argument('--namespace', default='', help='the suite\'s namespace (default none)')
