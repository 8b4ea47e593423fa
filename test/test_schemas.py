"""ros2msg schemas and type hashes: rosbag2's layout, parsing, and real decoders reading them back.

Every schema is checked the way a bag is used: CDR bytes (from rclpy, or rosbags for TFMessage,
which has no wheel) go into a bare MCAP with this module's schema, and both mcap_ros2 and rosbags
must decode them into the values that were serialized.
"""

from __future__ import annotations

import array
import dataclasses
import glob
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import generate_dynamic
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from vm_msgs_py import schemas, topics
from vm_msgs_py.errors import SchemaError, UnknownTypeError
from vm_msgs_py.msg_defs import MSG_DEFS

SEP = '\n' + '=' * 80 + '\n'
INSTALLED = sorted(f'{Path(p).parts[-3]}/msg/{Path(p).stem}'
                   for p in glob.glob(f'{sys.prefix}/share/*/msg/*.msg'))
JAZZY = get_typestore(Stores.ROS2_JAZZY)


def blocks(schema: str) -> list[tuple[str, str]]:
    """[(type or '', text)] of a concatenated schema."""
    parts = schema.split(SEP)
    out = [('', parts[0])]
    for part in parts[1:]:
        head, _, text = part.partition('\n')
        assert head.startswith('MSG: ')
        out.append((head[5:], text))
    return out


def plain(x):
    """Decoded message of any library -> nested dicts/lists/ints/floats/strings, comparable."""
    if hasattr(x, 'get_fields_and_field_types'):  # rclpy
        return {f: plain(getattr(x, f)) for f in x.get_fields_and_field_types()}
    if dataclasses.is_dataclass(x):  # rosbags
        return {f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)
                if not f.name.startswith('__') and not str(f.type).startswith('ClassVar')}
    if hasattr(x, '__slots__') and hasattr(x, '_type'):  # mcap_ros2
        return {f: plain(getattr(x, f)) for f in x.__slots__}
    if isinstance(x, bytes) and len(x) == 1:  # rclpy's byte scalar
        return x[0]
    if isinstance(x, (list, tuple, np.ndarray, array.array, bytes)):
        return [plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


# ---- layout ----

def test_joint_state_schema_layout():
    schema = schemas.ros2msg_schema('sensor_msgs/msg/JointState')
    parts = blocks(schema)
    assert [name for name, _ in parts] == ['', 'std_msgs/Header', 'builtin_interfaces/Time']
    assert parts[0][1] == schemas.msg_text('sensor_msgs/msg/JointState')
    for name, text in parts[1:]:
        assert text == schemas.msg_text(name)
    assert all(len(line) == 80 for line in schema.splitlines() if line.startswith('='))


def test_siblings_sorted_depth_first_like_rosbag2():
    """rosbag2 keeps each type's dependencies in a std::set: sorted, each written once."""
    names = [n for n, _ in blocks(schemas.ros2msg_schema('nav_msgs/msg/Odometry'))][1:]
    assert names == ['geometry_msgs/PoseWithCovariance', 'geometry_msgs/Pose',
                     'geometry_msgs/Point', 'geometry_msgs/Quaternion',
                     'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist',
                     'geometry_msgs/Vector3', 'std_msgs/Header', 'builtin_interfaces/Time']


@pytest.mark.parametrize('type_name', INSTALLED)
def test_every_installed_type(type_name):
    """Dependencies agree with the installed .json; the hash recomputed from the .msg matches it;
    both independent parsers accept the schema."""
    schema = schemas.ros2msg_schema(type_name)
    names = [n for n, _ in blocks(schema)][1:]
    assert len(names) == len(set(names))
    path = Path(sys.prefix, 'share', *type_name.split('/')).with_suffix('.json')
    data = json.loads(path.read_text())['type_description_msg']
    referenced = {schemas.short_name(t['type_name']) for t in data['referenced_type_descriptions']}
    assert set(names) == referenced
    assert schemas.hash_type_description(schemas.type_description(type_name)) == \
        schemas.installed_type_hash(type_name)
    expected = json.loads(json.dumps(data))
    for td in [expected['type_description'], *expected['referenced_type_descriptions']]:
        for field in td['fields']:
            del field['default_value']
    assert schemas.type_description(type_name) == expected
    assert type_name in get_types_from_msg(schema, type_name)
    assert type_name in generate_dynamic(type_name, schema)


def test_tf_message_comes_embedded_and_hashes_like_rosbags_jazzy():
    schema = schemas.ros2msg_schema('tf2_msgs/msg/TFMessage')
    assert blocks(schema)[0][1] == MSG_DEFS['tf2_msgs/msg/TFMessage']
    assert [n for n, _ in blocks(schema)][1:4] == ['geometry_msgs/TransformStamped',
                                                    'geometry_msgs/Transform',
                                                    'geometry_msgs/Quaternion']
    for name in ('tf2_msgs/msg/TFMessage', 'tf2_msgs/msg/TF2Error'):
        assert schemas.type_hash(name) == JAZZY.hash_rihs01(name)
    assert schemas.type_hash('sensor_msgs/JointState') == JAZZY.hash_rihs01(
        'sensor_msgs/msg/JointState')


# ---- parsing ----

EDGE = '''\
# a comment line, then constants
uint8 A=1
int32 B = -2   # trailing comment
string S = "x # y"
string<=8 bounded_name "hi"
wstring wide
float64[3] fixed [1.0, 2.0, 3.0]
int16[<=4] bounded_seq
string<=5[2] names
char c
byte b
Other bare
pkg_b/Thing[] things
'''


def test_parse_every_form():
    spec = schemas.parse_msg(EDGE, 'pkg_a/Edge')
    assert spec.type_name == 'pkg_a/msg/Edge'
    assert [(c.base, c.name, c.value) for c in spec.constants] == [
        ('uint8', 'A', '1'), ('int32', 'B', '-2'), ('string', 'S', '"x # y"')]
    f = {x.name: x for x in spec.fields}
    assert (f['bounded_name'].base, f['bounded_name'].string_capacity,
            f['bounded_name'].default) == ('string', 8, '"hi"')
    assert f['wide'].is_primitive
    assert (f['fixed'].array, f['fixed'].capacity, f['fixed'].default) == ('fixed', 3,
                                                                           '[1.0, 2.0, 3.0]')
    assert (f['bounded_seq'].array, f['bounded_seq'].capacity) == ('bounded', 4)
    assert (f['names'].array, f['names'].capacity, f['names'].string_capacity) == ('fixed', 2, 5)
    assert f['bare'].base == 'pkg_a/msg/Other'
    assert (f['things'].base, f['things'].array) == ('pkg_b/msg/Thing', 'unbounded')
    assert spec.dependencies == ['pkg_a/Other', 'pkg_b/Thing']
    ids = {x['name']: x['type'] for x in schemas._individual_description(spec)['fields']}
    assert ids['bounded_name']['type_id'] == 21 and ids['names']['type_id'] == 21 + 48
    assert ids['wide']['type_id'] == 18 and ids['bounded_seq']['type_id'] == 4 + 96
    assert ids['things'] == {'type_id': 1 + 144, 'capacity': 0, 'string_capacity': 0,
                             'nested_type_name': 'pkg_b/msg/Thing'}
    assert ids['c']['type_id'] == 3 and ids['b']['type_id'] == 16


@pytest.mark.parametrize('line', ['float64', 'float64 3x', 'foo-bar x', 'int32<=5 x',
                                  'int32[] A=1', 'int32[<=] x', 'int32 x-y'])
def test_parse_errors_name_the_line(line):
    with pytest.raises(SchemaError) as info:
        schemas.parse_msg(f'float64 ok\n{line}\n', 'pkg/Bad')
    assert info.value.line == line and info.value.type_name == 'pkg/msg/Bad'


def test_bad_type_names():
    for bad in ('JointState', 'a/b/c/d', 'sensor_msgs/srv/X', '1pkg/Type'):
        with pytest.raises(UnknownTypeError):
            schemas.canonical_name(bad)


# ---- search path ----

@pytest.fixture
def prefix(tmp_path, monkeypatch):
    """A private install prefix on AMENT_PREFIX_PATH with a package the wheels do not have."""
    msg = tmp_path / 'share' / 'my_pkg' / 'msg'
    msg.mkdir(parents=True)
    (msg / 'Foo.msg').write_text('std_msgs/Header header\nBar bar   # bare: my_pkg/Bar\n'
                                 'Bar[2] pair\nfloat64[<=3] values\n')
    (msg / 'Bar.msg').write_text('float64 x\nstring<=4 tag\n')
    (msg / 'Broken.msg').write_text('Baz baz\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path}{os.pathsep}/nonexistent')
    return tmp_path


def test_ament_prefix_path_is_searched_first(prefix):
    assert schemas.share_dirs()[0] == prefix / 'share'
    schema = schemas.ros2msg_schema('my_pkg/msg/Foo')
    assert [n for n, _ in blocks(schema)][1:] == ['my_pkg/Bar', 'std_msgs/Header',
                                                  'builtin_interfaces/Time']
    # no .json for my_pkg: the hash is computed, and rosbags computes the same one
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema, 'my_pkg/msg/Foo'))
    assert schemas.type_hash('my_pkg/msg/Foo') == store.hash_rihs01('my_pkg/msg/Foo')


def test_installed_definition_beats_embedded(prefix):
    tf = prefix / 'share' / 'tf2_msgs' / 'msg'
    tf.mkdir(parents=True)
    (tf / 'TFMessage.msg').write_text(
        '# from a full install\ngeometry_msgs/TransformStamped[] transforms\n')
    assert schemas.msg_text('tf2_msgs/msg/TFMessage').startswith('# from a full install')


def test_unknown_types_are_named(prefix):
    with pytest.raises(UnknownTypeError) as info:
        schemas.ros2msg_schema('my_pkg/msg/Missing')
    assert info.value.type_name == 'my_pkg/msg/Missing' and str(prefix) in str(info.value)
    with pytest.raises(UnknownTypeError) as info:
        schemas.ros2msg_schema('my_pkg/msg/Broken')
    assert info.value.type_name == 'my_pkg/msg/Baz'


# ---- exact CDR length ----

def test_trim_cdr_gives_the_bytes_an_exact_serializer_writes():
    """rclpy's serialize_message pads with garbage that rosbags refuses; trim_cdr cuts exactly
    where rosbags' own serializer ends. (Alignment padding inside rclpy's buffer is not
    zeroed either, so only lengths compare, not bytes.)"""
    for name, (_, trimmed) in samples().items():
        reencoded = bytes(JAZZY.serialize_cdr(JAZZY.deserialize_cdr(trimmed, name), name))
        assert len(reencoded) == len(trimmed), name
        assert schemas.cdr_length(name, trimmed) == len(trimmed)


def test_untrimmed_rclpy_bytes_are_what_rosbags_rejects():
    from sensor_msgs.msg import JointState

    raw = serialize_message(JointState(name=['a', 'b'], position=[1.0, 2.0]))
    assert schemas.cdr_length('sensor_msgs/msg/JointState', raw) == 68 < len(raw)
    with pytest.raises(Exception, match='size mismatch'):
        JAZZY.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
    trimmed = schemas.trim_cdr('sensor_msgs/msg/JointState', raw)
    assert list(JAZZY.deserialize_cdr(trimmed, 'sensor_msgs/msg/JointState').name) == ['a', 'b']
    with pytest.raises(SchemaError):
        schemas.cdr_length('sensor_msgs/msg/JointState', trimmed[:40])


# ---- decoding real CDR through a bare MCAP ----

def samples() -> dict[str, tuple[object, bytes]]:
    """type -> (original message, its CDR bytes as they come off the wire: trimmed)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock

    from vm_msgs_py import conversions as cv

    rng = np.random.default_rng(7)
    js = cv.arrays_to_joint_state([f'j{i}' for i in range(7)], rng.normal(size=7),
                                  rng.normal(size=7), stamp_ns=1_700_000_000_123_456_789,
                                  frame_id='arm1')
    T = np.eye(4)
    T[:3, 3] = rng.normal(size=3)
    odom = cv.se3_twist_to_odometry(T, rng.normal(size=6), 'odom', 'base_link', 12345)
    odom.pose.covariance = rng.normal(size=36)
    wrench = WrenchStamped(wrench=cv.array_to_wrench(rng.normal(size=6)))
    wrench.header.frame_id = 'arm1_tool'
    pose = cv.matrix_to_pose_stamped(T, 'arm1_link_0', 99)
    multi = cv.float64_array_to_msg(rng.normal(size=(2, 3)), labels=('row', 'col'))
    diag = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='arm1/fri', message='monitor mode',
        hardware_id='krc-1', values=[KeyValue(key='quality', value='GOOD'),
                                     KeyValue(key='state', value='MONITOR')])])
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 42, 7
    out = {}
    for m in (js, odom, wrench, pose, multi, diag, clock):
        name = m.__class__.__module__.split('.')[0] + '/msg/' + m.__class__.__name__
        out[name] = (m, schemas.trim_cdr(name, serialize_message(m)))
    # TFMessage: no wheel, so rosbags' own Jazzy store produces the reference bytes.
    t = JAZZY.types

    def stamped(i: int):
        header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=i, nanosec=5),
                                          frame_id='odom')
        transform = t['geometry_msgs/msg/Transform'](
            translation=t['geometry_msgs/msg/Vector3'](x=0.5 * i, y=-1.0, z=2.0),
            rotation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.6, w=0.8))
        return t['geometry_msgs/msg/TransformStamped'](header=header, child_frame_id=f'link{i}',
                                                       transform=transform)

    tf = t['tf2_msgs/msg/TFMessage'](transforms=[stamped(1), stamped(2)])
    out['tf2_msgs/msg/TFMessage'] = (tf, bytes(JAZZY.serialize_cdr(tf, 'tf2_msgs/msg/TFMessage')))
    return out


EXPECTED_TYPES = {'sensor_msgs/msg/JointState', 'nav_msgs/msg/Odometry',
                  'geometry_msgs/msg/WrenchStamped', 'geometry_msgs/msg/PoseStamped',
                  'std_msgs/msg/Float64MultiArray', 'diagnostic_msgs/msg/DiagnosticArray',
                  'tf2_msgs/msg/TFMessage', 'rosgraph_msgs/msg/Clock'}


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """A bare ros2-profile MCAP with one channel and two messages per sample type."""
    data = samples()
    assert set(data) == EXPECTED_TYPES
    path = tmp_path_factory.mktemp('mcap') / 'sample.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, compression=CompressionType.NONE)
        writer.start(profile='ros2', library='vm_msgs_py test')
        for i, (type_name, (_, cdr)) in enumerate(sorted(data.items())):
            schema_id = writer.register_schema(type_name, 'ros2msg',
                                               schemas.ros2msg_schema(type_name).encode())
            qos = topics.offered_qos_profiles_yaml([topics.qos_profile('latched')])
            channel = writer.register_channel(f'/t{i}', 'cdr', schema_id, {
                'offered_qos_profiles': qos, 'topic_type_hash': schemas.type_hash(type_name)})
            for k in range(2):
                writer.add_message(channel, log_time=1000 * i + k, data=cdr,
                                   publish_time=1000 * i + k)
        writer.finish()
    return path, data


def test_mcap_ros2_decodes_every_sample(bag):
    path, data = bag
    seen: dict[str, int] = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            assert plain(decoded) == plain(data[schema.name][0]), schema.name
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            seen[schema.name] = seen.get(schema.name, 0) + 1
    assert seen == {name: 2 for name in EXPECTED_TYPES}


def test_rosbags_decodes_every_sample(bag):
    path, data = bag
    seen: dict[str, int] = {}
    with AnyReader([path]) as reader:
        for connection in reader.connections:
            (qos,) = connection.ext.offered_qos_profiles
            assert qos.depth == 1 and qos.durability.name == 'TRANSIENT_LOCAL'
        for connection, _, raw in reader.messages():
            decoded = reader.deserialize(raw, connection.msgtype)
            assert plain(decoded) == plain(data[connection.msgtype][0]), connection.msgtype
            seen[connection.msgtype] = seen.get(connection.msgtype, 0) + 1
        # what rosbags rebuilt from our schema text hashes as the channel metadata says
        for connection in reader.connections:
            assert reader.typestore.hash_rihs01(connection.msgtype) == \
                schemas.type_hash(connection.msgtype)
    assert seen == {name: 2 for name in EXPECTED_TYPES}
