"""The task at every joint state, recomputed from the joint states alone, equals the task the
simulation itself scored (vm-sim's x0 from the true arms), and long runs report progress."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import CONFIG
from vm_control.metrics.run_data import RunData
from vm_control.method.scenario import load_scenario
from vm_control.tools.sim_cli import main as vm_sim
from vm_control.metrics.task_response import task_response


@pytest.mark.parametrize('name', ['exp1_dual_lwr_wool', 'exp2_dual_lwr_hold'])
def test_the_response_at_every_joint_state_is_the_simulated_task(tmp_path, name):
    path = CONFIG / 'scenarios' / f'{name}.yaml'
    assert vm_sim([str(path), '--duration', '3', '--out', str(tmp_path), '--quiet']) == 0
    run = RunData.from_sim_dir(tmp_path)
    calls = []
    response = task_response(run, load_scenario(path), lambda done, total: calls.append((done, total)))
    assert len(response) == len(run.joints['arm1']) and response.names == run.mechanism_actual.names
    np.testing.assert_allclose(response.values, run.mechanism_actual.at(response.t), atol=1e-6)
    assert [done for done, _ in calls] == sorted(done for done, _ in calls) and len(calls) == 9
    assert all(total == len(response) for _, total in calls)


def test_without_a_scenario_there_is_no_response(tmp_path):
    path = CONFIG / 'scenarios' / 'exp2_dual_lwr_hold.yaml'
    assert vm_sim([str(path), '--duration', '1', '--out', str(tmp_path), '--quiet']) == 0
    assert task_response(RunData.from_sim_dir(tmp_path), None) is None
