"""QoS profiles as rosbag2 stores them: the ``offered_qos_profiles`` YAML of a channel.

rosbag2 (metadata version 9, Jazzy) writes one entry per publisher it saw, policies as rmw
strings (``keep_last``, ``reliable``, ``transient_local``, ``automatic``) and durations as
``{sec, nsec}``, with ``9223372036 s 854775807 ns`` meaning infinite. Older bags (version <= 8)
use the rmw enum integers; both are read.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from orthoglide_ros.core.errors import BagError

INFINITE_NS = 2 ** 63 - 1   # RMW_DURATION_INFINITE
# The graph reports publishers' history as unknown with depth 0 (rosbag2 records exactly that);
# a replaying publisher then keeps this many messages, enough for a burst of chunks.
UNKNOWN_DEPTH_REPLACEMENT = 100

# rmw enum values of metadata version <= 8, by policy.
_LEGACY_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic',
                   5: 'best_available'},
}


@dataclass(frozen=True)
class QosProfile:
    """One publisher's offered QoS; policies as rmw strings, durations in ns."""

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_rosbag2(self) -> dict[str, Any]:
        """The mapping rosbag2 writes for this profile (its key order)."""
        return {
            'history': self.history, 'depth': self.depth, 'reliability': self.reliability,
            'durability': self.durability, 'deadline': _duration(self.deadline_ns),
            'lifespan': _duration(self.lifespan_ns), 'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_rosbag2(cls, entry: dict[str, Any]) -> 'QosProfile':
        """Parse one entry (version 9 strings or version <= 8 integers)."""
        try:
            policies = {}
            for policy, names in _LEGACY_NAMES.items():
                value = entry[policy]
                policies[policy] = names.get(value, 'unknown') if isinstance(value, int) else str(value)
            return cls(depth=int(entry['depth']),
                       deadline_ns=_nanoseconds(entry['deadline']),
                       lifespan_ns=_nanoseconds(entry['lifespan']),
                       liveliness_lease_duration_ns=_nanoseconds(entry['liveliness_lease_duration']),
                       avoid_ros_namespace_conventions=bool(entry['avoid_ros_namespace_conventions']),
                       **policies)
        except (KeyError, TypeError, ValueError) as error:
            raise BagError(f'offered_qos_profiles entry is malformed ({error!r})') from None


def _duration(ns: int) -> dict[str, int]:
    seconds, nanoseconds = divmod(int(ns), 1_000_000_000)
    return {'sec': seconds, 'nsec': nanoseconds}


def _nanoseconds(value: dict[str, Any]) -> int:
    return min(INFINITE_NS, int(value['sec']) * 1_000_000_000 + int(value['nsec']))


def offered_qos_yaml(profiles: list[QosProfile]) -> str:
    """The channel metadata value ``offered_qos_profiles``: a YAML list, '' for no profile."""
    if not profiles:
        return ''
    return yaml.safe_dump([profile.to_rosbag2() for profile in profiles], sort_keys=False,
                          default_flow_style=False)


def parse_offered_qos(text: str) -> list[QosProfile]:
    """Inverse of :func:`offered_qos_yaml`; raises BagError for malformed YAML."""
    if not text.strip():
        return []
    try:
        entries = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise BagError(f'offered_qos_profiles is not valid YAML ({str(error).splitlines()[0]})') from None
    if not isinstance(entries, list):
        raise BagError('offered_qos_profiles is not a YAML list')
    return [QosProfile.from_rosbag2(entry) for entry in entries]


def subscription_request(offers: list[QosProfile]) -> tuple[str, str]:
    """(reliability, durability) a recorder should request to hear every offering publisher.

    As rosbag2's ``adapt_request_to_offers``: reliable only if every publisher is reliable,
    transient local only if every publisher is (else a best-effort or volatile publisher would
    be incompatible and never heard).
    """
    if not offers:
        return 'reliable', 'volatile'
    reliable = all(offer.reliability == 'reliable' for offer in offers)
    latched = all(offer.durability == 'transient_local' for offer in offers)
    return ('reliable' if reliable else 'best_effort'), ('transient_local' if latched else 'volatile')


def replay_offer(offers: list[QosProfile]) -> QosProfile:
    """The profile a replaying publisher offers: the recorded one when all publishers agreed.

    As rosbag2's ``adapt_offer_to_recorded_offers`` (which falls back to its default when the
    recorded publishers disagree on a policy that affects compatibility); the recorded depth is
    kept (or UNKNOWN_DEPTH_REPLACEMENT when unknown) so that a burst of recorded chunks is not
    thinned out on replay.
    """
    if not offers:
        return QosProfile()
    first = offers[0]
    compatible = all((o.reliability, o.durability, o.deadline_ns, o.liveliness,
                      o.liveliness_lease_duration_ns) ==
                     (first.reliability, first.durability, first.deadline_ns, first.liveliness,
                      first.liveliness_lease_duration_ns) for o in offers)
    depth = max(o.depth for o in offers) or UNKNOWN_DEPTH_REPLACEMENT
    if not compatible:
        return QosProfile(depth=depth)
    return QosProfile(history='keep_last', depth=depth,
                      reliability=first.reliability, durability=first.durability,
                      deadline_ns=first.deadline_ns, lifespan_ns=first.lifespan_ns,
                      liveliness=first.liveliness,
                      liveliness_lease_duration_ns=first.liveliness_lease_duration_ns)
