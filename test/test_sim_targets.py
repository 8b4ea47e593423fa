"""The paper's scenarios in the offline simulation meet issue 2's targets (the full 60 s run included)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import CONFIG
from vm_control.method.scenario import load_scenario
from vm_control.tools.sim import run


def _check(metrics: dict, task_m: float = 1e-4, closure_m: float = 1e-4) -> None:
    assert metrics['non_finite_commands'] == 0
    assert all(math.isfinite(v) for v in metrics.values() if isinstance(v, float))
    assert metrics['task_rms_m'] <= task_m, metrics
    assert metrics['task_max_m'] <= 5 * task_m, metrics
    assert metrics['closure_max_m'] <= closure_m, metrics
    assert metrics['closure_max_rad'] <= 1e-3, metrics
    assert metrics['limit_violations'] == 0, metrics


def test_paper_simulation_60s_at_500hz_meets_targets():
    sc = load_scenario(CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml')
    assert sc.mobile_base is not None and sc.controller.rate_hz == 500.0
    result = run(sc, 60.0, progress=None)
    assert result.metrics['steps'] == 30000
    _check(result.metrics)
    # the base really drove its circle: base 2 moved by about the circle's diameter
    col = result.columns.index('base2_x')
    xy = result.rows[:, col:col + 2]
    span = (xy.max(axis=0) - xy.min(axis=0)).max()
    assert span == pytest.approx(2 * sc.mobile_base.motion.radius, rel=0.05)


@pytest.mark.parametrize('name,duration', [('exp1_dual_lwr_wool', 20.0), ('exp2_dual_lwr_hold', 12.0)])
@pytest.mark.parametrize('priority', ['extended', 'strict'])
def test_experiments_meet_targets(name, duration, priority):
    """The method's own accuracy: without the scenario's deliberate perturbations."""
    sc = dataclasses.replace(load_scenario(CONFIG / 'scenarios' / f'{name}.yaml'), perturbations=())
    sc.controller.priority = priority
    _check(run(sc, duration, progress=None).metrics)


def test_experiment_2_holds_the_objects_together_under_its_perturbations():
    """Paper 5.2: arm 2's joints 1-4 perturbed during the hold, the tool distance (task z) stays within
    1 mm of the hold's and the perturbation touches nothing outside its window."""
    sc = load_scenario(CONFIG / 'scenarios' / 'exp2_dual_lwr_hold.yaml')
    spec, = sc.perturbations
    assert (spec.arm, spec.joints, spec.phase) == ('arm2', (0, 1, 2, 3), 'hold')
    result = run(sc, 12.0, progress=None)
    c, rows = result.columns, result.rows
    t = rows[:, c.index('t')]
    dz = rows[:, c.index('x0_z')] - rows[:, c.index('x0_ref_z')]
    hold_start, hold_end = sc.trajectory.phase_window('hold')
    hold = (t >= hold_start) & (t < hold_end)
    before = t < spec.t_start
    assert np.abs(dz[hold]).max() <= 1e-3
    assert np.abs(dz[hold]).max() > 1e-5, 'the perturbation did nothing'
    assert np.abs(dz[before]).max() <= 1e-4             # untouched before it: the method's accuracy
    assert result.metrics['limit_violations'] == 0 and result.metrics['non_finite_commands'] == 0
