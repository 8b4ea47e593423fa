"""Node ``recorder`` and ``vm-record``: topics into a rosbag2 MCAP bag, as ``ros2 bag record -o``.

    vm-record -o DIR                      # every topic of the vm_msgs_py table (arms arm1 arm2)
    vm-record -o DIR --topics /arm1/joint_states /base/odom
    vm-record -o DIR --all                # every topic in the graph, also those that come later

Subscriptions are raw (the CDR bytes go into the bag untouched) with the topic's reliability and
durability and a deep history (1000), and polled (vm_msgs_py.polled): no executor callback per
message; every ``drain_period_s`` (20 ms) the recorder takes everything waiting on every topic and
writes it -- at the suite's ~2700 messages/s that is a third of the CPU of a callback each. Table
topics are subscribed at once; other topics, and table topics published with another QoS or type,
are (re)subscribed when the graph poll (every ``poll_period_s``) sees their publishers, with the
QoS those offer (rosbag2's adaptation: reliable only if every publisher is, transient local only
if every publisher is). A topic whose type has no Python module here (tf2_msgs without a full
ROS 2 install) cannot be subscribed through rclpy: that is logged once per topic and recording
goes on.

Tapped topics (``--tap TOPIC``, which vm-launch passes for the 500 Hz streams its own bridges and
controller publish): the recorder subscribes to the publisher's batches on ``TOPIC/_tap`` instead
of to ``TOPIC`` (vm_msgs_py.tap: the same CDR bytes, a tenth of the deliveries) and writes each
message as a message of ``TOPIC``. If a publisher of ``TOPIC`` is seen that publishes no tap (a
test probe, a third-party driver), the recorder says so and records ``TOPIC`` directly from then on.

Times: log_time = the middleware's receive timestamp, publish_time = the sender's source
timestamp, both [ns since epoch] from the message info of each take (whatever ``--executor`` runs
the recorder's timers); for a tapped topic both are the publisher's clock at the publish.

Stopping: SIGINT or SIGTERM finish the bag (last chunk, summary, footer, metadata.yaml) and exit 0;
after SIGKILL everything older than the flush interval (0.5 s) is still in the file. An
unwritable or existing output path, or a full disk, ends ``vm-record`` with one line on stderr
and exit code 1.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Optional, Sequence

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from vm_msgs_py.env import ensure_localhost_discovery
from vm_msgs_py.errors import VmMsgsError
from vm_msgs_py.node_runner import split_ros_args
from vm_msgs_py.polled import PolledSubscription
from vm_msgs_py.tap import TAP_QOS, TAP_SUFFIX, TAP_TYPE, tap_topic, unpack_batch
from vm_msgs_py.topics import DEFAULT_ARMS, QOS_KINDS, msg_class, resolve_topics

from vm_control.bag import BagError, BagWriter

RECORD_DEPTH = 1000  # subscription history: a backlog the recorder works off, not a loss
DRAIN_PERIOD_S = 0.02  # [s] how often every subscription is worked off (1000 deep: 2 s at 500 Hz)
# [s] how long the graph must show a publisher without a tap before a topic is taken directly: a node's
# endpoints are discovered one by one, and under load its tap's can follow its topic's by a second or more
# (then taking the topic directly, volatile, lost a bridge's first 1.9 s of joint states in a CI run)
UNCOVERED_S = 3.0
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'   # rmw's name of an endpoint whose node is not discovered yet


@dataclass
class _Sub:
    subscription: PolledSubscription
    msg_type: str
    reliability: ReliabilityPolicy
    durability: DurabilityPolicy
    tap_of: Optional[tuple[str, str]] = None   # (topic, its type) whose batches this subscription takes


class Recorder(Node):
    """Records topics into an open :class:`BagWriter`; ``destroy_node()`` closes the bag.

    Args:
        bag: an open writer (the node registers topics at their first message).
        topics: names to record (None: the table's, for ``arms`` under ``ns``).
        record_all: record every topic in the graph (plus the table's, subscribed at once).
        drain_period_s: [s] how often the subscriptions are worked off.
        status: called with a progress line every ``status_period_s`` (0: never).
        taps: table topics recorded from their publishers' taps (vm_msgs_py.tap) instead.
    """

    def __init__(self, bag: BagWriter, *, topics: Optional[Iterable[str]] = None,
                 record_all: bool = False, arms: Sequence[str] = DEFAULT_ARMS, ns: str = '',
                 include_hidden: bool = False, drain_period_s: float = DRAIN_PERIOD_S,
                 poll_period_s: float = 0.5, status_period_s: float = 2.0,
                 status: Callable[[str], None] = print, taps: Iterable[str] = (), **node_kwargs: Any) -> None:
        super().__init__('recorder', **node_kwargs)
        self.bag = bag
        self._include_hidden = include_hidden
        self._status_out = status
        self._subs: dict[str, _Sub] = {}
        self._refused: set[str] = set()
        self._said: set[str] = set()
        self._started = time.monotonic()
        self.error: Optional[BagError] = None  # the bag's I/O error: recording has stopped
        self.bad_batches = 0
        table = {name: spec for name, spec in resolve_topics(arms, ns)}
        self._table = table
        self._taps: dict[str, int] = {}        # tapped topic -> graph polls in a row with an untapped publisher
        for name in map(_absolute, taps):
            if name not in table:
                raise ValueError(f'--tap {name}: not a topic of the table (vm_msgs_py.topics) for arms {list(arms)}')
            self._taps[name] = 0
        if topics is not None:
            self._wanted: Optional[set[str]] = {_absolute(t) for t in topics}
            upfront = [n for n in table if n in self._wanted]
        else:
            self._wanted = None if record_all else set(table)
            upfront = list(table)
        for name in upfront:
            if name in self._taps:
                self._subscribe(tap_topic(name), TAP_TYPE, TAP_QOS.reliability, TAP_QOS.durability,
                                tap_of=(name, table[name].msg_type))
                continue
            kind = QOS_KINDS[table[name].qos_kind]
            self._subscribe(name, table[name].msg_type, kind.reliability, kind.durability)
        self.create_timer(drain_period_s, self.drain)
        self._uncovered_polls = max(2, math.ceil(UNCOVERED_S / poll_period_s))
        self.create_timer(poll_period_s, self._poll)
        if status_period_s > 0:
            self.create_timer(status_period_s, self._status)
        self.get_logger().info(f'Recording to {bag.path}')

    # ---- subscriptions ----

    def _subscribe(self, name: str, msg_type: str, reliability: ReliabilityPolicy,
                   durability: DurabilityPolicy, tap_of: Optional[tuple[str, str]] = None) -> None:
        try:
            cls = msg_class(msg_type)
        except VmMsgsError as exc:
            if not self.count_publishers(name):     # a table topic nobody publishes here (/tf without tf2_msgs)
                self.get_logger().info(f'{name} not recorded: {exc} (nothing publishes it now; a publisher '
                                       'that appears is warned about by the graph poll)')
                return
            self._refuse(name, f'cannot subscribe to {name}: {exc}; not recorded')
            return
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                         reliability=reliability, durability=durability)
        # one QoS event handler (incompatible QoS: a topic that would not be recorded), not rclpy's
        # default two: every handler is in every wait set of the single-threaded executor
        events = SubscriptionEventCallbacks(incompatible_qos=self._incompatible_qos(name), use_default_callbacks=False)
        sub = PolledSubscription(self, cls, name, qos, raw=True, event_callbacks=events)
        self._subs[name] = _Sub(sub, msg_type, reliability, durability, tap_of)
        what = f"the tap of '{tap_of[0]}'" if tap_of else f"topic '{name}'"
        self.get_logger().info(f'Subscribed to {what} ({msg_type}, '
                               f'{reliability.short_key}, {durability.short_key})')

    def _incompatible_qos(self, name: str) -> Callable[..., None]:
        def on_incompatible(status) -> None:
            self.get_logger().warning(f"'{name}': a publisher offers a QoS incompatible with the recorder's "
                                      f'(last policy: {status.last_policy_kind}); its messages are not recorded')
        return on_incompatible

    def drain(self) -> int:
        """Write every message waiting on every subscription; returns how many."""
        return sum(self._drain_one(name, sub) for name, sub in list(self._subs.items()))

    def _drain_one(self, name: str, sub: _Sub) -> int:
        n = 0
        while self.error is None and self._subs.get(name) is sub and (got := sub.subscription.take()) is not None:
            if sub.tap_of is None:
                self._record(name, sub.msg_type, got.msg, got.received_ns, got.source_ns)
                n += 1
                continue
            topic, msg_type = sub.tap_of
            try:
                for stamp_ns, data in unpack_batch(got.msg):
                    self._record(topic, msg_type, data, stamp_ns, stamp_ns)
                    n += 1
            except VmMsgsError as exc:   # counted; what came before the fault is recorded
                self.bad_batches += 1
                self.get_logger().error(f'{name}: {exc} ({self.bad_batches} bad batches)', throttle_duration_sec=1.0)
        return n

    def _record(self, name: str, msg_type: str, data: bytes, log_ns: int, pub_ns: int) -> None:
        try:
            self._write(name, msg_type, data, log_ns, pub_ns)
        except BagError as exc:  # disk full, I/O error: kept for the owner, no traceback here
            if self.error is None:
                self.error = exc

    def _write(self, name: str, msg_type: str, data: bytes, log_ns: int, pub_ns: int) -> None:
        if self.error is not None:
            return
        if not self.bag.has_topic(name):
            offered = [p.qos_profile for p in self.get_publishers_info_by_topic(name)
                       if p.topic_type == msg_type]
            try:
                self.bag.add_topic(name, msg_type, offered or [self._fallback_qos(name)])
            except VmMsgsError as exc:  # no .msg definition for the schema
                self._drop(name, record_waiting=False)
                self._refuse(name, f'cannot record {name}: {exc}')
                return
        self.bag.write(name, data, log_ns, pub_ns)

    def _fallback_qos(self, name: str) -> QoSProfile:
        """The QoS written for a topic whose publishers are gone: its subscription's, or the table's."""
        if name in self._subs:
            return self._subs[name].subscription.qos_profile
        kind = QOS_KINDS[self._table[name].qos_kind]
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH, reliability=kind.reliability,
                          durability=kind.durability)

    def _check_taps(self) -> None:
        """A tapped topic with a publisher that has no tap is recorded directly from now on."""
        for name, polls in list(self._taps.items()):
            nodes = {(p.node_namespace, p.node_name) for p in self.get_publishers_info_by_topic(name)
                     if p.node_name != UNKNOWN_NODE}
            tapped = {(p.node_namespace, p.node_name) for p in self.get_publishers_info_by_topic(tap_topic(name))}
            untapped = nodes - tapped
            self._taps[name] = polls = polls + 1 if untapped else 0
            if polls < self._uncovered_polls:
                continue
            del self._taps[name]
            who = ', '.join(sorted(f"{ns.rstrip('/')}/{n}" for ns, n in untapped))
            self.get_logger().warning(f'{name}: published by {who} without a tap: recording it directly from now on')
            self._drop(tap_topic(name))
            kind = QOS_KINDS[self._table[name].qos_kind]
            self._subscribe(name, self._table[name].msg_type, kind.reliability, kind.durability)

    def _poll(self) -> None:
        """Subscribe to topics that appeared; adapt to publishers a subscription cannot match."""
        if self.bag.error is not None and self.error is None:
            self.error = self.bag.error  # the flusher met it
        if self.error is not None:
            return
        self._check_taps()
        for name, types in self.get_topic_names_and_types():
            if name in self._refused or name in self._taps or name.endswith('/' + TAP_SUFFIX) or \
                    (self._wanted is not None and name not in self._wanted):
                continue
            if not self._include_hidden and any(p.startswith('_') for p in name.split('/')):
                continue
            sub = self._subs.get(name)
            if sub is not None and sub.subscription.publisher_count() >= \
                    self.count_publishers(name):
                continue  # every publisher matched
            pubs = self.get_publishers_info_by_topic(name)
            if not pubs:
                continue  # only subscribers: nothing to record yet (as rosbag2)
            if sub is None:
                if len(types) > 1:
                    self._say_once(f'types:{name}', f'{name} has several types {types}; '
                                   f'recording {types[0]}')
                self._subscribe(name, types[0], *_adapted_qos(pubs, types[0]))
            else:
                self._readapt(name, sub, types, pubs)

    def _readapt(self, name: str, sub: _Sub, types: list[str], pubs: list[Any]) -> None:
        if sub.msg_type not in types:
            if len(types) == 1 and not self.bag.has_topic(name):
                self.get_logger().warning(f'{name} is published as {types[0]}, not '
                                          f'{sub.msg_type}: resubscribing with {types[0]}')
                self._drop(name)
                self._subscribe(name, types[0], *_adapted_qos(pubs, types[0]))
            else:
                self._say_once(f'type:{name}', f'{name} is published as {types}; recording '
                               f'{sub.msg_type} only')
            return
        reliability, durability = _adapted_qos(pubs, sub.msg_type)
        weaker_rel = (sub.reliability == ReliabilityPolicy.RELIABLE
                      and reliability == ReliabilityPolicy.BEST_EFFORT)
        weaker_dur = (sub.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      and durability == DurabilityPolicy.VOLATILE)
        if weaker_rel or weaker_dur:
            self.get_logger().info(f'{name}: a publisher offers {reliability.short_key}, '
                                   f'{durability.short_key}: resubscribing to match it')
            self._drop(name)
            self._subscribe(name, sub.msg_type, reliability if weaker_rel else sub.reliability,
                            durability if weaker_dur else sub.durability)

    def _drop(self, name: str, record_waiting: bool = True) -> None:
        sub = self._subs.get(name)
        if sub is not None:
            if record_waiting:
                self._drain_one(name, sub)  # what it holds is recorded, not lost
            del self._subs[name]
            sub.subscription.destroy()

    def _refuse(self, name: str, text: str) -> None:
        self._refused.add(name)
        self._say_once(f'refuse:{name}', text)

    def _say_once(self, key: str, text: str) -> None:
        if key not in self._said:
            self._said.add(key)
            self.get_logger().warning(text)

    # ---- progress ----

    def status_line(self) -> str:
        """'<t> s: <n> messages on <k> topics, <MB> MB' for the bag so far."""
        counts = self.bag.topic_counts
        return (f'[vm-record] {time.monotonic() - self._started:.1f} s: '
                f'{sum(counts.values())} messages on {len(counts)} topics, '
                f'{self.bag.bytes_written / 1e6:.2f} MB')

    def _status(self) -> None:
        self._status_out(self.status_line())

    def destroy_node(self) -> None:
        """Stop the subscriptions, then finish the bag (once). Raises: BagError."""
        for name in list(self._subs):
            self._drop(name)
        try:
            self.bag.close()
        finally:
            super().destroy_node()


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def _adapted_qos(pubs: list[Any], msg_type: str) -> tuple[ReliabilityPolicy, DurabilityPolicy]:
    """Reliable if every publisher is, transient local if every publisher is (rosbag2's rule)."""
    offers = [p.qos_profile for p in pubs if p.topic_type == msg_type] or \
        [p.qos_profile for p in pubs]
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
    return (ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='vm-record', description='Record topics into a rosbag2 directory with MCAP storage '
        '(DIR/DIR_0.mcap + DIR/metadata.yaml), as `ros2 bag record -o DIR`. SIGINT/SIGTERM '
        'finish the bag.')
    p.add_argument('-o', '--output', help='bag directory to create (must not exist; default '
                   'rosbag2_YYYY_MM_DD-HH_MM_SS)')
    p.add_argument('-s', '--storage', choices=('mcap',), default='mcap',
                   help='storage format (as ros2 bag record -s; only mcap)')
    which = p.add_mutually_exclusive_group()
    which.add_argument('--topics', nargs='+', metavar='T', help='record these topics only')
    which.add_argument('--all', action='store_true', help='record every topic in the graph, '
                       'also those that appear later')
    p.add_argument('--arms', nargs='+', default=list(DEFAULT_ARMS), help='arm namespaces of the '
                   'table topics (default: %(default)s)')
    p.add_argument('--ns', default='', help='namespace prefix of the table topics')
    p.add_argument('--include-hidden-topics', action='store_true')
    p.add_argument('--tap', nargs='+', default=[], metavar='T',
                   help="table topics to record from their publishers' batches on T/_tap "
                   '(vm_msgs_py.tap; vm-launch passes those of its own bridges and controller)')
    p.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                   help='MCAP chunk compression (default: %(default)s)')
    p.add_argument('--chunk-size', type=int, default=768 * 1024, metavar='BYTES')
    p.add_argument('--flush-interval', type=float, default=0.5, metavar='S',
                   help='[s] chunk flush period: the most a SIGKILL can lose '
                   '(default: %(default)s)')
    p.add_argument('--fsync', action='store_true', help='fsync at every flush')
    p.add_argument('--executor', choices=('single', 'events'), default='single',
                   help="the executor of the recorder's timers (messages are taken by polling "
                   'either way): single (SingleThreadedExecutor) or events (EventsExecutor)')
    p.add_argument('--poll-period', type=float, default=0.5, metavar='S',
                   help='[s] graph poll for new topics')
    p.add_argument('--status-period', type=float, default=2.0, metavar='S',
                   help='[s] progress line period, 0 for none')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='[s] stop by itself after this long')
    p.add_argument('--custom-data', nargs='+', default=[], metavar='KEY=VALUE',
                   help='rosbag2 custom_data entries of the bag (e.g. vm.scenario=exp1)')
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    args = _parser().parse_args(own)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    output = args.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    custom = dict(item.partition('=')[::2] for item in args.custom_data)
    try:
        bag = BagWriter(output, compression=args.compression, chunk_size=args.chunk_size,
                        flush_interval_s=args.flush_interval, fsync=args.fsync,
                        custom_data=custom).open()
    except BagError as exc:
        print(f'vm-record: {exc}', file=sys.stderr)
        return 1
    code = 0
    node: Optional[Recorder] = None
    try:
        ensure_localhost_discovery()
        rclpy.init(args=['vm-record', *ros_args],
                   signal_handler_options=SignalHandlerOptions.NO)
        node = Recorder(bag, topics=args.topics, record_all=args.all, arms=args.arms,
                        ns=args.ns, include_hidden=args.include_hidden_topics,
                        poll_period_s=args.poll_period,
                        status_period_s=args.status_period, taps=args.tap,
                        status=lambda line: print(line, flush=True))
        if args.executor == 'events':
            from rclpy.experimental.events_executor import EventsExecutor
            executor: Any = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            if node.error is not None:
                raise node.error
            if deadline is not None and time.monotonic() >= deadline:
                break
    except BagError as exc:
        print(f'vm-record: {exc}', file=sys.stderr)
        code = 1
    except ValueError as exc:    # a bad --tap
        print(f'vm-record: {exc}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        summary = node.status_line() if node is not None else ''
        try:
            if node is not None:
                node.destroy_node()  # finishes the bag
            bag.close()
        except BagError as exc:
            if code == 0:
                print(f'vm-record: {exc}', file=sys.stderr)
            code = 1
        rclpy.try_shutdown()
    if code == 0:
        print(f'{summary} -> {bag.path} (finished)'.strip(), flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
