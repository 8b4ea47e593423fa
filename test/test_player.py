"""vm-play as a process, into a subscriber node in this process (raw: the bytes are compared).

Bags come from the bag writer, the rosbags library, and a cut file. No timing asserts: only
order, count and content; waits are for conditions, with generous timeouts.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from functools import partial
from pathlib import Path

import pytest
import rclpy
from mcap.reader import make_reader
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from test_bag_writer import (T0_NS, TOPICS, sample_message, write_rosbags_bag, write_sample_bag)
from vm_control.bag import BagReader
from vm_control.nodes.player import playback_qos
from vm_msgs_py.topics import msg_class, qos_profile, qos_to_rosbag2_dict

VM_PLAY = Path(sys.executable).parent / 'vm-play'
N = 20
PERIOD_NS = 20_000_000  # 50 Hz
# the bag: TOPICS plus arm 2's joint states (for the inputs-only replay)
BAG_TOPICS = TOPICS + (('/arm2/joint_states', 'sensor_msgs/msg/JointState', 'latest'),)
KIND = {topic: kind for topic, _, kind in BAG_TOPICS}
TYPE_OF = {topic: msg_type for topic, msg_type, _ in BAG_TOPICS}


def write_bag(path: Path, **writer_kw) -> list[tuple]:
    return write_sample_bag(path, N, PERIOD_NS, BAG_TOPICS, publish_before_ns=0, **writer_kw)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('play') / 'bag'
    return path, write_bag(path, chunk_size=4000)


class Listener:
    """Raw subscriptions in a fresh Context, spun in a background thread."""

    def __init__(self, topics: dict[str, tuple[str, str]]) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bag_test_listener', context=self.context)
        self.got: dict[str, list[bytes]] = {name: [] for name in topics}
        self._lock = threading.Lock()
        for name, (msg_type, kind) in topics.items():
            self.node.create_subscription(msg_class(msg_type), name, partial(self._on, name),
                                          qos_profile(kind, depth=1000), raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on(self, name: str, data: bytes) -> None:
        with self._lock:
            self.got[name].append(bytes(data))

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def counts(self) -> dict[str, int]:
        with self._lock:
            return {name: len(v) for name, v in self.got.items()}

    def wait_for(self, want: dict[str, int], timeout: float = 15.0) -> None:
        """Until every count in ``want`` is reached (or the timeout: the asserts then tell)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            counts = self.counts()
            if all(counts[name] >= n for name, n in want.items()):
                return
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def listener_factory():
    made = []

    def make(topics: dict[str, tuple[str, str]]) -> Listener:
        made.append(Listener(topics))
        return made[-1]

    yield make
    for listener in made:
        listener.close()


def play(*args: str) -> subprocess.CompletedProcess:
    result = subprocess.run([str(VM_PLAY), *args, '--status-period', '0.2'], capture_output=True,
                            text=True, timeout=120)
    assert 'Traceback' not in result.stderr, result.stderr
    return result


def wire(data: bytes) -> bytes:
    """``data`` as a subscriber in another process gets it: Fast DDS pads the serialized
    payload with zeros to a multiple of 4 bytes (a bag recorded from the wire has them already).
    """
    return bytes(data) + b'\0' * (-len(data) % 4)


def by_topic(expected: list[tuple]) -> dict[str, list[bytes]]:
    """Per topic, the bytes a subscriber gets for the bag's messages, in order."""
    out: dict[str, list[bytes]] = {}
    for topic, _, data, _, _ in expected:
        out.setdefault(topic, []).append(wire(data))
    return out


def test_plays_every_message_with_identical_bytes(bag, listener_factory):
    path, expected = bag
    listener = listener_factory({t: (TYPE_OF[t], KIND[t]) for t in TYPE_OF})
    result = play(str(path))
    assert result.returncode == 0, result.stderr
    want = by_topic(expected)
    listener.wait_for({t: len(v) for t, v in want.items()})
    assert listener.got == want  # every message, in order, bytes as recorded
    assert f'played {len(expected)} messages on {len(BAG_TOPICS)} topics' in result.stdout
    assert '[vm-play] bag time' in result.stdout  # progress lines


def test_inputs_only_replay_with_remap_and_clock(bag, listener_factory):
    path, expected = bag
    listener = listener_factory({
        '/replay/arm1/joint_states': ('sensor_msgs/msg/JointState', 'latest'),
        '/arm1/joint_states': ('sensor_msgs/msg/JointState', 'latest'),
        '/arm2/joint_states': ('sensor_msgs/msg/JointState', 'latest'),
        '/base/odom': ('nav_msgs/msg/Odometry', 'latest'),
        '/arm1/velocity_controller/commands': ('std_msgs/msg/Float64MultiArray', 'latest'),
        '/clock': ('rosgraph_msgs/msg/Clock', 'clock')})
    result = play(str(path), '--topics', '/arm1/joint_states', '/arm2/joint_states', '/base/odom',
                  '--remap', '/arm1/joint_states:=/replay/arm1/joint_states', '--clock', '100')
    assert result.returncode == 0, result.stderr
    want = by_topic(expected)
    listener.wait_for({'/replay/arm1/joint_states': N, '/arm2/joint_states': N,
                       '/base/odom': N, '/clock': 1})
    assert listener.got['/replay/arm1/joint_states'] == want['/arm1/joint_states']
    assert listener.got['/arm2/joint_states'] == want['/arm2/joint_states']
    assert listener.got['/base/odom'] == want['/base/odom']
    assert listener.got['/arm1/joint_states'] == []  # remapped away
    assert listener.got['/arm1/velocity_controller/commands'] == []  # not chosen
    clock_ns = [c.clock.sec * 10**9 + c.clock.nanosec
                for c in (deserialize_message(d, Clock) for d in listener.got['/clock'])]
    assert clock_ns == sorted(clock_ns)
    assert T0_NS <= clock_ns[0] and clock_ns[-1] <= expected[-1][3] + 10**9  # bag time


def test_start_offset_and_rate(bag, listener_factory):
    path, expected = bag
    listener = listener_factory({'/base/odom': ('nav_msgs/msg/Odometry', 'latest')})
    result = play(str(path), '--topics', '/base/odom', '--start', '0.2', '--rate', '4')
    assert result.returncode == 0, result.stderr
    want = [wire(m[2]) for m in expected
            if m[0] == '/base/odom' and m[3] >= T0_NS + 200_000_000]
    assert 0 < len(want) < N
    listener.wait_for({'/base/odom': len(want)})
    assert listener.got['/base/odom'] == want


def test_loop_plays_again_until_sigint(bag, listener_factory):
    path, expected = bag
    listener = listener_factory({'/base/odom': ('nav_msgs/msg/Odometry', 'latest')})
    proc = subprocess.Popen([str(VM_PLAY), str(path), '--loop', '--topics', '/base/odom',
                             '--rate', '2'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        listener.wait_for({'/base/odom': 2 * N + 1}, timeout=30)
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    want = by_topic(expected)['/base/odom']
    got = listener.got['/base/odom']
    assert len(got) > 2 * N and got == (want * (len(got) // N + 1))[:len(got)]
    assert 'passes' in out


def test_a_rosbags_written_bag_plays(tmp_path, listener_factory):
    expected = write_rosbags_bag(tmp_path / 'rb', n=10)
    topics = sorted({m[0] for m in expected})
    listener = listener_factory({t: (TYPE_OF[t], KIND[t]) for t in topics})
    result = play(str(tmp_path / 'rb'))
    assert result.returncode == 0, result.stderr
    want = by_topic(expected)
    listener.wait_for({t: len(v) for t, v in want.items()})
    assert listener.got == want


def test_a_cut_bag_plays_its_readable_part_and_says_where_it_stops(bag, tmp_path,
                                                                   listener_factory):
    path, expected = bag
    data = (path / 'bag_0.mcap').read_bytes()
    with open(path / 'bag_0.mcap', 'rb') as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    middle = chunks[len(chunks) // 2]
    size = middle.chunk_start_offset + middle.chunk_length // 2  # inside a chunk
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:size])
    readable = list(BagReader(cut).iter_messages())
    assert 0 < len(readable) < len(expected)
    listener = listener_factory({t: (TYPE_OF[t], KIND[t]) for t in TYPE_OF})
    result = play(str(cut))
    assert result.returncode == 0, result.stderr
    want = by_topic([tuple(m) for m in readable])
    listener.wait_for({t: len(v) for t, v in want.items()})
    assert {t: v for t, v in listener.got.items() if v} == want
    assert want == {t: v[:len(want[t])] for t, v in by_topic(expected).items() if t in want}
    assert f'stops at byte {middle.chunk_start_offset} of {size}' in result.stderr
    assert 'playing what is readable' in result.stderr


def test_not_a_bag_fails_in_one_line(tmp_path):
    (tmp_path / 'junk.mcap').write_bytes(b'not an mcap at all')
    result = play(str(tmp_path / 'junk.mcap'))
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('vm-play: ') and 'not an MCAP file' in lines[0]


def test_playback_qos_follows_the_recorded_offers():
    graph_offer = {'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
                   'durability': 'volatile', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
                   'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
                   'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
                   'avoid_ros_namespace_conventions': False}
    qos = playback_qos([graph_offer])
    assert (qos.history, qos.depth, qos.reliability, qos.durability) == (
        HistoryPolicy.KEEP_LAST, 10, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    latched = playback_qos([qos_to_rosbag2_dict(qos_profile('latched'))])
    assert (latched.depth, latched.durability) == (1, DurabilityPolicy.TRANSIENT_LOCAL)
    mixed = playback_qos([graph_offer, qos_to_rosbag2_dict(qos_profile('sensor'))])
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT  # matches every subscriber kind
    assert playback_qos([]).reliability == ReliabilityPolicy.RELIABLE  # rosbag2's default


def test_a_vm_record_bag_plays_back_byte_for_byte(tmp_path, listener_factory):
    """Record with vm-record from a live publisher, play it back: the very bytes of the bag."""
    from test_recorder import Recording, ros_node
    topics = ('/arm1/joint_states', '/arm1/fri_status')
    out = tmp_path / 'recorded'
    rec = Recording(out, '--topics', *topics)
    try:
        with ros_node('bag_test_source') as node:
            pubs = {t: node.create_publisher(msg_class(TYPE_OF[t]), t,
                                             qos_profile(KIND[t], depth=100)) for t in topics}
            rec.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()),
                         'the recorder to subscribe')
            for i in range(N):
                for topic, pub in pubs.items():
                    pub.publish(sample_message(TYPE_OF[topic], i))
                time.sleep(0.01)
            rec.wait_for(lambda: rec.metadata_counts() == {t: N for t in topics},
                         'every message in the bag')
        assert rec.stop() == 0, rec.stderr
    finally:
        if rec.proc.poll() is None:
            rec.proc.kill()
    recorded: dict[str, list[bytes]] = {}
    for m in BagReader(out).iter_messages():
        recorded.setdefault(m.topic, []).append(m.data)
    assert all(len(d) % 4 == 0 for v in recorded.values() for d in v)  # wire bytes, padded
    listener = listener_factory({t: (TYPE_OF[t], KIND[t]) for t in topics})
    result = play(str(out))
    assert result.returncode == 0, result.stderr
    listener.wait_for({t: N for t in topics})
    assert listener.got == recorded
