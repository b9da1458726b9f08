"""Topic discovery shared by the nodes that subscribe to whatever the graph offers (the recorder,
the Foxglove bridge): the message class and full definition of a topic's type, and the QoS to
subscribe with so that every publisher's offer matches."""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Collection, Iterator, MutableSet

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from orthoglide_ros.bag import DefinitionNotFoundError
from orthoglide_ros.bag.definitions import full_definition, split_type_name
from orthoglide_ros.bag.qos import QosProfile, subscription_request


def bag_qos(profile: QoSProfile) -> QosProfile:
    """An rclpy QoS profile (as the graph reports a publisher's offer) in the bag's terms."""
    return QosProfile(
        history=profile.history.name.lower(), depth=int(profile.depth),
        reliability=profile.reliability.name.lower(), durability=profile.durability.name.lower(),
        deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def message_class(type_name: str) -> type:
    """The Python message class of 'pkg/msg/Type' (DefinitionNotFoundError if not installed)."""
    package, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise DefinitionNotFoundError(f'message type {type_name} is not installed') from None


@dataclass(frozen=True)
class Discovered:
    """A wanted topic that has publishers: its type, definition and the publishers' offers."""

    topic: str
    type_name: str
    msg_type: type
    definition: str           # the full ros2msg definition (bag/definitions.py)
    offers: list[QosProfile]
    type_hash: str
    reliability: str          # what to request so that every offer matches
    durability: str

    def qos(self, depth: int) -> QoSProfile:
        """The subscription's QoS: keep last ``depth``, the requested reliability/durability."""
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                          reliability=ReliabilityPolicy[self.reliability.upper()],
                          durability=DurabilityPolicy[self.durability.upper()])


def discover(node: Node, wanted: Collection[str], known: Collection[str],
             skipped: MutableSet[str], verb: str) -> Iterator[Discovered]:
    """The topics in ``wanted`` (resolved names), neither ``known`` nor ``skipped``, that now
    have a publisher. A type without installed definition is logged once ("not ``verb``
    TOPIC: why") and added to ``skipped``."""
    for topic, types in node.get_topic_names_and_types():
        if topic not in wanted or topic in known or topic in skipped:
            continue
        publishers = node.get_publishers_info_by_topic(topic)
        if not publishers:
            continue
        type_name = types[0]
        try:
            msg_type = message_class(type_name)
            definition = full_definition(type_name)
        except DefinitionNotFoundError as error:
            node.get_logger().error(f'not {verb} {topic}: {error}')
            skipped.add(topic)
            continue
        offers = [bag_qos(info.qos_profile) for info in publishers]
        reliability, durability = subscription_request(offers)
        yield Discovered(topic, type_name, msg_type, definition, offers,
                         str(publishers[0].topic_type_hash), reliability, durability)
