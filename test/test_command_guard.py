"""CommandGuard: velocity integration, position/velocity clamps, watchdog, no jumps (pure numpy, no sockets)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vm_fri_mock.bridge import BridgeConfigError, BridgeError, CommandGuard, CommandRejectedError, check_velocity
from vm_fri_mock.bridge.command_guard import (IMPOSSIBLE_BEYOND_RAD, MAX_COMMAND_TIMEOUT_S, check_within_robot,
                                              robot_limits)
from vm_fri_mock.errors import FriError

N = 7
Q_MIN, Q_MAX = -np.full(N, 2.0), np.full(N, 2.0)
DQ_MAX = np.array([1.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0])
DT = 0.002


def guard(timeout_s: float = 0.05) -> CommandGuard:
    g = CommandGuard(Q_MIN, Q_MAX, DQ_MAX, timeout_s)
    g.sync(np.zeros(N))
    return g


def test_constant_velocity_integrates_with_the_given_step():
    g, dq = guard(), np.linspace(-0.5, 0.5, N)
    for _ in range(100):
        q = g.step(dq, 0.0, DT)
    np.testing.assert_allclose(q, 100 * DT * dq, atol=1e-12)
    assert not g.holding and g.watchdog_cycles == 0


def test_velocity_clamped_to_dq_max():
    g = guard()
    q = g.step(np.full(N, 100.0), 0.0, DT)
    np.testing.assert_allclose(q, DQ_MAX * DT)
    q = g.step(np.full(N, -100.0), 0.0, DT)
    np.testing.assert_allclose(q, np.zeros(N), atol=1e-15)
    assert g.velocity_clamped_cycles == 2


def test_position_stops_exactly_at_the_limit():
    g = guard()
    g.sync(Q_MAX - 0.001)
    for _ in range(10):
        q = g.step(np.full(N, 1.0), 0.0, DT)
        assert (q <= Q_MAX).all()
    np.testing.assert_array_equal(q, Q_MAX)
    assert g.position_clamped_cycles > 0
    q = g.step(np.full(N, -1.0), 0.0, DT)   # away from the limit is free
    np.testing.assert_allclose(q, Q_MAX - DT)


def test_outside_the_limits_no_jump_back_only_inwards():
    """Just outside (where an arm can be: the margin band, a tracking error), back inwards at dq_max."""
    g = guard()
    outside = Q_MAX + 0.5 * IMPOSSIBLE_BEYOND_RAD
    g.sync(outside)
    np.testing.assert_array_equal(g.step(np.full(N, 1.0), 0.0, DT), outside)   # further out: refused
    q = g.step(np.full(N, -100.0), 0.0, DT)                                     # inwards: at dq_max
    np.testing.assert_allclose(q, outside - DQ_MAX * DT)


@pytest.mark.parametrize('age_s', [0.051, 1.0, np.inf, np.nan])
def test_watchdog_stale_command_holds(age_s):
    g = guard(0.05)
    q1 = g.step(np.ones(N), 0.0, DT)
    q2 = g.step(np.ones(N), age_s, DT)
    np.testing.assert_array_equal(q1, q2)
    assert g.holding and g.watchdog_cycles == 1 and g.watchdog_trips == 1


def test_no_command_holds_and_zero_step_holds():
    g = guard()
    np.testing.assert_array_equal(g.step(None, 0.0, DT), np.zeros(N))
    np.testing.assert_array_equal(g.step(np.ones(N), 0.0, 0.0), np.zeros(N))
    assert g.watchdog_trips == 0   # never moved, so never tripped


def test_sync_sets_the_integrator_state():
    g = guard()
    g.step(np.ones(N), 0.0, DT)
    q_mirror = np.linspace(-1.0, 1.0, N)
    g.sync(q_mirror)
    np.testing.assert_allclose(g.step(np.zeros(N), 0.0, DT), q_mirror)


def test_step_before_sync_raises():
    with pytest.raises(BridgeError, match='sync'):
        CommandGuard(Q_MIN, Q_MAX, DQ_MAX).step(np.zeros(N), 0.0, DT)


@settings(max_examples=300, deadline=None)
@given(q0=st.lists(st.floats(-1.0, 1.0), min_size=N, max_size=N).map(
           lambda u: (0.5 * (Q_MIN + Q_MAX) + np.array(u) * (0.5 * (Q_MAX - Q_MIN) + IMPOSSIBLE_BEYOND_RAD)).tolist()),
       dqs=st.lists(st.lists(st.floats(-1e6, 1e6), min_size=N, max_size=N), min_size=1, max_size=20),
       dt=st.floats(1e-3, 0.1))
def test_never_a_jump_and_never_further_outside(q0, dqs, dt):
    g = guard(0.2)
    q = g.sync(np.array(q0))
    for dq in dqs:
        q_next = g.step(np.array(dq), 0.0, dt)
        assert (np.abs(q_next - q) <= DQ_MAX * dt * (1 + 1e-12)).all()
        # inside stays inside; outside never gets further out
        assert (q_next <= np.maximum(Q_MAX, q)).all() and (q_next >= np.minimum(Q_MIN, q)).all()
        q = q_next


@pytest.mark.parametrize('values, match', [
    ([0.0] * 6, 'shape'), ([0.0] * 8, 'shape'), ([[0.0] * 7], 'shape'), ('fast', 'shape|numbers'),
    ([0.0] * 6 + [float('nan')], 'non-finite'), ([float('inf')] + [0.0] * 6, 'non-finite'), (None, 'shape|numbers'),
])
def test_check_velocity_rejects_with_reason(values, match):
    with pytest.raises(CommandRejectedError, match=match) as info:
        check_velocity(values, N)
    assert isinstance(info.value, FriError) and info.value.value is values


def test_check_velocity_returns_a_fresh_copy():
    src = np.arange(7.0)
    out = check_velocity(src, N)
    src[0] = 99.0
    assert out[0] == 0.0


@pytest.mark.parametrize('kwargs, name', [
    (dict(q_min=Q_MAX, q_max=Q_MIN), 'limits.q_max'),
    (dict(dq_max=-DQ_MAX), 'limits.dq_max'),
    (dict(dq_max=[1.0] * 3), 'limits.dq_max'),
    (dict(q_max=[np.nan] * 7), 'limits.q_max'),
    (dict(command_timeout_s=0.0), 'command_timeout_s'),
    (dict(command_timeout_s=1e9), 'command_timeout_s'),     # a watchdog that never bites
    (dict(command_timeout_s=float('nan')), 'command_timeout_s'),
])
def test_bad_configuration_names_the_parameter(kwargs, name):
    args = dict(q_min=Q_MIN, q_max=Q_MAX, dq_max=DQ_MAX, command_timeout_s=0.05) | kwargs
    with pytest.raises(BridgeConfigError) as info:
        CommandGuard(**args)
    assert info.value.name == name


def test_a_watchdog_beyond_its_bound_names_value_and_bound():
    with pytest.raises(BridgeConfigError, match=r'command_timeout_s = 0\.5: .*<= 0\.2'):
        CommandGuard(Q_MIN, Q_MAX, DQ_MAX, 0.5)
    assert CommandGuard(Q_MIN, Q_MAX, DQ_MAX, MAX_COMMAND_TIMEOUT_S).command_timeout_s == 0.2


@pytest.mark.parametrize('which, name', [(0, 'limits.q_min'), (1, 'limits.q_max'), (2, 'limits.dq_max')])
def test_limits_beyond_the_urdf_are_refused(which, name):
    hardware = list(robot_limits('lwr4', 0.0, 1.0))
    check_within_robot(*hardware, 'lwr4')                                        # the URDF's own values ...
    check_within_robot(hardware[0] + 0.1, hardware[1] - 0.1, 0.5 * hardware[2])  # ... and narrower ones pass
    wider = [a.copy() for a in hardware]
    wider[which][3] += -0.01 if which == 0 else 0.01                             # one joint a little beyond
    with pytest.raises(BridgeConfigError) as info:
        check_within_robot(*wider)
    assert info.value.name == name and 'lwr4 hardware limits' in info.value.reason


def test_a_position_no_arm_can_be_at_is_clamped_even_on_a_held_cycle():
    """dt 0 (no measured cycle yet) holds, but never at a position beyond the limits + 0.1 rad."""
    g = guard()
    g.sync(Q_MAX + 10.0)
    np.testing.assert_array_equal(g.step(np.ones(N), 0.0, 0.0), Q_MAX)


def test_default_limits_are_the_lwr4_urdf_with_margin():
    q_min, q_max, dq_max = robot_limits('lwr4', np.deg2rad(2.0), 0.9)
    np.testing.assert_allclose(q_max, np.deg2rad([168, 118, 168, 118, 168, 118, 168]), atol=1e-9)
    np.testing.assert_allclose(q_min, -q_max)
    np.testing.assert_allclose(dq_max, 0.9 * np.deg2rad([112.5, 112.5, 112.5, 112.5, 180.0, 112.5, 112.5]))
    with pytest.raises(BridgeConfigError, match='limits.robot'):
        robot_limits('no_such_arm')
    with pytest.raises(BridgeConfigError, match='limits.velocity_scale'):
        robot_limits('lwr4', 0.0, 1.5)


@settings(max_examples=200, deadline=None)
@given(beyond=st.lists(st.floats(IMPOSSIBLE_BEYOND_RAD * 1.01, 1e30), min_size=N, max_size=N),
       side=st.lists(st.sampled_from([-1.0, 1.0]), min_size=N, max_size=N),
       dq=st.lists(st.floats(-1e6, 1e6), min_size=N, max_size=N))
def test_a_position_no_arm_can_be_at_is_commanded_within_the_limits_at_once(beyond, side, dq):
    """Synced to a mirror far beyond the limits (a faulty KRC): the first command is within them."""
    g = guard(0.2)
    side = np.array(side)
    g.sync(np.where(side > 0, Q_MAX, Q_MIN) + side * np.array(beyond))
    q = g.step(np.array(dq), 0.0, DT)
    assert (q >= Q_MIN).all() and (q <= Q_MAX).all()
    assert g.position_clamped_cycles >= 1
