"""Experiment 2's hold metric: the tool distance from the recorded joint states over the hold."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from conftest import CONFIG
from vm_control.view import plots
from vm_control.metrics.hold_metrics import hold_metrics, tool_distance
from vm_control.metrics.run_data import RunData
from vm_control.method.scenario import load_scenario
from vm_control.tools.sim_cli import main as vm_sim

EXP2 = CONFIG / 'scenarios' / 'exp2_dual_lwr_hold.yaml'
PUSH_M = 0.002          # [m] arm 2's flange moved away from arm 1 during part of the hold


@pytest.fixture(scope='module')
def exp2_run(tmp_path_factory):
    """Experiment 2 in the ideal simulation, without its perturbations: the hold is exact."""
    out = tmp_path_factory.mktemp('exp2')
    data = yaml.safe_load(EXP2.read_text())
    del data['perturbations']
    unperturbed = out.parent / 'exp2_unperturbed.yaml'
    unperturbed.write_text(yaml.safe_dump(data))
    assert vm_sim([str(unperturbed), '--duration', '12', '--out', str(out), '--quiet']) == 0
    return out


def test_ideal_hold_keeps_the_tool_distance_on_the_reference(exp2_run):
    sc = load_scenario(EXP2)
    run = RunData.from_sim_dir(exp2_run)
    distance = tool_distance(run, sc)
    # before anything moves the tools are q0_init's z apart
    assert distance.values[0, 0] == pytest.approx(sc.q0_init[2], abs=1e-6)
    hold = hold_metrics(run, distance)
    # the phases: approach 1 s, grasp 2 s, hold 6 s (the plateau's ends are where the quintics flatten)
    assert hold['start_s'] == pytest.approx(3.0, abs=0.1) and hold['end_s'] == pytest.approx(9.0, abs=0.1)
    assert hold['reference_m'] == pytest.approx(0.275, abs=1e-9)
    assert hold['deviation_from_reference_max_m'] < 1e-4
    assert hold['deviation_from_mean_max_m'] < 1e-4


def test_a_tool_pushed_off_during_the_hold_is_measured(exp2_run):
    """Arm 2's joints moved so that its flange goes PUSH_M away from arm 1 over a second of the hold."""
    sc = load_scenario(EXP2)
    run = RunData.from_sim_dir(exp2_run)
    q2 = run.joints['arm2']
    pushed = (q2.t >= 5.0) & (q2.t <= 6.0)
    T_wb = sc.arm2.T_world_base
    flange1 = sc.arm1.T_world_base @ sc.arm1.model.fk(run.joints['arm1'].values[0])
    for k in np.flatnonzero(pushed):
        T = sc.arm2.model.fk(q2.values[k])
        away = (T_wb[:3, :3] @ T[:3, 3] + T_wb[:3, 3]) - flange1[:3, 3]
        direction_base = T_wb[:3, :3].T @ (away / np.linalg.norm(away))
        J = sc.arm2.model.jacobian(q2.values[k])
        q2.values[k] = q2.values[k] + np.linalg.pinv(J[:3]) @ (PUSH_M * direction_base)
    hold = hold_metrics(run, tool_distance(run, sc))
    assert hold['deviation_from_reference_max_m'] == pytest.approx(PUSH_M, rel=0.05)
    assert hold['tool_distance_max_m'] == pytest.approx(0.275 + PUSH_M, abs=1e-4)


def test_runs_without_a_hold_have_no_hold_metric(tmp_path):
    sim = CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
    assert vm_sim([str(sim), '--duration', '1', '--out', str(tmp_path), '--quiet']) == 0
    run = RunData.from_sim_dir(tmp_path)
    assert tool_distance(run, load_scenario(sim)) is None      # the base moves
    assert hold_metrics(run, None) is None                      # so no hold metric


def test_vm_plot_writes_the_hold_into_metrics_and_the_figure(exp2_run, tmp_path):
    assert plots.main([str(exp2_run), '--out', str(tmp_path), '--scenario', str(EXP2)]) == 0
    m = json.loads((tmp_path / 'metrics.json').read_text())
    assert m['hold']['deviation_from_reference_max_m'] < 1e-4
    # the release opened the tools again to where they were before the grasp
    assert m['hold']['released'] and m['hold']['release_back_to_start_m'] < 1e-4
    assert any(line.startswith('release: flange distance 300.00 mm') for line in plots.summary(m)), plots.summary(m)
    assert m['grasp_position_max_m'] < 1e-4 and m['grasp_samples'] == 5500     # fixed bases: every step scored
    assert any(line.startswith('hold (6.') and 'tool distance 275.00 mm' in line for line in plots.summary(m)), \
        plots.summary(m)
    assert (tmp_path / 'fig9_hold.png').read_bytes()[:4] == b'\x89PNG'
    # experiment 2's figure only, and the scene of the run
    assert sorted(p.name for p in tmp_path.glob('*.png')) == ['fig9_hold.png', 'scene.png']


def test_a_run_that_ends_during_the_hold_says_the_release_is_not_complete(exp2_run):
    run = RunData.from_sim_dir(exp2_run)
    for name in ('mechanism_reference', 'mechanism_actual'):
        series = getattr(run, name)
        keep = series.t < 8.0                         # cut inside the hold
        setattr(run, name, type(series)(series.t[keep], series.values[keep], series.names))
    hold = hold_metrics(run, tool_distance(run, load_scenario(EXP2)))
    assert hold is not None and hold['released'] is False
    assert 'release: not complete' in ' '.join(plots.summary({'hold': hold}))
