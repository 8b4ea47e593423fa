"""vm_control.method.virtual_robot: T(q_r) = T1 T01 T0* T02 T2^-1 against the explicit product, J_r against
finite differences of T for every mechanism of test_mechanism, both robot pairs, default and random
grasps, at random, singular and at-limit configurations; the defaults and the q_r checks."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from conftest import CONFIG
from test_mechanism import MECHANISMS, fd_pose_jacobian, make_mechanism, random_q0
from vm_description.frames import pose
from vm_description.robots import ArmModel, load_arm

from vm_control.errors import ConfigurationError
from vm_control.method.scenario import load_scenario
from vm_control.method.virtual_robot import VirtualRobot

PAIRS = {'lwr_lwr': ('lwr4', 'lwr4'), 'lwr_pa10': ('lwr4', 'pa10')}
RX_PI = np.diag([1.0, -1.0, -1.0, 1.0])
N_RANDOM = 30


def random_grasps(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    T01 = pose(rng.uniform(-0.15, 0.15, 3), rng.uniform(-math.pi, math.pi, 3))
    T02 = pose(rng.uniform(-0.15, 0.15, 3), rng.uniform(-math.pi, math.pi, 3))
    return T01, T02


@pytest.fixture(scope='module')
def arms() -> dict[str, ArmModel]:
    return {'lwr4': load_arm('lwr4'), 'lwr4_b': load_arm('lwr4'), 'pa10': load_arm('pa10')}


def make_vr(arms: dict[str, ArmModel], pair: str, mechanism: str, grasp: str) -> VirtualRobot:
    key1, key2 = PAIRS[pair]
    arm2 = arms['lwr4_b'] if key2 == 'lwr4' else arms[key2]     # LWR + LWR: two separate models
    T01, T02 = (None, None) if grasp == 'default' else random_grasps(zlib.crc32(f'{pair}/{mechanism}'.encode()))
    return VirtualRobot(arms[key1], make_mechanism(mechanism), arm2, T01, T02)


def random_q_r(vr: VirtualRobot, rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([vr.arm1.random_q(rng), random_q0(vr.mechanism, rng), vr.arm2.random_q(rng)])


def special_q_r(vr: VirtualRobot) -> list[np.ndarray]:
    """Singular (both arms at q = 0: fully stretched; elbows stretched) and at the joint limits."""
    rng = np.random.default_rng(99)
    q0 = random_q0(vr.mechanism, rng)
    zeros1, zeros2 = np.zeros(vr.n1), np.zeros(vr.n2)
    elbow1, elbow2 = vr.arm1.random_q(rng), vr.arm2.random_q(rng)
    elbow1[3] = elbow2[3] = 0.0
    mixed1 = np.where(np.arange(vr.n1) % 2 == 0, vr.arm1.q_lower, vr.arm1.q_upper)
    mixed2 = np.where(np.arange(vr.n2) % 2 == 1, vr.arm2.q_lower, vr.arm2.q_upper)
    return [vr.join(zeros1, np.zeros(vr.n0), zeros2), vr.join(zeros1, q0, zeros2), vr.join(elbow1, q0, elbow2),
            vr.join(vr.arm1.q_lower, q0, vr.arm2.q_lower), vr.join(vr.arm1.q_upper, q0, vr.arm2.q_upper),
            vr.join(mixed1, q0, mixed2)]


def explicit_fk(vr: VirtualRobot, q_r: np.ndarray) -> np.ndarray:
    """T1 . T01 . T0* . T02 . T2^-1, each part by its own fk."""
    q1, q0, q2 = q_r[:vr.n1], q_r[vr.n1:vr.n1 + vr.n0], q_r[vr.n1 + vr.n0:]
    return vr.arm1.fk(q1) @ vr.T01 @ vr.mechanism.fk(q0) @ vr.T02 @ np.linalg.inv(vr.arm2.fk(q2))


def assert_jacobian_matches_fd(vr: VirtualRobot, q_r: np.ndarray) -> None:
    J = vr.jacobian(q_r)
    assert J.shape == (6, vr.n1 + vr.n0 + vr.n2)
    J_fd = fd_pose_jacobian(vr.fk, q_r)
    err = np.abs(J - J_fd).max()
    assert err <= 1e-6 * np.abs(J).max(), f'|J - J_fd| = {err:.3g} at q_r = {q_r.tolist()}'


CASES = [(pair, mechanism, grasp) for pair in PAIRS for mechanism in MECHANISMS for grasp in ('default', 'random')]
CASE_IDS = ['-'.join(c) for c in CASES]


@pytest.mark.parametrize('pair, mechanism, grasp', CASES, ids=CASE_IDS)
def test_fk_is_the_explicit_product(arms, pair: str, mechanism: str, grasp: str) -> None:
    vr = make_vr(arms, pair, mechanism, grasp)
    rng = np.random.default_rng(1)
    for q_r in [random_q_r(vr, rng) for _ in range(N_RANDOM)] + special_q_r(vr):
        T = vr.fk(q_r)
        assert T.shape == (4, 4)
        np.testing.assert_allclose(T, explicit_fk(vr, q_r), rtol=0, atol=1e-12)


@pytest.mark.parametrize('pair, mechanism, grasp', CASES, ids=CASE_IDS)
def test_jacobian_matches_finite_differences_random(arms, pair: str, mechanism: str, grasp: str) -> None:
    vr = make_vr(arms, pair, mechanism, grasp)
    rng = np.random.default_rng(22)
    for _ in range(N_RANDOM):
        assert_jacobian_matches_fd(vr, random_q_r(vr, rng))


@pytest.mark.parametrize('pair, mechanism, grasp', CASES, ids=CASE_IDS)
def test_jacobian_matches_finite_differences_singular_and_at_limits(arms, pair: str, mechanism: str,
                                                                     grasp: str) -> None:
    vr = make_vr(arms, pair, mechanism, grasp)
    for q_r in special_q_r(vr):
        assert_jacobian_matches_fd(vr, q_r)


def test_singular_configuration_is_singular(arms) -> None:
    """The special configurations above do include a rank-deficient arm part (both arms at q = 0)."""
    vr = make_vr(arms, 'lwr_lwr', 'xyz', 'default')
    J = vr.jacobian(special_q_r(vr)[0])
    assert np.linalg.matrix_rank(J[:, :vr.n1], tol=1e-9) < 6
    assert np.linalg.matrix_rank(J[:, vr.n1 + vr.n0:], tol=1e-9) < 6


def test_jacobian_columns_of_the_paper_mechanism(arms) -> None:
    """x0 = q0 moves the arm-2 flange along the arm-1 flange axes: base 2 moves by -R1 . e_k, no rotation."""
    vr = make_vr(arms, 'lwr_pa10', 'xyz', 'default')
    q_r = random_q_r(vr, np.random.default_rng(5))
    J0 = vr.jacobian(q_r)[:, vr.n1:vr.n1 + 3]
    R1 = vr.arm1.fk(q_r[:vr.n1])[:3, :3]
    np.testing.assert_allclose(J0[:3], R1, atol=1e-12)
    np.testing.assert_allclose(J0[3:], 0.0, atol=1e-12)


@pytest.mark.parametrize('mechanism', MECHANISMS)
def test_mechanism_pose_from_measured_arms_inverts_the_chain(arms, mechanism: str) -> None:
    """T0* = T01^-1 T1^-1 T T2 T02^-1: what the controller uses to find q0 from a measurement."""
    vr = make_vr(arms, 'lwr_pa10', mechanism, 'random')
    rng = np.random.default_rng(9)
    for _ in range(10):
        q_r = random_q_r(vr, rng)
        q1, q0, q2 = vr.split(q_r)
        np.testing.assert_allclose(vr.mechanism_pose_from(q1, q2, vr.fk(q_r)), vr.mechanism.fk(q0), atol=1e-12)


def test_does_not_alias_between_calls(arms) -> None:
    vr = make_vr(arms, 'lwr_pa10', 'skew', 'random')
    rng = np.random.default_rng(6)
    qa, qb = random_q_r(vr, rng), random_q_r(vr, rng)
    Ta, Ja = vr.fk(qa), vr.jacobian(qa)
    Ta_copy, Ja_copy = Ta.copy(), Ja.copy()
    vr.fk(qb), vr.jacobian(qb)
    np.testing.assert_array_equal(Ta, Ta_copy)
    np.testing.assert_array_equal(Ja, Ja_copy)


def test_kinematics_into_writes_the_jacobian_into_rows_of_a_larger_array(arms) -> None:
    vr = make_vr(arms, 'lwr_pa10', 'skew', 'random')
    q_r = random_q_r(vr, np.random.default_rng(7))
    J_e = np.full((9, vr.p), 7.0)
    T = vr.kinematics_into(q_r, J_e[3:])
    T_ref, J_ref = vr.kinematics(q_r)
    np.testing.assert_array_equal(T, T_ref)
    np.testing.assert_array_equal(J_e[3:], J_ref)
    np.testing.assert_array_equal(J_e[:3], 7.0)
    np.testing.assert_allclose(J_ref, vr.parts_kinematics(q_r).J_r, atol=1e-12)


# --- defaults and the scenario ---------------------------------------------------------------

def test_default_grasps_are_identity_and_rx_pi(arms) -> None:
    vr = VirtualRobot(arms['lwr4'], make_mechanism('xyz'), arms['pa10'])
    np.testing.assert_allclose(vr.T01, np.eye(4), atol=1e-15)
    np.testing.assert_allclose(vr.T02, RX_PI, atol=1e-15)
    assert (vr.n1, vr.n0, vr.n2) == (7, 3, 7)
    # at q0 = 0 the two flanges coincide, the second turned by Rx(pi): T = T1 Rx(pi) T2^-1
    q1, q2 = arms['lwr4'].random_q(np.random.default_rng(3)), arms['pa10'].random_q(np.random.default_rng(4))
    np.testing.assert_allclose(vr.fk(vr.join(q1, np.zeros(3), q2)),
                               arms['lwr4'].fk(q1) @ RX_PI @ np.linalg.inv(arms['pa10'].fk(q2)), atol=1e-12)


def test_sim_scenario_virtual_robot() -> None:
    vr = load_scenario(CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml').virtual_robot
    assert (vr.n1, vr.n0, vr.n2) == (7, 3, 7)
    assert vr.arm1.name == 'lwr4' and vr.arm2.name == 'pa10'
    assert vr.mechanism.joint_names == ['x', 'y', 'z']
    np.testing.assert_allclose(vr.T01, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(vr.T02, RX_PI, atol=1e-12)
    q_r = random_q_r(vr, np.random.default_rng(8))
    np.testing.assert_allclose(vr.fk(q_r), explicit_fk(vr, q_r), atol=1e-12)
    assert_jacobian_matches_fd(vr, q_r)


# --- bad q_r ---------------------------------------------------------------------------------

@pytest.mark.parametrize('method', ['fk', 'jacobian'])
@pytest.mark.parametrize('length', [16, 18, 0])
def test_q_r_of_wrong_length(arms, method: str, length: int) -> None:
    vr = make_vr(arms, 'lwr_pa10', 'xyz', 'default')
    with pytest.raises(ConfigurationError, match=rf'^q_r: expected 17 values \(n1=7, n0=3, n2=7\), got {length}$'):
        getattr(vr, method)(np.zeros(length))


@pytest.mark.parametrize('bad', [math.nan, math.inf])
@pytest.mark.parametrize('method', ['fk', 'jacobian'])
def test_q_r_not_finite(arms, method: str, bad: float) -> None:
    vr = make_vr(arms, 'lwr_pa10', 'cap', 'default')
    q_r = np.zeros(vr.n1 + vr.n0 + vr.n2)
    q_r[[2, 8]] = bad
    with pytest.raises(ConfigurationError, match=r'^q_r: non-finite value at index \[2, 8\]') as info:
        getattr(vr, method)(q_r)
    assert info.value.name == 'q_r'
