"""Recording taps (vm_msgs_py.tap): the batch format, and vm-record taking a stream from its tap.

What must hold: a batch carries every message unchanged and in order; bytes that are not a batch
are refused with a message, never half-read silently; vm-record told ``--tap`` records exactly the
published messages under the topic itself (not the tap), without subscribing to the topic; a
publisher of the topic without a tap makes the recorder take the topic directly (nothing of it is
lost from then on); vm-launch taps only what its own bridges and controller publish.
"""

from __future__ import annotations

import random
import struct
from pathlib import Path
import signal
import time

import pytest
from hypothesis import given, settings, strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt8MultiArray

from test_recorder import Recording, ros_node
from vm_control.tools import launch_spec
from vm_control.bag import BagReader
from vm_msgs_py.errors import VmMsgsError
from vm_msgs_py.tap import TapWriter, pack_batch, tap_topic, unpack_batch
from vm_msgs_py.topics import qos_profile

REPO = Path(__file__).resolve().parents[1]

messages = st.lists(st.tuples(st.integers(0, 2**63 - 1), st.binary(max_size=300)), max_size=30)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(messages)
def test_a_batch_carries_every_message_unchanged_and_in_order(items):
    cdr = pack_batch(items)
    assert list(unpack_batch(cdr)) == items
    # any ROS 2 tool reads it as the UInt8MultiArray it claims to be
    assert bytes(deserialize_message(cdr, UInt8MultiArray).data) == cdr[16:]


def test_what_is_not_a_batch_is_refused_with_a_reason():
    rng = random.Random(9)
    good = pack_batch([(rng.randrange(2**62), rng.randbytes(rng.randrange(1, 200))) for _ in range(5)])
    for cut in range(len(good)):                    # every truncation
        with pytest.raises(VmMsgsError, match='tap batch'):
            list(unpack_batch(good[:cut]))
    payload = pack_batch([(1, b'x')])[16:] + b'yz'              # two bytes the count does not cover
    with pytest.raises(VmMsgsError, match='2 bytes after its 1 messages'):
        list(unpack_batch(struct.pack('<4sIII', b'\x00\x01\x00\x00', 0, 0, len(payload)) + payload))
    with pytest.raises(VmMsgsError, match='magic'):
        list(unpack_batch(serialize_message(UInt8MultiArray(data=b'XXXX' + bytes(4)))))
    with pytest.raises(VmMsgsError, match='not a UInt8MultiArray'):
        list(unpack_batch(serialize_message(JointState(name=['a']))))


def _joint_state(i: int) -> bytes:
    return serialize_message(JointState(name=['a1', 'a2'], position=[0.001 * i, -0.002 * i], velocity=[0.0, 1.0],
                                        effort=[float(i), 0.0]))


def test_vm_record_takes_a_tapped_stream_from_its_tap_only(tmp_path):
    topic = '/arm1/joint_states'
    out = tmp_path / 'tapped'
    rec = Recording(out, '--topics', topic, '--tap', topic)
    sent: list[tuple[int, bytes]] = []
    try:
        with ros_node('fri_bridge') as node:
            pub = node.create_publisher(JointState, topic, qos_profile('latest'))
            tap = TapWriter(node, topic)
            rec.wait_for(lambda: tap.publisher.get_subscription_count() > 0, 'the recorder on the tap')
            for i in range(203):                    # not a multiple of the batch: the last batch is a flush
                data = _joint_state(i)
                stamp = time.time_ns()
                pub.publish(data)
                tap.add(data, stamp)
                sent.append((stamp, data))
                time.sleep(0.001)
            assert pub.get_subscription_count() == 0, 'the recorder subscribed to the topic itself'
            tap.flush()
            rec.wait_for(lambda: rec.metadata_counts().get(topic) == len(sent), 'every joint state in the bag')
            assert tap_topic(topic) not in rec.metadata_counts()
            assert 'without a tap' not in rec.stderr
        assert rec.stop(signal.SIGINT) == 0, rec.stderr
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)
    reader = BagReader(out)
    assert reader.topics[topic].type == 'sensor_msgs/msg/JointState'
    got = [(m.log_time_ns, m.publish_time_ns, bytes(m.data)) for m in reader.iter_messages(topics=[topic])]
    assert got == [(stamp, stamp, data) for stamp, data in sent]


def test_a_publisher_without_a_tap_makes_the_recorder_take_the_topic_directly(tmp_path):
    topic = '/arm2/velocity_controller/commands'
    from std_msgs.msg import Float64MultiArray
    out = tmp_path / 'fallback'
    rec = Recording(out, '--topics', topic, '--tap', topic, '--poll-period', '0.2')
    try:
        with ros_node('vm_controller') as node, ros_node('probe') as probe:
            tap = TapWriter(node, topic)
            tapped = node.create_publisher(Float64MultiArray, topic, qos_profile('latest'))
            rec.wait_for(lambda: tap.publisher.get_subscription_count() > 0, 'the recorder on the tap')
            plain = probe.create_publisher(Float64MultiArray, topic, qos_profile('latest'))
            rec.wait_for(lambda: plain.get_subscription_count() > 0, 'the recorder to take the topic directly')
            assert 'published by /probe without a tap: recording it directly' in rec.stderr
            for i in range(50):
                plain.publish(Float64MultiArray(data=[float(i)]))
                time.sleep(0.002)
            rec.wait_for(lambda: rec.metadata_counts().get(topic, 0) >= 50, 'the probe\'s commands in the bag')
            del tapped
        assert rec.stop(signal.SIGINT) == 0, rec.stderr
    finally:
        if rec.proc.poll() is None:
            rec.stop(signal.SIGKILL)
    values = [deserialize_message(bytes(m.data), Float64MultiArray).data[0]
              for m in BagReader(out).iter_messages(topics=[topic])]
    assert values == [float(i) for i in range(50)]


def test_a_tap_of_a_topic_outside_the_table_is_one_line(tmp_path):
    rec = Recording(tmp_path / 'bad', '--tap', '/chatter')
    assert rec.proc.wait(60) == 2
    assert 'vm-record: --tap /chatter: not a topic of the table' in rec.stderr
    assert 'Traceback' not in rec.stderr


def test_vm_launch_taps_what_its_own_bridges_and_controller_publish(tmp_path):
    spec = launch_spec.load_launch(REPO / 'config' / 'scenarios' / 'sim_lwr_pa10_mobile.yaml')
    taps = ['/arm1/joint_states', '/arm2/joint_states', '/arm1/velocity_controller/commands',
            '/arm2/velocity_controller/commands']
    assert launch_spec.tapped_topics(spec) == taps
    cmd = launch_spec.record_command(spec, tmp_path / 'bag')
    assert cmd[cmd.index('--tap') + 1:][:4] == taps
    # a bridge whose topics are remapped publishes its tap under the old name: not tapped
    nodes = tuple(n if n.label != 'arm1/fri_bridge' else
                  launch_spec.NodeSpec(**{**n.__dict__, 'remappings': (('joint_states', 'js'),)}) for n in spec.nodes)
    spec2 = launch_spec.LaunchSpec(spec.scenario_path, nodes, spec.record, spec.topics, spec.arms)
    assert '/arm1/joint_states' not in launch_spec.tapped_topics(spec2)
    # only recorded topics are tapped; another recorder gets no --tap
    spec3 = launch_spec.LaunchSpec(spec.scenario_path, spec.nodes,
                                   launch_spec.RecordSpec(topics=('/arm2/joint_states', '/base/odom')),
                                   spec.topics, spec.arms)
    assert launch_spec.tapped_topics(spec3) == ['/arm2/joint_states']
    assert '--tap' not in launch_spec.record_command(spec, tmp_path / 'bag', command=['python3', 'rec.py'])
