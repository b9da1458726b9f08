"""The Fast DDS set-up of the node processes: which shipped participant profile applies.

Every node executable calls :func:`ensure_dds_profile` before rclpy.init, so a node started by
hand, by a launch file or by Suite gets the same set-up. Two profiles ship in config/:

- ``fastdds.xml``: a 3 s participant lease (Fast DDS's default is 20 s), so that a node killed
  with SIGKILL leaves its peers' graph 3 s after the crash (the driver refuses commands while a
  dead guard's joint_command publisher is still counted), and UDP only.
- ``fastdds_localhost.xml``, for ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: rmw_fastrtps's own
  LOCALHOST set-up appends Fast DDS's shared-memory transport to whatever the profile says, and
  Fast DDS 2.14 loses a participant restarted after SIGKILL on it: the new process re-creates
  the dead one's port segment while its peers keep writing into the old one, so the restarted
  node receives nothing (eProsima/Fast-DDS#5053, PR #4728; seen here as a restarted guard that
  never forwarded a sample). The profile is the same localhost-only discovery without shared
  memory (UDP, no multicast, 127.0.0.1's well-known ports of 32 participants as initial peers)
  and the process runs with the rmw's ``SYSTEM_DEFAULT`` range, which leaves the profile alone.

A profile of the user's own (FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE)
is never touched; nor is LOCALHOST with ``ROS_STATIC_PEERS``, which the profile cannot express.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import MutableMapping

from orthoglide_ros.core.paths import dds_profile_path

PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
_PROFILE_VARIABLES = (PROFILE_VARIABLE, 'FASTDDS_DEFAULT_PROFILES_FILE')
RANGE_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
DEFAULT_PROFILE = 'fastdds.xml'
LOCALHOST_PROFILE = 'fastdds_localhost.xml'


def _localhost_only(environ: MutableMapping[str, str]) -> bool:
    """Discovery limited to this host, as rcl reads it (ROS_LOCALHOST_ONLY=1 is the old form)."""
    discovery_range = environ.get(RANGE_VARIABLE, '').strip().upper()
    if discovery_range:
        return discovery_range == 'LOCALHOST'
    return environ.get('ROS_LOCALHOST_ONLY', '').strip() == '1'


def ensure_dds_profile(environ: MutableMapping[str, str] = os.environ) -> None:
    """Select the shipped profile for this process's environment (module docstring)."""
    own = [environ[name] for name in _PROFILE_VARIABLES if environ.get(name)]
    if own and Path(own[0]) != dds_profile_path(DEFAULT_PROFILE):
        return
    if _localhost_only(environ) and not environ.get('ROS_STATIC_PEERS', '').strip():
        environ[PROFILE_VARIABLE] = str(dds_profile_path(LOCALHOST_PROFILE))
        environ[RANGE_VARIABLE] = 'SYSTEM_DEFAULT'
        environ.pop('ROS_LOCALHOST_ONLY', None)
    else:
        environ[PROFILE_VARIABLE] = str(dds_profile_path(DEFAULT_PROFILE))
