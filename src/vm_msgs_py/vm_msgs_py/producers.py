"""One producer per input: who may publish on a topic a node of the cell consumes.

Why: the wheels' DDS has no security plugins, and rclpy hands a subscriber every sample of every
publisher on its topic. A second launch on the same domain, a ``vm-play`` into a live cell or a
stray node would otherwise command the arms or stand in for their states, and nothing would say so.
So each consumer of a command or state topic knows the one node that produces it (the launch says
which, a parameter can name another) and latches that node's endpoint; while any other publisher is
on the topic, the consumer refuses what it takes from it, holds, and names every producer.

rclpy gives no publisher id with a taken message. What it gives is exact and cheap: the number of
publishers the subscription has matched (the DDS reader's own count, updated when a writer matches
and before any of its samples is delivered; 0.6 µs a call here) and the ROS graph, which names each
endpoint's node (75 µs a call; it can lag the match by a discovery round). :class:`ProducerCheck`
therefore reads the count after every take and asks the graph only when the count changed or the
producer is not named yet: exactly one matched publisher, the latched endpoint of the named node,
is the only state in which messages are taken. A writer that appears and is gone again between two
checks (under one tick) is not seen; anything that stays is, and a producer replaced between two
checks (the count the same) is found when the graph is asked again, at least every 0.5 s.
"""

from __future__ import annotations

import time
from typing import Optional

from rclpy.node import Node

__all__ = ['ProducerCheck', 'UNKNOWN_NODE', 'format_endpoint']

UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'   # rmw's node name of an endpoint whose node is not discovered yet
GRAPH_RETRY_S = 0.05                   # [s] how often an unnamed producer is looked up again
GRAPH_RECHECK_S = 0.5                  # [s] ... and a settled verdict (a producer replaced between two checks)


def format_endpoint(gid: str) -> str:
    """An endpoint's GID as ``ros2 topic info -v`` prints it: all of it (two processes of one program
    differ in the middle, not at the end)."""
    return '.'.join(gid[i:i + 2] for i in range(0, len(gid), 2))


def _fqn(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'


class ProducerCheck:
    """Whether the one producer of ``topic`` is the only publisher on it, for one subscription.

    Args:
        node: the consuming node (its view of the ROS graph).
        subscription: an rclpy Subscription of that node (``get_publisher_count``).
        producer: fully qualified node name that may publish (``/arm1/fri_bridge``); '' accepts the
            first node that is the topic's only publisher, latched as if it had been named.
    """

    def __init__(self, node: Node, subscription, producer: str = '') -> None:
        if producer and not producer.startswith('/'):
            producer = '/' + producer
        self.node, self.subscription, self.producer = node, subscription, producer
        self.topic: str = subscription.topic_name
        self.latched: Optional[tuple] = None    # (node, endpoint gid) of the producer served
        self.refused = 0                        # messages taken while the check failed
        self._count: Optional[int] = None      # matched publishers at the last verdict
        self._retry_at_s = 0.0                 # [s, monotonic] when the graph is asked again anyway
        self._problem = 'no producer yet'
        self.foreign = False                    # the verdict is another producer (a fault to count and name),
                                                # not a wait for the producer (none yet, not named yet, gone)

    def check(self) -> str:
        """'' while exactly the latched producer publishes on the topic, else why not (one line that
        names every publisher). Call it after taking: what was taken since the last '' is suspect."""
        count, now = self.subscription.get_publisher_count(), time.monotonic()
        if count != self._count or now >= self._retry_at_s:
            self._problem, settled, self.foreign = self._judge(count)
            self._count = count
            self._retry_at_s = now + (GRAPH_RECHECK_S if settled else GRAPH_RETRY_S)   # the graph lags a match
        return self._problem

    def refuse(self, n: int = 1) -> None:
        """Count ``n`` messages taken while :meth:`check` said no."""
        self.refused += n

    def _judge(self, count: int) -> tuple[str, bool, bool]:
        """(why not, or ''; whether the graph agrees with the count, so the verdict holds until it changes;
        whether another producer is the reason)."""
        if count == 0:
            return (f'no producer on {self.topic}' if self.latched is None else
                    f'{self.latched[0]}, the producer of {self.topic}, is gone'), True, False
        endpoints = self.node.get_publishers_info_by_topic(self.topic)
        settled = len(endpoints) == count
        named = [(_fqn(e.node_namespace, e.node_name), bytes(e.endpoint_gid).hex()) for e in endpoints]
        if count > 1 or len(named) > 1:
            listed = ', '.join(f'{name} (endpoint {format_endpoint(gid)})' for name, gid in named)
            named_all = not any(name.endswith('/' + UNKNOWN_NODE) for name, _ in named)   # else ask again soon:
            return f'{max(count, len(named))} producers on {self.topic}: {listed}; ' \
                   f'only {self._expected()} may publish', settled and named_all, True    # the log then names it
        if not named:
            return f'the publisher of {self.topic} is not in the graph yet', False, False
        name, gid = named[0]
        if self.latched is not None:
            if gid == self.latched[1]:       # the endpoint decides: the graph can forget a node's name
                return '', True, False
            return f'{name} (endpoint {format_endpoint(gid)}) publishes {self.topic} in place of the producer it served, ' \
                   f'{self.latched[0]} (endpoint {format_endpoint(self.latched[1])})', True, True
        if name.endswith('/' + UNKNOWN_NODE):
            return f'the publisher of {self.topic} (endpoint {format_endpoint(gid)}) is not named yet', False, False
        if self.producer and name != self.producer:
            return f'{name} publishes {self.topic}, not its producer {self.producer}', True, True
        self.latched = (name, gid)
        return '', True, False

    def _expected(self) -> str:
        if self.latched is not None:
            return f'{self.latched[0]} (endpoint {format_endpoint(self.latched[1])})'
        return self.producer or 'one node'
