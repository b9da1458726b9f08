"""Which shipped Fast DDS profile a node process selects (core/dds.py), and that both profiles
are valid Fast DDS XML as far as their shape goes (each node test then loads them for real)."""
from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import pytest

from orthoglide_ros.core.dds import (DEFAULT_PROFILE, LOCALHOST_PROFILE, PROFILE_VARIABLE,
                                     RANGE_VARIABLE, ensure_dds_profile)
from orthoglide_ros.core.paths import dds_profile_path

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def selected(**environ: str) -> dict[str, str]:
    ensure_dds_profile(environ)
    return environ


def test_localhost_gets_the_profile_without_shared_memory() -> None:
    environ = selected(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID='7')
    assert environ[PROFILE_VARIABLE] == str(dds_profile_path(LOCALHOST_PROFILE))
    assert environ[RANGE_VARIABLE] == 'SYSTEM_DEFAULT'
    assert environ['ROS_DOMAIN_ID'] == '7'


def test_the_old_localhost_only_switch_counts_as_localhost() -> None:
    environ = selected(ROS_LOCALHOST_ONLY='1')
    assert environ[PROFILE_VARIABLE] == str(dds_profile_path(LOCALHOST_PROFILE))
    assert 'ROS_LOCALHOST_ONLY' not in environ


@pytest.mark.parametrize('environ', [{}, {RANGE_VARIABLE: 'SUBNET'}, {'ROS_LOCALHOST_ONLY': '0'},
                                     {RANGE_VARIABLE: 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2'}])
def test_otherwise_the_default_profile_and_the_range_untouched(environ: dict[str, str]) -> None:
    before = dict(environ)
    ensure_dds_profile(environ)
    assert environ.pop(PROFILE_VARIABLE) == str(dds_profile_path(DEFAULT_PROFILE))
    assert environ == before


def test_the_suite_default_profile_is_refined_for_localhost() -> None:
    environ = selected(FASTRTPS_DEFAULT_PROFILES_FILE=str(dds_profile_path(DEFAULT_PROFILE)),
                       ROS_AUTOMATIC_DISCOVERY_RANGE='localhost')
    assert environ[PROFILE_VARIABLE] == str(dds_profile_path(LOCALHOST_PROFILE))


@pytest.mark.parametrize('variable', [PROFILE_VARIABLE, 'FASTDDS_DEFAULT_PROFILES_FILE'])
def test_a_profile_of_the_users_own_is_never_touched(variable: str) -> None:
    environ = {variable: '/etc/my_fastdds.xml', RANGE_VARIABLE: 'LOCALHOST'}
    before = dict(environ)
    ensure_dds_profile(environ)
    assert environ == before


def participant(name: str) -> ElementTree.Element:
    root = ElementTree.parse(dds_profile_path(name)).getroot()
    (element,) = root.findall('f:participant', NS)
    assert element.get('is_default_profile') == 'true'
    return element


@pytest.mark.parametrize('name', [DEFAULT_PROFILE, LOCALHOST_PROFILE])
def test_both_profiles_lease_3_s_over_udp_only(name: str) -> None:
    rtps = participant(name).find('f:rtps', NS)
    assert rtps.findtext('f:useBuiltinTransports', namespaces=NS) == 'false'
    assert rtps.findtext('f:builtin/f:discovery_config/f:leaseDuration/f:sec', namespaces=NS) == '3'
    transports = ElementTree.parse(dds_profile_path(name)).getroot().findall(
        'f:transport_descriptors/f:transport_descriptor', NS)
    assert [t.findtext('f:type', namespaces=NS) for t in transports] == ['UDPv4']


def test_the_localhost_profile_announces_to_127_0_0_1_only() -> None:
    builtin = participant(LOCALHOST_PROFILE).find('f:rtps/f:builtin', NS)
    peers = builtin.findall('f:initialPeersList/f:locator/f:udpv4/f:address', NS)
    assert [peer.text for peer in peers] == ['127.0.0.1']
    assert builtin.find('f:metatrafficMulticastLocatorList', NS) is None
    assert builtin.find('f:metatrafficUnicastLocatorList/f:locator/f:udpv4', NS) is not None
