"""Recording taps: a 500 Hz stream handed to the recorder in batches, every message unchanged.

Why: each DDS subscriber of a message costs its publisher and its own process a delivery (a
shared-memory write, a wake-up, a take). Measured here in the 60 s main job: the recorder's
subscriptions to the four 500 Hz streams (both arms' joint states and commands) cost the suite
about 23 points of CPU -- the recorder's takes and the publishers' second deliveries. In batches of
ten (50 deliveries a second per stream instead of 500) the suite ran 6-18 points lower.

So the publisher of such a stream (the FRI bridge its ``joint_states``, the controller its
``velocity_controller/commands``) also hands each message it publishes, as the same CDR bytes, to
a :class:`TapWriter`, which publishes them in batches on the hidden topic ``<topic>/_tap``; the
recorder, told to (``vm-record --tap TOPIC``), subscribes to the tap instead of the topic and
writes each message of a batch as a message of ``<topic>`` (:func:`unpack_batch`): the bag holds
the bytes that were published, in order, with the publisher's clock at each publish as their time.
Nobody subscribes to a tap without being asked: an unrecorded tap costs its publisher one publish
to no one per batch.

A batch is a ``std_msgs/msg/UInt8MultiArray`` (any ROS 2 tool can carry and record it) whose
``data`` is ``b'VMT1'``, the message count (uint32 LE) and per message its publish time (int64
LE, ns since epoch), its length (uint32 LE) and its CDR bytes.
"""

from __future__ import annotations

import struct
import threading
import time
from typing import Iterator

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from vm_msgs_py.errors import VmMsgsError

__all__ = ['TAP_SUFFIX', 'TAP_TYPE', 'TAP_QOS', 'TapWriter', 'tap_topic', 'pack_batch', 'unpack_batch']

TAP_SUFFIX = '_tap'
TAP_TYPE = 'std_msgs/msg/UInt8MultiArray'
# reliable and deep: a recorder that falls behind gets every batch (500 batches: 10 s at 500 Hz);
# transient local: one that discovers the publisher late still gets its first 10 s (a busy start-up
# was seen to take 2.1 s to discover a bridge, when 2 s were kept: its first 60 states were lost)
TAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
BATCH_MESSAGES = 10        # 50 batches a second from a 500 Hz stream
BATCH_MAX_AGE_S = 0.05     # a slower stream is flushed at least this often (checked when a message comes)

_MAGIC = b'VMT1'
_HEAD = struct.Struct('<4sI')
_ITEM = struct.Struct('<qI')
# CDR (little endian) of a UInt8MultiArray: encapsulation, layout.dim = [] , layout.data_offset = 0, data length
_CDR_HEAD = struct.Struct('<4sIII')
_CDR_LE = b'\x00\x01\x00\x00'


def tap_topic(topic: str) -> str:
    """The hidden topic that carries ``topic``'s messages to the recorder."""
    return f'{topic.rstrip("/")}/{TAP_SUFFIX}'


def pack_batch(items: list[tuple[int, bytes]]) -> bytes:
    """CDR bytes of the UInt8MultiArray carrying ``items`` ((publish ns, CDR bytes) each)."""
    parts = [_HEAD.pack(_MAGIC, len(items))]
    for stamp_ns, data in items:
        parts.append(_ITEM.pack(stamp_ns, len(data)))
        parts.append(data)
    payload = b''.join(parts)
    return _CDR_HEAD.pack(_CDR_LE, 0, 0, len(payload)) + payload


def unpack_batch(cdr: bytes) -> Iterator[tuple[int, bytes]]:
    """(publish ns, CDR bytes) of each message of a batch, in order.

    Raises: VmMsgsError for bytes that are not a batch (the message says where it went wrong).
    """
    if len(cdr) < _CDR_HEAD.size + _HEAD.size:
        raise VmMsgsError(f'tap batch of {len(cdr)} bytes: too short')
    encap, dims, _, length = _CDR_HEAD.unpack_from(cdr)
    if encap != _CDR_LE or dims != 0 or length != len(cdr) - _CDR_HEAD.size:
        raise VmMsgsError('tap batch: not a UInt8MultiArray written by vm_msgs_py.tap')
    magic, count = _HEAD.unpack_from(cdr, _CDR_HEAD.size)
    if magic != _MAGIC:
        raise VmMsgsError(f'tap batch: magic {magic!r}, expected {_MAGIC!r}')
    at = _CDR_HEAD.size + _HEAD.size
    for i in range(count):
        if at + _ITEM.size > len(cdr):
            raise VmMsgsError(f'tap batch: message {i + 1} of {count} cut off')
        stamp_ns, n = _ITEM.unpack_from(cdr, at)
        at += _ITEM.size
        if at + n > len(cdr):
            raise VmMsgsError(f'tap batch: message {i + 1} of {count} cut off')
        yield stamp_ns, cdr[at:at + n]
        at += n
    if at != len(cdr):
        raise VmMsgsError(f'tap batch: {len(cdr) - at} bytes after its {count} messages')


class TapWriter:
    """Collects what a publisher of ``topic`` publishes and publishes it in batches on its tap.

    :meth:`add` is called by the one thread that publishes the stream, right after each publish;
    :meth:`flush` (and :meth:`close`, at a stop) by anyone. A batch goes out every ``every`` messages,
    or at the next message once the oldest waiting is ``max_age_s`` old.
    """

    def __init__(self, node: Node, topic: str, every: int = BATCH_MESSAGES, max_age_s: float = BATCH_MAX_AGE_S) -> None:
        from std_msgs.msg import UInt8MultiArray
        self.publisher = node.create_publisher(UInt8MultiArray, tap_topic(node.resolve_topic_name(topic)), TAP_QOS)
        self.every, self.max_age_ns = max(1, int(every)), int(max_age_s * 1e9)
        self._items: list[tuple[int, bytes]] = []
        self._lock = threading.Lock()
        self.batches = 0

    def add(self, data: bytes, stamp_ns: int | None = None) -> None:
        """Queue the CDR bytes just published (``stamp_ns``: when, ns since epoch; default now)."""
        now = time.time_ns() if stamp_ns is None else stamp_ns
        with self._lock:            # held while publishing: batches go out in order
            items = self._items
            items.append((now, data))
            if len(items) >= self.every or now - items[0][0] >= self.max_age_ns:
                self._items = []
                self._publish(items)

    def flush(self) -> None:
        """Publish what is waiting (a stop must not lose the last messages)."""
        with self._lock:
            items, self._items = self._items, []
            if items:
                self._publish(items)

    def _publish(self, items: list[tuple[int, bytes]]) -> None:
        self.publisher.publish(pack_batch(items))
        self.batches += 1

    def close(self, timeout_s: float = 1.0) -> bool:
        """Flush and wait until the recorders have the last batch (a process that exits right after a
        publish may take it with it); False if they did not acknowledge it within ``timeout_s``."""
        self.flush()
        return self.publisher.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9)))
