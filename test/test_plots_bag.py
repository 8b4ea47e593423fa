"""vm-plot on a bag: time series decoded from the recorded topics, metrics recomputed from them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from conftest import CONFIG
from vm_control.view import plots
from vm_control.bag import BagWriter
from vm_control.metrics.run_data import Series
from vm_control.metrics.run_data_bag import run_from_bag
from vm_control.view.scene_figure import read_scene
from vm_control.view.scene_messages import ENTITIES_TOPIC, TRANSFORMS_TOPIC
from vm_msgs_py.conversions import arrays_to_joint_state, float64_array_to_msg, matrix_to_pose_stamped
from vm_msgs_py.schemas import trim_cdr
from vm_msgs_py.topics import topic_name

EXP2 = CONFIG / 'scenarios' / 'exp2_dual_lwr_hold.yaml'
LWR = ['a1', 'a2', 'e1', 'a3', 'a4', 'a5', 'a6']
Q = [0.0139, -0.4441, -0.0186, 1.5827, -0.0066, 0.4559, 0.0139]
TASK_OFFSET = 0.002           # [m] the response lags the reference by this along z


def _write(w: BagWriter, key: str, arm: str | None, msg_type: str, msg, t_ns: int) -> None:
    name = topic_name(key, arm) if arm else topic_name(key)
    if name not in w.topic_counts:
        w.add_topic(name, msg_type)
    w.write(name, trim_cdr(msg_type, serialize_message(msg)), t_ns)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run'
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path, custom_data={'vm.scenario': str(EXP2)}) as w:
        for k in range(500):                      # 5 s at 100 Hz
            t_ns = t0 + k * 10_000_000
            z = 0.30 - 0.02 * min(k / 200, 1.0)
            _write(w, 'mechanism_reference', None, 'sensor_msgs/msg/JointState',
                   arrays_to_joint_state(['x', 'y', 'z'], [0.0, 0.0, z], stamp_ns=t_ns), t_ns)
            _write(w, 'mechanism_actual', None, 'sensor_msgs/msg/JointState',
                   arrays_to_joint_state(['x', 'y', 'z'], [0.0, 0.0, z + TASK_OFFSET], stamp_ns=t_ns), t_ns)
            T = np.eye(4)
            T[:3, 3] = (1.5, 0.0, 0.0)
            _write(w, 'closure_reference', None, 'geometry_msgs/msg/PoseStamped',
                   matrix_to_pose_stamped(T, 'arm1_base', t_ns), t_ns)
            T[0, 3] += 0.0005
            _write(w, 'closure_actual', None, 'geometry_msgs/msg/PoseStamped',
                   matrix_to_pose_stamped(T, 'arm1_base', t_ns), t_ns)
            _write(w, 'controller_errors', None, 'std_msgs/msg/Float64MultiArray',
                   float64_array_to_msg(np.array([TASK_OFFSET, 0.0005, 0.001, 0.2, 0.0, 5e-5, 0.0, 0.0]),
                                        labels=('errors',)), t_ns)
            for arm in ('arm1', 'arm2'):
                _write(w, 'joint_states', arm, 'sensor_msgs/msg/JointState',
                       arrays_to_joint_state(LWR, Q, np.full(7, 0.01), stamp_ns=t_ns), t_ns)
                _write(w, 'velocity_commands', arm, 'std_msgs/msg/Float64MultiArray',
                       float64_array_to_msg(np.zeros(7)), t_ns)
            if k % 5 == 0:                        # what the controller applied, at its state rate
                applied = np.zeros(14)
                applied[7:11] = 0.03 * np.sin(k * 0.01 * 2 * np.pi)
                _write(w, 'perturbation', None, 'sensor_msgs/msg/JointState',
                       arrays_to_joint_state([f'{a}/{j}' for a in ('arm1', 'arm2') for j in LWR], dq=applied,
                                             stamp_ns=t_ns), t_ns)
    return path


def test_run_from_bag_decodes_every_series(bag):
    run = run_from_bag(bag)
    assert run.scenario_path == str(EXP2)
    assert len(run.mechanism_reference) == 500 and run.mechanism_reference.names == ['x', 'y', 'z']
    # header stamps beside the log times (the same here), relative to the bag's start
    np.testing.assert_allclose(run.joints['arm1'].stamps, run.joints['arm1'].t, atol=1e-9)
    np.testing.assert_allclose(run.closure_actual.stamps, np.arange(500) * 0.01, atol=1e-9)
    assert run.joints['arm1'].names == LWR and run.joints['arm2'].values.shape == (500, 7)
    assert run.topic_rates_hz[topic_name('joint_states', 'arm1')] == pytest.approx(100.0, rel=1e-6)
    # the perturbation the controller applied, per arm, its joints by name
    p2 = run.perturbations['arm2']
    assert p2.names == LWR and len(p2) == 100 and not run.perturbations['arm1'].values.any()
    expected = 0.03 * np.sin(np.arange(0, 500, 5) * 0.01 * 2 * np.pi)
    np.testing.assert_allclose(p2.values[:, :4], np.repeat(expected[:, None], 4, axis=1))
    assert not p2.values[:, 4:].any()


def test_vm_plot_on_a_bag_writes_figures_and_recomputed_metrics(bag, tmp_path):
    assert plots.main([str(bag), '--out', str(tmp_path)]) == 0
    # the scenario from the bag: experiment 2's figure, and no other
    assert (tmp_path / 'fig9_hold.png').read_bytes()[:4] == b'\x89PNG'
    assert sorted(p.name for p in tmp_path.glob('*.png')) == ['fig9_hold.png', 'scene.png']
    # and the run as the live view shows it: one frame every 1/30 s of arm 1's states (100 Hz here)
    scene = read_scene(tmp_path / 'scene.mcap')
    stamps = run_from_bag(bag).joints['arm1'].stamps
    assert len(scene[TRANSFORMS_TOPIC]) == len(scene[ENTITIES_TOPIC]) == pytest.approx(30 * np.ptp(stamps), abs=2)
    m = json.loads((tmp_path / 'metrics.json').read_text())
    assert m['task_rms_at_ticks_m'] == pytest.approx(TASK_OFFSET, rel=1e-6)
    assert m['closure_max_at_ticks_m'] == pytest.approx(0.0005, rel=1e-6)
    assert m['task_samples_at_ticks'] == 400                   # 5 s at 100 Hz, after the 1 s settle
    # and every joint state of arm 1 after the settle (from the first reference, t = 0), by header stamps
    assert m['grasp_samples'] == 400 and m['grasp_scoring']['time_base'] == 'header stamps'
    assert np.isfinite(m['grasp_position_rms_m']) and m['grasp_scoring']['base2_in_base1'] == 'fixed (scenario)'
    assert plots.summary(m)[0] == 'figures (hold run): fig9_hold.png, scene.mcap, scene.png'
    assert plots.summary(m)[1].startswith('grasp error at every joint state (400 of arm 1, 1.0-5.0 s, '
                                          'by header stamps): ')
    assert m['topic_counts'][topic_name('velocity_commands', 'arm2')] == 500
    assert m['stream_gaps']['arm1/joint_states'] == {'count': 0, 'longest_s': pytest.approx(0.01),
                                                     'over_s': pytest.approx(0.03)}


def test_gaps_count_the_silences_longer_than_three_periods():
    t = np.arange(0.0, 1.0, 0.002)
    t = np.concatenate([t[:100], t[103:300], t[315:]])       # silent 8 ms, then 32 ms
    count, longest_s, over_s = Series(t, np.zeros((len(t), 1))).gaps()
    mean_interval_s = (t[-1] - t[0]) / (len(t) - 1)
    assert (count, longest_s, over_s) == (2, pytest.approx(0.032), pytest.approx(3 * mean_interval_s))
    assert 'arm1/commands 2 (longest 32 ms)' in plots.summary(
        {'stream_gaps': {'arm1/commands': {'count': count, 'longest_s': longest_s, 'over_s': over_s}}})[0]


# ---- a bag recorded while a faulty publisher ran (issue 10, item 8), losses against the publishers (10) ----

def _status(answers: int, t_ns: int):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray(status=[DiagnosticStatus(name='fri', values=[
        KeyValue(key='answers', value=str(answers)), KeyValue(key='measurements', value=str(answers)),
        KeyValue(key='command_drops', value='0')])])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    return msg


def _faulty_bag(path, seed: int, n: int = 1000, lose: int = 0):
    """n joint states and commands per arm; ``seed`` picks messages that a faulty publisher got wrong:
    CDR cut short (does not decode), or a JointState of 6 values / a command of 8 among those of 7.
    ``lose`` states of arm 1 are published (the status counts them) but never reach the bag."""
    rng = np.random.default_rng(seed)
    bad = {('joint_states', 'arm1'): set(), ('joint_states', 'arm2'): set(), ('velocity_commands', 'arm1'): set()}
    plan = {key: {int(i): rng.choice(['cut', 'shape']) for i in rng.choice(np.arange(5, n - 5), 7, replace=False)}
            for key in bad}
    skipped = {topic_name(k, a): {} for k, a in bad}
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path, custom_data={'vm.scenario': str(EXP2)}) as w:
        for k in range(n):
            t_ns = t0 + k * 2_000_000
            for arm in ('arm1', 'arm2'):
                for key, msg_type, msg in (
                        ('joint_states', 'sensor_msgs/msg/JointState',
                         arrays_to_joint_state(LWR, Q, np.full(7, 0.01), stamp_ns=t_ns)),
                        ('velocity_commands', 'std_msgs/msg/Float64MultiArray', float64_array_to_msg(np.zeros(7)))):
                    if key == 'joint_states' and arm == 'arm1' and n - lose <= k:
                        continue                                        # lost on the way
                    fault = plan.get((key, arm), {}).get(k)
                    name = topic_name(key, arm)
                    if name not in w.topic_counts:
                        w.add_topic(name, msg_type)
                    data = trim_cdr(msg_type, serialize_message(msg))
                    if fault == 'shape':
                        data = trim_cdr(msg_type, serialize_message(
                            arrays_to_joint_state(LWR[:6], Q[:6], stamp_ns=t_ns) if key == 'joint_states'
                            else float64_array_to_msg(np.zeros(8))))
                    elif fault == 'cut':
                        data = data[:len(data) // 2]
                    if fault:
                        why = 'CDR does not decode' if fault == 'cut' else "shape differs from the stream's"
                        skipped[name][why] = skipped[name].get(why, 0) + 1
                    w.write(name, data, t_ns)
            if k % 50 == 49 or k == n - 1:
                for arm in ('arm1', 'arm2'):
                    name = topic_name('fri_status', arm)
                    if name not in w.topic_counts:
                        w.add_topic(name, 'diagnostic_msgs/msg/DiagnosticArray')
                    w.write(name, trim_cdr('diagnostic_msgs/msg/DiagnosticArray',
                                           serialize_message(_status(k + 1, t_ns))), t_ns)
    return skipped


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_a_bag_with_a_faulty_publisher_still_plots_and_says_what_it_left_out(tmp_path, seed):
    import subprocess
    import sys
    from pathlib import Path
    skipped = _faulty_bag(tmp_path / 'run', seed)
    done = subprocess.run([str(Path(sys.executable).parent / 'vm-plot'), str(tmp_path / 'run'), '--out',
                           str(tmp_path / 'plots')], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and 'Traceback' not in done.stderr, done.stderr[-3000:]
    assert (tmp_path / 'plots' / 'fig9_hold.png').exists()
    metrics = json.loads((tmp_path / 'plots' / 'metrics.json').read_text())
    assert metrics['skipped_messages'] == skipped
    for topic, reasons in skipped.items():
        for why, n in reasons.items():
            assert f'{n} ({why})' in next(line for line in done.stdout.splitlines() if f'skipped in {topic}:' in line)


def test_losses_are_counted_against_what_the_bridge_published(tmp_path):
    _faulty_bag(tmp_path / 'run', seed=4, lose=5)
    m = plots.metrics(run_from_bag(tmp_path / 'run'))
    assert m['losses']['arm1']['joint_states'] == {'published': 1000, 'in_bag': 995, 'lost': 5}
    assert m['losses']['arm2']['joint_states'] == {'published': 1000, 'in_bag': 1000, 'lost': 0}
    assert any(line.startswith('5 messages lost') for line in plots.summary(m))
