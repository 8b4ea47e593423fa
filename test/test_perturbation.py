"""Velocity perturbations of a scenario: their window in trajectory time, their values, and the
scenario reader's refusals (every one names the file and the key)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from conftest import CONFIG
from vm_control.errors import ConfigError
from vm_control.method.perturbation import VelocityPerturbation
from vm_control.method.scenario import load_scenario

EXP2 = CONFIG / 'scenarios' / 'exp2_dual_lwr_hold.yaml'


def test_the_window_is_the_hold_phase_in_trajectory_time_and_the_value_a_sine_on_its_joints():
    sc = load_scenario(EXP2)
    p, = sc.perturbations
    hold_start, hold_end = sc.trajectory.phase_window('hold')
    assert (p.t_start, p.t_end) == (hold_start + 1.0, hold_start + 5.0)
    assert p.value(p.t_start - 1e-9) is None and p.value(p.t_end) is None
    v = p.value(p.t_start + 0.25)                      # a quarter period of 1 Hz: the peak
    np.testing.assert_allclose(v, [0.03] * 4 + [0.0] * 3)
    np.testing.assert_allclose(p.value(p.t_start + 0.5), 0.0, atol=1e-15)


def test_a_constant_perturbation_has_frequency_zero():
    p = VelocityPerturbation('arm1', (6,), np.array([-0.01]), 0.0, 'hold', 1.0, 2.0)
    np.testing.assert_array_equal(p.value(1.5), [0, 0, 0, 0, 0, 0, -0.01])


def _with(tmp_path, perturbations, trajectory=None):
    data = yaml.safe_load(EXP2.read_text())
    data['perturbations'] = perturbations
    if trajectory is not None:
        data['trajectory'] = trajectory
    path = tmp_path / 'exp2.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('entry, needle', [
    ({'arm': 'arm3', 'joints': [0], 'amplitude_rad_s': 0.1, 'phase': 'hold'}, "perturbations[0].arm"),
    ({'arm': 'arm2', 'joints': [7], 'amplitude_rad_s': 0.1, 'phase': 'hold'}, 'perturbations[0].joints'),
    ({'arm': 'arm2', 'joints': [1, 1], 'amplitude_rad_s': 0.1, 'phase': 'hold'}, 'perturbations[0].joints'),
    ({'arm': 'arm2', 'joints': [0, 1], 'amplitude_rad_s': [0.1], 'phase': 'hold'}, 'amplitude_rad_s'),
    ({'arm': 'arm2', 'joints': [0], 'amplitude_rad_s': math.inf, 'phase': 'hold'}, 'amplitude_rad_s'),
    ({'arm': 'arm2', 'joints': [0], 'amplitude_rad_s': 0.1, 'phase': 'hold', 'frequency_hz': -1.0}, 'frequency_hz'),
    ({'arm': 'arm2', 'joints': [0], 'amplitude_rad_s': 0.1, 'phase': 'squeeze'}, "no such phase"),
    ({'arm': 'arm2', 'joints': [0], 'amplitude_rad_s': 0.1, 'phase': 'hold', 'start_s': 5.0, 'duration_s': 2.0},
     'must lie inside'),
    ({'arm': 'arm2', 'joints': [0], 'amplitude_rad_s': 0.1, 'phase': 'hold', 'speed': 1.0}, "unknown key(s) ['speed']"),
])
def test_bad_entries_are_refused_naming_the_key(tmp_path, entry, needle):
    with pytest.raises(ConfigError, match=None) as err:
        load_scenario(_with(tmp_path, [entry]))
    assert needle in str(err.value) and 'exp2.yaml' in str(err.value), str(err.value)


def test_a_trajectory_without_phases_takes_no_perturbation(tmp_path):
    wool = yaml.safe_load((CONFIG / 'scenarios' / 'exp1_dual_lwr_wool.yaml').read_text())
    data = yaml.safe_load(EXP2.read_text())
    entry = {'arm': 'arm2', 'joints': [0], 'amplitude_rad_s': 0.1, 'phase': 'hold'}
    data.update(perturbations=[entry], trajectory=wool['trajectory'], mechanism=wool['mechanism'])
    path = tmp_path / 'exp2.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match='phased trajectory'):
        load_scenario(path)
