"""Run inside host A of a TwoHosts pair: the suite with its driver in host B, and the demo job.

argv: DRIVER_HOST BAG LOG_DIR PROFILE_A PROFILE_B (the Fast DDS profiles of TwoHosts.dds_profile).
Discovery is the default (subnet, multicast over the veth). Prints one line per job segment,
then the exit codes; exits 0 once every segment arrived and every node exited 0.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from orthoglide_ros.tools.jobs import pocket_job  # noqa: E402
from orthoglide_ros.core.machine import load_machine  # noqa: E402
from orthoglide_ros.core.paths import default_config_path  # noqa: E402
from orthoglide_ros.tools.suite import Suite, SuiteClient  # noqa: E402
from support.netns import TwoHosts  # noqa: E402
from support.ros import DomainLease  # noqa: E402


def main() -> int:
    driver_host, bag, log_dir, profile_a, profile_b = sys.argv[1:6]
    lease = DomainLease()
    env = lease.environment()
    env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE')          # subnet: across the veth
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile_a
    os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile_a   # this process's client
    driver_prefix = TwoHosts.command(driver_host, ['env', f'FASTRTPS_DEFAULT_PROFILES_FILE={profile_b}'])
    suite = Suite(log_dir=Path(log_dir), config=default_config_path(), bag=Path(bag), env=env,
                  command_prefix=lambda name: driver_prefix if name == 'driver' else [])
    machine = load_machine()
    codes: dict[str, int] = {}
    try:
        suite.start()
        client = SuiteClient(lease.domain_id)
        try:
            client.wait_for_nodes(suite.names(), 90.0, suite.dead)
            client.enable_and_home(120.0)
            for segment in pocket_job(machine.workspace):
                seconds = client.run_path(segment.points, machine.frame_id, timeout=120.0)
                print(f'{segment.name} arrived in {seconds:.2f} s', flush=True)
        finally:
            client.close()
    finally:
        codes = suite.stop()
        lease.release()
    print('exit codes', codes, flush=True)
    return 0 if codes and all(code == 0 for code in codes.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
