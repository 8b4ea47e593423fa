"""vm_description.robots: URDFs against ROBOTS.md (flange at zero, standard DH, limits), Jacobians
against finite differences, and every failure mode of loading and of q."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIG

from vm_description.errors import ConfigError, ConfigurationError
from vm_description.robots import KNOWN_ARMS, ROBOTS_DIR, ArmModel, MobileBaseModel, load_arm, load_mobile_base

ARMS = list(KNOWN_ARMS)
HALF_PI = math.pi / 2

# Standard DH of ROBOTS.md: a = 0, theta_i = q_i; set B's d from its segment lengths.
DH = {
    'lwr4': dict(d=[0.3105, 0, 0.40, 0, 0.39, 0, 0.078],
                 alpha=[HALF_PI, -HALF_PI, -HALF_PI, HALF_PI, HALF_PI, -HALF_PI, 0]),
    'pa10': dict(d=[0.317, 0, 0.45, 0, 0.48, 0, 0.07],
                 alpha=[-HALF_PI, HALF_PI, -HALF_PI, HALF_PI, -HALF_PI, HALF_PI, 0]),
    'pa10_set_b': dict(d=[0.315, 0, 0.45, 0, 0.50, 0, 0.08],
                       alpha=[-HALF_PI, HALF_PI, -HALF_PI, HALF_PI, -HALF_PI, HALF_PI, 0]),
}
FLANGE_AT_ZERO = {'lwr4': 1.1785, 'pa10': 1.317, 'pa10_set_b': 0.315 + 0.45 + 0.50 + 0.08}

PA10_LIMITS = dict(
    q_deg=[177, 94, 174, 137, 255, 165, 255],
    dq=[1, 1, 2, 2, 2 * math.pi, 2 * math.pi, 2 * math.pi],
    tau=[200, 200, 80, 80, 15, 15, 10],
)
LIMITS = {
    'lwr4': dict(q_deg=[170, 120, 170, 120, 170, 120, 170],
                 dq=np.radians([112.5, 112.5, 112.5, 112.5, 180, 112.5, 112.5]),
                 tau=[176, 176, 100, 100, 100, 38, 38]),
    'pa10': PA10_LIMITS,
    'pa10_set_b': PA10_LIMITS,
}
JOINT_NAMES = {
    'lwr4': ['a1', 'a2', 'e1', 'a3', 'a4', 'a5', 'a6'],
    'pa10': ['s1', 's2', 's3', 'e1', 'e2', 'w1', 'w2'],
    'pa10_set_b': ['s1', 's2', 's3', 'e1', 'e2', 'w1', 'w2'],
}


@pytest.fixture(scope='module', params=ARMS)
def arm(request) -> ArmModel:
    return load_arm(request.param)


def dh_fk(q: np.ndarray, d: list[float], alpha: list[float]) -> np.ndarray:
    """Standard DH: T_i = Rz(theta_i) Tz(d_i) Tx(a_i = 0) Rx(alpha_i)."""
    T = np.eye(4)
    for theta, d_i, alpha_i in zip(q, d, alpha):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha_i), math.sin(alpha_i)
        T = T @ np.array([[ct, -st * ca, st * sa, 0.0],
                          [st, ct * ca, -ct * sa, 0.0],
                          [0.0, sa, ca, d_i],
                          [0.0, 0.0, 0.0, 1.0]])
    return T


def fd_jacobian(arm: ArmModel, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of fk: linear from the position, angular from vee(skew(dR R^T))."""
    J = np.zeros((6, arm.nq))
    R = arm.fk(q)[:3, :3]
    for i in range(arm.nq):
        step = np.zeros(arm.nq)
        step[i] = h
        T_plus, T_minus = arm.fk(q + step), arm.fk(q - step)
        J[:3, i] = (T_plus[:3, 3] - T_minus[:3, 3]) / (2 * h)
        W = (T_plus[:3, :3] - T_minus[:3, :3]) / (2 * h) @ R.T
        W = (W - W.T) / 2
        J[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


def special_configurations(arm: ArmModel) -> list[np.ndarray]:
    """Singular (q = 0 is fully stretched for both arms; elbow and wrist stretched) and at-limit configurations."""
    rng = np.random.default_rng(7)
    elbow_stretched = arm.random_q(rng)
    elbow_stretched[3] = 0.0
    wrist_stretched = arm.random_q(rng)
    wrist_stretched[5] = 0.0
    mixed = np.where(np.arange(arm.nq) % 2 == 0, arm.q_lower, arm.q_upper)
    return [np.zeros(arm.nq), elbow_stretched, wrist_stretched, arm.q_lower.copy(), arm.q_upper.copy(), mixed]


# --- kinematics against ROBOTS.md ------------------------------------------------------------

def test_flange_at_zero(arm: ArmModel) -> None:
    T_base_flange = arm.fk(np.zeros(arm.nq))
    np.testing.assert_allclose(T_base_flange[:3, 3], [0, 0, FLANGE_AT_ZERO[arm.name]], atol=1e-12)
    np.testing.assert_allclose(T_base_flange[:3, :3], np.eye(3), atol=1e-12)


def test_fk_matches_standard_dh(arm: ArmModel) -> None:
    rng = np.random.default_rng(2012)
    for _ in range(64):
        q = arm.random_q(rng)
        np.testing.assert_allclose(arm.fk(q), dh_fk(q, **DH[arm.name]), rtol=0, atol=1e-10)


def test_set_b_differs_from_set_a() -> None:
    q = np.full(7, 0.3)
    assert not np.allclose(load_arm('pa10').fk(q), load_arm('pa10_set_b').fk(q), atol=1e-3)


def test_jacobian_matches_finite_differences_random(arm: ArmModel) -> None:
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = arm.random_q(rng)
        J = arm.jacobian(q)
        assert np.abs(J - fd_jacobian(arm, q)).max() <= 1e-6 * np.abs(J).max()


def test_jacobian_matches_finite_differences_singular_and_at_limits(arm: ArmModel) -> None:
    for q in special_configurations(arm):
        J = arm.jacobian(q)
        assert np.abs(J - fd_jacobian(arm, q)).max() <= 1e-6 * np.abs(J).max(), q


def test_stretched_is_singular(arm: ArmModel) -> None:
    """q = 0 is singular for both arms (the FD check above covers a rank-deficient J)."""
    assert np.linalg.matrix_rank(arm.jacobian(np.zeros(arm.nq)), tol=1e-9) < 6


def test_fk_jacobian_equals_fk_and_jacobian_and_does_not_alias(arm: ArmModel) -> None:
    rng = np.random.default_rng(3)
    q1, q2 = arm.random_q(rng), arm.random_q(rng)
    T1, J1 = arm.fk_jacobian(q1)
    T2, J2 = arm.fk_jacobian(q2)
    np.testing.assert_allclose(T1, arm.fk(q1), atol=1e-14)
    np.testing.assert_allclose(J1, arm.jacobian(q1), atol=1e-14)
    np.testing.assert_allclose(T2, arm.fk(q2), atol=1e-14)
    np.testing.assert_allclose(J2, arm.jacobian(q2), atol=1e-14)
    assert T1.shape == (4, 4) and J1.shape == (6, arm.nq)


# --- limits, names ---------------------------------------------------------------------------

def test_limits_as_in_robots_md(arm: ArmModel) -> None:
    expected = LIMITS[arm.name]
    q_max = np.radians(expected['q_deg'])
    np.testing.assert_allclose(arm.q_upper, q_max, rtol=1e-12)
    np.testing.assert_allclose(arm.q_lower, -q_max, rtol=1e-12)
    np.testing.assert_allclose(arm.dq_max, expected['dq'], rtol=1e-12)
    np.testing.assert_allclose(arm.tau_max, expected['tau'], rtol=1e-12)


def test_limits_are_read_only(arm: ArmModel) -> None:
    with pytest.raises(ValueError):
        arm.q_lower[0] = 0.0


def test_joint_names_and_sizes(arm: ArmModel) -> None:
    assert arm.joint_names == JOINT_NAMES[arm.name]
    assert arm.nq == arm.model.nq == arm.model.nv == 7
    assert arm.flange_frame == 'flange'


def test_random_q_respects_margin(arm: ArmModel) -> None:
    rng = np.random.default_rng(5)
    samples = np.array([arm.random_q(rng, margin=0.1) for _ in range(200)])
    assert np.all(samples >= arm.q_lower + 0.1) and np.all(samples <= arm.q_upper - 0.1)


@pytest.mark.parametrize('margin', [-0.1, 10.0])
def test_random_q_rejects_bad_margin(margin: float) -> None:
    with pytest.raises(ConfigurationError, match='margin'):
        load_arm('lwr4').random_q(np.random.default_rng(0), margin=margin)


# --- loading ---------------------------------------------------------------------------------

def test_robots_dir_is_the_repo_config() -> None:
    assert ROBOTS_DIR == CONFIG / 'robots'
    assert all((ROBOTS_DIR / f).is_file() for f in KNOWN_ARMS.values())


def test_robots_dir_env_override(tmp_path) -> None:
    env = dict(os.environ, VM_CONFIG_DIR=str(tmp_path), PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run([sys.executable, '-c', 'import vm_description.robots as r; print(r.ROBOTS_DIR)'],
                         env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert out == str(tmp_path / 'robots')


def test_load_by_path_names_arm_after_file() -> None:
    arm = load_arm(str(CONFIG / 'robots' / 'pa10_7c.urdf'))
    assert arm.name == 'pa10_7c'
    np.testing.assert_allclose(arm.fk(np.zeros(7))[:3, 3], [0, 0, 1.317], atol=1e-12)


def test_unknown_key_lists_known() -> None:
    with pytest.raises(ConfigError, match=r"unknown arm 'kr16'.*lwr4.*pa10"):
        load_arm('kr16')


def test_vm_control_catches_the_description_errors_by_its_own_names() -> None:
    """vm_control's ``except ConfigError`` / ``except VmError`` sites catch what the moved models raise."""
    from vm_control import errors

    for caught in (errors.ConfigError, errors.VmError, ValueError):
        with pytest.raises(caught):
            load_arm('kr16')
    with pytest.raises(errors.ConfigurationError):
        load_arm('lwr4').check_q([0.0] * 6)


def test_missing_file(tmp_path) -> None:
    path = tmp_path / 'nope.urdf'
    with pytest.raises(ConfigError, match='nope.urdf: no such URDF file'):
        load_arm(str(path))


def test_broken_xml(tmp_path) -> None:
    path = tmp_path / 'broken.urdf'
    path.write_text('<robot name="x"><link name="a">\n')
    with pytest.raises(ConfigError, match=r'broken.urdf: not well-formed XML: .*line'):
        load_arm(str(path))


def test_xml_that_is_not_a_urdf(tmp_path) -> None:
    path = tmp_path / 'nolimits.urdf'
    path.write_text('<robot name="x"><link name="a"/><link name="b"/>'
                    '<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(ConfigError, match='nolimits.urdf: pinocchio cannot build a model'):
        load_arm(str(path))


def test_urdf_without_flange(tmp_path) -> None:
    path = tmp_path / 'noflange.urdf'
    path.write_text((ROBOTS_DIR / 'lwr4.urdf').read_text().replace('"flange"', '"tool0"'))
    with pytest.raises(ConfigError, match="noflange.urdf: no frame 'flange'"):
        load_arm(str(path))


# --- bad q -----------------------------------------------------------------------------------

@pytest.mark.parametrize('method', ['fk', 'jacobian', 'check_q'])
def test_q_of_wrong_length(method: str) -> None:
    arm = load_arm('lwr4')
    with pytest.raises(ConfigurationError, match=r'q: expected shape \(7,\) for lwr4, got \(6,\)'):
        getattr(arm, method)(np.zeros(6))


@pytest.mark.parametrize('bad', [math.nan, math.inf])
@pytest.mark.parametrize('method', ['fk', 'jacobian', 'check_q'])
def test_q_not_finite(method: str, bad: float) -> None:
    arm = load_arm('lwr4')
    q = np.zeros(7)
    q[2] = bad
    with pytest.raises(ConfigurationError, match=r'q: expected finite values, got .* at index \[2\]'):
        getattr(arm, method)(q)


def test_check_q_returns_float_copy_and_names_the_vector() -> None:
    arm = load_arm('lwr4')
    q_in = [0, 1, 2, 3, 4, 5, 6]
    q = arm.check_q(q_in)
    assert q.dtype == np.float64 and q.shape == (7,)
    q_arr = np.zeros(7)
    assert arm.check_q(q_arr) is not q_arr
    with pytest.raises(ConfigurationError, match='^q_rest: ') as info:
        arm.check_q(np.zeros((7, 1)), name='q_rest')
    assert info.value.name == 'q_rest'
    with pytest.raises(ConfigurationError, match='expected 7 numbers'):
        arm.check_q('abc')


# --- mobile base -----------------------------------------------------------------------------

@pytest.fixture(scope='module')
def base() -> MobileBaseModel:
    return load_mobile_base()


def test_mount_frame_is_0_60_above_the_base(base: MobileBaseModel) -> None:
    assert base.mount_frame == 'arm_mount'
    np.testing.assert_allclose(base.T_base_mount, pin.SE3(np.eye(3), np.array([0, 0, 0.60])).homogeneous)


def test_mount_pose_is_planar_pose_times_mount(base: MobileBaseModel) -> None:
    rng = np.random.default_rng(4000)
    for _ in range(50):
        x, y = rng.uniform(-5, 5, size=2)
        theta = rng.uniform(-4, 4)
        T_world_base = np.eye(4)
        T_world_base[:3, :3] = pin.rpy.rpyToMatrix(0, 0, theta)
        T_world_base[:2, 3] = x, y
        np.testing.assert_allclose(base.mount_pose(x, y, theta), T_world_base @ base.T_base_mount, atol=1e-12)


def test_planar_configuration_round_trip(base: MobileBaseModel) -> None:
    q = base.q_from_xytheta(1.0, -2.0, 3.0)
    np.testing.assert_allclose(q, [1.0, -2.0, math.cos(3.0), math.sin(3.0)])
    assert base.xytheta_from_q(q) == pytest.approx((1.0, -2.0, 3.0))
    assert base.model.nq == 4 and base.model.nv == 3


def test_random_configuration_works_on_the_base(base: MobileBaseModel) -> None:
    q = pin.randomConfiguration(base.model)
    assert np.all(np.abs(q[:2]) <= 10.0)
    assert math.hypot(q[2], q[3]) == pytest.approx(1.0)


def test_mount_pose_rejects_nan(base: MobileBaseModel) -> None:
    with pytest.raises(ConfigurationError, match=r'xytheta: expected finite values, got \(0.0, nan, 0.0\)'):
        base.mount_pose(0.0, math.nan, 0.0)


def test_unknown_base_and_arm_urdf_as_base() -> None:
    with pytest.raises(ConfigError, match=r"unknown mobile base 'nomad'.*xr4000"):
        load_mobile_base('nomad')
    with pytest.raises(ConfigError, match='expected exactly one planar joint'):
        load_mobile_base(str(ROBOTS_DIR / 'lwr4.urdf'))


def test_planar_joint_without_limits(tmp_path) -> None:
    path = tmp_path / 'nolimit.urdf'
    text = (ROBOTS_DIR / 'xr4000.urdf').read_text()
    path.write_text(text.replace('<limit lower="-10.0" upper="10.0" velocity="1.0" effort="1000"/>', ''))
    with pytest.raises(ConfigError, match='nolimit.urdf: the planar joint needs finite x, y limits'):
        load_mobile_base(str(path))
