"""What the operator panel shows and who may command: pure, no rclpy, no web server.

The panel has no machine logic: the nodes decide what is allowed. This module only turns their
status topics into the page's read-outs and an event log, holds the one-operator control lock,
checks the access token, and formats the live view (docs/panel.md).
"""
from __future__ import annotations

import hmac
import ipaddress
import secrets
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from orthoglide_ros.core.errors import KinematicsError, PanelError
from orthoglide_ros.core.kinematics import conditioning, forward_kinematics
from orthoglide_ros.core.machine import MachineDescription


# Node states that are an alarm (docs/interfaces.md: the *_status `state` values).
ALARM_STATES = {
    'driver': {'fault', 'quick_stop'},
    'guard': {'halted'},
    'trajectory': {'refused', 'fault'},
    'kinematics': {'refused'},
    'program': {'refused', 'aborted'},
}
# Incremental jog steps offered (m).
JOG_STEPS = (1e-5, 1e-4, 1e-3, 1e-2)


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and 'localhost': binding there needs no token."""
    if host == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A random access token (URL-safe, 128 bits)."""
    return secrets.token_urlsafe(16)


def token_ok(expected: str | None, given: str | None) -> bool:
    """Whether ``given`` matches ``expected`` (None: no token needed); constant-time."""
    if expected is None:
        return True
    return given is not None and hmac.compare_digest(expected.encode(), given.encode())


@dataclass
class ControlLock:
    """One operator holds control at a time; everyone else has a read-only view.

    The holder keeps control until it releases it or disconnects; another client may take it
    only when it is free. ``holder`` is an opaque client id.
    """

    holder: str | None = None

    def take(self, client: str) -> bool:
        if self.holder is None:
            self.holder = client
        return self.holder == client

    def release(self, client: str) -> bool:
        """Release if ``client`` holds control; True if it did."""
        if self.holder == client:
            self.holder = None
            return True
        return False

    def has(self, client: str) -> bool:
        return self.holder == client


def status_dict(values: Iterable[Any]) -> dict[str, str]:
    """{key: value} of DiagnosticStatus key/values (anything with .key and .value)."""
    return {kv.key: kv.value for kv in values}


@dataclass(frozen=True)
class Event:
    """One line of the alarms-and-events list."""

    time: float          # wall-clock s (time.time())
    source: str          # node name or 'panel'
    level: str           # 'alarm' or 'info'
    text: str

    def to_json(self) -> dict[str, Any]:
        return {'time': self.time, 'source': self.source, 'level': self.level, 'text': self.text}


@dataclass
class EventLog:
    """Every refusal, halt and fault the nodes report, and the answers to panel commands.

    Statuses repeat every second, so a status is news only when something in it changed: the
    node entering a state of ALARM_STATES (an alarm, with its reason), a new ``last_refusal``
    (the guard and kinematics refuse chunks without leaving ``ok``: an alarm), or another state
    change (info; the first status of a healthy node is not news). Newest first, at most
    ``size`` kept.
    """

    size: int = 200
    events: deque[Event] = field(default_factory=deque)
    _last: dict[str, tuple[str, str, str]] = field(default_factory=dict)

    def add(self, source: str, level: str, text: str, when: float | None = None) -> Event:
        event = Event(time.time() if when is None else when, source, level, text)
        self.events.appendleft(event)
        while len(self.events) > self.size:
            self.events.pop()
        return event

    def status(self, node: str, values: Mapping[str, str], when: float | None = None
               ) -> Event | None:
        """Record one status of ``node``; the event it makes, or None if it is no news."""
        state, reason, refusal = (values.get(key, '') for key in ('state', 'reason', 'last_refusal'))
        previous = self._last.get(node, ('', '', ''))
        self._last[node] = (state, reason, refusal)
        if state in ALARM_STATES.get(node, set()) and (state, reason) != previous[:2]:
            return self.add(node, 'alarm', f'{state}: {reason}' if reason else state, when)
        if refusal and refusal != previous[2]:
            return self.add(node, 'alarm', f'refused: {refusal}', when)
        if previous[0] and state != previous[0]:
            return self.add(node, 'info', f'{state}: {reason}' if reason else state, when)
        return None

    def to_json(self, limit: int = 50) -> list[dict[str, Any]]:
        return [event.to_json() for event in list(self.events)[:limit]]


def _vector(text: str | None) -> list[float] | None:
    """'x y z' (a status value) as floats, None when empty or 'none'."""
    if not text or text == 'none':
        return None
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        return None
    return values if len(values) == 3 else None


def readout(machine: MachineDescription, statuses: Mapping[str, Mapping[str, str]],
            actuators: np.ndarray | None, velocities: np.ndarray | None,
            work_offset: np.ndarray | None = None) -> dict[str, Any]:
    """The DRO: tool point (machine and work coordinates, m), actuator positions (m) and
    velocities (m/s), distance to go (m), live psi/kappa against the guard's band, node states.

    The tool point is FK of the measured actuators (seed eq. 1-2); psi and kappa are those of
    eq. 5 and 7 there. ``work_offset`` is the work origin in machine coordinates (none: zero).
    """
    trajectory, driver, guard = (statuses.get(n, {}) for n in ('trajectory', 'driver', 'guard'))
    tool = None
    psi = kappa = None
    if actuators is not None:
        try:
            point = forward_kinematics(actuators, machine.leg_length)
            tool = point.tolist()
            quality = conditioning(point, machine.leg_length)
            psi = [float(quality.psi[0]), float(quality.psi[2])]
            kappa = float(quality.kappa)
        except KinematicsError:
            tool = None
    offset = np.zeros(3) if work_offset is None else np.asarray(work_offset, dtype=float)
    target = _vector(trajectory.get('target'))
    to_go = (float(np.linalg.norm(np.subtract(target, tool))) if target is not None and tool is not None
             else 0.0)
    return {
        'tool': tool,
        'work': (np.subtract(tool, offset).tolist() if tool is not None else None),
        'actuators': actuators.tolist() if actuators is not None else None,
        'velocities': velocities.tolist() if velocities is not None else None,
        'target': target,
        'to_go': to_go,
        'remaining_time': _float(trajectory.get('remaining_time')),
        'psi': psi,            # [psi_max, psi_min] here (largest and smallest amplification)
        'kappa': kappa,
        'psi_band': [machine.psi_min, machine.psi_max],
        'speed_scale': _float(guard.get('speed_scale')),
        'states': {name: statuses.get(name, {}).get('state', 'unknown')
                   for name in ('driver', 'guard', 'trajectory', 'kinematics')},
        'homed': driver.get('homed') == 'True',
        'reasons': {name: statuses.get(name, {}).get('reason', '')
                    for name in ('driver', 'guard', 'trajectory', 'kinematics')},
    }


def _float(text: str | None) -> float | None:
    try:
        return float(text) if text not in (None, '', 'none') else None
    except ValueError:
        return None


def jog_step_target(base: Iterable[float], axis: int, step: float) -> list[float]:
    """The setpoint of an incremental jog: ``base`` (m) moved by ``step`` (m) along ``axis``.

    Only the step sizes the page offers are accepted; the trajectory node refuses a target
    outside the workspace as from any client.
    """
    if axis not in (0, 1, 2):
        raise PanelError(f'jog: axis must be 0, 1 or 2, got {axis!r}')
    if not any(abs(abs(step) - allowed) < 1e-12 for allowed in JOG_STEPS):
        raise PanelError(f'jog: step {step!r} m is not one of '
                         + ', '.join(f'{s * 1e3:g} mm' for s in JOG_STEPS))
    target = [float(v) for v in base]
    target[axis] += step
    return target


def jog_velocity(direction: Iterable[float], speed: float, max_speed: float) -> list[float]:
    """The jog twist (m/s) for a held button: ``direction`` in {-1, 0, 1}^3 times ``speed``.

    The speed is clipped to [0, ``max_speed``]; the trajectory node clips again to the
    actuator limits there.
    """
    axes = [float(v) for v in direction]
    if len(axes) != 3 or any(v not in (-1.0, 0.0, 1.0) for v in axes):
        raise PanelError(f'jog: direction must be three of -1, 0, 1, got {list(direction)!r}')
    if not np.isfinite(speed) or speed < 0:
        raise PanelError(f'jog: speed must be a non-negative number, got {speed!r}')
    speed = min(float(speed), max_speed)
    return [v * speed for v in axes]
