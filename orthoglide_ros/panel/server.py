"""The operator panel's web server: static page + one WebSocket per browser (aiohttp).

The page gets the machine's description once and the live view ten times a second; it sends
commands as JSON and gets each node's answer back. Access (docs/panel.md): the server binds
127.0.0.1 unless told otherwise, and then every request needs the token printed at start-up;
one client holds control at a time, the others see a read-only view; the quick stop works from
every client. The jog deadman lives here too: the page repeats a held jog every
JOG_REPEAT_S, and the server stops the jog when the repeats stop, the page loses focus or
the connection drops (the trajectory node's own `trajectory.jog_timeout` stops it after that).
"""
from __future__ import annotations

import asyncio
import itertools
import json
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Awaitable, Callable

from aiohttp import WSMsgType, web

from orthoglide_ros.core.errors import OrthoglideError, PanelError
from orthoglide_ros.panel.bridge import OVERRIDES, SWITCHES, TRIGGERS, PanelBridge
from orthoglide_ros.panel.model import (JOG_STEPS, ControlLock, jog_step_target, jog_velocity,
                                        token_ok)

STATIC = Path(__file__).parent / 'static'
STATE_PERIOD_S = 0.1          # live view to every page
JOG_PERIOD_S = 0.02           # jog twists to the trajectory node while a jog is held (50 Hz)
JOG_DEADMAN_S = 0.3           # no repeat from the page for this long: the jog stops
JOG_REPEAT_S = 0.1            # how often the page repeats a held jog (told to the page)
JOG_MAX_SPEED = 0.05          # m/s, the fastest jog the page offers (trajectory.jog_speed)
MAX_PROGRAM_BYTES = 5_000_000
HEARTBEAT_S = 10.0            # WebSocket ping period; no pong within half of it: disconnected
# Program buttons that are the trajectory node's own hold and resume.
ALIASES = {'program_hold': 'hold', 'program_resume': 'resume'}


@dataclass
class _Jog:
    client: str
    velocity: list[float]
    expires: float            # time.monotonic()


class PanelServer:
    """The aiohttp application around one :class:`PanelBridge`."""

    def __init__(self, bridge: PanelBridge, token: str | None = None) -> None:
        self.bridge = bridge
        self.token = token
        self.control = ControlLock()
        self._jog: _Jog | None = None
        self._ids = itertools.count(1)
        self._sockets: dict[str, web.WebSocketResponse] = {}
        self._program_sent: dict[str, int] = {}      # client -> program version it has
        self.app = web.Application(middlewares=[self._access])
        self.app.add_routes([web.get('/', self._index), web.get('/ws', self._socket),
                             web.get('/api/health', self._health),
                             web.static('/static', STATIC)])
        self.app.on_startup.append(self._start_tasks)
        self.app.on_cleanup.append(self._stop_tasks)
        self._tasks: list[asyncio.Task] = []

    # --- access -------------------------------------------------------------------------------
    @web.middleware
    async def _access(self, request: web.Request, handler: Callable[[web.Request], Awaitable]):
        if request.path != '/api/health' and not token_ok(self.token, request.query.get('token')):
            raise web.HTTPForbidden(text='orthoglide panel: a valid ?token= is required '
                                         '(printed when the panel started)')
        return await handler(request)

    async def _index(self, request: web.Request) -> web.FileResponse:
        return web.FileResponse(STATIC / 'index.html')

    async def _health(self, request: web.Request) -> web.Response:
        return web.json_response({'ok': True})

    # --- periodic work ------------------------------------------------------------------------
    async def _start_tasks(self, app: web.Application) -> None:
        self._tasks = [asyncio.create_task(self._broadcast()), asyncio.create_task(self._jog_loop())]

    async def _stop_tasks(self, app: web.Application) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._jog is not None:
            self.bridge.jog([0.0, 0.0, 0.0])
        for socket in list(self._sockets.values()):
            await socket.close()

    async def _broadcast(self) -> None:
        since = 0.0
        while True:
            await asyncio.sleep(STATE_PERIOD_S)
            if not self._sockets:
                continue
            view = self.bridge.snapshot(since)
            newest = [series[-1][0] for series in view['plot'].values() if series]
            since = max(newest, default=since)
            view['jogging'] = self._jog is not None
            for client, socket in list(self._sockets.items()):
                message = dict(view, type='state', control=self.control.has(client),
                               controlled=self.control.holder is not None)
                try:
                    if self._program_sent.get(client, 0) != view['program_version']:
                        self._program_sent[client] = view['program_version']
                        await socket.send_str(json.dumps(dict(self.bridge.program_view(),
                                                              type='program')))
                    await socket.send_str(json.dumps(message))
                except (ConnectionError, RuntimeError):
                    pass            # the socket's own handler cleans up

    async def _jog_loop(self) -> None:
        """Publish the held jog at 50 Hz; a zero twist once when it ends (the deadman)."""
        while True:
            await asyncio.sleep(JOG_PERIOD_S)
            jog = self._jog
            if jog is None:
                continue
            if time.monotonic() > jog.expires:
                self._end_jog('no repeat from the page (deadman)')
            else:
                self.bridge.jog(jog.velocity)

    def _end_jog(self, why: str, client: str | None = None) -> None:
        if self._jog is None or (client is not None and self._jog.client != client):
            return
        self._jog = None
        self.bridge.jog([0.0, 0.0, 0.0])
        self.bridge.note('info', f'jog stopped: {why}')

    # --- one page -----------------------------------------------------------------------------
    async def _socket(self, request: web.Request) -> web.WebSocketResponse:
        # A dead page is noticed by the heartbeat (a ping every HEARTBEAT_S, the pong due within
        # half of it): generous, since a dropped socket releases control (1 s for the pong is
        # tight on a loaded machine); held jogs do not depend on it (JOG_DEADMAN_S).
        socket = web.WebSocketResponse(heartbeat=HEARTBEAT_S)
        await socket.prepare(request)
        client = f'client-{next(self._ids)}'
        self._sockets[client] = socket
        machine = self.bridge.machine
        workspace = machine.workspace
        await socket.send_str(json.dumps({
            'type': 'hello', 'client': client,
            # Who holds control, before the first live view: a page must not offer to take
            # control while another page holds it (the lock refuses it anyway).
            'control': self.control.has(client), 'controlled': self.control.holder is not None,
            'machine': {'frame_id': machine.frame_id, 'leg_length': machine.leg_length,
                        'cube': [workspace.cube_min, workspace.cube_max],
                        'psi_band': [machine.psi_min, machine.psi_max],
                        'max_velocity': machine.max_actuator_velocity.tolist(),
                        'max_acceleration': machine.max_actuator_acceleration.tolist(),
                        'jog_steps': list(JOG_STEPS), 'jog_max_speed': JOG_MAX_SPEED,
                        'jog_repeat': JOG_REPEAT_S}}))
        view = self.bridge.program_view()
        if view['version']:
            self._program_sent[client] = view['version']
            await socket.send_str(json.dumps(dict(view, type='program')))
        try:
            async for message in socket:
                if message.type != WSMsgType.TEXT:
                    continue
                reply = await self._handle(client, message.data)
                try:
                    await socket.send_str(json.dumps(dict(reply, type='reply')))
                except ConnectionError:          # the page left while its command ran
                    break
        finally:
            del self._sockets[client]
            self._program_sent.pop(client, None)
            self._end_jog('the page disconnected', client)
            if self.control.release(client):
                self.bridge.note('info', f'{client} disconnected; control released')
        return socket

    async def _handle(self, client: str, text: str) -> dict[str, Any]:
        """One command from a page: {'id': n, 'cmd': name, ...}; the answer."""
        try:
            request = json.loads(text)
            if not isinstance(request, dict) or not isinstance(request.get('cmd'), str):
                raise PanelError('a command is a JSON object with a "cmd" string')
        except (json.JSONDecodeError, PanelError) as error:
            return {'id': None, 'ok': False, 'message': f'bad request: {error}'}
        command, ident = request['cmd'], request.get('id')
        try:
            ok, text = await self._command(client, command, request)
        except OrthoglideError as error:      # PanelError, SuiteError (service not there)
            ok, text = False, str(error)
        except (TypeError, ValueError) as error:     # a malformed argument
            ok, text = False, f'{command}: bad argument ({error})'
        if command not in ('jog', 'jog_stop') or not ok:
            self.bridge.note('info' if ok and command != 'quick_stop' else 'alarm',
                             f'{command}: ' + (text or ('done' if ok else 'refused')))
        return {'id': ident, 'cmd': command, 'ok': ok, 'message': text}

    async def _command(self, client: str, command: str, request: dict[str, Any]) -> tuple[bool, str]:
        loop = asyncio.get_running_loop()
        if command == 'quick_stop':        # from every page, control or not
            self._end_jog('quick stop')
            ok, text = await loop.run_in_executor(None, self.bridge.trigger, 'quick_stop')
            try:        # the planner's stop only keeps its stream from being refused
                await loop.run_in_executor(None, self.bridge.trigger, 'stop')
            except OrthoglideError as error:
                text += f' (trajectory/stop: {error})'
            return ok, text
        if command == 'take_control':
            if self.control.take(client):
                return True, f'{client} has control'
            return False, f'{self.control.holder} has control'
        if command == 'release_control':
            self._end_jog('control released', client)
            return self.control.release(client), ''
        if command == 'jog_stop':          # stopping is never refused
            self._end_jog('released', client)
            return True, ''
        if not self.control.has(client):
            raise PanelError(f'{command}: this page has no control (read-only view)')
        command = ALIASES.get(command, command)
        if command in TRIGGERS:
            return await loop.run_in_executor(None, self.bridge.trigger, command)
        if command in SWITCHES:
            return await loop.run_in_executor(None, self.bridge.switch, command,
                                              bool(request.get('value')))
        if command in OVERRIDES:
            return await loop.run_in_executor(None, self.bridge.override, command,
                                              float(request.get('value', -1.0)))
        if command == 'program_load':
            name, text = request.get('name') or 'program', request.get('text')
            if not isinstance(text, str) or not isinstance(name, str):
                raise PanelError('program_load: needs a name and the program text')
            if len(text.encode()) > MAX_PROGRAM_BYTES:
                raise PanelError(f'program_load: larger than {MAX_PROGRAM_BYTES // 1_000_000} MB')
            self.bridge.load_program(name, text)
            return True, f'{name} sent ({len(text.splitlines())} lines); checking'
        if command == 'mdi':
            line = request.get('line')
            if not isinstance(line, str) or not line.strip():
                raise PanelError('mdi: needs one line of G-code')
            self.bridge.mdi(line)
            return True, line
        if command in ('enable', 'disable'):
            return await loop.run_in_executor(None, self.bridge.enable, command == 'enable')
        if command == 'jog_step':
            base = self.bridge.jog_base()
            if base is None:
                raise PanelError('jog: the tool position is not known yet')
            target = jog_step_target(base, int(request.get('axis', -1)), float(request.get('step', 0)))
            self.bridge.setpoint(target)
            return True, 'setpoint ' + ' '.join(f'{v * 1e3:.3f}' for v in target) + ' mm'
        if command == 'jog':
            velocity = jog_velocity(request.get('direction', ()), float(request.get('speed', 0)),
                                    JOG_MAX_SPEED)
            self._jog = _Jog(client, velocity, time.monotonic() + JOG_DEADMAN_S)
            self.bridge.jog(velocity)
            return True, ''
        raise PanelError(f'unknown command {command!r}')


def serve(bridge: PanelBridge, host: str, port: int, token: str | None,
          ready: Callable[[str], None]) -> None:
    """Run the panel until SIGINT/SIGTERM; ``ready(url)`` once it listens."""
    server = PanelServer(bridge, token)

    async def main() -> None:
        stop = asyncio.Event()
        for signum in (signal.SIGINT, signal.SIGTERM):
            asyncio.get_running_loop().add_signal_handler(signum, stop.set)
        runner = web.AppRunner(server.app)
        await runner.setup()
        site = web.TCPSite(runner, host, port)
        await site.start()
        bound = runner.addresses[0][1] if runner.addresses else port
        shown = f'[{host}]' if ':' in host else host
        ready(f'http://{shown}:{bound}/' + (f'?token={token}' if token else ''))
        try:
            await stop.wait()
        finally:
            await runner.cleanup()
    asyncio.run(main())
