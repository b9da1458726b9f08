"""The guard node's decisions on the joint_reference stream (pure: no rclpy, times in ns).

For every chunk the monitor decides: forward it unchanged, or halt. A chunk passes when its
stamps are sane (not stale, not rewriting samples already due), every sample passes the
halt-band rules of :mod:`orthoglide_ros.safety.rules` and the machine can still stop safely from its
last sample: the jerk-limited stop from that state (:mod:`orthoglide_ros.safety.stopping`) is computed
and checked with the same rules before the chunk is forwarded. So the driver's buffer always
ends in a state from which a verified stop exists, and a halt (a refused chunk, a malformed
message, the watchdog) sends exactly that stop, starting one sample period after the last
forwarded sample. The fault latches until :meth:`GuardMonitor.reset` finds the machine at rest
at a safe position.

While chunks pass, the slow-down band sets the speed scale (with the direction test of
:func:`orthoglide_ros.safety.rules.speed_scale`); halted, the scale is 0.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from orthoglide_ros.core.chunk import ChunkBuffer, TrajectoryChunk, at_rest
from orthoglide_ros.safety.rules import (
    ActuatorLimits, GuardLimits, check_actuator_samples, slow_down_margin, speed_scale,
)
from orthoglide_ros.core.machine import MachineDescription
from orthoglide_ros.core.settings import GuardSettings
from orthoglide_ros.safety.stopping import stop_trajectory


class GuardState(enum.Enum):
    """What the guard is doing; the `state` of guard_status."""

    OK = 'ok'
    SLOWING = 'slowing'
    HALTED = 'halted'


@dataclass(frozen=True)
class MonitorSettings:
    """Stream supervision parameters (``guard.*``), in the units the monitor works in."""

    min_speed_scale: float
    watchdog_timeout_ns: int
    stale_tolerance_ns: int
    stop_sample_period: float      # s

    @classmethod
    def from_settings(cls, guard: GuardSettings) -> 'MonitorSettings':
        return cls(min_speed_scale=guard.min_speed_scale,
                   watchdog_timeout_ns=round(guard.watchdog_timeout * 1e9),
                   stale_tolerance_ns=round(guard.stale_tolerance * 1e9),
                   stop_sample_period=guard.stop_sample_period)


@dataclass(frozen=True)
class GuardStatus:
    """The guard's state for guard_status: the last chunk's worst indices and the latched trip."""

    state: GuardState = GuardState.OK
    speed_scale: float = 1.0
    rule: str | None = None            # rule that tripped the halt (or sets the slow-down)
    sample: int | None = None          # its sample index in the chunk
    reason: str = 'waiting for joint_reference'
    worst_psi_max: float = math.nan
    worst_psi_min: float = math.nan
    worst_kappa: float = math.nan
    forwarded: int = 0                 # chunks forwarded
    refused: int = 0                   # chunks refused (including those while halted)
    last_refusal: str = ''
    stop_lead: float = math.nan        # s between sending the stop and its first sample

    def values(self) -> dict[str, Any]:
        """Key/values of the DiagnosticStatus."""
        return {'state': self.state.value, 'speed_scale': self.speed_scale,
                'rule': self.rule or '', 'sample': '' if self.sample is None else self.sample,
                'reason': self.reason, 'worst_psi_max': self.worst_psi_max,
                'worst_psi_min': self.worst_psi_min, 'worst_kappa': self.worst_kappa,
                'forwarded': self.forwarded, 'refused': self.refused,
                'last_refusal': self.last_refusal, 'stop_lead': self.stop_lead}


@dataclass(frozen=True)
class Decision:
    """What the node must publish now: on joint_command ``forward`` then ``stop``; the scale."""

    forward: TrajectoryChunk | None = None
    stop: TrajectoryChunk | None = None
    speed_scale: float | None = None
    status_changed: bool = False       # state, rule or refusal changed: publish the status now


class _Horizon(ChunkBuffer):
    """The forwarded samples the driver may still be executing (absolute times, ns)."""

    def last_due_ns(self, now_ns: int) -> int | None:
        """Time of the newest forwarded sample due at or before ``now_ns``."""
        times = self.times_ns
        index = int(np.searchsorted(times, now_ns, side='right'))
        return int(times[index - 1]) if index else None

    def extend(self, chunk: TrajectoryChunk, now_ns: int) -> None:
        """Forget the samples executed before the newest one due (the driver is past them),
        then buffer the chunk: it replaces the samples from its first time on."""
        due_ns = self.last_due_ns(now_ns)
        if due_ns is not None:
            self.drop_before(due_ns)
        self.add_chunk(chunk)


class GuardMonitor:
    """Decides, chunk by chunk and tick by tick, what the guard node forwards."""

    def __init__(self, machine: MachineDescription, limits: GuardLimits,
                 actuator_limits: ActuatorLimits, settings: MonitorSettings) -> None:
        self._machine = machine
        self._limits = limits
        self._actuator_limits = actuator_limits
        self._settings = settings
        self._horizon = _Horizon()
        self._stop: TrajectoryChunk | None = None      # verified stop from the horizon's end
        self._last_margin: float | None = None         # slow-down margin at the horizon's end
        self._last_arrival_ns: int | None = None
        self.status = GuardStatus()

    def configure(self, limits: GuardLimits, actuator_limits: ActuatorLimits,
                  settings: MonitorSettings) -> None:
        """New thresholds (a parameter change); they apply from the next chunk on."""
        self._limits, self._actuator_limits, self._settings = limits, actuator_limits, settings

    @property
    def halted(self) -> bool:
        return self.status.state is GuardState.HALTED

    def on_chunk(self, chunk: TrajectoryChunk, now_ns: int) -> Decision:
        """A well-formed chunk from joint_reference arrived at ``now_ns``."""
        if self.halted:
            self.status = replace(self.status, refused=self.status.refused + 1,
                                  last_refusal=f'halted ({self.status.rule}): reset first')
            return Decision()
        self._last_arrival_ns = now_ns
        stamp_problem = self._check_stamps(chunk, now_ns)
        if stamp_problem is not None:
            return self._halt(*stamp_problem, now_ns)
        # The chunk and the stop from its last sample are judged in one pass over both.
        stop = self._stop_after(chunk)
        parts = (chunk,) if stop is None else (chunk, stop)
        count = len(chunk)
        check = check_actuator_samples(
            self._machine, self._limits, self._actuator_limits,
            *(np.concatenate([getattr(part, name) for part in parts])
              for name in ('positions', 'velocities', 'accelerations')))
        verdict, indices = check.verdict, check.indices
        worst = {} if indices is None else dict(
            worst_psi_max=float(indices.psi_max[:count].max()),
            worst_psi_min=float(indices.psi_min[:count].min()),
            worst_kappa=float(indices.kappa[:count].max()))
        self.status = replace(self.status, **worst)
        if not verdict.ok:
            if verdict.index is not None and verdict.index >= count:
                return self._halt('stopping', count - 1,
                                  f'a stop from the last sample would break {verdict.rule} '
                                  f'at stop sample {verdict.index - count}: {verdict.reason}',
                                  now_ns)
            return self._halt(verdict.rule, verdict.index, verdict.reason, now_ns)
        end_ns = self._horizon.end_ns
        replacing = end_ns is not None and chunk.times_ns[0] <= end_ns
        margin = slow_down_margin(self._limits, indices)[:count]
        scale, slowest = speed_scale(margin, None if replacing else self._last_margin,
                                     self._settings.min_speed_scale)
        self._horizon.extend(chunk, now_ns)
        self._stop, self._last_margin = stop, float(margin[-1])
        state = GuardState.SLOWING if scale < 1.0 else GuardState.OK
        changed = state is not self.status.state
        self.status = replace(
            self.status, state=state, speed_scale=scale, forwarded=self.status.forwarded + 1,
            rule='slow_down' if slowest is not None else None, sample=slowest,
            reason=(f'approaching a bound: {margin[slowest]:.0%} of the slow-down band left'
                    if slowest is not None else 'ok'))
        return Decision(forward=chunk, speed_scale=scale, status_changed=changed)

    def refuse(self, reason: str, now_ns: int) -> Decision:
        """A malformed joint_reference message: never forwarded, and the stream is halted."""
        if self.halted:
            self.status = replace(self.status, refused=self.status.refused + 1,
                                  last_refusal=f'malformed: {reason}')
            return Decision(status_changed=True)
        return self._halt('malformed', None, reason, now_ns)

    def on_tick(self, now_ns: int) -> Decision:
        """Watchdog: mid-motion, silent for longer than the timeout and the forwarded samples
        end within it -> the stop.

        Both conditions, because the stop starts after the last forwarded sample whenever it
        is sent: sending it while samples are still buffered ahead does not stop the machine
        sooner, it only turns a stall of the producer (or of this process: after a stall the
        executor runs this timer before the chunks that arrived meanwhile) into a halt. The
        timeout left before the end is the time the stop has to reach the driver.
        """
        if self.halted or self._horizon.end_at_rest() or self._last_arrival_ns is None:
            return Decision()
        timeout_ns = self._settings.watchdog_timeout_ns
        silence = now_ns - self._last_arrival_ns
        ahead = self._horizon.end_ns - now_ns
        if silence <= timeout_ns or ahead >= timeout_ns:
            return Decision()
        return self._halt('watchdog', None,
                          f'no joint_reference for {silence * 1e-9:.3f} s while moving, the '
                          f'forwarded samples end in {ahead * 1e-9:.3f} s '
                          f'(timeout {timeout_ns * 1e-9:.3f} s)', now_ns,
                          refused_chunk=False)

    def reset(self, now_ns: int) -> tuple[bool, str]:
        """Clear a latched halt once the stop has run out and the machine rests at a safe place."""
        if not self.halted:
            return True, 'not halted'
        if len(self._horizon):
            remaining = self._horizon.end_ns - now_ns
            if remaining > 0:
                return False, (f'still stopping: the forwarded samples run for another '
                               f'{remaining * 1e-9:.3f} s')
            rest = self._horizon.positions[-1:]
            verdict = check_actuator_samples(self._machine, self._limits, self._actuator_limits,
                                             rest, np.zeros((1, 3)), np.zeros((1, 3))).verdict
            if not verdict.ok:
                return False, f'the rest position is not safe: {verdict.reason}'
        tripped = self.status.rule
        self._last_margin = None
        self.status = replace(self.status, state=GuardState.OK, speed_scale=1.0, rule=None,
                              sample=None, reason=f'reset after {tripped}', stop_lead=math.nan)
        return True, f'reset after {tripped}'

    def _check_stamps(self, chunk: TrajectoryChunk, now_ns: int) -> tuple[str, int, str] | None:
        """Stamp sanity: (rule, sample, reason) for a stale or non-monotonic chunk, else None."""
        first_ns = int(chunk.times_ns[0])
        due_ns = self._horizon.last_due_ns(now_ns)
        if due_ns is not None and first_ns <= due_ns:
            return ('non_monotonic', 0, f'the chunk starts {(due_ns - first_ns) * 1e-9:.4f} s before '
                    'the last forwarded sample already due: it would rewrite executed motion')
        if first_ns < now_ns - self._settings.stale_tolerance_ns:
            return ('stale', 0, f'the chunk starts {(now_ns - first_ns) * 1e-9:.4f} s in the past '
                    f'(tolerance {self._settings.stale_tolerance_ns * 1e-9:.4f} s)')
        return None

    def _stop_after(self, chunk: TrajectoryChunk) -> TrajectoryChunk | None:
        """The stop from the chunk's last sample (None when the chunk ends at rest)."""
        if at_rest(chunk.velocities[-1], chunk.accelerations[-1]):
            return None
        return stop_trajectory(self._machine, chunk.positions[-1], chunk.velocities[-1],
                               chunk.accelerations[-1], chunk.end_ns,
                               self._settings.stop_sample_period)

    def _halt(self, rule: str, sample: int | None, reason: str, now_ns: int,
              refused_chunk: bool = True) -> Decision:
        """Latch the fault and send the verified stop from the last forwarded sample (if moving)."""
        stop = self._stop
        refusals = dict(refused=self.status.refused + 1, last_refusal=reason) if refused_chunk else {}
        if stop is not None:
            self._horizon.extend(stop, now_ns)
        self._stop = None
        self.status = replace(
            self.status, state=GuardState.HALTED, speed_scale=0.0, rule=rule, sample=sample,
            reason=reason, **refusals,
            stop_lead=(stop.stamp_ns - now_ns) * 1e-9 if stop is not None else math.nan)
        return Decision(stop=stop, speed_scale=0.0, status_changed=True)
