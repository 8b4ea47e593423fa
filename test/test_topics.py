"""The topic table: names, types, QoS kinds, and the rosbag2 QoS metadata round trip."""

from __future__ import annotations

import dataclasses

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.duration import Duration, Infinite
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSCompatibility,
                       QoSProfile, ReliabilityPolicy, qos_check_compatible,
                       qos_profile_sensor_data, qos_profile_system_default)

from vm_msgs_py import topics
from vm_msgs_py.errors import (TopicNameError, UnknownQosError, UnknownTopicError,
                               UnknownTypeError, VmMsgsError)

REQUIRED = {
    '/{arm}/joint_states': 'sensor_msgs/msg/JointState',
    '/{arm}/velocity_controller/commands': 'std_msgs/msg/Float64MultiArray',
    '/{arm}/external_joint_torques': 'sensor_msgs/msg/JointState',
    '/{arm}/external_wrench': 'geometry_msgs/msg/WrenchStamped',
    '/{arm}/fri_status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/base/odom': 'nav_msgs/msg/Odometry',
    '/base/cmd_vel': 'geometry_msgs/msg/Twist',
    '/vm_controller/mechanism_reference': 'sensor_msgs/msg/JointState',
    '/vm_controller/mechanism_actual': 'sensor_msgs/msg/JointState',
    '/vm_controller/closure_reference': 'geometry_msgs/msg/PoseStamped',
    '/vm_controller/closure_actual': 'geometry_msgs/msg/PoseStamped',
    '/vm_controller/errors': 'std_msgs/msg/Float64MultiArray',
    '/tf': 'tf2_msgs/msg/TFMessage',
    '/tf_static': 'tf2_msgs/msg/TFMessage',
    '/clock': 'rosgraph_msgs/msg/Clock',
}


def test_table_holds_every_required_topic_with_its_type():
    by_pattern = {spec.pattern: spec.msg_type for spec in topics.TOPICS}
    for pattern, msg_type in REQUIRED.items():
        assert by_pattern.get(pattern) == msg_type, pattern


def test_keys_and_patterns_unique_and_kinds_known():
    keys = [s.key for s in topics.TOPICS]
    patterns = [s.pattern for s in topics.TOPICS]
    assert len(set(keys)) == len(keys) and len(set(patterns)) == len(patterns)
    for spec in topics.TOPICS:
        assert spec.qos_kind in topics.QOS_KINDS, spec.key
        assert spec.description and spec.publisher and spec.subscribers


def test_spec_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        topics.TOPICS[0].pattern = '/x'  # type: ignore[misc]


def test_every_type_imports_except_those_without_a_wheel():
    for spec in topics.TOPICS:
        if spec.msg_type.startswith('tf2_msgs/'):
            with pytest.raises(UnknownTypeError) as info:
                topics.msg_class(spec.msg_type)
            assert 'tf2_msgs' in str(info.value)
            continue
        cls = topics.msg_class(spec.msg_type)
        pkg, _, name = spec.msg_type.split('/')
        assert cls.__name__ == name and cls.__module__.startswith(f'{pkg}.msg')


def test_msg_class_accepts_short_names_and_names_the_bad_ones():
    assert topics.msg_class('std_msgs/Float64MultiArray') is topics.msg_class(
        'std_msgs/msg/Float64MultiArray')
    for bad in ('std_msgs/msg/NoSuchType', 'no_such_pkg/msg/Foo', 'JointState', 'a/b/c/d'):
        with pytest.raises(UnknownTypeError) as info:
            topics.msg_class(bad)
        assert bad in str(info.value) and isinstance(info.value, VmMsgsError)


def test_topic_name_per_arm_and_namespace():
    assert topics.topic_name('joint_states', arm='arm1') == '/arm1/joint_states'
    assert topics.topic_name('velocity_commands', 'lbr') == '/lbr/velocity_controller/commands'
    assert topics.topic_name('base_odom') == '/base/odom'
    assert topics.topic_name('joint_states', 'arm2', ns='/sim/') == '/sim/arm2/joint_states'
    assert topics.topic_name('base_odom', ns='a/b') == '/a/b/base/odom'
    # ROS-global topics ignore the namespace: tf consumers look for /tf.
    assert topics.topic_name('tf', ns='sim') == '/tf'
    assert topics.topic_name('clock', ns='sim') == '/clock'


@pytest.mark.parametrize('call', [
    lambda: topics.topic_name('joint_states'),
    lambda: topics.topic_name('joint_states', arm='1arm'),
    lambda: topics.topic_name('joint_states', arm='arm/1'),
    lambda: topics.topic_name('base_odom', ns='/s-im'),
])
def test_bad_names_raise(call):
    with pytest.raises(TopicNameError):
        call()


def test_unknown_key_lists_the_known_ones():
    with pytest.raises(UnknownTopicError) as info:
        topics.topic_name('joint_state')
    assert 'joint_states' in info.value.known


def test_resolve_topics_expands_each_arm_once():
    resolved = topics.resolve_topics(arms=('a', 'b', 'c'))
    per_arm = sum(s.per_arm for s in topics.TOPICS)
    assert len(resolved) == 3 * per_arm + (len(topics.TOPICS) - per_arm)
    names = [n for n, _ in resolved]
    assert len(set(names)) == len(names)
    assert '/c/external_wrench' in names and '/base/odom' in names
    assert all(name == spec.name(name.split('/')[1] if spec.per_arm else None)
               for name, spec in resolved)
    default = topics.resolve_topics()
    assert {n.split('/')[1] for n, s in default if s.per_arm} == set(topics.DEFAULT_ARMS)
    only = topics.resolve_topics(keys=['joint_states', 'clock'])
    assert [n for n, _ in only] == ['/arm1/joint_states', '/arm2/joint_states', '/clock']


@pytest.mark.parametrize('kind, depth, reliability, durability', [
    ('default', 10, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE),
    ('sensor', 5, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE),
    ('latched', 1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL),
])
def test_interop_kinds(kind, depth, reliability, durability):
    qos = topics.qos_profile(kind)
    assert (qos.history, qos.depth, qos.reliability, qos.durability) == (
        HistoryPolicy.KEEP_LAST, depth, reliability, durability)


def test_sensor_kind_equals_rclpy_sensor_preset():
    assert topics.qos_profile('sensor') == qos_profile_sensor_data


def test_qos_profile_is_fresh_and_depth_overridable():
    a, b = topics.qos_profile('latest'), topics.qos_profile('latest')
    a.depth = 99
    assert b.depth == topics.QOS_KINDS['latest'].depth
    assert topics.qos_profile('latest', depth=100).depth == 100
    with pytest.raises(UnknownQosError):
        topics.qos_profile('fast')


def test_latched_and_tf_choices():
    assert topics.topic_spec('tf_static').qos_kind == 'latched'
    assert topics.qos_profile(topics.topic_spec('tf').qos_kind).depth == 100


def test_publishers_reach_their_subscribers():
    """Reliable offers serve both best-effort and reliable requests; a ros2_control command
    subscriber (system default = reliable) must connect to our command publisher."""
    for spec in topics.TOPICS:
        offered = topics.qos_profile(spec.qos_kind)
        compat, _ = qos_check_compatible(offered, qos_profile_sensor_data)
        assert compat != QoSCompatibility.ERROR, spec.key
        compat, _ = qos_check_compatible(offered, topics.qos_profile(spec.qos_kind))
        assert compat != QoSCompatibility.ERROR, spec.key
    # the check can fail: a best-effort offer does not serve a reliable request
    compat, _ = qos_check_compatible(topics.qos_profile('sensor'), topics.qos_profile('default'))
    assert compat == QoSCompatibility.ERROR
    cmd = topics.qos_profile(topics.topic_spec('velocity_commands').qos_kind)
    compat, _ = qos_check_compatible(cmd, qos_profile_system_default)
    assert compat != QoSCompatibility.ERROR


def test_rosbag2_dict_v9_field_names_and_values():
    entry = topics.qos_to_rosbag2_dict(topics.qos_profile('latched'))
    assert list(entry) == ['history', 'depth', 'reliability', 'durability', 'deadline',
                           'lifespan', 'liveliness', 'liveliness_lease_duration',
                           'avoid_ros_namespace_conventions']
    assert entry['history'] == 'keep_last' and entry['depth'] == 1
    assert entry['reliability'] == 'reliable' and entry['durability'] == 'transient_local'
    assert entry['deadline'] == {'sec': 0, 'nsec': 0}
    assert entry['avoid_ros_namespace_conventions'] is False


def test_infinite_durations_as_rmw_writes_them():
    qos = QoSProfile(depth=3, deadline=Infinite, lifespan=Duration(seconds=1.5))
    entry = topics.qos_to_rosbag2_dict(qos)
    assert entry['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert entry['lifespan'] == {'sec': 1, 'nsec': 500_000_000}
    assert topics.qos_from_rosbag2_dict(entry) == qos


def test_reads_pre_v9_integers_and_foxy_infinities():
    entry = {'history': 1, 'depth': 7, 'reliability': 2, 'durability': 1,
             'deadline': {'sec': 2147483647, 'nsec': 4294967295},
             'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 1,
             'liveliness_lease_duration': {'sec': 2147483647, 'nsec': 2147483647},
             'avoid_ros_namespace_conventions': False}
    qos = topics.qos_from_rosbag2_dict(entry)
    assert qos.history == HistoryPolicy.KEEP_LAST and qos.depth == 7
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.liveliness == LivelinessPolicy.AUTOMATIC
    assert qos.deadline == Infinite and qos.liveliness_lease_duration == Infinite


def test_unknown_policy_value_raises():
    entry = topics.qos_to_rosbag2_dict(topics.qos_profile('default'))
    entry['reliability'] = 'very_reliable'
    with pytest.raises(UnknownQosError) as info:
        topics.qos_from_rosbag2_dict(entry)
    assert 'best_effort' in info.value.known


durations = st.one_of(st.just(Infinite),
                      st.integers(0, 10**12).map(lambda ns: Duration(nanoseconds=ns)))


@settings(max_examples=200, deadline=None)
@given(history=st.sampled_from([HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL,
                                HistoryPolicy.SYSTEM_DEFAULT]),
       depth=st.integers(1, 10000),
       reliability=st.sampled_from([ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT,
                                    ReliabilityPolicy.SYSTEM_DEFAULT,
                                    ReliabilityPolicy.BEST_AVAILABLE]),
       durability=st.sampled_from(list(DurabilityPolicy)),
       liveliness=st.sampled_from([LivelinessPolicy.AUTOMATIC, LivelinessPolicy.MANUAL_BY_TOPIC,
                                   LivelinessPolicy.SYSTEM_DEFAULT]),
       deadline=durations, lifespan=durations, lease=durations, avoid=st.booleans())
def test_rosbag2_dict_round_trip(history, depth, reliability, durability, liveliness,
                                 deadline, lifespan, lease, avoid):
    qos = QoSProfile(history=history, depth=depth, reliability=reliability,
                     durability=durability, liveliness=liveliness, deadline=deadline,
                     lifespan=lifespan, liveliness_lease_duration=lease,
                     avoid_ros_namespace_conventions=avoid)
    entry = topics.qos_to_rosbag2_dict(qos)
    assert topics.qos_from_rosbag2_dict(entry) == qos
    # what metadata.yaml holds survives YAML, and its integers are plain ints
    assert topics.qos_from_rosbag2_dict(yaml.safe_load(yaml.safe_dump(entry))) == qos


def test_offered_qos_yaml_is_read_by_yaml_and_rosbags():
    from rosbags.interfaces import QosDurability, QosReliability
    from rosbags.rosbag2.metadata import parse_qos

    profiles = [topics.qos_profile('latched'), topics.qos_profile('sensor'),
                QoSProfile(depth=4, deadline=Infinite)]
    text = topics.offered_qos_profiles_yaml(profiles)
    assert yaml.safe_load(text) == [topics.qos_to_rosbag2_dict(p) for p in profiles]
    parsed = parse_qos(text)
    assert [q.depth for q in parsed] == [1, 5, 4]
    assert parsed[0].durability == QosDurability.TRANSIENT_LOCAL
    assert parsed[1].reliability == QosReliability.BEST_EFFORT
    assert (parsed[2].deadline.sec, parsed[2].deadline.nsec) == (9223372036, 854775807)


def test_markdown_table_lists_every_topic_and_kind():
    table = topics.markdown_table()
    lines = table.splitlines()
    for spec in topics.TOPICS:
        shown = spec.pattern.replace('{arm}', '<arm>')
        row = [ln for ln in lines if ln.startswith(f'| `{shown}`')]
        assert len(row) == 1 and spec.msg_type in row[0] and f'| {spec.qos_kind} |' in row[0]
    for kind in topics.QOS_KINDS:
        assert any(ln.startswith(f'| {kind} |') for ln in lines)
    assert all(ln.count('|') == 7 for ln in lines[:len(topics.TOPICS) + 2])


def test_error_layout_documented_in_description():
    desc = topics.topic_spec('controller_errors').description
    for i, (name, unit) in enumerate(topics.CONTROLLER_ERROR_FIELDS):
        assert f'{i} {name} [{unit}]' in desc
