"""The panel's pure side: access (loopback, token), the one-operator lock, the event log made
from status topics, the DRO, and the jog commands it forwards."""
from __future__ import annotations

import numpy as np
import pytest

from orthoglide_ros.core.errors import PanelError
from orthoglide_ros.core.kinematics import conditioning, forward_kinematics
from orthoglide_ros.core.machine import load_machine
from orthoglide_ros.panel.model import (ControlLock, EventLog, is_loopback, jog_step_target,
                                        jog_velocity, new_token, readout, token_ok)

MACHINE = load_machine()
L = MACHINE.leg_length


@pytest.mark.parametrize('host, loopback', [('127.0.0.1', True), ('127.3.4.5', True), ('::1', True),
                                            ('localhost', True), ('0.0.0.0', False),
                                            ('192.168.1.10', False), ('::', False),
                                            ('panel.example', False)])
def test_only_loopback_addresses_go_without_a_token(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback


def test_tokens_are_random_and_checked_exactly() -> None:
    token = new_token()
    assert len(token) >= 20 and token != new_token()
    assert token_ok(token, token)
    assert not token_ok(token, None) and not token_ok(token, token[:-1]) and not token_ok(token, '')
    assert token_ok(None, None) and token_ok(None, 'anything')


def test_one_operator_holds_control_until_released() -> None:
    lock = ControlLock()
    assert lock.take('a') and lock.has('a')
    assert not lock.take('b') and not lock.has('b')
    assert not lock.release('b') and lock.has('a')
    assert lock.release('a') and lock.holder is None
    assert lock.take('b')


def test_events_are_alarms_state_changes_and_refusals_newest_first() -> None:
    log = EventLog()
    assert log.status('driver', {'state': 'operation', 'reason': ''}, when=1.0) is None
    assert log.status('driver', {'state': 'operation', 'reason': ''}, when=2.0) is None  # repeat
    fault = log.status('driver', {'state': 'fault', 'reason': 'following error 3 mm'}, when=3.0)
    assert (fault.level, fault.text) == ('alarm', 'fault: following error 3 mm')
    assert log.status('driver', {'state': 'fault', 'reason': 'following error 3 mm'}) is None
    assert log.status('driver', {'state': 'disabled', 'reason': 'following error 3 mm'}).level == 'info'
    refusal = log.status('guard', {'state': 'ok', 'last_refusal': 'stale chunk'}, when=4.0)
    assert (refusal.level, refusal.text) == ('alarm', 'refused: stale chunk')
    halted = log.status('guard', {'state': 'halted', 'reason': 'psi_max 3.1', 'last_refusal': 'stale chunk'})
    assert halted.level == 'alarm' and 'psi_max' in halted.text
    refused = log.status('trajectory', {'state': 'refused', 'reason': 'setpoint: outside'})
    assert refused.level == 'alarm'
    assert [e['source'] for e in log.to_json()] == ['trajectory', 'guard', 'guard', 'driver', 'driver']


def test_the_event_log_keeps_the_newest() -> None:
    log = EventLog(size=3)
    for index in range(5):
        log.add('panel', 'info', str(index))
    assert [e['text'] for e in log.to_json()] == ['4', '3', '2']


def test_readout_is_the_forward_kinematics_and_conditioning_of_the_measured_state() -> None:
    rho = np.array([L + 0.01, L - 0.005, L])
    point = forward_kinematics(rho, L)
    statuses = {'trajectory': {'state': 'moving', 'target': '0.01 0 0', 'remaining_time': '0.5'},
                'driver': {'state': 'operation', 'homed': 'True'},
                'guard': {'state': 'ok', 'speed_scale': '1'}}
    dro = readout(MACHINE, statuses, rho, np.array([0.1, 0.0, 0.0]), work_offset=np.array([0.001, 0, 0]))
    assert dro['tool'] == pytest.approx(point.tolist())
    assert dro['work'] == pytest.approx((point - [0.001, 0, 0]).tolist())
    assert dro['to_go'] == pytest.approx(np.linalg.norm(point - [0.01, 0, 0]))
    quality = conditioning(point, L)
    assert dro['psi'] == pytest.approx([quality.psi[0], quality.psi[2]])
    assert dro['kappa'] == pytest.approx(float(quality.kappa))
    assert dro['psi_band'] == [MACHINE.psi_min, MACHINE.psi_max]
    assert dro['homed'] and dro['states']['kinematics'] == 'unknown'
    assert dro['remaining_time'] == 0.5 and dro['speed_scale'] == 1.0
    empty = readout(MACHINE, {}, None, None)
    assert empty['tool'] is None and empty['to_go'] == 0.0 and not empty['homed']


def test_step_jog_offers_only_the_four_steps() -> None:
    assert jog_step_target([0.0, 0.01, 0.0], 1, -1e-3) == pytest.approx([0.0, 0.009, 0.0])
    assert jog_step_target([0.0, 0.0, 0.0], 2, 1e-5) == pytest.approx([0.0, 0.0, 1e-5])
    with pytest.raises(PanelError, match='not one of'):
        jog_step_target([0.0, 0.0, 0.0], 0, 0.05)
    with pytest.raises(PanelError, match='axis'):
        jog_step_target([0.0, 0.0, 0.0], 3, 1e-3)


def test_continuous_jog_velocity_is_a_signed_axis_clipped_to_the_jog_speed() -> None:
    assert jog_velocity([0, -1, 0], 0.01, 0.05) == [0.0, -0.01, 0.0]
    assert jog_velocity([1, 0, 0], 1.0, 0.05) == [0.05, 0.0, 0.0]
    for bad in ([2, 0, 0], [0.5, 0, 0], [1, 0]):
        with pytest.raises(PanelError):
            jog_velocity(bad, 0.01, 0.05)
    with pytest.raises(PanelError):
        jog_velocity([1, 0, 0], float('nan'), 0.05)
