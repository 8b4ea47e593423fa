"""vm-record as a process, fed by a real publisher node in this process.

Bags it writes must decode completely and identically with rosbags (AnyReader on the directory
and the bare .mcap, rosbag2.Reader) and mcap_ros2, hold exactly what was published, carry the
publishers' QoS; SIGKILL must leave everything flushed readable; bad paths fail in one line.
No timing asserts: waits are for conditions, with generous timeouts.
"""

from __future__ import annotations

import contextlib
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest
import rclpy
import yaml
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from test_bag_writer import TOPICS, fields, sample_message, typestore
from vm_control.bag import BagReader
from vm_msgs_py.topics import (msg_class, offered_qos_profiles_yaml, qos_from_rosbag2_dict,
                               qos_profile)

VM_RECORD = Path(sys.executable).parent / 'vm-record'
N = 40  # messages per topic
WARM_UP = 9999  # sample number of the warm-up messages
TYPE_OF = {topic: msg_type for topic, msg_type, _ in TOPICS}


def is_warm_up(msg_type: str, data: bytes) -> bool:
    return fields(deserialize_message(data, msg_class(msg_type))) == \
        fields(sample_message(msg_type, WARM_UP))


def warm_ups(out: Path, topic: str) -> int:
    """Warm-up messages of ``topic`` in the bag (readable while it is being written)."""
    return sum(is_warm_up(m.type, m.data) for m in BagReader(out).iter_messages(topics=[topic]))


def counted(messages):
    """``messages`` without the warm-up ones."""
    return [m for m in messages if not is_warm_up(m.type, m.data)]


class Recording:
    """A ``vm-record -o OUT ...`` process, its output in files (no pipe can fill up)."""

    def __init__(self, out: Path, *args: str, preexec_fn: Callable[[], None] | None = None):
        self.out = out
        self._stdout = open(out.parent / f'{out.name}.stdout', 'w+')
        self._stderr = open(out.parent / f'{out.name}.stderr', 'w+')
        self.proc = subprocess.Popen([str(VM_RECORD), '-o', str(out), '--status-period', '1',
                                      *args], stdout=self._stdout, stderr=self._stderr,
                                     preexec_fn=preexec_fn)

    def stop(self, signum: int = signal.SIGINT, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signum)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise

    @property
    def stdout(self) -> str:
        self._stdout.seek(0)
        return self._stdout.read()

    @property
    def stderr(self) -> str:
        self._stderr.seek(0)
        return self._stderr.read()

    def metadata_counts(self) -> dict[str, int]:
        """Per-topic counts of the periodically rewritten metadata.yaml (what is flushed)."""
        try:
            info = yaml.safe_load((self.out / 'metadata.yaml').read_text())
        except (OSError, yaml.YAMLError):
            return {}
        return {t['topic_metadata']['name']: t['message_count']
                for t in info['rosbag2_bagfile_information']['topics_with_message_count']}

    def wait_for(self, condition: Callable[[], bool], what: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if self.proc.poll() is not None:
                raise AssertionError(f'vm-record exited ({self.proc.returncode}) waiting for '
                                     f'{what}:\n{self.stderr[-3000:]}')
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out waiting for {what} (flushed: '
                                     f'{self.metadata_counts()}):\n{self.stderr[-3000:]}')
            time.sleep(0.05)


@contextlib.contextmanager
def ros_node(name: str):
    """A node in a fresh rclpy Context (nothing to spin: it only publishes)."""
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(name, context=ctx)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A default-mode (table topics) recording of N messages on each of TOPICS."""
    out = tmp_path_factory.mktemp('rec') / 'run'
    rec = Recording(out)
    try:
        with ros_node('bag_test_publisher') as node:
            pubs = {topic: node.create_publisher(msg_class(t), topic, qos_profile(kind, depth=100))
                    for topic, t, kind in TOPICS}
            rec.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()),
                         'the recorder to subscribe')
            # Matched on our side is not yet matched on the recorder's: a best-effort sample
            # sent in between is dropped. Warm up until every topic has reached the bag.
            def warm_up() -> bool:
                for topic, msg_type, _ in TOPICS:
                    pubs[topic].publish(sample_message(msg_type, WARM_UP))
                time.sleep(0.05)
                return set(rec.metadata_counts()) >= {topic for topic, _, _ in TOPICS}

            rec.wait_for(warm_up, 'a first message of each topic in the bag')
            for i in range(N):
                for topic, msg_type, _ in TOPICS:
                    pubs[topic].publish(sample_message(msg_type, i))
                time.sleep(0.01)
            rec.wait_for(lambda: all(warm_ups(out, topic) + N == count for topic, count
                                     in rec.metadata_counts().items()),
                         'every message in the bag')
            code = rec.stop(signal.SIGINT)
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)
    return out, code, rec


def test_sigint_finishes_the_bag(recorded):
    out, code, rec = recorded
    assert code == 0, rec.stderr
    assert sorted(p.name for p in out.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    assert '[vm-record]' in rec.stdout and 'messages on' in rec.stdout
    assert '(finished)' in rec.stdout
    assert rec.stderr.count('/tf not recorded:') == 1 and '[WARN]' not in rec.stderr   # said once, as news: nothing publishes it
    reader = BagReader(out)
    assert reader.issues == [] and list(reader.iter_messages()) and reader.issues == []
    with open(out / 'run_0.mcap', 'rb') as f:
        assert make_reader(f).get_summary() is not None  # summary and footer written


def test_counts_equal_what_was_published(recorded):
    out, _, _ = recorded
    reader = BagReader(out)
    messages = list(reader.iter_messages())
    for topic, _, _ in TOPICS:
        on_topic = [m for m in messages if m.topic == topic]
        assert len(counted(on_topic)) == N, topic  # every message published after the warm-up
        assert on_topic[-N:] == counted(on_topic)  # and the warm-ups all came first
        assert reader.topics[topic].message_count == len(on_topic)
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['message_count'] == len(messages)
    assert info['relative_file_paths'] == ['run_0.mcap']


def test_decodes_identically_with_rosbags_and_mcap_ros2(recorded):
    out, _, _ = recorded
    want = {topic: [fields(sample_message(t, i)) for i in range(N)] for topic, t, _ in TOPICS}

    def per_topic(items):
        got: dict[str, list] = {}
        for topic, value in items:
            got.setdefault(topic, []).append(value)
        return got

    results = {}
    for target in (out, out / 'run_0.mcap'):
        with AnyReader([target], default_typestore=typestore()) as reader:
            results[f'AnyReader {target.name}'] = per_topic(
                (c.topic, fields(reader.deserialize(raw, c.msgtype)))
                for c, _, raw in reader.messages())
    store = typestore()
    with Rosbag2Reader(out) as reader:
        results['rosbag2.Reader'] = per_topic(
            (c.topic, fields(store.deserialize_cdr(raw, c.msgtype)))
            for c, _, raw in reader.messages())
    with open(out / 'run_0.mcap', 'rb') as f:
        results['mcap_ros2'] = per_topic(
            (ch.topic, fields(msg)) for _, ch, _, msg in
            make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    results['BagReader'] = per_topic(
        (m.topic, fields(deserialize_message(m.data, msg_class(m.type))))
        for m in BagReader(out).iter_messages())
    warm = {topic: warm_ups(out, topic) for topic, _, _ in TOPICS}
    for name, got in results.items():
        assert {t: v[warm[t]:] for t, v in got.items()} == want, name
        for topic, values in got.items():  # what comes before is warm-up
            assert values[:warm[topic]] == [fields(sample_message(TYPE_OF[topic], WARM_UP))] \
                * warm[topic]


def test_channel_qos_is_the_publishers_and_round_trips(recorded):
    out, _, _ = recorded
    reader = BagReader(out)
    with open(out / 'run_0.mcap', 'rb') as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    meta_qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
                for t in meta['topics_with_message_count']}
    for topic, _, kind in TOPICS:
        (entry,) = reader.topics[topic].offered_qos_profiles
        want = qos_profile(kind)
        assert entry['reliability'] == want.reliability.short_key
        assert entry['durability'] == want.durability.short_key
        assert (entry['history'], entry['depth']) == ('unknown', 0)  # as the graph reports it
        assert channels[topic].metadata['offered_qos_profiles'] == \
            offered_qos_profiles_yaml([qos_from_rosbag2_dict(entry)])
        assert channels[topic].metadata['topic_type_hash'].startswith('RIHS01_')
        assert meta_qos[topic] == [entry]


def test_times_are_receive_and_source_stamps(recorded):
    out, _, _ = recorded
    messages = list(BagReader(out).iter_messages())
    assert all(0 < m.publish_time_ns <= m.log_time_ns for m in messages)
    assert any(m.publish_time_ns < m.log_time_ns for m in messages)


def test_all_records_late_topics_adapts_qos_and_refuses_a_second_recorder(tmp_path):
    out = tmp_path / 'all'
    rec = Recording(out, '--all')
    try:
        with ros_node('bag_test_late') as node:
            js = node.create_publisher(JointState, '/arm1/joint_states', qos_profile('latest'))
            rec.wait_for(lambda: js.get_subscription_count() > 0, 'the recorder to start')
            second = subprocess.run([str(VM_RECORD), '-o', str(out)], capture_output=True,
                                    text=True, timeout=60)
            assert second.returncode == 1
            assert 'exists already' in second.stderr and 'Traceback' not in second.stderr
            late = node.create_publisher(String, '/late/chatter', 10)
            # the table says reliable for /base/odom; a best-effort publisher must be matched
            odom_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                                  durability=DurabilityPolicy.VOLATILE)
            odom = node.create_publisher(msg_class('nav_msgs/msg/Odometry'), '/base/odom',
                                         odom_qos)
            rec.wait_for(lambda: late.get_subscription_count() > 0
                         and odom.get_subscription_count() > 0, 'late topics to be subscribed')
            for i in range(20):
                late.publish(String(data=f'late {i}'))
                odom.publish(sample_message('nav_msgs/msg/Odometry', i))
                time.sleep(0.01)
            rec.wait_for(lambda: rec.metadata_counts().get('/late/chatter') == 20
                         and rec.metadata_counts().get('/base/odom') == 20, 'late messages')
        assert rec.stop(signal.SIGTERM) == 0, rec.stderr
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)
    reader = BagReader(out)
    assert reader.topics['/late/chatter'].type == 'std_msgs/msg/String'
    assert [deserialize_message(m.data, String).data
            for m in reader.iter_messages(topics=['/late/chatter'])] == \
        [f'late {i}' for i in range(20)]
    (entry,) = reader.topics['/base/odom'].offered_qos_profiles
    assert entry['reliability'] == 'best_effort'
    assert "resubscribing" in rec.stderr


def test_an_incompatible_publisher_is_reported(tmp_path):
    """The table says reliable for the commands: a best-effort publisher cannot reach the recorder."""
    rec = Recording(tmp_path / 'incompatible')
    try:
        with ros_node('bag_test_incompatible') as node:
            best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                                     durability=DurabilityPolicy.VOLATILE)
            node.create_publisher(msg_class('std_msgs/msg/Float64MultiArray'),
                                  '/arm1/velocity_controller/commands', best_effort)
            rec.wait_for(lambda: "'/arm1/velocity_controller/commands': a publisher offers a QoS incompatible"
                         in rec.stderr, 'the incompatible QoS warning')
        assert rec.stop(signal.SIGINT) == 0, rec.stderr
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)


def test_kill_9_leaves_everything_flushed_readable(tmp_path):
    out = tmp_path / 'killed'
    rec = Recording(out, '--topics', '/arm1/joint_states')
    try:
        with ros_node('bag_test_kill') as node:
            pub = node.create_publisher(JointState, '/arm1/joint_states',
                                        qos_profile('latest', depth=100))
            rec.wait_for(lambda: pub.get_subscription_count() > 0, 'the recorder to subscribe')

            def publish(i: int) -> None:
                msg = sample_message('sensor_msgs/msg/JointState', 0)
                msg.position = [float(i)] * 7
                pub.publish(msg)

            for i in range(150):
                publish(i)
                time.sleep(0.01)
            # the flusher wrote them and described them in metadata.yaml, while still open
            rec.wait_for(lambda: rec.metadata_counts().get('/arm1/joint_states') == 150,
                         'the first 150 messages flushed')
            for i in range(150, 300):  # still publishing when the recorder dies
                publish(i)
                time.sleep(0.01)
                if i == 270:
                    rec.proc.kill()
        assert rec.stop(timeout=30) == -signal.SIGKILL
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)
    mcap_path = out / 'killed_0.mcap'
    with open(mcap_path, 'rb') as f:  # mcap's summary-less stream reader, independent of ours
        indices = []
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    indices.append(int(deserialize_message(record.data, JointState).position[0]))
        except Exception:  # the cut end of the file
            pass
    assert indices[:150] == list(range(150))
    assert indices == list(range(len(indices)))  # a gap-free prefix of what was sent
    reader = BagReader(out)
    ours = [int(deserialize_message(m.data, JointState).position[0])
            for m in reader.iter_messages()]
    assert ours == indices
    (issue,) = reader.issues
    assert issue.fatal and issue.offset <= mcap_path.stat().st_size


def test_unwritable_path_fails_in_one_line(tmp_path):
    (tmp_path / 'plain_file').write_text('x')
    result = subprocess.run([str(VM_RECORD), '-o', str(tmp_path / 'plain_file' / 'bag')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('vm-record: ') and 'Not a directory' in lines[0]


def test_existing_path_is_refused(tmp_path):
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'taken' / 'keep.txt').write_text('mine')
    result = subprocess.run([str(VM_RECORD), '-o', str(tmp_path / 'taken')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert len(result.stderr.strip().splitlines()) == 1 and 'exists already' in result.stderr
    assert os.listdir(tmp_path / 'taken') == ['keep.txt']


def test_disk_full_fails_in_one_line(tmp_path):
    """RLIMIT_FSIZE stands in for a full disk (EFBIG where a full disk gives ENOSPC)."""
    out = tmp_path / 'full'

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    rec = Recording(out, '--compression', 'none', '--chunk-size', '20000', '--topics',
                    '/arm1/velocity_controller/commands', preexec_fn=limit)
    try:
        with ros_node('bag_test_full') as node:
            pub = node.create_publisher(Float64MultiArray, '/arm1/velocity_controller/commands',
                                        qos_profile('latest', depth=100))
            rec.wait_for(lambda: pub.get_subscription_count() > 0, 'the recorder to subscribe')
            msg = Float64MultiArray(data=[float(i) for i in range(2000)])
            deadline = time.monotonic() + 60
            while rec.proc.poll() is None and time.monotonic() < deadline:
                pub.publish(msg)
                time.sleep(0.01)
        code = rec.stop(timeout=30)
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)
    assert code == 1
    last = rec.stderr.strip().splitlines()[-1]
    assert last.startswith('vm-record: ') and 'File too large (EFBIG)' in last
    assert 'Traceback' not in rec.stderr
    reader = BagReader(out)  # what reached the disk is still readable
    assert sum(1 for _ in reader.iter_messages()) > 0 and reader.issues
