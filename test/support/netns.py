"""Two test "hosts" on one machine: network namespaces joined by a veth pair (needs root).

Each namespace gets one end of the pair with an address on a private /24 of its own, loopback
up, multicast enabled and a 224.0.0.0/4 route, so DDS discovery runs over UDP between them
exactly as between two machines. Everything is deleted on exit; traffic never leaves them.

Both "hosts" have the same hostname, so Fast DDS may take a peer for a local one and send to
its loopback address, which in the other namespace is its own. :meth:`TwoHosts.dds_profile`
writes a participant profile whose UDP transport uses the veth address only (and the suite's
3 s lease), one per host.
"""
from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import Sequence


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, text=True)


class TwoHosts:
    """Context manager: namespaces ``host_a`` and ``host_b`` with addresses ``address_a/_b``."""

    def __init__(self, tag: str | None = None) -> None:
        tag = tag or str(os.getpid() % 100000)
        self.host_a, self.host_b = f'og{tag}a', f'og{tag}b'
        subnet = 200 + os.getpid() % 50
        self.address_a, self.address_b = f'10.231.{subnet}.1', f'10.231.{subnet}.2'

    def __enter__(self) -> 'TwoHosts':
        try:
            for host in (self.host_a, self.host_b):
                _ip('netns', 'add', host)
                _ip('-n', host, 'link', 'set', 'lo', 'up')
            _ip('link', 'add', f'{self.host_a}v', 'netns', self.host_a, 'type', 'veth',
                'peer', 'name', f'{self.host_b}v', 'netns', self.host_b)
            for host, address in ((self.host_a, self.address_a), (self.host_b, self.address_b)):
                device = f'{host}v'
                _ip('-n', host, 'addr', 'add', f'{address}/24', 'dev', device)
                _ip('-n', host, 'link', 'set', device, 'multicast', 'on', 'up')
                _ip('-n', host, 'route', 'add', '224.0.0.0/4', 'dev', device)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *_: object) -> None:
        for host in (self.host_a, self.host_b):
            subprocess.run(['ip', 'netns', 'del', host], capture_output=True)

    def address(self, host: str) -> str:
        return self.address_a if host == self.host_a else self.address_b

    def dds_profile(self, host: str, path: Path) -> Path:
        """Write a Fast DDS profile for processes in ``host``: UDPv4 on its veth address only."""
        path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>veth_only</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>{self.address(host)}</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="two_hosts" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>veth_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec></leaseDuration>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
""")
        return path

    @staticmethod
    def command(host: str, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside namespace ``host``."""
        return ['ip', 'netns', 'exec', host, *argv]
