"""vm_control.method.scenario: the shipped scenarios load and close their chains; the closure reference and its
velocity; every kind of bad file gives one ConfigError naming the file, the key path, expected and got; every
number is refused outside its physical bound (the message names file, key, bound and value)."""

from __future__ import annotations

import copy
import math
import pathlib
import re
import tempfile
from typing import Callable

import numpy as np
import pytest
import yaml
from conftest import CONFIG
from hypothesis import given, settings, strategies as st
from vm_description.base_motion import BaseCircle

from vm_control.errors import ConfigError
from vm_control.method.frames import inverse, planar_pose
from vm_control.method.scenario import load_scenario
from vm_control.method.trajectories import PhasedMotion, WoolWinding

SCENARIOS = CONFIG / 'scenarios'
SIM = SCENARIOS / 'sim_lwr_pa10_mobile.yaml'
SIM_DICT = yaml.safe_load(SIM.read_text())
BROKEN_URDF = '<robot name="broken"><link name="a">\n'


def variant(tmp_path: pathlib.Path, mutate: Callable[[dict], None], name: str = 'variant.yaml') -> pathlib.Path:
    """The sim scenario with ``mutate`` applied, written to tmp_path."""
    data = copy.deepcopy(SIM_DICT)
    mutate(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load_error(path: pathlib.Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert '\n' not in message.strip() or 'YAML' in message, message       # one line (YAML's own may wrap)
    return message


def fd_twist(fn, t: float, h: float = 1e-6) -> np.ndarray:
    T_plus, T_minus, R = fn(t + h)[0], fn(t - h)[0], fn(t)[0][:3, :3]
    W = (T_plus[:3, :3] - T_minus[:3, :3]) / (2 * h) @ R.T
    return np.concatenate([(T_plus[:3, 3] - T_minus[:3, 3]) / (2 * h), [W[2, 1], W[0, 2], W[1, 0]]])


# --- the shipped scenarios -------------------------------------------------------------------

def test_sim_scenario_loads_as_the_paper_describes() -> None:
    sc = load_scenario(str(SIM))
    assert sc.name == 'sim_lwr_pa10_mobile' and sc.path == SIM
    assert sc.arm1.model.name == 'lwr4' and sc.arm2.model.name == 'pa10'
    assert (sc.arm1.namespace, sc.arm2.namespace) == (SIM_DICT['arms']['arm1']['namespace'],
                                                      SIM_DICT['arms']['arm2']['namespace'])
    np.testing.assert_allclose(sc.arm1.T_world_base, planar_pose(0.0, 0.0, 0.0, z=0.6), atol=1e-15)
    assert sc.mobile_base is not None and isinstance(sc.mobile_base.motion, BaseCircle)
    np.testing.assert_allclose(sc.mobile_base.start, [1.5, 0.0, math.pi], atol=1e-12)
    assert sc.mobile_base.motion.radius == 0.10 and sc.mobile_base.motion.period_s == 20.0
    # arm 2 stands on the mount of the base at its start pose (0.6 m above the floor)
    np.testing.assert_allclose(sc.arm2.T_world_base, planar_pose(1.5, 0.0, math.pi, z=0.6), atol=1e-12)
    vr = sc.virtual_robot
    assert (vr.n1, vr.n0, vr.n2) == (7, 3, 7) and sc.virtual_robot.mechanism.task == 'joints'
    np.testing.assert_allclose(sc.q0_init, [0.0, 0.0, 0.3])
    assert isinstance(sc.trajectory, WoolWinding)
    assert (sc.trajectory.radius, sc.trajectory.period_s, sc.trajectory.z_amplitude) == (0.05, 4.0, 0.10)
    c = sc.controller
    assert (c.rate_hz, c.priority, c.limit_margin) == (500.0, 'extended', 0.1)
    assert (c.gains.task_kp, c.gains.closure_kp, c.gains.closure_ko) == (20.0, 20.0, 20.0)
    np.testing.assert_array_equal(c.weights, np.ones(17))
    limits = sc.joint_limits()
    assert limits.lower.shape == limits.upper.shape == limits.margin.shape == (17,)


@pytest.mark.parametrize('path', sorted(SCENARIOS.glob('*.yaml')), ids=lambda p: p.stem)
def test_every_shipped_scenario_loads_and_closes_its_chain(path: pathlib.Path) -> None:
    sc = load_scenario(path)
    q1, q2 = sc.initial_configuration()
    vr = sc.virtual_robot
    T_ref, V_ref = sc.closure_reference(0.0)
    np.testing.assert_allclose(vr.fk(vr.join(q1, sc.q0_init, q2)), T_ref, atol=1e-9)
    np.testing.assert_array_equal(V_ref, 0.0)                # everything starts at rest
    assert np.all(q2 >= vr.arm2.q_lower) and np.all(q2 <= vr.arm2.q_upper)
    assert sc.trajectory.dim == vr.mechanism.task_dim


def test_closure_reference_is_base_2_in_base_1_and_its_velocity_the_derivative() -> None:
    sc = load_scenario(SIM)
    base = sc.mobile_base
    for t in (0.0, 1.0, 2.0, 7.3, 15.0):
        T, V = sc.closure_reference(t)
        (x, y, theta), _ = base.motion.sample(t, base.start)
        np.testing.assert_allclose(T, inverse(sc.arm1.T_world_base) @ planar_pose(x, y, theta, z=0.6), atol=1e-12)
        if t > 0.0:
            np.testing.assert_allclose(V, fd_twist(sc.closure_reference, t), atol=1e-7)
    assert np.linalg.norm(sc.closure_reference(10.0)[1][:3]) == pytest.approx(2 * math.pi * 0.10 / 20.0)


def test_phased_scenario_fills_holds_with_zeros() -> None:
    sc = load_scenario(SCENARIOS / 'exp2_dual_lwr_hold.yaml')
    assert isinstance(sc.trajectory, PhasedMotion) and sc.mobile_base is None
    assert [p.name for p in sc.trajectory.phases] == ['approach', 'grasp', 'hold', 'release', 'rest']
    np.testing.assert_array_equal(sc.trajectory.phases[0].delta, np.zeros(3))
    np.testing.assert_allclose(sc.trajectory.phases[1].delta, [0.0, 0.0, -0.025])


def test_round_trip_of_the_sim_yaml_loads_the_same(tmp_path) -> None:
    path = variant(tmp_path, lambda d: None)
    a, b = load_scenario(SIM), load_scenario(path)
    q_r = np.linspace(-0.5, 0.5, 17)
    np.testing.assert_allclose(a.virtual_robot.fk(q_r), b.virtual_robot.fk(q_r), atol=1e-15)
    assert b.path == path


def test_mechanism_from_joints_with_offsets_and_helical(tmp_path) -> None:
    def mutate(d):
        d['mechanism'] = {'task': 'position', 'joints': [
            {'name': 'turn', 'type': 'revolute', 'axis': [0.0, 0.0, 1.0], 'xyz': [0.0, 0.0, 0.1]},
            {'name': 'screw', 'type': 'helical', 'axis': 'z', 'pitch': 0.005, 'rpy': [0.1, 0.0, 0.0]},
            {'name': 'slide', 'type': 'prismatic', 'axis': '-x', 'lower': -0.2, 'upper': 0.2}],
            'tip': {'xyz': [0.0, 0.0, 0.3]}, 'q_init': [0.0, 0.0, 0.0]}
    sc = load_scenario(variant(tmp_path, mutate))
    mech = sc.virtual_robot.mechanism
    assert mech.joint_names == ['turn', 'screw', 'slide'] and mech.task_dim == 3
    np.testing.assert_allclose(mech.q_lower[2], -0.2) and np.testing.assert_allclose(mech.q_upper[2], 0.2)
    np.testing.assert_allclose(mech.fk(np.zeros(3))[:3, 3], [0.0, -0.3 * math.sin(0.1), 0.1 + 0.3 * math.cos(0.1)],
                               atol=1e-12)


def test_mechanism_from_a_urdf_next_to_the_scenario(tmp_path) -> None:
    (tmp_path / 'slider.urdf').write_text(
        '<robot name="slider"><link name="base"/><link name="tip"/><joint name="s" type="prismatic">'
        '<parent link="base"/><child link="tip"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')

    def mutate(d):
        d['mechanism'] = {'urdf': 'slider.urdf', 'task': 'position', 'q_init': [0.3]}
    sc = load_scenario(variant(tmp_path, mutate))
    assert sc.virtual_robot.n0 == 1 and sc.virtual_robot.mechanism.joint_names == ['s']
    np.testing.assert_allclose(sc.q0_init, [0.3])


# --- bad input: the message names the file, the key path, expected vs got --------------------

def set_in(keys: tuple, value) -> Callable[[dict], None]:
    def mutate(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return mutate


BAD = {
    'unknown_top_level_key': (set_in(('typo',), 1),
                              r"top level: unknown key\(s\) \['typo'\] \(known here: .*arms.*controller.*\)"),
    'unknown_nested_key': (set_in(('controller', 'gains', 'typo'), 1.0),
                           r"controller.gains: unknown key\(s\) \['typo'\] "
                           r"\(known here: closure_ko, closure_kp, task_kp\)"),
    'unknown_key_in_a_list_item': (lambda d: d['mechanism']['joints'][1].update(axle='y'),
                                   r"mechanism.joints\[1\]: unknown key\(s\) \['axle'\]"),
    'rate_hz_a_string': (set_in(('controller', 'rate_hz'), 'fast'),
                         r"controller.rate_hz: expected a number, got str 'fast'"),
    'rate_hz_a_bool': (set_in(('controller', 'rate_hz'), True),
                       r'controller.rate_hz: expected a number, got bool True'),
    'rate_hz_nan': (set_in(('controller', 'rate_hz'), float('nan')),
                    r'controller.rate_hz: expected a finite number, got nan'),
    'rate_hz_out_of_range': (set_in(('controller', 'rate_hz'), 0.5),
                             r'controller.rate_hz: expected 1 to 10000 \[Hz\], got 0.5'),
    'q_init_a_string': (set_in(('arms', 'arm1', 'q_init'), 'zeros'),
                        r"arms.arm1.q_init: expected a list, got str 'zeros'"),
    'q_init_too_short': (set_in(('arms', 'arm1', 'q_init'), [0.0] * 6),
                         r'arms.arm1.q_init: expected 7 numbers, got 6'),
    'q_init_with_a_string': (set_in(('arms', 'arm2', 'q_init'), [0.0, 'a', 0, 0, 0, 0, 0]),
                             r"arms.arm2.q_init: expected a list of numbers, got \[0.0, 'a'"),
    'nan_in_a_vector': (set_in(('arms', 'arm2', 'q_init'), [0.0, 0.1, float('nan'), 0.2, 0.0, 0.0, 0.0]),
                        r'arms.arm2.q_init: expected finite numbers, got \[0.0, 0.1, nan'),
    'nan_in_the_mechanism_q_init': (set_in(('mechanism', 'q_init'), [0.0, float('nan'), 0.3]),
                                    r'mechanism.q_init: expected finite numbers, got \[0.0, nan, 0.3\]'),
    'mechanism_q_init_wrong_length': (set_in(('mechanism', 'q_init'), [0.0, 0.3]),
                                      r'mechanism.q_init: expected 3 numbers, got 2'),
    'missing_required_key': (lambda d: d['arms']['arm1'].pop('robot'),
                             r'arms.arm1.robot: missing \(expected a string\)'),
    'missing_section': (lambda d: d.pop('trajectory'), r'trajectory: missing \(expected a mapping\)'),
    'section_not_a_mapping': (set_in(('controller',), [1, 2]), r'controller: expected a mapping, got list'),
    'unknown_joint_type': (lambda d: d['mechanism']['joints'][0].update(type='ball'),
                           r"mechanism.joints\[0\].type: expected one of \('prismatic', 'revolute', 'helical'\), "
                           r"got 'ball'"),
    'unknown_axis_name': (lambda d: d['mechanism']['joints'][2].update(axis='w'),
                          r"mechanism.joints\[2\].axis: expected one of \[.*'x'.*\] or \[x, y, z\], got 'w'"),
    'unknown_trajectory_type': (set_in(('trajectory', 'type'), 'spiral'),
                                r"trajectory.type: expected 'wool_winding' or 'phased', got 'spiral'"),
    'unknown_priority': (set_in(('controller', 'priority'), 'lexicographic'),
                         r"controller.priority: expected one of \('extended', 'strict'\), got 'lexicographic'"),
    'non_positive_weight': (set_in(('controller', 'weights', 'arm2'), -1.0),
                            r'controller.weights.arm2: expected 0.001 to 1000 \[-\], got -1'),
    'limit_margin_below_a_step': (set_in(('controller', 'limit_margin'), 0.001),
                                  r'controller.limit_margin: must exceed dq_max \* dt .* got 0.001'),
    'base_on_a_mobile_arm': (set_in(('arms', 'arm2', 'base'), {'xyz': [0, 0, 0]}),
                             r'arms.arm2.base: an arm on a mobile_base is placed by the base; remove base'),
    'unknown_base_motion': (set_in(('arms', 'arm2', 'mobile_base', 'motion', 'type'), 'zigzag'),
                            r"arms.arm2.mobile_base.motion.type: expected 'circle' or 'still', got 'zigzag'"),
    'trajectory_dimension': (set_in(('trajectory',), {'type': 'phased', 'phases': [
        {'name': 'move', 'duration_s': 1.0, 'delta': [0.1, 0.0]}]}),
        r"trajectory: drives 2 task coordinates, the mechanism task 'joints' has 3"),
    'urdf_and_joints': (set_in(('mechanism', 'urdf'), 'x.urdf'), r'mechanism.urdf: give either joints or urdf'),
    # checked by the objects themselves, once without the file or under another key: named here now
    'unknown_base_heading': (set_in(('arms', 'arm2', 'mobile_base', 'motion', 'heading'), 'sideways'),
                             r"arms.arm2.mobile_base.motion.heading: expected one of \('fixed', 'tangent'\), "
                             r"got 'sideways'"),
    'zero_axis': (lambda d: d['mechanism']['joints'][0].update(axis=[0.0, 0.0, 0.0]),
                  r'mechanism.joints\[0\].axis: expected a non-zero direction, got \[0.0, 0.0, 0.0\]'),
    'helical_without_pitch': (lambda d: d['mechanism']['joints'][1].update(type='helical'),
                              r'mechanism.joints\[1\].pitch: a helical joint needs a non-zero pitch, '
                              r'-1 to 1 \[m/rad\]'),
    'limits_crossed': (lambda d: d['mechanism']['joints'][2].update(lower=0.2, upper=-0.2),
                       r'mechanism.joints\[2\].upper: expected above lower \(0.2\), got -0.2'),
    'phases_of_two_lengths': (set_in(('trajectory',), {'type': 'phased', 'phases': [
        {'name': 'a', 'duration_s': 1.0, 'delta': [0.0, 0.0, 0.1]}, {'name': 'b', 'duration_s': 1.0, 'delta': [0.1]}]}),
        r'trajectory.phases: give delta \(the same length\)'),
    'keys_of_mixed_types': (lambda d: d.update({1: 'x', 'typo': 2}), r"top level: unknown key\(s\) \[1, 'typo'\]"),
}


@pytest.mark.parametrize('case', list(BAD))
def test_bad_input_names_file_key_expected_and_got(tmp_path, case: str) -> None:
    mutate, pattern = BAD[case]
    path = variant(tmp_path, mutate)
    message = load_error(path)
    assert re.match(re.escape(f'{path}: ') + pattern, message), message


def test_missing_file(tmp_path) -> None:
    path = tmp_path / 'nope.yaml'
    assert load_error(path) == f'{path}: cannot read scenario: No such file or directory'


def test_a_directory_is_not_a_scenario(tmp_path) -> None:
    assert load_error(tmp_path).startswith(f'{tmp_path}: cannot read scenario: ')


@pytest.mark.parametrize('text, match', [
    ('name: x\narms: [unclosed\n', r'not valid YAML: (?s:.*)line 2'),
    ('name: x\n  bad: indentation\n', r'not valid YAML: (?s:.*)line 2, column 6'),
    ('- a\n- b\n', r'top level: expected a mapping, got list'),
    ('', r'top level: expected a mapping, got NoneType None'),
])
def test_invalid_yaml(tmp_path, text: str, match: str) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(f'{path}: ') + match):
        load_scenario(path)


def test_nan_written_as_yaml_dot_nan(tmp_path) -> None:
    path = tmp_path / 'nan.yaml'
    text = SIM.read_text().replace('q_init: [0.0, 0.0, 0.3]', 'q_init: [0.0, .nan, 0.3]')
    assert '.nan' in text
    path.write_text(text)
    assert re.match(re.escape(f'{path}: mechanism.q_init: expected finite numbers, got [0.0, nan, 0.3]'),
                    load_error(path))


# --- bad input whose message lacks the scenario's key path (see the report) ------------------

def test_mechanism_without_joints_is_refused(tmp_path) -> None:
    message = load_error(variant(tmp_path, set_in(('mechanism', 'joints'), [])))
    assert 'at least one joint, got none' in message


def test_mechanism_without_joints_names_file_and_key(tmp_path) -> None:
    path = variant(tmp_path, set_in(('mechanism', 'joints'), []))
    assert load_error(path).startswith(f'{path}: mechanism.joints: ')


def test_broken_mechanism_urdf_is_refused_naming_the_urdf(tmp_path) -> None:
    (tmp_path / 'broken.urdf').write_text(BROKEN_URDF)
    message = load_error(variant(tmp_path, set_in(('mechanism',), {'urdf': 'broken.urdf'})))
    assert f'{tmp_path / "broken.urdf"}: does not load' in message


def test_missing_mechanism_urdf_is_refused_naming_the_urdf(tmp_path) -> None:
    message = load_error(variant(tmp_path, set_in(('mechanism',), {'urdf': 'gone.urdf'})))
    assert f'{tmp_path / "gone.urdf"}: no such file' in message


def test_broken_mechanism_urdf_names_scenario_and_key(tmp_path) -> None:
    (tmp_path / 'broken.urdf').write_text(BROKEN_URDF)
    path = variant(tmp_path, set_in(('mechanism',), {'urdf': 'broken.urdf'}))
    assert load_error(path).startswith(f'{path}: mechanism.urdf: ')


def test_broken_arm_urdf_is_refused_naming_the_urdf(tmp_path) -> None:
    urdf = tmp_path / 'broken.urdf'
    urdf.write_text(BROKEN_URDF)
    message = load_error(variant(tmp_path, set_in(('arms', 'arm1', 'robot'), str(urdf))))
    assert f'{urdf}: not well-formed XML' in message


def test_unknown_arm_is_refused_listing_the_known_ones(tmp_path) -> None:
    message = load_error(variant(tmp_path, set_in(('arms', 'arm2', 'robot'), 'kr16')))
    assert "unknown arm 'kr16': known are ['lwr4', 'pa10', 'pa10_set_b']" in message


def test_broken_arm_urdf_names_scenario_and_key(tmp_path) -> None:
    urdf = tmp_path / 'broken.urdf'
    urdf.write_text(BROKEN_URDF)
    path = variant(tmp_path, set_in(('arms', 'arm1', 'robot'), str(urdf)))
    assert load_error(path).startswith(f'{path}: arms.arm1.robot: ')


def test_unreachable_grasp_is_refused_at_initial_configuration(tmp_path) -> None:
    path = variant(tmp_path, set_in(('arms', 'arm2', 'mobile_base', 'start'), [5.0, 0.0, math.pi]))
    sc = load_scenario(path)
    with pytest.raises(ConfigError, match='arm 2 cannot reach the grasp pose from arm2.q_init') as info:
        sc.initial_configuration()
    assert str(info.value).startswith(f'{path}: arms.arm2.q_init: '), str(info.value)


# --- physical bounds: every number of a scenario is refused outside its range ---------------

EXP2 = SCENARIOS / 'exp2_dual_lwr_hold.yaml'
EXP2_DICT = yaml.safe_load(EXP2.read_text())
ARM2_MOTION = ('arms', 'arm2', 'mobile_base', 'motion')
JOINT0 = ('mechanism', 'joints', 0)
PERTURBATION0 = ('perturbations', 0)

def dotted(keys: tuple) -> str:
    """('a', 'b', 0, 'c') -> 'a.b[0].c', as the messages write key paths."""
    return ''.join(f'[{k}]' if isinstance(k, int) else f'.{k}' for k in keys).lstrip('.')


# (scenario, key path, value written there, the key path the message names, the bound as it reads)
OUT_OF_BOUNDS = [
    (SIM, ARM2_MOTION + ('radius',), 1e300, None, '0 to 10 [m]'),
    (SIM, ARM2_MOTION + ('period_s',), 0.01, None, '0.1 to 3600 [s]'),
    (SIM, ARM2_MOTION + ('ramp_s',), 4000, None, '0 to 3600 [s]'),
    (SIM, ARM2_MOTION + ('center_direction',), 7.0, None, '-6.28319 to 6.28319 [rad]'),
    (SIM, ('arms', 'arm2', 'mobile_base', 'start'), [1.5, 11.0, 0.0], 'arms.arm2.mobile_base.start[1]',
     '-10 to 10 [m]'),
    (SIM, ('arms', 'arm2', 'mobile_base', 'start'), [1.5, 0.0, 10.0], 'arms.arm2.mobile_base.start[2]',
     '-6.28319 to 6.28319 [rad]'),
    (SIM, ('arms', 'arm1', 'base', 'xyz'), [0.0, 0.0, 1e300], 'arms.arm1.base.xyz[2]', '-10 to 10 [m]'),
    (SIM, ('arms', 'arm1', 'q_init'), [0.0, 1e6, 0, 0, 0, 0, 0], 'arms.arm1.q_init[1]', '-6.28319 to 6.28319 [rad]'),
    (SIM, ('grasp', 'T02', 'rpy'), [-100.0, 0.0, 0.0], 'grasp.T02.rpy[0]', '-6.28319 to 6.28319 [rad]'),
    (SIM, JOINT0 + ('axis',), [0.0, 0.0, 5000.0], 'mechanism.joints[0].axis[2]', '-1000 to 1000 [-]'),
    (SIM, JOINT0 + ('xyz',), [20.0, 0.0, 0.0], 'mechanism.joints[0].xyz[0]', '-10 to 10 [m]'),
    (SIM, JOINT0 + ('upper',), 50.0, None, '-10 to 10 [m]'),
    (SIM, JOINT0 + ('pitch',), 2.0, None, '-1 to 1 [m/rad]'),
    (SIM, ('mechanism', 'q_init'), [0.0, 0.0, 11.0], 'mechanism.q_init[2]', '-10 to 10 [m]'),
    (SIM, ('trajectory', 'radius'), -0.05, None, '0 to 10 [m]'),
    (SIM, ('trajectory', 'z_amplitude'), 11.0, None, '-10 to 10 [m]'),
    (SIM, ('trajectory', 'z_period_s'), 1e9, None, '0.1 to 3600 [s]'),
    (SIM, ('trajectory', 'ramp_s'), -1.0, None, '0 to 3600 [s]'),
    (SIM, ('controller', 'rate_hz'), 20000, None, '1 to 10000 [Hz]'),
    (SIM, ('controller', 'gains', 'closure_ko'), 5000.0, None, '0 to 1000 [1/s]'),
    (SIM, ('controller', 'damping', 'sigma_threshold'), -0.1, None, '0 to 1 [-]'),
    (SIM, ('controller', 'nullspace', 'limit_gain'), 1e4, None, '0 to 1000 [1/s]'),
    (SIM, ('controller', 'limit_margin'), 2.0, None, '0 to 0.5 [rad]'),
    (SIM, ('controller', 'weights', 'mechanism'), 1e6, None, '0.001 to 1000 [-]'),
    (SIM, ('controller', 'weights', 'arm1'), [1.0] * 6 + [1e-9], 'controller.weights.arm1[6]', '0.001 to 1000 [-]'),
    (EXP2, PERTURBATION0 + ('amplitude_rad_s',), 50.0, None, '-10 to 10 [rad/s]'),
    (EXP2, PERTURBATION0 + ('frequency_hz',), 1e5, None, '0 to 100 [Hz]'),
    (EXP2, PERTURBATION0 + ('start_s',), -1.0, None, '0 to 3600 [s]'),
    (EXP2, ('trajectory', 'phases', 1, 'duration_s'), 1e5, None, '0.001 to 3600 [s]'),
    (EXP2, ('trajectory', 'phases', 1, 'delta'), [0.0, 0.0, -20.0], 'trajectory.phases[1].delta[2]', '-10 to 10 [m]'),
]


def written(tmp_path: pathlib.Path, base: pathlib.Path, keys: tuple, value, name: str = 'bounds.yaml') -> pathlib.Path:
    data = copy.deepcopy(SIM_DICT if base == SIM else EXP2_DICT)
    set_in(keys, value)(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize('base, keys, value, named, bound', OUT_OF_BOUNDS,
                         ids=[named or dotted(keys) for _, keys, _, named, _ in OUT_OF_BOUNDS])
def test_a_number_outside_its_bound_is_refused_naming_file_key_bound_and_value(tmp_path, base, keys, value, named,
                                                                                 bound) -> None:
    path = written(tmp_path, base, keys, value)
    shown = value[int(named.rsplit('[', 1)[1].rstrip(']'))] if isinstance(value, list) else value
    assert load_error(path) == f'{path}: {named or dotted(keys)}: expected {bound}, got {float(shown):g}'


def test_the_shipped_scenarios_lie_inside_the_bounds() -> None:
    """Loading checks every bound; the values the tests above push out are the shipped ones inside."""
    for path in sorted(SCENARIOS.glob('*.yaml')):
        load_scenario(path)
    assert SIM_DICT['controller']['rate_hz'] == 500 and SIM_DICT['trajectory']['radius'] == 0.05


# key path -> (bound, how the loaded scenario holds the value)
BOUNDED = {
    ('trajectory', 'radius'): ((0.0, 10.0), lambda sc: sc.trajectory.radius),
    ARM2_MOTION + ('period_s',): ((0.1, 3600.0), lambda sc: sc.mobile_base.motion.period_s),
    ('controller', 'gains', 'task_kp'): ((0.0, 1000.0), lambda sc: sc.controller.gains.task_kp),
    ('controller', 'damping', 'damping_max'): ((0.0, 1.0), lambda sc: sc.controller.damping.damping_max),
    ('arms', 'arm1', 'base', 'xyz', 1): ((-10.0, 10.0), lambda sc: sc.arm1.T_world_base[1, 3]),
}
FINITE = {'allow_nan': False, 'allow_infinity': False}


@settings(max_examples=120, deadline=None, derandomize=True)
@given(st.data())
def test_random_finite_values_are_refused_outside_the_bound_and_taken_inside(data) -> None:
    keys = data.draw(st.sampled_from(sorted(BOUNDED, key=str)))
    (lower, upper), held = BOUNDED[keys]
    inside = data.draw(st.booleans())
    if inside:
        value = data.draw(st.floats(lower, upper, **FINITE))
    else:
        value = data.draw(st.floats(max_value=lower, exclude_max=True, **FINITE)
                          | st.floats(min_value=upper, exclude_min=True, **FINITE))
    with tempfile.TemporaryDirectory() as tmp:
        path = written(pathlib.Path(tmp), SIM, keys, value)
        if inside:
            assert held(load_scenario(path)) == value
        else:
            assert load_error(path) == f'{path}: {dotted(keys)}: expected {lower:g} to {upper:g} [{_unit(keys)}], ' \
                                       f'got {value:g}'


def _unit(keys: tuple) -> str:
    return {'radius': 'm', 'period_s': 's', 'task_kp': '1/s', 'damping_max': '-'}.get(keys[-1], 'm')


# --- hostile files: one ConfigError naming file and key, never a traceback -------------------

def test_a_400_digit_integer_is_refused_naming_file_key_and_the_64_bit_bound(tmp_path) -> None:
    path = tmp_path / 'digits.yaml'
    path.write_text(SIM.read_text().replace('rate_hz: 500', 'rate_hz: ' + '9' * 400))
    message = load_error(path)
    assert message.startswith(f'{path}: controller.rate_hz: integer ') and '(400 characters)' in message
    assert 'out of the 64-bit range (|n| < 2^63' in message and '9' * 100 not in message, message


def test_a_5000_deep_list_is_refused_naming_file_and_key(tmp_path) -> None:
    path = tmp_path / 'deep.yaml'
    path.write_text(SIM.read_text().replace('description: ', 'description: ' + '[' * 5000 + ']' * 5000 + ' #'))
    message = load_error(path)
    assert message.startswith(f'{path}: description[0][0]') and 'nested deeper than 64 levels' in message, message
    assert len(message) < 300, message


def test_an_overflowing_float_is_refused_naming_file_key_and_bound(tmp_path) -> None:
    path = tmp_path / 'overflow.yaml'
    path.write_text(SIM.read_text().replace('radius: 0.05\n', 'radius: 1e400\n'))
    assert load_error(path).startswith(f"{path}: trajectory.radius: '1e400' overflows a 64-bit float (|x| <= 1.8e308")
