"""vm_msgs_py.serialized: a template refilled in place deserializes to the message built the normal way."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vm_msgs_py.conversions import float64_array_to_msg
from vm_msgs_py.errors import ShapeError
from vm_msgs_py.serialized import SerializedTemplate

NAMES = ['a1', 'a2', 'e1', 'a3', 'a4', 'a5', 'a6']


def test_joint_state_refilled_equals_the_message_serialized_by_rclpy():
    rng = np.random.default_rng(7)
    zeros = [0.0] * 7
    template = SerializedTemplate(JointState(name=NAMES, position=zeros, velocity=zeros, effort=zeros),
                                  ('position', 'velocity', 'effort'), stamp=True)
    for _ in range(50):
        q, dq, tau = rng.normal(size=(3, 7)) * rng.choice([1e-9, 1.0, 1e6])
        stamp_ns = int(rng.integers(0, 2**31 * 10**9))   # int32 seconds
        template.stamp(stamp_ns)
        template.fill('position', q)
        template.fill('velocity', dq)
        template.fill('effort', tau)
        expected = JointState(name=NAMES, position=q.tolist(), velocity=dq.tolist(), effort=tau.tolist())
        expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        got = deserialize_message(template.bytes(), JointState)   # (CDR padding bytes are not defined)
        assert got == expected
        assert list(got.name) == NAMES and np.array_equal(got.position, q) and np.array_equal(got.effort, tau)


def test_a_template_starts_as_the_message_it_was_made_from():
    msg = JointState(name=NAMES, position=[0.5] * 7, velocity=[0.0] * 7, effort=[-1.0] * 7)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    original = deserialize_message(serialize_message(msg), JointState)
    template = SerializedTemplate(msg, ('position', 'velocity', 'effort'), stamp=True)
    assert deserialize_message(template.bytes(), JointState) == original    # no marker value left in it
    assert msg == original                                                   # and the message is as it was


def test_command_refilled_keeps_its_layout():
    template = SerializedTemplate(float64_array_to_msg(np.zeros(7)), ['data'])
    assert np.array_equal(deserialize_message(template.bytes(), Float64MultiArray).data, np.zeros(7))
    dq = np.linspace(-1.0, 1.0, 7)
    template.fill('data', dq)
    assert deserialize_message(template.bytes(), Float64MultiArray) == float64_array_to_msg(dq)
    assert np.array_equal(deserialize_message(template.bytes(), Float64MultiArray).data, dq)


def test_a_wrong_length_is_refused_and_leaves_the_bytes_alone():
    template = SerializedTemplate(float64_array_to_msg(np.zeros(7)), ['data'])
    before = template.bytes()
    with pytest.raises(ShapeError):
        template.fill('data', np.zeros(6))
    assert template.bytes() == before


def test_a_field_that_is_not_a_float64_sequence_is_refused():
    with pytest.raises((ValueError, TypeError, AssertionError)):
        SerializedTemplate(JointState(name=NAMES), ['name'])


def test_odometry_scalars_refilled_equal_the_message_serialized_by_rclpy():
    from nav_msgs.msg import Odometry
    fields = ['pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.z', 'pose.pose.orientation.w',
              'twist.twist.linear.x', 'twist.twist.linear.y', 'twist.twist.angular.z']
    msg = Odometry(child_frame_id='base_link')
    msg.header.frame_id = 'odom'
    msg.pose.covariance[0] = 1e-4
    template = SerializedTemplate(msg, stamp=True, scalars=fields)
    rng = np.random.default_rng(11)
    for _ in range(20):
        values = rng.normal(size=len(fields)).tolist()
        template.set_scalars(values)
        template.stamp(123_456_789_012)
        expected = deserialize_message(serialize_message(msg), Odometry)
        for name, value in zip(fields, values):
            *head, last = name.split('.')
            target = expected
            for part in head:
                target = getattr(target, part)
            setattr(target, last, value)
        expected.header.stamp.sec, expected.header.stamp.nanosec = 123, 456_789_012
        assert deserialize_message(template.bytes(), Odometry) == expected


def test_serialize_exact_ends_where_the_message_ends():
    """rclpy's serialize_message pads a JointState without velocity with undefined bytes, which bag
    readers refuse (rosbags: more than 3 trailing bytes); serialize_exact gives the message alone."""
    from rosbags.typesys import Stores, get_typestore
    from vm_msgs_py.serialized import serialize_exact
    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(5)
    for n, velocity in ((7, False), (7, True), (6, False), (3, True), (0, False)):
        msg = JointState(name=[f'j{i}' for i in range(n)], position=rng.normal(size=n).tolist(),
                         velocity=rng.normal(size=n).tolist() if velocity else [], effort=rng.normal(size=n).tolist())
        data = serialize_exact(msg)
        assert deserialize_message(data, JointState) == msg
        with pytest.raises(Exception):                 # one byte less is not the message any more
            deserialize_message(data[:-1], JointState)
        decoded = store.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
        assert decoded.position.tolist() == list(msg.position) and decoded.effort.tolist() == list(msg.effort)
