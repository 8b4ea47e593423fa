"""vm_control.bag: the rosbag2-layout MCAP writer and the damage-tolerant reader, no nodes.

Bags written here are read back by BagReader, rosbags (AnyReader on the directory and on the bare
.mcap, rosbag2.Reader) and mcap_ros2, and must decode identically; cut and damaged files must
yield what is complete and say where they stop.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import Stores, get_typestore

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vm_control.bag import (BagError, BagExistsError, BagReader, BagReadError, BagTopicError,
                            BagWriteError, BagWriter)
from vm_msgs_py.schemas import trim_cdr
from vm_msgs_py.topics import (offered_qos_profiles_yaml, qos_from_rosbag2_dict, qos_profile,
                               qos_to_rosbag2_dict)

# (topic, type, table QoS kind): one of each message kind the suite records
TOPICS = (
    ('/arm1/joint_states', 'sensor_msgs/msg/JointState', 'latest'),
    ('/arm1/velocity_controller/commands', 'std_msgs/msg/Float64MultiArray', 'latest'),
    ('/base/odom', 'nav_msgs/msg/Odometry', 'latest'),
    ('/vm_controller/closure_actual', 'geometry_msgs/msg/PoseStamped', 'default'),
    ('/arm1/external_wrench', 'geometry_msgs/msg/WrenchStamped', 'sensor'),
    ('/arm1/fri_status', 'diagnostic_msgs/msg/DiagnosticArray', 'default'),
)
T0_NS = 1_700_000_000_000_000_000


def sample_message(msg_type: str, i: int):
    """A distinct, fully populated message of ``msg_type`` number ``i``."""
    stamp_sec, stamp_ns = 1_700_000_000 + i // 100, (i % 100) * 10_000_000
    if msg_type == 'sensor_msgs/msg/JointState':
        m = JointState(name=[f'a1_joint_{k}' for k in range(7)],
                       position=[0.1 * k + i for k in range(7)],
                       velocity=[0.01 * k for k in range(7)], effort=[float(-k) for k in range(7)])
    elif msg_type == 'std_msgs/msg/Float64MultiArray':
        m = Float64MultiArray(data=[i + 0.5 * k for k in range(7)])
    elif msg_type == 'nav_msgs/msg/Odometry':
        m = Odometry(child_frame_id='base_link')
        m.header.frame_id = 'odom'
        m.pose.pose.position.x = 0.01 * i
        m.pose.pose.orientation.w = 1.0
        m.twist.twist.angular.z = 0.3
        m.pose.covariance[0] = 1e-3 * i
    elif msg_type == 'geometry_msgs/msg/PoseStamped':
        m = PoseStamped()
        m.header.frame_id = 'arm1_base'
        m.pose.position.y = -0.5 + i
        m.pose.orientation.z = 1.0
    elif msg_type == 'geometry_msgs/msg/WrenchStamped':
        m = WrenchStamped()
        m.header.frame_id = 'arm1_tool'
        m.wrench.force.z = -9.81 * i
        m.wrench.torque.x = 0.25
    elif msg_type == 'diagnostic_msgs/msg/DiagnosticArray':
        m = DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.OK, name='arm1/fri', message=f'command {i}', hardware_id='krc1',
            values=[KeyValue(key='state', value='COMMAND'), KeyValue(key='n', value=str(i))])])
    else:
        raise ValueError(msg_type)
    if hasattr(m, 'header'):
        m.header.stamp.sec, m.header.stamp.nanosec = stamp_sec, stamp_ns
    return m


def cdr(msg_type: str, msg) -> bytes:
    """Exact CDR bytes of ``msg`` (rclpy's serializer pads the end with garbage: trimmed)."""
    return trim_cdr(msg_type, serialize_message(msg))


def write_sample_bag(path: Path, n: int = 20, period_ns: int = 20_000_000, topics=TOPICS,
                     publish_before_ns: int = 500, **writer_kw):
    """Bag with ``n`` messages per topic of ``topics`` (publish time ``publish_before_ns`` before the
    log time); returns the expected BagMessage tuples."""
    expected = []
    with BagWriter(path, **writer_kw) as bag:
        for topic, msg_type, kind in topics:
            bag.add_topic(topic, msg_type, [qos_to_rosbag2_dict(qos_profile(kind))])
        for i in range(n):
            for k, (topic, msg_type, _) in enumerate(topics):
                log_ns = T0_NS + i * period_ns + k * 1000
                data = cdr(msg_type, sample_message(msg_type, i))
                bag.write(topic, data, log_ns, log_ns - publish_before_ns)
                expected.append((topic, msg_type, data, log_ns, log_ns - publish_before_ns))
    return expected


@pytest.fixture(scope='module')
def sample_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'sample'
    return path, write_sample_bag(path)


def typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def fields(msg) -> tuple:
    """A comparable digest of the sample messages, for rclpy, rosbags and mcap_ros2 objects."""
    if hasattr(msg, 'position') and hasattr(msg, 'name'):
        return tuple(msg.name), tuple(msg.position), tuple(msg.effort)
    if hasattr(msg, 'child_frame_id'):
        return msg.header.frame_id, msg.pose.pose.position.x, msg.pose.covariance[0]
    if hasattr(msg, 'wrench'):
        return msg.header.frame_id, msg.wrench.force.z
    if hasattr(msg, 'pose'):
        return msg.header.frame_id, msg.pose.position.y
    if hasattr(msg, 'status'):
        return tuple((s.name, s.message, tuple((v.key, v.value) for v in s.values))
                     for s in msg.status)
    return tuple(msg.data)


# ---- layout, metadata, round trips ----

def test_layout_is_rosbag2s(sample_bag):
    path, expected = sample_bag
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'sample_0.mcap']
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['message_count'] == len(expected)
    assert info['starting_time']['nanoseconds_since_epoch'] == expected[0][3]
    assert info['duration']['nanoseconds'] == expected[-1][3] - expected[0][3]
    assert info['relative_file_paths'] == ['sample_0.mcap']
    assert info['files'] == [{'path': 'sample_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': expected[0][3]},
                              'duration': {'nanoseconds': expected[-1][3] - expected[0][3]},
                              'message_count': len(expected)}]
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    by_name = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    for topic, msg_type, kind in TOPICS:
        meta = by_name[topic]['topic_metadata']
        assert by_name[topic]['message_count'] == 20
        assert meta['type'] == msg_type and meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'].startswith('RIHS01_')
        assert isinstance(meta['offered_qos_profiles'], list)  # v9: nested, not a string
        assert meta['offered_qos_profiles'] == [qos_to_rosbag2_dict(qos_profile(kind))]


def test_mcap_records_are_rosbag2s(sample_bag):
    path, _ = sample_bag
    with open(path / 'sample_0.mcap', 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        by_topic = {c.topic: c for c in summary.channels.values()}
        for topic, msg_type, kind in TOPICS:
            channel = by_topic[topic]
            assert channel.message_encoding == 'cdr'
            schema = summary.schemas[channel.schema_id]
            assert schema.name == msg_type and schema.encoding == 'ros2msg'
            assert channel.metadata['offered_qos_profiles'] == \
                offered_qos_profiles_yaml([qos_profile(kind)])
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        compressions = {c.compression for c in summary.chunk_indexes}
        assert compressions == {'zstd'}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    doc = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert doc['rosbag2_bagfile_information']['message_count'] == 120


def test_bag_reader_reads_directory_and_bare_file(sample_bag):
    path, expected = sample_bag
    for target in (path, path / 'sample_0.mcap'):
        reader = BagReader(target)
        assert [tuple(m) for m in reader.iter_messages()] == expected
        assert reader.issues == []
        assert reader.message_count == len(expected)
        assert reader.start_ns == expected[0][3] and reader.end_ns == expected[-1][3]
        assert {t: i.message_count for t, i in reader.topics.items()} == \
            {t: 20 for t, _, _ in TOPICS}


def test_rosbags_and_mcap_ros2_decode_identically(sample_bag):
    path, expected = sample_bag
    want = [(topic, fields(sample_message(t, i)))
            for i in range(20) for topic, t, _ in TOPICS]
    results = {}
    for target in (path, path / 'sample_0.mcap'):
        with AnyReader([target], default_typestore=typestore()) as reader:
            results[f'AnyReader {target.name}'] = [
                (c.topic, fields(reader.deserialize(raw, c.msgtype)))
                for c, _, raw in reader.messages()]
    store = typestore()
    with Rosbag2Reader(path) as reader:
        results['rosbag2.Reader'] = [(c.topic, fields(store.deserialize_cdr(raw, c.msgtype)))
                                     for c, _, raw in reader.messages()]
        assert {c.topic: c.msgcount for c in reader.connections} == {t: 20 for t, _, _ in TOPICS}
    with open(path / 'sample_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        results['mcap_ros2'] = [(ch.topic, fields(msg))
                                for _, ch, _, msg in reader.iter_decoded_messages()]
    for name, got in results.items():
        assert got == want, name
    with AnyReader([path]) as reader:
        raw = [(c.topic, bytes(r)) for c, _, r in reader.messages()]
    assert raw == [(m[0], m[2]) for m in expected]  # the bytes as written


def test_channel_qos_round_trips(sample_bag):
    path, _ = sample_bag
    topics = BagReader(path).topics
    with AnyReader([path]) as reader:
        rosbags_qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    for topic, _, kind in TOPICS:
        (entry,) = topics[topic].offered_qos_profiles
        assert qos_from_rosbag2_dict(entry) == qos_profile(kind)
        (q,) = rosbags_qos[topic]
        assert (q.depth, q.reliability.name.lower(), q.durability.name.lower()) == \
            (entry['depth'], entry['reliability'], entry['durability'])


@pytest.mark.parametrize('compression', ['none', 'lz4'])
def test_other_compressions(tmp_path, compression):
    expected = write_sample_bag(tmp_path / 'b', n=3, compression=compression)
    assert [tuple(m) for m in BagReader(tmp_path / 'b').iter_messages()] == expected
    with AnyReader([tmp_path / 'b']) as reader:
        assert sum(1 for _ in reader.messages()) == len(expected)


def test_filters_by_topic_and_time(sample_bag):
    path, expected = sample_bag
    reader = BagReader(path)
    start, end = expected[30][3], expected[90][3]
    got = [tuple(m) for m in reader.iter_messages(topics=['/base/odom', '/arm1/fri_status'],
                                                  start_ns=start, end_ns=end)]
    assert got == [m for m in expected if m[0] in ('/base/odom', '/arm1/fri_status')
                   and start <= m[3] < end]


# ---- writer contract ----

def test_refuses_an_existing_path_and_finishes_once(tmp_path):
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'taken' / 'keep.txt').write_text('mine')
    with pytest.raises(BagExistsError, match='exists already'):
        BagWriter(tmp_path / 'taken').open()
    assert os.listdir(tmp_path / 'taken') == ['keep.txt']
    (tmp_path / 'file').write_text('x')
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / 'file').open()
    bag = BagWriter(tmp_path / 'deep' / 'er' / 'b').open()  # parents are made
    with pytest.raises(BagError):
        bag.open()
    bag.add_topic('/a', 'std_msgs/msg/Float64MultiArray')
    with pytest.raises(BagTopicError):
        bag.add_topic('/a', 'sensor_msgs/msg/JointState')
    with pytest.raises(BagTopicError):
        bag.write('/unknown', b'', 1)
    bag.close()
    size = (tmp_path / 'deep' / 'er' / 'b' / 'b_0.mcap').stat().st_size
    bag.close()  # a second close does nothing
    assert (tmp_path / 'deep' / 'er' / 'b' / 'b_0.mcap').stat().st_size == size
    with pytest.raises(BagError):
        bag.write('/a', b'', 1)
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / 'deep' / 'er' / 'b').open()


def test_unwritable_path_is_a_clear_error(tmp_path):
    (tmp_path / 'plain_file').write_text('x')
    with pytest.raises(BagWriteError) as info:
        BagWriter(tmp_path / 'plain_file' / 'bag').open()
    assert 'Not a directory' in str(info.value) and '\n' not in str(info.value)
    with pytest.raises(BagWriteError):
        BagWriter('/proc/vm_bag_test/bag').open()


_CHILD_PRELUDE = f'''
import os, sys, time
sys.path[:0] = {[str(Path(__file__).resolve().parents[1] / 'src' / p)
                 for p in ('vm_control', 'vm_description', 'vm_msgs_py')]!r}
'''


def _run_child(code: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', _CHILD_PRELUDE + code], capture_output=True,
                          text=True, timeout=60, **kw)


def test_disk_full_is_a_clear_error(tmp_path):
    """RLIMIT_FSIZE stands in for a full disk: writes fail with EFBIG like ENOSPC."""
    code = f'''
from vm_control.bag import BagWriter, BagWriteError
bag = BagWriter({str(tmp_path / "full")!r}, compression='none', flush_interval_s=None).open()
bag.add_topic('/a', 'std_msgs/msg/Float64MultiArray')
try:
    for i in range(1000):
        bag.write('/a', b'\\x00\\x01\\x00\\x00' + bytes(4000), i)
        if i % 10 == 0:
            bag.flush()
except BagWriteError as exc:
    print('ERROR', exc)
    bag.close()  # only releases the file; the error was raised already
    sys.exit(3)
'''

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))

    result = _run_child(code, preexec_fn=limit)
    assert result.returncode == 3, result.stderr
    assert 'ERROR' in result.stdout and 'File too large (EFBIG)' in result.stdout
    reader = BagReader(tmp_path / 'full')  # what reached the disk is readable
    assert 0 < sum(1 for _ in reader.iter_messages()) < 1000
    assert reader.issues and reader.issues[-1].fatal


def test_file_side_needs_no_rclpy(tmp_path):
    code = f'''
sys.modules['rclpy'] = None  # any import of rclpy fails
from vm_control.bag import BagReader, BagWriter
with BagWriter({str(tmp_path / "b")!r}) as bag:
    bag.add_topic('/a', 'std_msgs/msg/Float64MultiArray', [{{'history': 'keep_last',
                  'depth': 1, 'reliability': 'reliable', 'durability': 'volatile'}}])
    bag.write('/a', bytes.fromhex('000100000000000000000000000000000000'), 5)
print(len(list(BagReader({str(tmp_path / "b")!r}).iter_messages())))
'''
    result = _run_child(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '1'


# ---- crash safety and damage ----

def test_open_bag_is_flushed_and_described_periodically(tmp_path):
    bag = BagWriter(tmp_path / 'live', flush_interval_s=0.1, metadata_interval_s=0.2).open()
    try:
        bag.add_topic('/arm1/joint_states', 'sensor_msgs/msg/JointState')
        for i in range(25):
            bag.write('/arm1/joint_states', cdr('sensor_msgs/msg/JointState',
                                                sample_message('sensor_msgs/msg/JointState', i)),
                      T0_NS + i)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            info = yaml.safe_load((tmp_path / 'live' / 'metadata.yaml').read_text())
            if info['rosbag2_bagfile_information']['message_count'] == 25:
                break
            time.sleep(0.05)
        assert info['rosbag2_bagfile_information']['message_count'] == 25
        assert _stream_count(tmp_path / 'live' / 'live_0.mcap') == 25  # no summary yet
        reader = BagReader(tmp_path / 'live')
        assert len(list(reader.iter_messages())) == 25
        assert 'did not finish' in reader.issues[0].reason
    finally:
        bag.close()
    assert BagReader(tmp_path / 'live').issues == []


def _stream_count(path: Path) -> int:
    """Messages mcap's summary-less StreamReader yields before the file ends."""
    count = 0
    with open(path, 'rb') as f:
        try:
            for record in StreamReader(f).records:
                count += isinstance(record, Message)
        except Exception:  # the cut end of a file being written
            pass
    return count


def test_killed_writer_leaves_everything_flushed_readable(tmp_path):
    code = f'''
from vm_control.bag import BagWriter
bag = BagWriter({str(tmp_path / "killed")!r}, flush_interval_s=0.2, metadata_interval_s=0.2)
bag.open()
bag.add_topic('/a', 'std_msgs/msg/Float64MultiArray')
for i in range(300):
    bag.write('/a', bytes.fromhex('0001000000000000') + i.to_bytes(4, 'little'), 1000 + i)
time.sleep(1.5)
os.kill(os.getpid(), 9)
'''
    result = _run_child(code)
    assert result.returncode == -signal.SIGKILL
    reader = BagReader(tmp_path / 'killed')
    got = list(reader.iter_messages())
    assert [int.from_bytes(m.data[8:], 'little') for m in got] == list(range(300))
    assert len(reader.issues) == 1 and 'did not finish' in reader.issues[0].reason
    assert _stream_count(tmp_path / 'killed' / 'killed_0.mcap') == 300
    info = yaml.safe_load((tmp_path / 'killed' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == 300


def test_cut_file_yields_the_complete_prefix(tmp_path):
    src = tmp_path / 'multi'
    expected = write_sample_bag(src, n=40, chunk_size=2000)
    data = (src / 'multi_0.mcap').read_bytes()
    with open(src / 'multi_0.mcap', 'rb') as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 5
    cuts = list(range(0, len(data), max(1, len(data) // 60))) + \
        [c.chunk_start_offset + c.chunk_length for c in chunks] + [len(data) - 1]
    for cut in cuts:
        cut_path = tmp_path / 'cut.mcap'
        cut_path.write_bytes(data[:cut])
        if cut < 8:
            with pytest.raises(BagReadError):
                BagReader(cut_path)
            continue
        reader = BagReader(cut_path)
        got = [tuple(m) for m in reader.iter_messages()]
        complete = sum(1 for c in chunks if c.chunk_start_offset + c.chunk_length <= cut)
        n_complete = sum(sum(1 for m in expected if c.message_start_time <= m[3]
                             <= c.message_end_time) for c in chunks[:complete])
        if cut < chunks[-1].chunk_start_offset + chunks[-1].chunk_length:
            assert got == expected[:n_complete], cut
            (issue,) = reader.issues
            assert issue.fatal and issue.offset <= cut and issue.size == cut
            assert f'byte {issue.offset} of {cut}' in str(issue)
        else:
            assert got == expected, cut
        assert reader.message_count == len(got)  # a scan, since the summary is gone


def test_damaged_chunk_is_skipped_and_reported(tmp_path):
    src = tmp_path / 'dmg'
    expected = write_sample_bag(src, n=40, chunk_size=2000)
    mcap_path = src / 'dmg_0.mcap'
    with open(mcap_path, 'rb') as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    victim = chunks[3]
    data = bytearray(mcap_path.read_bytes())
    middle = victim.chunk_start_offset + victim.chunk_length - 20
    data[middle] ^= 0xFF
    mcap_path.write_bytes(bytes(data))
    reader = BagReader(src)
    got = [tuple(m) for m in reader.iter_messages()]
    lost = [m for m in expected if victim.message_start_time <= m[3] <= victim.message_end_time]
    assert got == [m for m in expected if m not in lost]
    (issue,) = reader.issues
    assert not issue.fatal and issue.offset == victim.chunk_start_offset
    assert 'damaged chunk record' in issue.reason


def test_not_a_bag_is_an_error(tmp_path):
    (tmp_path / 'x.mcap').write_bytes(b'hello world')
    with pytest.raises(BagReadError, match='not an MCAP file'):
        BagReader(tmp_path / 'x.mcap')
    with pytest.raises(BagReadError, match='no such bag'):
        BagReader(tmp_path / 'missing')
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(BagReadError, match='no .mcap file'):
        BagReader(tmp_path / 'empty_dir')


# ---- bags of other writers ----

def write_rosbags_bag(path: Path, n: int = 10) -> list[tuple]:
    """A rosbag2 bag (v9, MCAP) written by the rosbags library; returns what it holds."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = typestore()
    inf = QosTime(sec=9223372036, nsec=854775807)
    qos = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.VOLATILE, inf, inf,
              QosLiveliness.AUTOMATIC, inf, False)
    expected = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for topic, msg_type, _ in TOPICS[:3]:
            conns[topic] = writer.add_connection(topic, msg_type, typestore=store,
                                                 offered_qos_profiles=[qos])
        for i in range(n):
            for k, (topic, msg_type, _) in enumerate(TOPICS[:3]):
                data = cdr(msg_type, sample_message(msg_type, i))
                t_ns = T0_NS + i * 10_000_000 + k
                writer.write(conns[topic], t_ns, data)
                expected.append((topic, msg_type, data, t_ns, t_ns))
    return expected


def test_reads_a_rosbags_written_bag(tmp_path):
    expected = write_rosbags_bag(tmp_path / 'rb')
    reader = BagReader(tmp_path / 'rb')
    assert [tuple(m) for m in reader.iter_messages()] == expected
    info = reader.topics['/arm1/joint_states']
    assert info.type == 'sensor_msgs/msg/JointState'
    (entry,) = info.offered_qos_profiles
    assert (entry['history'], entry['depth'], entry['reliability']) == ('keep_last', 1, 'reliable')
    assert info.message_count == 10 and reader.issues == []


def test_custom_data_round_trips(tmp_path):
    write_sample_bag(tmp_path / 'cd', n=1, custom_data={'vm.scenario': 'exp1_dual_lwr_wool'})
    info = yaml.safe_load((tmp_path / 'cd' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['custom_data'] == \
        {'vm.scenario': 'exp1_dual_lwr_wool'}
    assert BagReader(tmp_path / 'cd').custom_data == {'vm.scenario': 'exp1_dual_lwr_wool'}
    bare = BagReader(tmp_path / 'cd' / 'cd_0.mcap')  # from the rosbag2 metadata record
    assert bare.custom_data == {'vm.scenario': 'exp1_dual_lwr_wool'}


def test_metadata_lost_the_mcap_speaks(tmp_path):
    expected = write_sample_bag(tmp_path / 'nometa', n=3)
    (tmp_path / 'nometa' / 'metadata.yaml').unlink()
    assert [tuple(m) for m in BagReader(tmp_path / 'nometa').iter_messages()] == expected
    shutil.rmtree(tmp_path / 'nometa')
