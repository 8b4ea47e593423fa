"""vm_control.method.limits: velocity bounds that taper to zero at the position limits, the null-space push out
of the margins, the violation count, infinite limits and bad margins."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vm_control.method.limits import JointLimits

HYPOTHESIS = settings(database=None, derandomize=True, deadline=None, max_examples=200)


def limits(lower=(-1.0,), upper=(1.0,), dq_max=(2.0,), margin=(0.1,)) -> JointLimits:
    return JointLimits(lower=np.array(lower, dtype=float), upper=np.array(upper, dtype=float),
                       dq_max=np.array(dq_max, dtype=float), margin=np.array(margin, dtype=float))


def random_limits(seed: int, n: int, infinite_fraction: float = 0.0) -> JointLimits:
    rng = np.random.default_rng(seed)
    lower = rng.uniform(-3.0, 0.0, n)
    upper = lower + rng.uniform(0.3, 4.0, n)
    dq_max = rng.uniform(0.1, 5.0, n)
    lower[rng.uniform(size=n) < infinite_fraction] = -np.inf
    upper[rng.uniform(size=n) < infinite_fraction] = np.inf
    dq_max[rng.uniform(size=n) < infinite_fraction] = np.inf
    return JointLimits(lower=lower, upper=upper, dq_max=dq_max, margin=rng.uniform(0.01, 0.2, n))


@HYPOTHESIS
@given(seed=st.integers(0, 2 ** 32 - 1), spread=st.floats(0.0, 10.0), infinite_fraction=st.floats(0.0, 0.5))
def test_bounds_always_bracket_zero_and_are_finite_or_inf_never_nan(seed: int, spread: float,
                                                                     infinite_fraction: float) -> None:
    lim = random_limits(seed, 12, infinite_fraction)
    q = np.random.default_rng(seed + 1).uniform(-spread, spread, 12)      # inside, in margins, beyond limits
    lo, hi = lim.velocity_bounds(q)
    assert not np.any(np.isnan(lo)) and not np.any(np.isnan(hi))
    assert np.all(lo <= 0.0) and np.all(hi >= 0.0)
    assert np.all(lo >= -lim.dq_max) and np.all(hi <= lim.dq_max)


def test_bounds_taper_linearly_inside_the_margin() -> None:
    lim = limits()
    for d in np.linspace(0.0, 0.1, 11):                       # distance to the upper limit
        lo, hi = lim.velocity_bounds(np.array([1.0 - d]))
        assert hi[0] == pytest.approx(2.0 * d / 0.1, abs=1e-12)
        assert lo[0] == -2.0                                  # away from the limit: full speed
        lo, hi = lim.velocity_bounds(np.array([-1.0 + d]))
        assert lo[0] == pytest.approx(-2.0 * d / 0.1, abs=1e-12)
        assert hi[0] == 2.0
    lo, hi = lim.velocity_bounds(np.array([1.0]))
    assert hi[0] == 0.0                                       # exactly at the limit: stop
    lo, hi = lim.velocity_bounds(np.array([0.5]))
    assert (lo[0], hi[0]) == (-2.0, 2.0)                      # outside the margins: full speed both ways


@pytest.mark.parametrize('q, expected', [(1.0, (-2.0, 0.0)), (1.3, (-2.0, 0.0)), (50.0, (-2.0, 0.0)),
                                         (-1.0, (0.0, 2.0)), (-1.01, (0.0, 2.0)), (-7.0, (0.0, 2.0))])
def test_beyond_a_limit_a_joint_can_only_move_back(q: float, expected: tuple[float, float]) -> None:
    lo, hi = limits().velocity_bounds(np.array([q]))
    assert (lo[0], hi[0]) == expected


@HYPOTHESIS
@given(seed=st.integers(0, 2 ** 32 - 1), dt=st.floats(1e-4, 0.1))
def test_an_euler_step_never_crosses_a_limit_when_margin_exceeds_dq_max_dt(seed: int, dt: float) -> None:
    rng = np.random.default_rng(seed)
    n = 10
    dq_max = rng.uniform(0.1, 5.0, n)
    lower = rng.uniform(-3.0, 0.0, n)
    upper = lower + rng.uniform(0.5, 4.0, n)
    lim = JointLimits(lower=lower, upper=upper, dq_max=dq_max, margin=dq_max * dt * rng.uniform(1.0, 3.0, n))
    q = rng.uniform(lower, upper)
    lo, hi = lim.velocity_bounds(q)
    assert np.all(q + hi * dt <= upper + 1e-12)
    assert np.all(q + lo * dt >= lower - 1e-12)


def test_infinite_limits_give_full_speed_everywhere() -> None:
    lim = limits(lower=[-np.inf, -np.inf, -1.0], upper=[np.inf, 1.0, np.inf], dq_max=[3.0, 3.0, 3.0],
                 margin=[0.1, 0.1, 0.1])
    for q in ([0.0, 0.0, 0.0], [1e9, -1e9, 1e9], [-1e9, 0.95, -0.95]):
        lo, hi = lim.velocity_bounds(np.array(q))
        assert lo[0] == -3.0 and hi[0] == 3.0
        assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
    lo, hi = lim.velocity_bounds(np.array([0.0, 0.95, -0.95]))
    assert (lo[1], hi[1]) == (-3.0, pytest.approx(1.5))       # the finite side still tapers
    assert (lo[2], hi[2]) == (pytest.approx(-1.5), 3.0)
    np.testing.assert_array_equal(lim.avoidance(np.array([1e9, 0.0, 0.0]), 5.0), 0.0)
    assert lim.violations(np.array([1e12, 0.0, 0.0]), np.zeros(3)) == 0


def test_infinite_velocity_limit_with_finite_position_limits_stops_at_the_limit() -> None:
    """The virtual joints: no velocity limit, but a finite position limit still closes the bound (no NaN)."""
    lim = limits(lower=[-0.5], upper=[0.5], dq_max=[np.inf], margin=[0.01])
    for q, closed_side in ((0.5, 'hi'), (0.6, 'hi'), (-0.5, 'lo'), (-0.6, 'lo')):
        lo, hi = lim.velocity_bounds(np.array([q]))
        assert not np.isnan(lo[0]) and not np.isnan(hi[0])
        assert (hi[0] if closed_side == 'hi' else lo[0]) == 0.0
        assert abs(lo[0] if closed_side == 'hi' else hi[0]) >= 1e6    # the way back: practically unbounded
    lo, hi = lim.velocity_bounds(np.array([0.0]))
    assert lo[0] <= -1e6 and hi[0] >= 1e6
    lo, hi = lim.velocity_bounds(np.array([0.499]))
    assert 0.0 < hi[0] < np.inf


def test_avoidance_is_zero_outside_the_margins_and_pushes_inwards_inside() -> None:
    lim = limits(lower=[-1.0] * 6, upper=[1.0] * 6, dq_max=[2.0] * 6, margin=[0.1] * 6)
    q = np.array([0.0, 0.85, 0.95, 1.2, -0.95, -1.5])
    push = lim.avoidance(q, gain=5.0)
    np.testing.assert_allclose(push, [0.0, 0.0, -5.0 * 0.05, -5.0 * 0.3, 5.0 * 0.05, 5.0 * 0.6], atol=1e-12)
    np.testing.assert_array_equal(lim.avoidance(q, gain=0.0), 0.0)


def test_avoidance_of_a_range_narrower_than_two_margins_pulls_to_its_middle() -> None:
    lim = limits(lower=[0.0], upper=[0.1], dq_max=[1.0], margin=[0.08])
    np.testing.assert_allclose(lim.avoidance(np.array([0.02]), gain=2.0), [2.0 * 0.03], atol=1e-15)
    np.testing.assert_allclose(lim.avoidance(np.array([0.09]), gain=2.0), [-2.0 * 0.04], atol=1e-15)
    np.testing.assert_allclose(lim.avoidance(np.array([0.05]), gain=2.0), [0.0], atol=1e-15)


def test_violations_counts_each_offending_joint_once() -> None:
    lim = limits(lower=[-1.0] * 5, upper=[1.0] * 5, dq_max=[2.0] * 5, margin=[0.1] * 5)
    q = np.array([0.0, 1.0 + 1e-6, 0.0, -2.0, 1.0])          # joint 1 and 3 beyond a limit; 4 exactly at it
    dq = np.array([0.0, 0.0, -2.1, 3.0, 2.0])                 # joint 2 and 3 too fast; 4 exactly at dq_max
    assert lim.violations(q, dq) == 3
    assert lim.violations(np.zeros(5), np.zeros(5)) == 0
    assert lim.violations(np.full(5, 1.0 + 1e-10), np.zeros(5)) == 0   # within tol
    assert lim.violations(np.full(5, 1.0 + 1e-10), np.zeros(5), tol=0.0) == 5


@pytest.mark.parametrize('margin', [0.0, -0.1, np.inf, np.nan])
def test_margin_must_be_positive_and_finite(margin: float) -> None:
    with pytest.raises(ValueError, match='limit margins must be finite and > 0'):
        limits(margin=[margin])


@HYPOTHESIS
@given(seed=st.integers(0, 2 ** 32 - 1), infinite_fraction=st.floats(0.0, 0.5))
def test_bounds_and_avoidance_equal_the_separate_calls_bit_for_bit(seed: int, infinite_fraction: float) -> None:
    """The clear-of-margins shortcut changes nothing, also right at a margin's edge and in narrow ranges."""
    lim = random_limits(seed, 12, infinite_fraction)
    rng = np.random.default_rng(seed + 2)
    finite_lower = np.where(np.isfinite(lim.lower), lim.lower, -5.0)
    finite_upper = np.where(np.isfinite(lim.upper), lim.upper, 5.0)
    edges = np.concatenate([finite_lower + lim.margin, finite_upper - lim.margin])
    for q in [rng.uniform(finite_lower, finite_upper), 0.5 * (finite_lower + finite_upper),
              rng.choice(edges, 12) * (1.0 + rng.uniform(-1e-12, 1e-12, 12))]:
        lo, hi, push = lim.bounds_and_avoidance(q, 5.0)
        lo_ref, hi_ref = lim.velocity_bounds(q)
        np.testing.assert_array_equal(lo, lo_ref)
        np.testing.assert_array_equal(hi, hi_ref)
        np.testing.assert_array_equal(0.0 if push is None else push, lim.avoidance(q, 5.0))


def test_bounds_and_avoidance_shortcut_only_when_clear_of_every_margin() -> None:
    lim = limits(lower=[-1.0, -np.inf, -1.0], upper=[1.0, np.inf, 1.0], dq_max=[2.0, 3.0, np.inf],
                 margin=[0.1, 0.1, 0.1])
    lo, hi, push = lim.bounds_and_avoidance(np.array([0.0, 0.0, 0.0]), 5.0)
    assert push is not None                   # joint 3: no speed limit but a position limit, a finite taper
    lim = limits(lower=[-1.0, -np.inf], upper=[1.0, np.inf], dq_max=[2.0, np.inf], margin=[0.1, 0.1])
    lo, hi, push = lim.bounds_and_avoidance(np.array([0.0, 1e9]), 5.0)
    assert push is None and lo.tolist() == [-2.0, -np.inf] and hi.tolist() == [2.0, np.inf]
    assert not hi.flags.writeable                         # the shared constant bounds cannot be changed
    assert lim.bounds_and_avoidance(np.array([0.95, 0.0]), 5.0)[2] is not None    # inside a margin
    assert lim.bounds_and_avoidance(np.array([np.nan, 0.0]), 5.0)[2] is not None
