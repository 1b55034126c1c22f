"""Single-writer check of a node's topics against the graph's description (quadftc_ros/topology).

Why the ROS graph and not each message: rclpy (Jazzy) gives a subscription callback no
publisher identity. Its message info holds the source and reception timestamps and the
sequence numbers only (rmw's publisher_gid is not passed on), and the events executor
passes no message info at all; so a reader cannot take "only the messages of node X". What
the graph does give is every publisher endpoint of a topic with its node name and
namespace (``Node.get_publishers_info_by_topic``, about 15 us a call). A reader polls it
twice a second and reports any publisher that breaks the topic's single-writer rule at
once; the supervisor turns that into FAILSAFE (docs/reliability.md). Enforcement per
message needs DDS security access control (SROS2, docs/security.md).
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node

from quadftc_ros.topology import SINGLE_WRITERS, foreign_publishers

__all__ = ['WriterCheck', 'CHECK_PERIOD_S']

#: [s wall] Between two looks at the graph: a stray publisher is reported within this plus
#: its discovery (on loopback, well under a second).
CHECK_PERIOD_S = 0.5
#: The name rmw gives an endpoint whose node is not known (yet): for a moment during
#: discovery every new publisher looks like this; a DDS program that is no ROS node stays so.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Consecutive looks an unknown-node publisher must persist before it counts (>= 1 s).
UNKNOWN_CHECKS = 3


class WriterCheck:
    """The foreign publishers on some topics, as the ROS graph lists them.

    Attributes:
        foreign: topic -> sorted '/ns/node' names of its foreign publishers (topics with
            none are absent).

    """

    def __init__(self, node: Node, topics: Iterable[str]) -> None:
        self._node = node
        self._topics = tuple(t for t in dict.fromkeys(topics) if t in SINGLE_WRITERS)
        self._namespace = node.get_namespace()
        self.foreign: dict[str, list[str]] = {}
        self._unknown: dict[str, int] = {}  # topic -> consecutive looks with an unknown node

    @property
    def topics(self) -> tuple[str, ...]:
        """The checked topics (those with a single-writer rule)."""
        return self._topics

    def check(self) -> bool:
        """Look at the graph now; True when the set of foreign publishers changed."""
        found: dict[str, list[str]] = {}
        for topic in self._topics:
            infos = [(i.node_name, i.node_namespace)
                     for i in self._node.get_publishers_info_by_topic(topic)]
            if any(name == UNKNOWN_NODE for name, _ in infos):
                self._unknown[topic] = self._unknown.get(topic, 0) + 1
                if self._unknown[topic] < UNKNOWN_CHECKS:
                    infos = [(n, ns) for n, ns in infos if n != UNKNOWN_NODE]
            else:
                self._unknown.pop(topic, None)
            names = foreign_publishers(topic, infos, self._namespace)
            if names:
                found[topic] = names
        changed = found != self.foreign
        self.foreign = found
        return changed

    def text(self) -> str:
        """'on /topic: /node, /node; on ...' ('' when every topic has its writer only)."""
        return '; '.join(f'on {topic}: {", ".join(names)}'
                         for topic, names in sorted(self.foreign.items()))
