"""Subscriptions that no executor services: their owner takes messages when it needs them.

Why: on this suite's 500 Hz streams an executor callback per message is the largest CPU cost a
node has that it can choose not to pay. Measured here (JointState at 500 Hz, one process
receiving, CPU per message): an EventsExecutor callback 130 µs; a direct take in the consumer's
own loop, raw and batched, 55 µs -- the rest is the middleware's own receive path. So the
controller takes the newest joint state at its tick, the bridge the newest command when it
answers the KRC, and the recorder works off every topic in batches; the DDS layer keeps the
samples in the subscription's history (its QoS depth) meanwhile.

rclpy has no public "subscription without an executor". :class:`PolledSubscription` creates one
with ``Node.create_subscription`` and takes it out of the node's entity list before any executor
sees it, so the node still owns it in the ROS graph (``ros2 node info`` lists it) while no
executor waits on it (test_polled checks both). It must be destroyed by its owner
(:meth:`PolledSubscription.destroy`; ``Node.destroy_node`` no longer knows it).
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple, Optional

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile

__all__ = ['PolledSubscription', 'Taken']


class Taken(NamedTuple):
    """One message taken: the message (bytes when raw), and its middleware timestamps."""

    msg: Any
    received_ns: int      # [ns since epoch] when the middleware received it (system clock)
    source_ns: int        # [ns since epoch] the publisher's source timestamp

    def age_s(self, now_ns: Optional[int] = None) -> float:
        """[s] how long ago it was received (system clock)."""
        return ((time.time_ns() if now_ns is None else now_ns) - self.received_ns) * 1e-9


def _never_called(*_: Any) -> None:
    raise AssertionError('a polled subscription has no callback: an executor took it')


class PolledSubscription:
    """A subscription of ``node`` taken from directly with :meth:`take`.

    Thread-safe against the node's executor (which never touches it); one thread takes.
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile, raw: bool = False,
                 event_callbacks: Optional[SubscriptionEventCallbacks] = None) -> None:
        """``event_callbacks`` (QoS events) stay with the node's executor; none by default."""
        self.node = node
        self.subscription = node.create_subscription(
            msg_type, topic, _never_called, qos, raw=raw,
            event_callbacks=event_callbacks or SubscriptionEventCallbacks(use_default_callbacks=False))
        node._subscriptions.remove(self.subscription)   # rclpy: the list every executor services
        self._handle = self.subscription.handle
        self._msg_type = msg_type
        self._raw = raw
        self.topic = self.subscription.topic_name
        self.taken = 0

    def take(self) -> Optional[Taken]:
        """The oldest message waiting, or None when there is none."""
        with self._handle:
            got = self._handle.take_message(self._msg_type, self._raw)
        if got is None:
            return None
        self.taken += 1
        msg, info = got
        received = info.get('received_timestamp') or time.time_ns()
        return Taken(msg, received, info.get('source_timestamp') or received)

    def publisher_count(self) -> int:
        return self.subscription.get_publisher_count()

    @property
    def qos_profile(self) -> QoSProfile:
        return self.subscription.qos_profile

    def destroy(self) -> None:
        """Destroy the subscription (idempotent)."""
        if self.subscription is not None:
            for handler in self.subscription.event_handlers:
                self.node.remove_waitable(handler)
            self.subscription.destroy()
            self.subscription = None
