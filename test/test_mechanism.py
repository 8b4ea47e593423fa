"""vm_control.method.mechanism: the virtual mechanism's fk against hand-written matrix products, its Jacobian
against finite differences, the task maps, the inverse, URDF loading and every failure mode."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vm_description.frames import pose

from vm_control.errors import ConfigError, ConfigurationError
from vm_control.method.mechanism import MechanismJoint, VirtualMechanism

X, Y, Z = np.eye(3)

# The mechanisms of the suite: name -> (joints, tip offset). Also used by test_virtual_robot.
MECHANISM_SPECS = {
    # the paper's: 3 prismatic x, y, z (x0 = q0)
    'xyz': ([MechanismJoint('x', 'prismatic', X), MechanismJoint('y', 'prismatic', Y),
             MechanismJoint('z', 'prismatic', Z)], None),
    # screwing a cap on a bottle: turn about z, then advance along z
    'cap': ([MechanismJoint('turn', 'revolute', Z), MechanismJoint('advance', 'prismatic', Z)], None),
    # a thread: one helical joint, 5 mm per rad
    'helical': ([MechanismJoint('screw', 'helical', Z, pitch=0.005)], None),
    # the full 6 DOF: 3 prismatic then roll-pitch-yaw like revolutes
    'six_dof': ([MechanismJoint('x', 'prismatic', X), MechanismJoint('y', 'prismatic', Y),
                 MechanismJoint('z', 'prismatic', Z), MechanismJoint('rz', 'revolute', Z),
                 MechanismJoint('ry', 'revolute', Y), MechanismJoint('rx', 'revolute', X)], None),
    # non-principal axes, non-trivial fixed offsets and tip offset
    'skew': ([MechanismJoint('slide', 'prismatic', np.array([1.0, 2.0, -1.0]),
                             offset=pose((0.1, -0.05, 0.2), (0.3, -0.2, 0.5))),
              MechanismJoint('hinge', 'revolute', np.array([0.3, -1.0, 0.4]),
                             offset=pose((-0.07, 0.12, 0.03), (-0.4, 0.9, 0.1))),
              MechanismJoint('thread', 'helical', np.array([-0.2, 0.5, 1.0]), pitch=-0.01,
                             offset=pose((0.02, 0.0, -0.15), (1.2, 0.1, -0.7)))],
             pose((0.05, 0.04, -0.03), (0.2, 0.3, -0.1))),
}
MECHANISMS = list(MECHANISM_SPECS)


def make_mechanism(name: str, task: str = 'joints') -> VirtualMechanism:
    joints, tip = MECHANISM_SPECS[name]
    return VirtualMechanism.from_joints(joints, task=task, tip_offset=tip)


def random_q0(mechanism: VirtualMechanism, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    """Prismatic/helical travel within +-0.3 m or rad scaled, revolutes within +-1.2 rad scaled."""
    return rng.uniform(-scale, scale, mechanism.n0) * np.where(_is_revolute(mechanism), 1.2, 0.3)


def _is_revolute(mechanism: VirtualMechanism) -> np.ndarray:
    return np.array(['Revolute' in mechanism.model.joints[i].shortname() for i in range(1, mechanism.model.njoints)])


def skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    K = skew(axis / np.linalg.norm(axis))
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def joint_motion(joint: MechanismJoint, q: float) -> np.ndarray:
    """The joint's own 4x4 motion, written out from its definition (not from Pinocchio)."""
    a = np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)
    T = np.eye(4)
    if joint.type == 'prismatic':
        T[:3, 3] = q * a
    elif joint.type == 'revolute':
        T[:3, :3] = rodrigues(a, q)
    else:
        T[:3, :3] = rodrigues(a, q)
        T[:3, 3] = joint.pitch * q * a
    return T


def hand_fk(name: str, q0: np.ndarray) -> np.ndarray:
    """T0* = prod_i (offset_i . motion_i(q_i)) . tip."""
    joints, tip = MECHANISM_SPECS[name]
    T = np.eye(4)
    for joint, q in zip(joints, q0):
        T = T @ joint.offset @ joint_motion(joint, q)
    return T @ (np.eye(4) if tip is None else tip)


def fd_pose_jacobian(fk, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of a pose function: linear from the position, angular from vee(dR R^T)."""
    R = fk(q)[:3, :3]
    J = np.zeros((6, q.size))
    for i in range(q.size):
        step = np.zeros(q.size)
        step[i] = h
        T_plus, T_minus = fk(q + step), fk(q - step)
        J[:3, i] = (T_plus[:3, 3] - T_minus[:3, 3]) / (2 * h)
        W = (T_plus[:3, :3] - T_minus[:3, :3]) / (2 * h) @ R.T
        W = (W - W.T) / 2
        J[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


@pytest.fixture(scope='module', params=MECHANISMS)
def mech_name(request) -> str:
    return request.param


# --- kinematics ------------------------------------------------------------------------------

def test_sizes_and_names(mech_name: str) -> None:
    mechanism = make_mechanism(mech_name)
    joints, _ = MECHANISM_SPECS[mech_name]
    assert mechanism.n0 == len(joints) == mechanism.task_dim
    assert mechanism.joint_names == [j.name for j in joints]
    assert make_mechanism(mech_name, 'position').task_dim == 3


def test_fk_matches_hand_written_products(mech_name: str) -> None:
    mechanism = make_mechanism(mech_name)
    rng = np.random.default_rng(29)
    np.testing.assert_allclose(mechanism.fk(np.zeros(mechanism.n0)), hand_fk(mech_name, np.zeros(mechanism.n0)),
                               atol=1e-14)
    for _ in range(40):
        q0 = random_q0(mechanism, rng, scale=3.0)
        np.testing.assert_allclose(mechanism.fk(q0), hand_fk(mech_name, q0), rtol=0, atol=1e-12)


def test_fk_of_the_paper_mechanism_is_a_translation() -> None:
    np.testing.assert_allclose(make_mechanism('xyz').fk([0.1, -0.2, 0.3]), pose((0.1, -0.2, 0.3)), atol=1e-15)


def test_helical_advances_pitch_per_radian() -> None:
    T = make_mechanism('helical').fk([2.0])
    np.testing.assert_allclose(T[:3, 3], [0.0, 0.0, 0.010], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], rodrigues(Z, 2.0), atol=1e-15)


def test_jacobian_matches_finite_differences(mech_name: str) -> None:
    mechanism = make_mechanism(mech_name)
    rng = np.random.default_rng(31)
    for q0 in [np.zeros(mechanism.n0)] + [random_q0(mechanism, rng, scale=2.0) for _ in range(30)]:
        J = mechanism.jacobian(q0)
        assert J.shape == (6, mechanism.n0)
        J_fd = fd_pose_jacobian(mechanism.fk, q0)
        assert np.abs(J - J_fd).max() <= 1e-6 * max(np.abs(J).max(), 1e-3), (q0, J, J_fd)


def test_fk_jacobian_is_fk_and_jacobian(mech_name: str) -> None:
    mechanism = make_mechanism(mech_name)
    q0 = random_q0(mechanism, np.random.default_rng(1))
    T, J = mechanism.fk_jacobian(q0)
    np.testing.assert_allclose(T, mechanism.fk(q0), atol=1e-15)
    np.testing.assert_allclose(J, mechanism.jacobian(q0), atol=1e-15)


def test_task_joints_is_q0_with_identity_jacobian(mech_name: str) -> None:
    mechanism = make_mechanism(mech_name, 'joints')
    q0 = random_q0(mechanism, np.random.default_rng(2))
    T, J6 = mechanism.fk_jacobian(q0)
    x0 = mechanism.task_value(q0, T)
    np.testing.assert_array_equal(x0, q0)
    assert x0 is not q0
    np.testing.assert_array_equal(mechanism.task_jacobian(J6), np.eye(mechanism.n0))


def test_task_position_is_tip_position_with_its_jacobian(mech_name: str) -> None:
    mechanism = make_mechanism(mech_name, 'position')
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(10):
        q0 = random_q0(mechanism, rng)
        T, J6 = mechanism.fk_jacobian(q0)
        x0 = mechanism.task_value(q0, T)
        np.testing.assert_allclose(x0, hand_fk(mech_name, q0)[:3, 3], atol=1e-12)
        J0 = mechanism.task_jacobian(J6)
        assert J0.shape == (3, mechanism.n0)
        J0_fd = np.column_stack([
            (mechanism.task_value(q0 + h * e, mechanism.fk(q0 + h * e))
             - mechanism.task_value(q0 - h * e, mechanism.fk(q0 - h * e))) / (2 * h)
            for e in np.eye(mechanism.n0)])
        assert np.abs(J0 - J0_fd).max() <= 1e-6 * max(np.abs(J0).max(), 1e-3)


# --- inverse ---------------------------------------------------------------------------------

def test_inverse_recovers_q0_of_a_six_dof_mechanism_exactly() -> None:
    mechanism = make_mechanism('six_dof')
    rng = np.random.default_rng(6)
    for _ in range(20):
        q0 = random_q0(mechanism, rng)
        q0_found = mechanism.inverse(mechanism.fk(q0))
        np.testing.assert_allclose(q0_found, q0, atol=1e-9)


def test_inverse_of_a_six_dof_mechanism_reaches_any_pose() -> None:
    mechanism = make_mechanism('six_dof')
    T_target = pose((0.2, -0.1, 0.05), (0.4, -0.3, 1.0))
    np.testing.assert_allclose(mechanism.fk(mechanism.inverse(T_target)), T_target, atol=1e-10)


@pytest.mark.parametrize('name', ['xyz', 'cap', 'helical', 'skew'])
def test_inverse_recovers_q0_from_a_reachable_pose(name: str) -> None:
    mechanism = make_mechanism(name)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q0 = random_q0(mechanism, rng, scale=0.5)
        q0_found = mechanism.inverse(mechanism.fk(q0))
        np.testing.assert_allclose(q0_found, q0, atol=1e-9)


def test_inverse_from_a_guess() -> None:
    mechanism = make_mechanism('cap')
    q0 = np.array([2.9, 0.1])       # far from the zero guess, near the +-pi wrap
    np.testing.assert_allclose(mechanism.inverse(mechanism.fk(q0), q0_guess=q0 + 0.2), q0, atol=1e-9)


def test_inverse_of_an_unreachable_pose_is_the_least_squares_fit() -> None:
    """3 prismatic joints cannot rotate: the fit is (nearly) the target's position, whatever its rotation.

    Nearly: the error is the se(3) log, whose linear part couples in the rotation residual (here 6e-8 m).
    """
    mechanism = make_mechanism('xyz')
    T_target = pose((0.1, 0.2, -0.3), (0.3, 0.2, 0.1))
    np.testing.assert_allclose(mechanism.inverse(T_target), [0.1, 0.2, -0.3], atol=1e-6)
    np.testing.assert_allclose(mechanism.inverse(pose((0.1, 0.2, -0.3))), [0.1, 0.2, -0.3], atol=1e-12)


def test_inverse_stays_within_joint_limits() -> None:
    mechanism = VirtualMechanism.from_joints([MechanismJoint('x', 'prismatic', X, lower=-0.1, upper=0.1)])
    np.testing.assert_allclose(mechanism.q_lower, [-0.1])
    np.testing.assert_allclose(mechanism.q_upper, [0.1])
    assert mechanism.inverse(pose((0.5, 0.0, 0.0)))[0] == pytest.approx(0.1)


# --- URDF ------------------------------------------------------------------------------------

URDF = """<?xml version="1.0"?>
<robot name="cap_on_bottle">
  <link name="bottle"/>
  <link name="l1"/>
  <link name="cap"/>
  <link name="tip"/>
  <joint name="turn" type="revolute">
    <parent link="bottle"/><child link="l1"/>
    <origin xyz="0.01 0.02 0.03" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="1" velocity="1"/>
  </joint>
  <joint name="advance" type="prismatic">
    <parent link="l1"/><child link="cap"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.2" effort="1" velocity="1"/>
  </joint>
  <joint name="to_tip" type="fixed">
    <parent link="cap"/><child link="tip"/>
    <origin xyz="0.05 0 0" rpy="0 0.5 0"/>
  </joint>
</robot>
"""


def test_from_urdf_equals_from_joints(tmp_path) -> None:
    path = tmp_path / 'cap.urdf'
    path.write_text(URDF)
    from_urdf = VirtualMechanism.from_urdf(str(path))
    from_joints = VirtualMechanism.from_joints(
        [MechanismJoint('turn', 'revolute', Z, offset=pose((0.01, 0.02, 0.03), (0.1, -0.2, 0.3)), lower=-10, upper=10),
         MechanismJoint('advance', 'prismatic', Z, offset=pose((0, 0, 0.1)), lower=-0.2, upper=0.2)],
        tip_offset=pose((0.05, 0, 0), (0, 0.5, 0)))
    assert from_urdf.n0 == 2 and from_urdf.joint_names == ['turn', 'advance']
    np.testing.assert_allclose(from_urdf.q_lower, [-10, -0.2])
    np.testing.assert_allclose(from_urdf.q_upper, [10, 0.2])
    rng = np.random.default_rng(8)
    for _ in range(10):
        q0 = rng.uniform(-0.2, 0.2, 2)
        np.testing.assert_allclose(from_urdf.fk(q0), from_joints.fk(q0), atol=1e-12)
        np.testing.assert_allclose(from_urdf.jacobian(q0), from_joints.jacobian(q0), atol=1e-12)
        assert np.abs(from_urdf.jacobian(q0) - fd_pose_jacobian(from_urdf.fk, q0)).max() <= 1e-6


def test_from_urdf_with_position_task_and_another_tip(tmp_path) -> None:
    path = tmp_path / 'cap.urdf'
    path.write_text(URDF)
    mechanism = VirtualMechanism.from_urdf(str(path), tip_frame='cap', task='position')
    assert mechanism.task == 'position' and mechanism.task_dim == 3
    np.testing.assert_allclose(mechanism.fk([0.0, 0.0])[:3, 3], pose((0.01, 0.02, 0.03), (0.1, -0.2, 0.3))[:3, :3]
                               @ [0, 0, 0.1] + [0.01, 0.02, 0.03], atol=1e-12)


@pytest.mark.parametrize('text, match', [
    ('<robot name="x"><link name="a">\n', 'does not load'),
    ('this is not xml at all', 'does not load'),
])
def test_from_urdf_broken(tmp_path, text: str, match: str) -> None:
    path = tmp_path / 'broken.urdf'
    path.write_text(text)
    with pytest.raises(ConfigError, match=f'virtual mechanism URDF .*broken.urdf: {match}'):
        VirtualMechanism.from_urdf(str(path))


def test_from_urdf_missing_file(tmp_path) -> None:
    with pytest.raises(ConfigError, match='nope.urdf: no such file'):
        VirtualMechanism.from_urdf(str(tmp_path / 'nope.urdf'))


def test_from_urdf_without_moving_joints(tmp_path) -> None:
    path = tmp_path / 'rigid.urdf'
    path.write_text('<robot name="rigid"><link name="a"/><link name="tip"/><joint name="j" type="fixed">'
                    '<parent link="a"/><child link="tip"/></joint></robot>')
    with pytest.raises(ConfigError, match="'rigid': it needs at least one joint, got none"):
        VirtualMechanism.from_urdf(str(path))


def test_from_urdf_with_a_continuous_joint(tmp_path) -> None:
    path = tmp_path / 'wheel.urdf'
    path.write_text('<robot name="wheel"><link name="a"/><link name="tip"/><joint name="j" type="continuous">'
                    '<parent link="a"/><child link="tip"/><axis xyz="0 0 1"/></joint></robot>')
    with pytest.raises(ConfigError, match='only 1-DOF joints .* got nq=2 != nv=1'):
        VirtualMechanism.from_urdf(str(path))


def test_from_urdf_without_the_tip_frame(tmp_path) -> None:
    path = tmp_path / 'cap.urdf'
    path.write_text(URDF)
    with pytest.raises(ConfigError, match=r"no frame 'flange' \(frames: .*'tip'"):
        VirtualMechanism.from_urdf(str(path), tip_frame='flange')


# --- bad definitions -------------------------------------------------------------------------

def test_no_joints() -> None:
    with pytest.raises(ConfigError, match='virtual mechanism: it needs at least one joint, got none'):
        VirtualMechanism.from_joints([])


@pytest.mark.parametrize('axis', [np.zeros(3), np.array([1.0, 0.0]), np.array([np.nan, 0.0, 1.0]), 'z'])
def test_bad_axis(axis) -> None:
    with pytest.raises(ConfigError, match="mechanism joint 'j': axis must be a non-zero 3-vector, got"):
        MechanismJoint('j', 'prismatic', axis)


def test_axis_is_normalised() -> None:
    np.testing.assert_allclose(MechanismJoint('j', 'revolute', np.array([0.0, 3.0, 4.0])).axis, [0.0, 0.6, 0.8])


@pytest.mark.parametrize('pitch', [0.0, math.nan, math.inf])
def test_helical_needs_finite_non_zero_pitch(pitch: float) -> None:
    with pytest.raises(ConfigError, match="mechanism joint 'h': a helical joint needs a finite non-zero pitch"):
        MechanismJoint('h', 'helical', Z, pitch=pitch)


def test_unknown_type() -> None:
    with pytest.raises(ConfigError, match=r"mechanism joint 'j': type must be one of \('prismatic', 'revolute', "
                                          r"'helical'\), got 'spherical'"):
        MechanismJoint('j', 'spherical', Z)


def test_duplicate_names() -> None:
    with pytest.raises(ConfigError, match=r"joint names must be unique, got \['a', 'b', 'a'\]"):
        VirtualMechanism.from_joints([MechanismJoint('a', 'prismatic', X), MechanismJoint('b', 'prismatic', Y),
                                      MechanismJoint('a', 'prismatic', Z)])


@pytest.mark.parametrize('lower, upper', [(0.1, 0.1), (0.2, -0.2), (math.nan, 1.0)])
def test_limits_must_be_ordered(lower: float, upper: float) -> None:
    with pytest.raises(ConfigError, match="mechanism joint 'j': lower limit .* must be below upper"):
        MechanismJoint('j', 'prismatic', X, lower=lower, upper=upper)


@pytest.mark.parametrize('offset', [np.full((4, 4), np.nan), np.eye(3), 2.0 * np.eye(4),
                                    np.diag([1.0, 1.0, -1.0, 1.0])])
def test_offset_must_be_a_rigid_transform(offset: np.ndarray) -> None:
    with pytest.raises(ConfigError, match="mechanism joint 'j': offset: expected a finite 4x4 rigid transform"):
        MechanismJoint('j', 'prismatic', X, offset=offset)


def test_tip_offset_must_be_a_rigid_transform() -> None:
    with pytest.raises(ConfigError, match='tip_offset: expected a finite 4x4 rigid transform'):
        VirtualMechanism.from_joints([MechanismJoint('j', 'prismatic', X)], tip_offset=np.zeros((4, 4)))


def test_unknown_task() -> None:
    with pytest.raises(ConfigError, match=r"task must be one of \('joints', 'position'\), got 'pose'"):
        VirtualMechanism.from_joints([MechanismJoint('j', 'prismatic', X)], task='pose')


# --- bad q0 ----------------------------------------------------------------------------------

@pytest.mark.parametrize('method', ['fk', 'jacobian', 'check_q', 'inverse_guess'])
def test_q0_of_wrong_length(method: str) -> None:
    mechanism = make_mechanism('xyz')
    with pytest.raises(ConfigurationError, match=r'^q0(_guess)?: expected 3 values, got 2$') as info:
        if method == 'inverse_guess':
            mechanism.inverse(np.eye(4), q0_guess=np.zeros(2))
        else:
            getattr(mechanism, method)(np.zeros(2))
    assert info.value.name == ('q0_guess' if method == 'inverse_guess' else 'q0')


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('method', ['fk', 'jacobian', 'check_q'])
def test_q0_not_finite(method: str, bad: float) -> None:
    q0 = np.zeros(3)
    q0[1] = bad
    with pytest.raises(ConfigurationError, match=r'^q0: non-finite value in \[0\.0, -?(nan|inf), 0\.0\]'):
        getattr(make_mechanism('xyz'), method)(q0)
