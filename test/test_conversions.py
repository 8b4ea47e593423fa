"""Message <-> array / transform conversions, both ways, with the errors a controller relies on."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import Pose, PoseStamped, Quaternion, Transform, Twist, Wrench
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from vm_msgs_py import conversions as cv
from vm_msgs_py.errors import (ConversionError, InvalidQuaternionError, InvalidTransformError,
                               MissingJointsError, NonFiniteError, ShapeError, StampRangeError,
                               VmMsgsError)

NAMES = [f'lwr_joint_{i}' for i in range(1, 8)]
RNG = np.random.default_rng(20120901)


def random_transform(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    T = np.eye(4)
    T[:3, :3] = pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix()
    T[:3, 3] = rng.uniform(-2.0, 2.0, 3)
    return T


def message(names, position=(), velocity=(), effort=()) -> JointState:
    return JointState(name=list(names), position=list(map(float, position)),
                      velocity=list(map(float, velocity)), effort=list(map(float, effort)))


# ---- time ----

@given(st.integers(-2**31 * 10**9, 2**31 * 10**9 - 1))
def test_stamp_round_trip(ns):
    stamp = cv.ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 10**9
    assert cv.stamp_to_ns(stamp) == ns


def test_stamp_out_of_range():
    with pytest.raises(StampRangeError) as info:
        cv.ns_to_stamp(2**31 * 10**9)
    assert info.value.stamp_ns == 2**31 * 10**9


# ---- JointState ----

def test_joint_state_same_order():
    q, dq, tau = RNG.normal(size=(3, 7))
    msg = cv.arrays_to_joint_state(NAMES, q, dq, tau, stamp_ns=1_500_000_001)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_001)
    q2, dq2, tau2 = cv.joint_state_to_arrays(msg, NAMES,
                                             required=('position', 'velocity', 'effort'))
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(dq2, dq)
    np.testing.assert_array_equal(tau2, tau)


@given(st.permutations(range(7)), st.integers(1, 7))
def test_joint_state_reorders_and_selects_by_name(perm, n):
    q = np.arange(7.0)
    msg = message([NAMES[i] for i in perm], q[list(perm)], 10 * q[list(perm)])
    wanted = NAMES[:n][::-1]
    q2, dq2, tau2 = cv.joint_state_to_arrays(msg, wanted)
    np.testing.assert_array_equal(q2, [float(NAMES.index(w)) for w in wanted])
    np.testing.assert_array_equal(dq2, 10 * q2)
    assert tau2 is None


def test_results_are_copies_not_views():
    msg = message(NAMES, range(7))
    q, _, _ = cv.joint_state_to_arrays(msg, NAMES)
    q[0] = 42.0
    assert msg.position[0] == 0.0
    msg.position.append(1.0)  # would fail if a numpy view still held the buffer


def test_missing_joints_are_named():
    msg = message(NAMES[:5], range(5))
    with pytest.raises(MissingJointsError) as info:
        cv.joint_state_to_arrays(msg, NAMES)
    assert info.value.missing == tuple(NAMES[5:])
    assert NAMES[5] in str(info.value) and isinstance(info.value, VmMsgsError)


def test_empty_fields_are_none_and_required_ones_raise():
    msg = message(NAMES, range(7))
    assert cv.joint_state_to_arrays(msg, NAMES)[1:] == (None, None)
    with pytest.raises(ShapeError) as info:
        cv.joint_state_to_arrays(msg, NAMES, required=('position', 'velocity'))
    assert info.value.what == 'JointState.velocity'
    torques = message(NAMES, effort=range(7))
    q, dq, tau = cv.joint_state_to_arrays(torques, NAMES, required=('effort',))
    assert q is None and dq is None and tau[3] == 3.0
    with pytest.raises(ShapeError):
        cv.joint_state_to_arrays(torques, NAMES)


def test_field_length_must_match_names():
    msg = message(NAMES, range(7), velocity=range(6))
    with pytest.raises(ShapeError) as info:
        cv.joint_state_to_arrays(msg, NAMES)
    assert info.value.got == 6


def test_duplicate_names_rejected():
    msg = message(NAMES[:2] + NAMES[:1], range(3))
    with pytest.raises(ConversionError):
        cv.joint_state_to_arrays(msg, NAMES[:2])


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_in_requested_joint_raises(bad):
    values = list(range(7))
    values[4] = bad
    msg = message(NAMES, values)
    with pytest.raises(NonFiniteError) as info:
        cv.joint_state_to_arrays(msg, NAMES)
    assert info.value.what == 'JointState.position'
    # a joint nobody asked for may be NaN (e.g. an unused gripper)
    q, _, _ = cv.joint_state_to_arrays(msg, NAMES[:4])
    np.testing.assert_array_equal(q, [0, 1, 2, 3])


def test_huge_finite_values_are_not_mistaken_for_inf():
    msg = message(NAMES[:2], [1e308, 1e308])
    q, _, _ = cv.joint_state_to_arrays(msg, NAMES[:2])
    assert np.isfinite(q).all()


def test_arrays_to_joint_state_checks():
    with pytest.raises(ShapeError):
        cv.arrays_to_joint_state(NAMES, np.zeros(6))
    with pytest.raises(NonFiniteError):
        cv.arrays_to_joint_state(NAMES, np.full(7, np.nan))
    msg = cv.arrays_to_joint_state(NAMES, np.full(7, np.nan), check_finite=False)
    assert math.isnan(msg.position[0])
    msg = cv.arrays_to_joint_state(NAMES, dq=np.ones(7))
    assert len(msg.position) == 0 and list(msg.velocity) == [1.0] * 7


def test_built_messages_serialize():
    msg = cv.arrays_to_joint_state(NAMES, RNG.normal(size=7), RNG.normal(size=7), stamp_ns=5)
    back = deserialize_message(serialize_message(msg), JointState)
    assert back == msg


def test_joint_state_to_arrays_timing():
    """One call must stay far below a 1 kHz tick; the measured value is printed."""
    msg = cv.arrays_to_joint_state(NAMES, *RNG.normal(size=(3, 7)))
    shuffled = NAMES[::-1]
    for wanted, label in ((NAMES, 'same order'), (shuffled, 'reordered')):
        samples = []
        for _ in range(50):
            t0 = time.perf_counter_ns()
            for _ in range(200):
                cv.joint_state_to_arrays(msg, wanted)
            samples.append((time.perf_counter_ns() - t0) / 200)
        median_us = statistics.median(samples) / 1000
        print(f'joint_state_to_arrays ({label}, 7 joints): {median_us:.2f} us median')
        assert median_us < 50.0


# ---- Float64MultiArray ----

@settings(max_examples=50)
@given(st.integers(0, 5), st.integers(0, 5), st.booleans())
def test_float64_array_round_trip(rows, cols, two_d):
    a = RNG.normal(size=(rows, cols)) if two_d else RNG.normal(size=rows)
    msg = cv.float64_array_to_msg(a)
    if two_d:
        assert [(d.size, d.stride) for d in msg.layout.dim] == [(rows, rows * cols), (cols, cols)]
    else:
        assert [(d.size, d.stride) for d in msg.layout.dim] == [(rows, rows)]
    back = cv.msg_to_float64_array(deserialize_message(serialize_message(msg), Float64MultiArray))
    assert back.shape == a.shape
    np.testing.assert_array_equal(back, a)


def test_float64_labels_and_non_contiguous_input():
    a = np.arange(12.0).reshape(3, 4).T  # Fortran-ordered view
    msg = cv.float64_array_to_msg(a, labels=('joint', 'sample'))
    assert [d.label for d in msg.layout.dim] == ['joint', 'sample']
    np.testing.assert_array_equal(cv.msg_to_float64_array(msg), a)


def test_float64_offset_padding_and_bare_data():
    msg = Float64MultiArray(data=[9.0, 1.0, 2.0, 9.0, 3.0, 4.0, 9.0])
    msg.layout.data_offset = 1
    msg.layout.dim = [MultiArrayDimension(size=2, stride=6), MultiArrayDimension(size=2, stride=3)]
    np.testing.assert_array_equal(cv.msg_to_float64_array(msg), [[1.0, 2.0], [3.0, 4.0]])
    bare = Float64MultiArray(data=[1.0, 2.0, 3.0])  # what `ros2 topic pub` sends
    np.testing.assert_array_equal(cv.msg_to_float64_array(bare), [1.0, 2.0, 3.0])
    out = cv.msg_to_float64_array(bare)
    out[0] = 5.0
    assert bare.data[0] == 1.0


def test_float64_errors():
    with pytest.raises(ShapeError):
        cv.float64_array_to_msg(np.zeros((2, 2, 2)))
    with pytest.raises(NonFiniteError):
        cv.float64_array_to_msg([0.0, np.inf])
    short = Float64MultiArray(data=[1.0, 2.0])
    short.layout.dim = [MultiArrayDimension(size=3, stride=3)]
    with pytest.raises(ShapeError):
        cv.msg_to_float64_array(short)
    with pytest.raises(NonFiniteError):
        cv.msg_to_float64_array(Float64MultiArray(data=[1.0, math.nan]))
    assert math.isnan(cv.msg_to_float64_array(Float64MultiArray(data=[math.nan]),
                                              check_finite=False)[0])


# ---- rotations and transforms ----

NONZERO_QUATERNIONS = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(   # (x, y, z, w)
    lambda v: sum(x * x for x in v) > 1e-3)


@settings(max_examples=200)
@given(NONZERO_QUATERNIONS)
def test_quaternion_matches_pinocchio_and_round_trips(v):
    x, y, z, w = v
    R = cv.quaternion_to_rotation(x, y, z, w)
    expected = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
    np.testing.assert_allclose(R, expected, atol=1e-12)
    q = cv.rotation_to_quaternion(R)
    assert q[3] >= 0.0 and math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(cv.quaternion_to_rotation(*q), R, atol=1e-12)


@settings(max_examples=200)
@given(NONZERO_QUATERNIONS)
def test_quaternion_yaw_is_the_heading_of_its_rotation(v):
    x, y, z, w = v
    R = cv.quaternion_to_rotation(x, y, z, w)
    yaw = cv.quaternion_yaw(Quaternion(x=x, y=y, z=z, w=w))
    # the heading points along the x axis's projection on the floor (parallel and not opposite to it); an
    # angle comparison would be ill-conditioned for an x axis almost vertical, where atan2 of ~1e-9 is noise
    c, s = math.cos(yaw), math.sin(yaw)
    assert abs(c * R[1, 0] - s * R[0, 0]) < 1e-12 and c * R[0, 0] + s * R[1, 0] > -1e-12


def test_quaternion_yaw_of_planar_turns_and_nan():
    for angle in np.linspace(-math.pi + 1e-9, math.pi - 1e-9, 13):
        q = Quaternion(x=0.0, y=0.0, z=3.0 * math.sin(angle / 2), w=3.0 * math.cos(angle / 2))   # not unit
        assert math.isclose(cv.quaternion_yaw(q), angle, abs_tol=1e-12)
    assert math.isnan(cv.quaternion_yaw(Quaternion(x=0.0, y=0.0, z=math.nan, w=1.0)))


def test_rotation_to_quaternion_near_half_turns():
    for axis in np.eye(3):
        R = pin.exp3(axis * (math.pi - 1e-9))
        np.testing.assert_allclose(cv.quaternion_to_rotation(*cv.rotation_to_quaternion(R)), R,
                                   atol=1e-12)


@pytest.mark.parametrize('q', [(0, 0, 0, 0), (math.nan, 0, 0, 1), (0, 0, math.inf, 1)])
def test_bad_quaternions_rejected(q):
    pose = Pose(orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
    with pytest.raises(InvalidQuaternionError):
        cv.pose_to_matrix(pose)


def test_unnormalised_quaternion_is_normalised():
    pose = Pose(orientation=Quaternion(x=0.0, y=0.0, z=2.0, w=2.0))
    expected = pin.exp3(np.array([0.0, 0.0, math.pi / 2]))
    np.testing.assert_allclose(cv.pose_to_matrix(pose)[:3, :3], expected, atol=1e-12)


def test_pose_and_transform_round_trip():
    for _ in range(50):
        T = random_transform(RNG)
        np.testing.assert_allclose(cv.pose_to_matrix(cv.matrix_to_pose(T)), T, atol=1e-12)
        T2 = cv.transform_to_matrix(cv.matrix_to_transform(T))
        np.testing.assert_allclose(T2, T, atol=1e-12)
        pose = cv.matrix_to_pose(T)
        assert pose == deserialize_message(serialize_message(pose), Pose)


def test_position_nan_rejected():
    pose = Pose()
    pose.position.x = math.nan
    with pytest.raises(NonFiniteError):
        cv.pose_to_matrix(pose)


@pytest.mark.parametrize('mutate, error', [
    (lambda T: T.__setitem__((0, 0), 2.0), InvalidTransformError),
    (lambda T: T.__setitem__((3, 0), 1.0), InvalidTransformError),
    (lambda T: T.__setitem__((slice(0, 3), 0), -T[:3, 0]), InvalidTransformError),  # det -1
    (lambda T: T.__setitem__((1, 3), math.nan), NonFiniteError),
])
def test_matrix_validation(mutate, error):
    T = random_transform(RNG)
    mutate(T)
    with pytest.raises(error):
        cv.matrix_to_pose(T)
    with pytest.raises(ShapeError):
        cv.matrix_to_transform(np.eye(3))


def test_stamped_forms_keep_frame_and_stamp():
    T = random_transform(RNG)
    msg = cv.matrix_to_pose_stamped(T, 'arm1_link_0', stamp_ns=3_000_000_007)
    T2, frame, stamp_ns = cv.pose_stamped_to_matrix(msg)
    np.testing.assert_allclose(T2, T, atol=1e-12)
    assert (frame, stamp_ns) == ('arm1_link_0', 3_000_000_007)
    tf = cv.matrix_to_transform_stamped(T, 'odom', 'base_link', 42)
    T3, parent, child, stamp = cv.transform_stamped_to_matrix(tf)
    np.testing.assert_allclose(T3, T, atol=1e-12)
    assert (parent, child, stamp) == ('odom', 'base_link', 42)


def test_se3_both_ways():
    M = pin.SE3(random_transform(RNG))
    pose = cv.from_se3(M)
    assert isinstance(pose, Pose)
    assert cv.to_se3(pose).isApprox(M, 1e-12)
    tf = cv.from_se3(M, Transform)
    assert isinstance(tf, Transform) and cv.to_se3(tf).isApprox(M, 1e-12)
    stamped = cv.matrix_to_pose_stamped(M, 'world')  # SE3 accepted where a matrix is
    assert cv.to_se3(stamped).isApprox(M, 1e-12)
    assert cv.to_se3(cv.matrix_to_transform_stamped(M, 'a', 'b')).isApprox(M, 1e-12)
    with pytest.raises(ConversionError):
        cv.to_se3(Twist())
    with pytest.raises(ConversionError):
        cv.from_se3(M, Twist)


# ---- twist, wrench, odometry ----

def test_twist_and_wrench_round_trip():
    v = RNG.normal(size=6)
    np.testing.assert_array_equal(cv.twist_to_array(cv.array_to_twist(v)), v)
    np.testing.assert_array_equal(cv.wrench_to_array(cv.array_to_wrench(v)), v)
    assert cv.array_to_twist(v).linear.x == v[0] and cv.array_to_wrench(v).torque.z == v[5]
    with pytest.raises(ShapeError):
        cv.array_to_twist(np.zeros(5))
    bad = Wrench()
    bad.force.y = math.inf
    with pytest.raises(NonFiniteError):
        cv.wrench_to_array(bad)


def test_odometry_round_trip():
    M = pin.SE3(random_transform(RNG))
    twist = RNG.normal(size=6)
    msg = cv.se3_twist_to_odometry(M, twist, 'odom', 'base_link', stamp_ns=7)
    msg = deserialize_message(serialize_message(msg), Odometry)
    assert (msg.header.frame_id, msg.child_frame_id, msg.header.stamp.nanosec) == (
        'odom', 'base_link', 7)
    M2, twist2 = cv.odometry_to_se3_twist(msg)
    assert isinstance(M2, pin.SE3) and M2.isApprox(M, 1e-12)
    np.testing.assert_array_equal(twist2, twist)
    T, twist3 = cv.odometry_to_matrix_twist(msg)
    np.testing.assert_allclose(T, M.homogeneous, atol=1e-12)
    msg.twist.twist.angular.z = math.nan
    with pytest.raises(NonFiniteError):
        cv.odometry_to_se3_twist(msg)


def test_pose_stamped_type():
    assert isinstance(cv.matrix_to_pose_stamped(np.eye(4), 'f'), PoseStamped)


def test_status_numbers_reads_a_list_value_or_says_none():
    from vm_msgs_py.conversions import status_numbers
    np.testing.assert_array_equal(status_numbers('0.5 -1 2e-3'), [0.5, -1.0, 0.002])
    assert status_numbers('0.5 -1', 3) is None and status_numbers('', None) is None and status_numbers(None) is None
    assert status_numbers('1 nan') is None and status_numbers('1 x') is None
