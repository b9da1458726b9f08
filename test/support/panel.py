"""The operator panel and the Foxglove node as processes next to a RunningSuite, and a headless
Chromium (Debian's, driven by Playwright) with a fresh profile, for the system tests."""
from __future__ import annotations

import re
import socket
from pathlib import Path
from typing import Iterator

from orthoglide_ros.cli.panel import READY
from orthoglide_ros.tools.process import ChildProcess
from support.ros import wait_until

CHROMIUM = '/usr/bin/chromium'
CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
                 '--disable-component-update', '--disable-sync', '--no-first-run']
STARTUP_TIMEOUT = 60.0


def free_port() -> int:
    """A TCP port nobody listens on now (the OS's pick)."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def start_panel(env: dict[str, str], log_dir: Path, *options: str) -> tuple[ChildProcess, str]:
    """``orthoglide panel --port 0`` on the suite's domain; (process, URL) once it is ready."""
    process = ChildProcess('orthoglide', ['panel', '--port', '0', *options],
                           dict(env, PYTHONUNBUFFERED='1'), log_dir / 'panel.log', 'panel')
    pattern = re.compile(re.escape(READY) + r'(\S+)')
    match = wait_until(lambda: pattern.search(process.output()) or not process.alive(),
                       STARTUP_TIMEOUT, 'the panel to be ready')
    assert process.alive(), process.output()
    return process, match.group(1)


def start_foxglove(env: dict[str, str], log_dir: Path, port: int) -> ChildProcess:
    """``foxglove_node`` on ``port``, once its server is up and the suite's topics forwarded."""
    process = ChildProcess('foxglove_node', ['--ros-args', '-p', f'foxglove.port:={port}'],
                           dict(env, PYTHONUNBUFFERED='1'), log_dir / 'foxglove.log', 'foxglove')
    wait_until(lambda: ('forwarding /joint_states' in process.output()
                        and 'foxglove server ready' in process.output()) or not process.alive(),
               STARTUP_TIMEOUT, 'the Foxglove node to forward joint_states')
    assert process.alive(), process.output()
    return process


def browser_context(user_data_dir: Path) -> Iterator:
    """A Playwright browser context on Debian's chromium with a profile of its own."""
    from playwright.sync_api import sync_playwright
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(user_data_dir), executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True,
            viewport={'width': 1400, 'height': 1000})
        try:
            yield context
        finally:
            context.close()
