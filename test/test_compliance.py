"""CompliancePolicy (experiment 1): drop at once above threshold, gradual monotone ramp back, nothing below."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vm_fri_mock.bridge import BridgeConfigError, CompliancePolicy

N, DT = 7, 0.002
NOMINAL, LOW, RAMP_S = 1000.0, 50.0, 1.0
THRESHOLD = np.array([20.0, 20.0, 15.0, 15.0, 10.0, 5.0, 5.0])


def policy(hold_s: float = 0.0, ramp_s: float = RAMP_S) -> CompliancePolicy:
    return CompliancePolicy(NOMINAL, LOW, THRESHOLD, ramp_s=ramp_s, hold_s=hold_s, n=N)


def push(joint: int = 5, factor: float = 1.5) -> np.ndarray:
    tau = np.zeros(N)
    tau[joint] = -factor * THRESHOLD[joint]
    return tau


def test_below_threshold_stays_nominal():
    p = policy()
    rng = np.random.default_rng(7)
    for _ in range(2000):
        k = p(rng.uniform(-0.99, 0.99, N) * THRESHOLD, DT)
        np.testing.assert_array_equal(k, np.full(N, NOMINAL))
    assert not p.compliant and p.drops == 0


def test_drop_is_immediate_on_any_joint():
    for joint in range(N):
        p = policy()
        p(np.zeros(N), DT)
        np.testing.assert_array_equal(p(push(joint), DT), np.full(N, LOW))
        assert p.compliant and p.drops == 1


def test_ramp_back_is_gradual_monotone_and_reaches_nominal_in_ramp_s():
    p = policy()
    p(push(), DT)
    ks = np.array([p(np.zeros(N), DT)[0] for _ in range(int(1.5 * RAMP_S / DT))])
    assert (np.diff(ks) >= 0.0).all()
    assert np.max(np.diff(ks)) <= (NOMINAL - LOW) / RAMP_S * DT * (1 + 1e-9)   # no step
    n_ramp = int(round(RAMP_S / DT))
    assert ks[n_ramp // 2] == pytest.approx(LOW + 0.5 * (NOMINAL - LOW), rel=0.01)
    assert ks[n_ramp - 2] < NOMINAL and ks[n_ramp + 1] == NOMINAL and ks.max() == NOMINAL


def test_hold_time_delays_the_ramp():
    p = policy(hold_s=0.1)
    p(push(), DT)
    ks = np.array([p(np.zeros(N), DT)[0] for _ in range(100)])   # 0.2 s
    assert (ks[:49] == LOW).all() and ks[-1] > LOW


def test_push_during_the_ramp_drops_again_at_once():
    p = policy()
    p(push(), DT)
    for _ in range(200):
        p(np.zeros(N), DT)
    assert p.stiffness[0] > LOW
    np.testing.assert_array_equal(p(push(2), DT), np.full(N, LOW))
    assert p.drops == 2


def test_nan_estimate_counts_as_a_push():
    tau = np.zeros(N)
    tau[3] = np.nan
    np.testing.assert_array_equal(policy()(tau, DT), np.full(N, LOW))


def test_zero_ramp_returns_straight_to_nominal_and_reset():
    p = policy(ramp_s=0.0)
    p(push(), DT)
    np.testing.assert_array_equal(p(np.zeros(N), DT), np.full(N, NOMINAL))
    p(push(), DT)
    p.reset()
    assert not p.compliant


def test_returned_arrays_are_copies():
    p = policy()
    k = p(np.zeros(N), DT)
    k[:] = 0.0
    assert p.stiffness[0] == NOMINAL


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-40.0, 40.0), min_size=N, max_size=N))
def test_always_between_low_and_nominal(tau):
    p = policy()
    for _ in range(3):
        k = p(np.array(tau), DT)
        assert ((k >= LOW) & (k <= NOMINAL)).all()


@pytest.mark.parametrize('kwargs, name', [
    (dict(low_stiffness=2000.0), 'compliance.low_stiffness'),
    (dict(low_stiffness=-1.0), 'compliance.low_stiffness'),
    (dict(torque_threshold=0.0), 'compliance.torque_threshold'),
    (dict(torque_threshold=[1.0, 2.0]), 'compliance.torque_threshold'),
    (dict(ramp_s=-1.0), 'compliance.ramp_s'),
    (dict(hold_s=np.inf), 'compliance.hold_s'),
    (dict(nominal_stiffness=[1.0] * 3), 'jnt_stiffness'),
])
def test_bad_configuration_names_the_parameter(kwargs, name):
    args = dict(nominal_stiffness=NOMINAL, low_stiffness=LOW, torque_threshold=THRESHOLD) | kwargs
    with pytest.raises(BridgeConfigError) as info:
        CompliancePolicy(**args)
    assert info.value.name == name
