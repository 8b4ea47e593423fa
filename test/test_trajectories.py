"""vm_control.method.trajectories and vm_description.base_motion: velocities are the derivatives of the
positions, start at rest, are continuous at the ramp end and phase boundaries; the shapes (circle
radius, phase targets); bad parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vm_description.base_motion import BaseCircle, BaseStill
from vm_description.ramps import quintic, ramped_phase

from vm_control.errors import ConfigError
from vm_control.method.trajectories import Phase, PhasedMotion, WoolWinding

X_START = np.array([0.1, -0.2, 0.3])
BASE_START = np.array([1.5, 0.0, math.pi])
H = 1e-6


def wool(**kw) -> WoolWinding:
    params = dict(radius=0.05, period_s=4.0, z_amplitude=0.1, z_period_s=20.0, ramp_s=1.0)
    params.update(kw)
    return WoolWinding(**params)


def phased() -> PhasedMotion:
    return PhasedMotion((Phase('grasp', 0.5, np.zeros(3)), Phase('lift', 2.0, np.array([0.0, 0.0, 0.1])),
                         Phase('move', 1.5, np.array([0.2, -0.1, 0.0])), Phase('release', 1.0, np.zeros(3))))


TRAJECTORIES = {
    'wool': (wool(), X_START),
    'wool_clockwise_no_ramp': (wool(clockwise=True, ramp_s=0.0, radius=0.08), X_START),
    'phased': (phased(), X_START),
    'base_fixed': (BaseCircle(radius=0.1, period_s=20.0, heading='fixed', ramp_s=2.0), BASE_START),
    'base_tangent': (BaseCircle(radius=0.3, period_s=10.0, center_direction=0.3, heading='tangent', ramp_s=1.5),
                     BASE_START),
    'base_still': (BaseStill(), BASE_START),
}


@pytest.fixture(params=list(TRAJECTORIES))
def case(request):
    return TRAJECTORIES[request.param]


def fd_velocity(traj, start: np.ndarray, t: float) -> np.ndarray:
    return (traj.sample(t + H, start)[0] - traj.sample(t - H, start)[0]) / (2 * H)


def test_velocity_is_the_derivative_of_the_position(case) -> None:
    traj, start = case
    for t in np.r_[np.linspace(0.003, 12.0, 401), [0.5 + 1e-3, 1.0 - 1e-3, 2.5 + 1e-3, 4.0 - 1e-3]]:
        _, v = traj.sample(t, start)
        np.testing.assert_allclose(v, fd_velocity(traj, start, t), atol=1e-7, err_msg=f't = {t}')


def test_starts_at_rest_at_the_start(case) -> None:
    traj, start = case
    x, v = traj.sample(0.0, start)
    np.testing.assert_allclose(x, start, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(v, 0.0)
    x, v = traj.sample(-1.0, start)                          # before the start: still there, at rest
    np.testing.assert_allclose(x, start, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(v, 0.0)


def test_does_not_modify_the_start(case) -> None:
    traj, start = case
    kept = start.copy()
    traj.sample(3.0, start)
    np.testing.assert_array_equal(start, kept)


@pytest.mark.parametrize('name', ['wool', 'phased', 'base_fixed', 'base_tangent'])
def test_velocity_continuous_at_start_ramp_end_and_phase_boundaries(name: str) -> None:
    traj, start = TRAJECTORIES[name]
    if name == 'phased':
        boundaries = [0.0, 0.5, 2.5, 4.0, 5.0]
    else:
        boundaries = [0.0, traj.ramp_s]
    for t in boundaries:
        v_before = traj.sample(t - 1e-7, start)[1]
        v_after = traj.sample(t + 1e-7, start)[1]
        v_at = traj.sample(t, start)[1]
        np.testing.assert_allclose(v_before, v_at, atol=1e-5, err_msg=f't = {t}')
        np.testing.assert_allclose(v_after, v_at, atol=1e-5, err_msg=f't = {t}')


def test_ramp_speeds_up_smoothly_then_runs_at_full_speed() -> None:
    Phi, s = ramped_phase(0.5, 1.0)
    assert 0.0 < s < 1.0
    assert ramped_phase(1.0, 1.0) == (0.5, 1.0)
    assert ramped_phase(3.0, 1.0) == (2.5, 1.0)
    assert ramped_phase(3.0, 0.0) == (3.0, 1.0)
    assert quintic(0.0) == (0.0, 0.0) and quintic(1.0) == (1.0, 0.0) and quintic(0.5)[0] == pytest.approx(0.5)


def test_wool_winding_circle_has_its_radius_about_its_centre() -> None:
    traj = wool(radius=0.07)
    centre = X_START[:2] + np.array([-0.07, 0.0])
    for t in np.linspace(1.0, 30.0, 200):                    # after the ramp (and during it as well)
        x, v = traj.sample(t, X_START)
        assert np.linalg.norm(x[:2] - centre) == pytest.approx(0.07, abs=1e-12)
        # at full speed: tangential speed radius * 2 pi / period, tangent to the circle
        assert np.linalg.norm(v[:2]) == pytest.approx(0.07 * 2 * math.pi / 4.0, rel=1e-12)
        assert abs((x[:2] - centre) @ v[:2]) < 1e-12
    # one period after the ramp it is back where it was, and z follows its own period
    x_a, _ = traj.sample(5.0, X_START)
    x_b, _ = traj.sample(9.0, X_START)
    np.testing.assert_allclose(x_a[:2], x_b[:2], atol=1e-12)
    zs = [traj.sample(t, X_START)[0][2] for t in np.linspace(0.0, 40.0, 4001)]
    assert min(zs) == pytest.approx(X_START[2], abs=1e-9) and max(zs) == pytest.approx(X_START[2] + 0.1, abs=1e-6)


def test_wool_winding_direction() -> None:
    (x_ccw, v_ccw), (x_cw, v_cw) = wool().sample(2.0, X_START), wool(clockwise=True).sample(2.0, X_START)
    # mirrored in y about the start: same x, opposite y offset and y speed
    np.testing.assert_allclose(x_cw - X_START, (x_ccw - X_START) * [1, -1, 1], atol=1e-15)
    np.testing.assert_allclose(v_cw, v_ccw * [1, -1, 1], atol=1e-15)
    assert v_ccw[0] != 0.0
    assert wool().sample(0.5, X_START)[1][1] > 0.0           # counter-clockwise: sets off towards +y
    assert wool(clockwise=True).sample(0.5, X_START)[1][1] < 0.0


def test_phased_motion_reaches_the_sum_of_the_deltas_and_names_its_phases() -> None:
    traj = phased()
    assert traj.dim == 3 and traj.duration_s == pytest.approx(5.0)
    total = sum(ph.delta for ph in traj.phases)
    for t in (5.0, 6.0, 100.0):
        x, v = traj.sample(t, X_START)
        np.testing.assert_allclose(x, X_START + total, atol=1e-15)
        np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_allclose(traj.sample(2.5, X_START)[0], X_START + [0.0, 0.0, 0.1], atol=1e-15)
    np.testing.assert_allclose(traj.sample(0.4, X_START)[0], X_START, atol=1e-15)   # grasp: holds
    # half-way through 'move' (quintic: s = 1/2) and moving at 15/8 delta / duration
    x, v = traj.sample(3.25, X_START)
    np.testing.assert_allclose(x, X_START + [0.1, -0.05, 0.1], atol=1e-12)
    np.testing.assert_allclose(v, 15.0 / 8.0 * np.array([0.2, -0.1, 0.0]) / 1.5, atol=1e-12)
    expected = {-1.0: 'grasp', 0.0: 'grasp', 0.49: 'grasp', 0.5: 'lift', 2.49: 'lift', 2.5: 'move',
                3.99: 'move', 4.0: 'release', 4.99: 'release', 5.0: 'release', 60.0: 'release'}
    for t, name in expected.items():
        assert traj.phase_at(t) == name, t


def test_base_circle_passes_through_the_start_and_keeps_its_radius() -> None:
    for heading in ('fixed', 'tangent'):
        traj = BaseCircle(radius=0.25, period_s=10.0, center_direction=1.0, heading=heading, ramp_s=1.0)
        centre = BASE_START[:2] + 0.25 * np.array([math.cos(1.0), math.sin(1.0)])
        for t in np.linspace(0.0, 25.0, 101):
            pose, rate = traj.sample(t, BASE_START)
            assert np.linalg.norm(pose[:2] - centre) == pytest.approx(0.25, abs=1e-12)
            if heading == 'fixed':
                assert pose[2] == BASE_START[2] and rate[2] == 0.0
        # after the ramp, one period brings it back, and 'tangent' turns by a full turn with it
        p_a, _ = traj.sample(2.0, BASE_START)
        p_b, _ = traj.sample(12.0, BASE_START)
        np.testing.assert_allclose(p_b[:2], p_a[:2], atol=1e-12)
        if heading == 'tangent':
            assert p_b[2] - p_a[2] == pytest.approx(2 * math.pi)
            assert traj.sample(5.0, BASE_START)[1][2] == pytest.approx(2 * math.pi / 10.0)


def test_base_still_stays() -> None:
    for t in (0.0, 1.0, 1e6):
        pose, rate = BaseStill().sample(t, BASE_START)
        np.testing.assert_array_equal(pose, BASE_START)
        np.testing.assert_array_equal(rate, 0.0)


# --- bad parameters --------------------------------------------------------------------------

@pytest.mark.parametrize('kw, match', [
    (dict(period_s=0.0), r'wool_winding.period_s: must be > 0, got 0.0'),
    (dict(z_period_s=-1.0), r'wool_winding.z_period_s: must be > 0, got -1.0'),
    (dict(period_s=math.nan), r'wool_winding.period_s: must be > 0, got nan'),
    (dict(radius=-0.1), r'wool_winding: radius and ramp_s must be finite and >= 0, got -0.1, 1.0'),
    (dict(ramp_s=-1.0), r'wool_winding: radius and ramp_s must be finite and >= 0, got 0.05, -1.0'),
])
def test_wool_winding_bad_parameters(kw: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        wool(**kw)


@pytest.mark.parametrize('kw', [dict(radius=math.nan), dict(ramp_s=math.nan), dict(z_amplitude=math.nan),
                                dict(radius=math.inf), dict(z_amplitude=math.inf)])
def test_wool_winding_rejects_non_finite_parameters(kw: dict) -> None:
    with pytest.raises(ConfigError, match='wool_winding'):
        wool(**kw)


def test_phased_motion_bad_parameters() -> None:
    with pytest.raises(ConfigError, match='phased trajectory: needs at least one phase, got none'):
        PhasedMotion(())
    with pytest.raises(ConfigError, match="phased trajectory: phase 'b' duration_s must be > 0, got 0.0"):
        PhasedMotion((Phase('a', 1.0, np.zeros(3)), Phase('b', 0.0, np.zeros(3))))
    with pytest.raises(ConfigError, match="phase 'b' duration_s must be > 0, got nan"):
        PhasedMotion((Phase('a', 1.0, np.zeros(3)), Phase('b', math.nan, np.zeros(3))))
    with pytest.raises(ConfigError, match="phase 'b' delta has 2 values, the first phase has 3"):
        PhasedMotion((Phase('a', 1.0, np.zeros(3)), Phase('b', 1.0, np.zeros(2))))
    with pytest.raises(ConfigError, match="phase 'a' delta .* finite"):
        PhasedMotion((Phase('a', 1.0, np.array([0.0, np.nan, 0.0])),))


def test_phase_delta_given_as_a_list_works() -> None:
    traj = PhasedMotion((Phase('a', 1.0, [0.1, 0.2]),))
    np.testing.assert_allclose(traj.sample(2.0, np.zeros(2))[0], [0.1, 0.2])


@pytest.mark.parametrize('kw, match', [
    (dict(heading='sideways'), "heading must be 'fixed' or 'tangent', got 'sideways'"),
    (dict(period_s=0.0), 'needs period_s > 0 and radius >= 0, got 0.0, 0.1'),
    (dict(radius=-0.1), 'needs period_s > 0 and radius >= 0, got 30.0, -0.1'),
    (dict(radius=math.nan), 'base circle'),
    (dict(center_direction=math.inf), 'base circle'),
    (dict(ramp_s=-1.0), 'base circle'),
])
def test_base_circle_bad_parameters(kw: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        BaseCircle(**kw)
