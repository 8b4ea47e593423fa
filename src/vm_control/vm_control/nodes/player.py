"""``vm-play``: republish a bag with its recorded timing, as ``ros2 bag play``.

    vm-play BAG [--rate R] [--loop] [--topics T ...] [--start S] [--clock [HZ]]
                [--remap FROM:=TO ...] [--delay S] [--wait-subscribers S]

BAG is a rosbag2 directory (MCAP storage) or a bare ``.mcap`` — ours, rosbag2's or one written by
the ``rosbags`` library. Each message goes out as the bytes recorded, at its recorded log time
(scaled by 1/R) from the start; publishers use the recorded publishers' QoS (channel metadata
``offered_qos_profiles``: reliable / transient local only if every recorded publisher was, as
rosbag2), default QoS when the bag has none.

Before the first message the player waits until every subscriber that is in the graph at start
has matched its publisher, so nothing is lost at the start: until another node has been
discovered (a new DDS participant can take a few seconds to be), all subscribers on the played
topics have matched and the graph has been quiet for 0.3 s; at most ``--wait-subscribers``
seconds (default 3; with nobody listening the player starts after that). ``--delay`` sleeps that
much more before playing. ``--clock`` publishes /clock (rosgraph_msgs/Clock,
bag time) at HZ (default 40) for nodes with use_sim_time. A truncated or damaged bag plays what is
readable; vm-play says where the file stops (byte offset, last readable time).

Inputs-only replay into a live controller:
``vm-play BAG --topics /arm1/joint_states /arm2/joint_states /base/odom``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from vm_msgs_py.env import ensure_localhost_discovery
from vm_msgs_py.errors import VmMsgsError
from vm_msgs_py.node_runner import split_ros_args
from vm_msgs_py.topics import msg_class, qos_from_rosbag2_dict, qos_profile

from vm_control.bag import BagError, BagReader, ReadIssue

DEFAULT_DEPTH = 10  # rosbag2's player QoS when the recording says nothing usable


def playback_qos(offered: Iterable[Mapping[str, Any]]) -> QoSProfile:
    """Publisher QoS from recorded offers: reliable / transient local only if every offer is.

    Keep-last with the recorded depth when the offer has one (the graph reports publishers as
    history 'unknown', depth 0: then 10). No offers: default QoS (keep-last 10, reliable, volatile).
    """
    profiles = []
    for entry in offered:
        try:
            profiles.append(qos_from_rosbag2_dict(dict(entry)))
        except (VmMsgsError, KeyError, TypeError, ValueError):
            continue
    if not profiles:
        return QoSProfile(depth=DEFAULT_DEPTH)
    first = profiles[0]
    depth = first.depth if first.history == HistoryPolicy.KEEP_LAST and first.depth > 0 \
        else DEFAULT_DEPTH
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


@dataclass
class PlayStats:
    """What one :meth:`Player.play` did: messages sent, passes, last bag time [ns]."""

    messages: int = 0
    passes: int = 0
    last_log_time_ns: Optional[int] = None


class Player(Node):
    """Node ``player``: one publisher per bag topic chosen (name remapped), optional /clock.

    Args:
        reader: the bag.
        topics: bag topics to play (None: all).
        remap: bag topic -> published name.
        clock_hz: /clock rate [Hz], 0 for none.
        say: called with warnings (types that cannot be published here).
    """

    def __init__(self, reader: BagReader, *, topics: Optional[Iterable[str]] = None,
                 remap: Optional[Mapping[str, str]] = None, clock_hz: float = 0.0,
                 say: Callable[[str], None] = print, **node_kwargs: Any) -> None:
        super().__init__('player', **node_kwargs)
        self.reader = reader
        remap = dict(remap or {})
        infos = reader.topics
        chosen = list(infos) if topics is None else [t for t in topics if t in infos]
        self.publishers_by_topic: dict[str, Any] = {}
        self.output_names: dict[str, str] = {}
        for name in chosen:
            info = infos[name]
            try:
                cls = msg_class(info.type)
            except VmMsgsError as exc:
                say(f'[vm-play] cannot publish {name}: {exc}; skipped')
                continue
            out = remap.get(name, name)
            self.publishers_by_topic[name] = self.create_publisher(
                cls, out, playback_qos(info.offered_qos_profiles))
            self.output_names[name] = out
        self.clock_hz = float(clock_hz)
        self._clock_due = self._status_due = 0  # [ns, monotonic]
        self._status: Callable[[str], None] = print
        self._clock_pub = None
        if self.clock_hz > 0:
            from rosgraph_msgs.msg import Clock
            self._clock_cls = Clock
            self._clock_pub = self.create_publisher(Clock, '/clock', qos_profile('clock'))

    def wait_for_subscribers(self, timeout_s: float = 3.0, settle_s: float = 0.5,
                             grace_s: float = 0.3) -> list[str]:
        """Wait until each topic's graph subscribers have matched its publisher.

        Discovery first: until another node shows up in the graph (a new participant can take
        a few seconds to be discovered: nobody seen means nobody waited for), then until every
        subscriber in the graph has matched, the graph has not changed for ``grace_s`` (the
        publisher side matches a moment before the subscriber side, and a best-effort sample
        sent in between is lost) and ``settle_s`` has passed. At most ``timeout_s``. Returns the
        output names still unmatched (QoS-incompatible subscribers, or none discovered).
        """
        t0 = last_change = time.monotonic()
        seen: tuple = ()
        while True:
            now = time.monotonic()
            nodes = len(self.get_node_names_and_namespaces()) - 1  # without this node
            matched = [self.publishers_by_topic[name].get_subscription_count()
                       for name in self.output_names]
            graph = [self.count_subscribers(out) for out in self.output_names.values()]
            if (nodes, matched, graph) != seen:
                seen, last_change = (nodes, matched, graph), now
            waiting = [out for out, n, m in zip(self.output_names.values(), graph, matched)
                       if n > m]
            if now - t0 >= timeout_s:
                return waiting
            if nodes > 0 and not waiting and now - t0 >= settle_s \
                    and now - last_change >= grace_s:
                return []
            time.sleep(0.02)

    def play(self, stop: threading.Event, *, rate: float = 1.0, start_offset_ns: int = 0,
             loop: bool = False, status_period_s: float = 1.0,
             status: Callable[[str], None] = print,
             on_issue: Optional[Callable[[ReadIssue], None]] = None) -> PlayStats:
        """Publish the chosen topics with the recorded spacing / ``rate`` until done or ``stop``.

        ``start_offset_ns``: skip the bag's first so many ns. A progress line goes to ``status``
        every ``status_period_s`` (0: none); damage met in the bag goes to ``on_issue`` once
        per distinct issue.
        """
        self._status = status
        stats = PlayStats()
        bag_start_ns = self.reader.start_ns
        if bag_start_ns is None or not self.publishers_by_topic:
            return stats
        first_ns = bag_start_ns + int(start_offset_ns)
        span_ns = max(0, (self.reader.end_ns or first_ns) - first_ns)
        reported: set[str] = set()
        while not stop.is_set():
            wall0 = time.monotonic_ns()
            self._publish_clock(first_ns)
            for topic, _, data, log_ns, _ in self.reader.iter_messages(
                    topics=list(self.publishers_by_topic), start_ns=first_ns):
                target = wall0 + int((log_ns - first_ns) / rate)
                if not self._wait_until(target, stop, wall0, first_ns, rate, span_ns, stats,
                                        status_period_s):
                    return stats
                self.publishers_by_topic[topic].publish(data)
                stats.messages += 1
                stats.last_log_time_ns = log_ns
            stats.passes += 1
            for issue in self.reader.issues:
                if on_issue is not None and str(issue) not in reported:
                    reported.add(str(issue))
                    on_issue(issue)
            if not loop:
                break
        return stats

    def _wait_until(self, target_ns: int, stop: threading.Event, wall0: int, first_ns: int,
                    rate: float, span_ns: int, stats: PlayStats, status_period_s: float) -> bool:
        """Sleep until ``target_ns`` (monotonic), publishing /clock and progress on the way."""
        while True:
            now = time.monotonic_ns()
            if stop.is_set():
                return False
            bag_ns = first_ns + int((now - wall0) * rate)
            if self._clock_pub is not None and now >= self._clock_due:
                self._publish_clock(bag_ns)
                self._clock_due = now + int(1e9 / self.clock_hz)
            if status_period_s > 0 and now >= self._status_due:
                if self._status_due:
                    self._status(f'[vm-play] bag time {(bag_ns - first_ns) / 1e9:.1f} / '
                              f'{span_ns / 1e9:.1f} s, {stats.messages} messages')
                self._status_due = now + int(status_period_s * 1e9)
            if now >= target_ns:
                return True
            wake = min(target_ns, now + 100_000_000,
                       self._clock_due if self._clock_pub is not None else target_ns,
                       self._status_due if status_period_s > 0 else target_ns)
            time.sleep(max(0.0, (wake - now) / 1e9))

    def _publish_clock(self, bag_ns: int) -> None:
        if self._clock_pub is None:
            return
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        self._clock_pub.publish(msg)


def _remaps(items: Sequence[str]) -> dict[str, str]:
    out = {}
    for item in items:
        src, sep, dst = item.partition(':=')
        if not sep or not src or not dst:
            raise ValueError(f'--remap {item!r}: expected FROM:=TO')
        out[src] = dst
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='vm-play', description='Republish a rosbag2 MCAP bag (or a '
                                'bare .mcap) with its recorded timing, as `ros2 bag play`.')
    p.add_argument('bag', help='bag directory or .mcap file')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='playback rate factor')
    p.add_argument('-l', '--loop', action='store_true', help='play again and again')
    p.add_argument('--topics', nargs='+', metavar='T', help='play only these bag topics')
    p.add_argument('--start', type=float, default=0.0, metavar='S',
                   help='[s] skip the first S seconds of the bag')
    p.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0, metavar='HZ',
                   help='publish /clock with the bag time at HZ (default 40 when given)')
    p.add_argument('-m', '--remap', nargs='+', default=[], metavar='FROM:=TO',
                   help='publish bag topic FROM as TO')
    p.add_argument('-d', '--delay', type=float, default=0.0, metavar='S',
                   help='[s] sleep this long before playing (after subscribers matched)')
    p.add_argument('--wait-subscribers', type=float, default=3.0, metavar='S',
                   help='[s] at most this long for discovery and for the subscribers present '
                   'to match (0: no wait; default %(default)s)')
    p.add_argument('--status-period', type=float, default=1.0, metavar='S',
                   help='[s] progress line period, 0 for none')
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    args = _parser().parse_args(own)
    say = lambda line: print(line, flush=True)  # noqa: E731
    warn = lambda line: print(line, file=sys.stderr, flush=True)  # noqa: E731
    if args.rate <= 0:
        warn('vm-play: --rate must be > 0')
        return 1
    try:
        remap = _remaps(args.remap)
        reader = BagReader(args.bag)
        topics = reader.topics
    except (BagError, ValueError) as exc:
        warn(f'vm-play: {exc}')
        return 1
    reported = {str(i) for i in reader.issues}
    for issue in reader.issues:
        warn(f'vm-play: {issue}; playing what is readable')
    if args.topics:
        missing = [t for t in args.topics if t not in topics]
        if missing:
            warn(f'vm-play: not in the bag: {" ".join(missing)} (it has: {" ".join(topics)})')
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    ensure_localhost_discovery()
    rclpy.init(args=['vm-play', *ros_args],
                   signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = Player(reader, topics=args.topics, remap=remap, clock_hz=args.clock, say=warn)
        if not node.publishers_by_topic:
            warn('vm-play: nothing to play')
            return 1
        if args.wait_subscribers > 0:
            unmatched = node.wait_for_subscribers(args.wait_subscribers)
            if unmatched:
                warn(f'vm-play: subscribers on {" ".join(unmatched)} did not match within '
                     f'{args.wait_subscribers} s (QoS incompatible?); playing anyway')
            elif len(node.get_node_names_and_namespaces()) <= 1:
                warn(f'vm-play: no other node discovered within {args.wait_subscribers} s; '
                     'playing anyway')
        if args.delay > 0:
            stop.wait(args.delay)

        def on_issue(issue: ReadIssue) -> None:
            if str(issue) not in reported:
                warn(f'vm-play: {issue}')

        stats = node.play(stop, rate=args.rate, start_offset_ns=int(args.start * 1e9),
                          loop=args.loop, status_period_s=args.status_period, status=say,
                          on_issue=on_issue)
        last = ('' if stats.last_log_time_ns is None or reader.start_ns is None else
                f', up to bag time {(stats.last_log_time_ns - reader.start_ns) / 1e9:.3f} s')
        passes = f' in {stats.passes} passes' if stats.passes > 1 else ''
        say(f'[vm-play] played {stats.messages} messages on {len(node.publishers_by_topic)} '
            f'topics{passes}{last}')
        time.sleep(0.2)  # let reliable repairs of the last samples go out before exit
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
