"""JointStateCheck: states no robot can be in are refused; stale and future stamps are not fresh."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vm_control.method.state_check import ImplausibleStateError, JointStateCheck
from vm_description.robots import load_arm

LWR = load_arm('lwr4')


def make(**kw) -> JointStateCheck:
    return JointStateCheck(LWR.q_lower, LWR.q_upper, LWR.dq_max, **kw)


def random_q(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(LWR.q_lower, LWR.q_upper)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), joint=st.integers(0, 6), beyond=st.floats(0.051, 1e300), above=st.booleans())
def test_outside_the_limits_by_more_than_the_margin_is_refused(seed, joint, beyond, above):
    check = make(margin_rad=0.05)
    q = random_q(np.random.default_rng(seed))
    q[joint] = LWR.q_upper[joint] + beyond if above else LWR.q_lower[joint] - beyond
    with pytest.raises(ImplausibleStateError, match=f'joint {joint} at'):
        check.check(q, 0.0)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), joint=st.integers(0, 6), inside=st.floats(0.0, 0.049))
def test_at_the_limits_and_within_the_margin_is_taken(seed, joint, inside):
    check = make(margin_rad=0.05)
    q = random_q(np.random.default_rng(seed))
    q[joint] = LWR.q_upper[joint] + inside
    check.check(q, 0.0)
    q2 = q.copy()
    q2[joint] = LWR.q_lower[joint] - inside
    check.check(q2, 10.0)           # 10 s later: any motion inside the limits is reachable


def test_a_jump_faster_than_the_joint_can_move_is_refused_and_the_last_good_state_stays():
    rng = np.random.default_rng(3)
    check = make(speed_factor=1.5, slack_rad=1e-3)
    q = random_q(rng) * 0.5
    check.check(q, 0.0)
    dt = 0.002
    reach = LWR.dq_max * 1.5 * dt + 1e-3
    for joint in range(7):
        ok = q.copy()
        ok[joint] += 0.99 * reach[joint]
        jump = q.copy()
        jump[joint] += 1.01 * reach[joint]
        fresh = make(speed_factor=1.5, slack_rad=1e-3)
        fresh.check(q, 0.0)
        fresh.check(ok, dt)
        fresh = make(speed_factor=1.5, slack_rad=1e-3)
        fresh.check(q, 0.0)
        with pytest.raises(ImplausibleStateError, match=f'joint {joint} is .* rad from the newest good state'):
            fresh.check(jump, dt)
        fresh.check(q, 2 * dt)      # back where it was: taken, the refused one was not the reference


@pytest.mark.parametrize('age_s,problem', [(0.0, ''), (0.049, ''), (0.051, 'ago'), (10.0, 'ago'),
                                           (-0.009, ''), (-0.011, 'future'), (-3600.0, 'future')])
def test_stamps_older_than_the_loss_threshold_or_from_the_future_are_not_fresh(age_s, problem):
    check = make(max_age_s=0.05, future_s=0.01)
    said = check.stamp_problem(1000.0 - age_s, 1000.0)
    assert (problem in said) if problem else said == ''


@pytest.mark.parametrize('before_s', [0.001, 0.0])
def test_a_state_stamped_at_or_before_the_newest_good_one_is_held_to_the_same_reach(before_s):
    """A republished state with A1 + 0.3 rad, stamped 1 ms older than the newest real one (or the same
    stamp), is refused: older stamps are no way around the jump test."""
    rng = np.random.default_rng(7)
    check = make(speed_factor=1.5, slack_rad=1e-3)
    q = random_q(rng) * 0.5
    check.check(q, 10.0)
    forged = q.copy()
    forged[0] += 0.3
    with pytest.raises(ImplausibleStateError, match='joint 0 is 0.3 rad from the newest good state'):
        check.check(forged, 10.0 - before_s)
    near = q.copy()
    near[0] += 0.5 * (LWR.dq_max[0] * 1.5 * before_s + 1e-3)
    check.check(near, 10.0 - before_s)       # a real late sample, as close as the joint could be: taken
    check.check(q, 10.002)                   # and the newest good state is still the reference


def test_stamp_zero_is_never_fresh():
    check = make(max_age_s=0.05)
    assert 'unstamped' in check.stamp_problem(0.0, 0.0)
    assert 'unstamped' in check.stamp_problem(0.0, 1e9)
