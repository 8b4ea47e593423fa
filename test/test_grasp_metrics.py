"""The grasp error at every recorded joint state (vm_control.metrics.grasp_metrics), from real MCAP bags."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import serialize_message

from conftest import CONFIG
from vm_control.metrics import grasp_metrics as gm
from vm_control.view import plots
from vm_control.bag import BagWriter
from vm_control.method.frames import inverse, planar_pose
from vm_control.metrics.run_data import RunData, Series
from vm_control.metrics.run_data_bag import run_from_bag
from vm_control.method.scenario import close_chain, load_scenario
from vm_control.tools.sim_cli import main as vm_sim
from vm_msgs_py.conversions import (arrays_to_joint_state, float64_array_to_msg, matrix_to_pose_stamped,
                                    se3_twist_to_odometry)
from vm_msgs_py.schemas import trim_cdr
from vm_msgs_py.topics import topic_name

SIM = CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
EXP1 = CONFIG / 'scenarios' / 'exp1_dual_lwr_wool.yaml'
EXP2 = CONFIG / 'scenarios' / 'exp2_dual_lwr_hold.yaml'
T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 2_000_000             # joint states at 500 Hz
DIVIDER = 10                      # the controller's state every 10th joint state (50 Hz)
ODOM_EVERY = 5                    # odometry at 100 Hz
ARM2_PHASE_NS = 700_000           # arm 2's FRI stream runs 0.7 ms after arm 1's
ODOM_PHASE_NS = 400_000           # the odometry 0.4 ms after arm 1's joint state
STATE_PHASE_NS = 1_000_000        # the controller's state 1 ms after it
LATENCY_NS = 300_000              # log time - stamp, outside the recorder's stall
DURATION_S = 3.0
STALL_S = (1.6, 1.8)              # the controller publishes nothing in here (200 ms)
EXCURSION_M = 0.003               # [m] arm 2's flange pushed off during the stall
RECORDER_STALL_S = (2.3, 2.4)     # the recorder logs everything stamped in here at the end, in one burst
Q0_RATE = np.array([0.01, -0.006, 0.015])     # [m/s] a linear task motion: interpolated exactly


def _sample_motion(sc, seed: int):
    """A closed chain over DURATION_S, each stream sampled at its own stamps: q1 wanders (arm 1's joint
    states at 500 Hz), q0 moves linearly (the reference), the base drives its circle (odometry), q2 closes
    the chain at arm 2's stamps (scenario.close_chain). Returns arm 1's times t [s], q1, q0 and the base's
    (x, y, theta) at the reference and odometry stamps, q2 at arm 2's."""
    rng = np.random.default_rng(seed)
    vr = sc.virtual_robot
    n = int(round(DURATION_S * 1e9 / PERIOD_NS))
    t = np.arange(n) * PERIOD_NS / 1e9
    amplitude, omega, phase = rng.uniform(0.02, 0.06, 7), rng.uniform(0.5, 2.0, 7), rng.uniform(0, 2 * np.pi, 7)

    def q1_at(tk):
        return sc.arm1.q_init + amplitude * (np.sin(omega * np.asarray(tk)[..., None] + phase) - np.sin(phase))

    def q0_at(tk):
        return sc.q0_init + Q0_RATE * np.asarray(tk)[..., None]

    t2 = t + ARM2_PHASE_NS / 1e9
    q2 = np.empty((n, vr.n2))
    guess = sc.arm2.q_init
    for k in range(n):
        q2[k] = guess = close_chain(vr, q1_at(t2[k]), q0_at(t2[k]), sc.closure_reference(t2[k])[0], guess,
                                    tol_m=1e-12)
    t_odom = np.arange(0, n + ODOM_EVERY, ODOM_EVERY) * PERIOD_NS / 1e9 + ODOM_PHASE_NS / 1e9   # beyond the end
    base = np.array([sc.mobile_base.motion.sample(tk, sc.mobile_base.start)[0] for tk in t_odom]) \
        if sc.mobile_base is not None else None
    return t, q1_at(t), q0_at(t + STATE_PHASE_NS / 1e9), q2, base


@pytest.fixture(scope='module')
def sim_motion():
    return _sample_motion(load_scenario(SIM), seed=7)


def _push_off(sc, q2: np.ndarray, distance_m: float) -> np.ndarray:
    """q2 moved so that arm 2's flange goes ``distance_m`` along base 2's y (first order, 1e-3 relative)."""
    J = sc.arm2.model.jacobian(q2)
    return q2 + np.linalg.pinv(J[:3]) @ np.array([0.0, distance_m, 0.0])


def _write_bag(path, scenario_path, motion, *, odometry=True, stamps=True, excursion_m=0.0,
               recorder_stall=False) -> None:
    """The recorded run of ``motion``: both arms' joint states, odometry, the controller's state topics.

    The controller's messages say it tracks perfectly (mechanism actual = reference, closure actual =
    reference, zero errors) and it publishes nothing during STALL_S, in which arm 2 is pushed off by
    ``excursion_m``; with ``recorder_stall``, every message stamped in RECORDER_STALL_S is logged at
    its end, one topic's backlog after the other (as the recorder's callbacks take them).
    """
    sc = load_scenario(scenario_path)
    t, q1, q0, q2, base = motion
    events = []                   # (stamp_ns, key, arm, type, message builder)

    def add(stamp_ns: int, key: str, arm, msg_type: str, make) -> None:
        events.append((stamp_ns, key, arm, msg_type, make))

    in_stall = (t >= STALL_S[0]) & (t < STALL_S[1])
    for k, tk in enumerate(t):
        s1 = T0_NS + k * PERIOD_NS
        q2k = _push_off(sc, q2[k], excursion_m) if in_stall[k] and excursion_m else q2[k]
        add(s1, 'joint_states', 'arm1', 'sensor_msgs/msg/JointState',
            lambda s, q=q1[k]: arrays_to_joint_state(sc.arm1.model.joint_names, q, stamp_ns=s))
        add(s1 + ARM2_PHASE_NS, 'joint_states', 'arm2', 'sensor_msgs/msg/JointState',
            lambda s, q=q2k: arrays_to_joint_state(sc.arm2.model.joint_names, q, stamp_ns=s))
        if (k % DIVIDER == 0 or k == len(t) - 1) and not in_stall[k]:      # and a last one at the end
            T_ref = sc.closure_reference(tk + STATE_PHASE_NS / 1e9)[0]
            for key, msg_type, make in (
                    ('mechanism_reference', 'sensor_msgs/msg/JointState',
                     lambda s, x=q0[k]: arrays_to_joint_state(['x', 'y', 'z'], x, stamp_ns=s)),
                    ('mechanism_actual', 'sensor_msgs/msg/JointState',
                     lambda s, x=q0[k]: arrays_to_joint_state(['x', 'y', 'z'], x, stamp_ns=s)),
                    ('closure_reference', 'geometry_msgs/msg/PoseStamped',
                     lambda s, T=T_ref: matrix_to_pose_stamped(T, 'arm1_base', s)),
                    ('closure_actual', 'geometry_msgs/msg/PoseStamped',
                     lambda s, T=T_ref: matrix_to_pose_stamped(T, 'arm1_base', s)),
                    ('controller_errors', 'std_msgs/msg/Float64MultiArray',
                     lambda s: float64_array_to_msg(np.array([0.0, 0.0, 0.0, 0.3, 0.0, 5e-5, 0.0, 0.0]),
                                                    labels=('errors',)))):
                add(s1 + STATE_PHASE_NS, key, None, msg_type, make)
    for i, b in enumerate(base if odometry and base is not None else []):
        add(T0_NS + i * ODOM_EVERY * PERIOD_NS + ODOM_PHASE_NS, 'base_odom', None, 'nav_msgs/msg/Odometry',
            lambda s, b=b: se3_twist_to_odometry(planar_pose(*b), np.zeros(6), 'odom', 'base', s))
    stall_ns = (T0_NS + int(RECORDER_STALL_S[0] * 1e9), T0_NS + int(RECORDER_STALL_S[1] * 1e9))
    burst = sorted((e for e in events if recorder_stall and stall_ns[0] <= e[0] < stall_ns[1]),
                   key=lambda e: (e[1], e[2] or '', e[0]))
    logged = {id(e): stall_ns[1] + j for j, e in enumerate(burst)}       # 1 ns apart, topic by topic
    events.sort(key=lambda e: logged.get(id(e), e[0] + LATENCY_NS))
    with BagWriter(path, custom_data={'vm.scenario': str(scenario_path)}) as w:
        for e in events:
            stamp_ns, key, arm, msg_type, make = e
            log_ns = logged.get(id(e), stamp_ns + LATENCY_NS)
            name = topic_name(key, arm) if arm else topic_name(key)
            if name not in w.topic_counts:
                w.add_topic(name, msg_type)
            msg = make(stamp_ns if stamps else 0)
            w.write(name, trim_cdr(msg_type, serialize_message(msg)), log_ns)


def _scored_count(t: np.ndarray) -> int:
    """Arm-1 joint states from the first reference (t = 0, +1 ms) plus the 1 s settle on."""
    return int(np.count_nonzero(t >= STATE_PHASE_NS / 1e9 + plots.SETTLE_S))


# ---- the chain against the virtual robot ----

@pytest.mark.parametrize('scenario', [SIM, EXP2])
def test_the_chain_of_a_consistent_configuration_has_zero_grasp_error(scenario):
    """T1^-1 T(q_r) T2 = T01 T0*(q0) T02 for random q_r, T from VirtualRobot.fk (DESIGN.md's chain)."""
    sc = load_scenario(scenario)
    vr = sc.virtual_robot
    rng = np.random.default_rng(11)
    q1 = np.array([vr.arm1.random_q(rng) for _ in range(50)])
    q2 = np.array([vr.arm2.random_q(rng) for _ in range(50)])
    q0 = rng.uniform(-0.3, 0.3, (50, vr.n0))
    T_b1_b2 = np.array([vr.fk(vr.join(a, b, c)) for a, b, c in zip(q1, q0, q2)])
    flange1 = vr.arm1.model.getFrameId(vr.arm1.flange_frame)
    flange2 = vr.arm2.model.getFrameId(vr.arm2.flange_frame)
    T_act = gm.grasp_actual(gm.frame_poses(vr.arm1.model, flange1, q1), T_b1_b2,
                            gm.frame_poses(vr.arm2.model, flange2, q2))
    T_cmd = gm.commanded_grasp(sc, q0)
    np.testing.assert_allclose(T_cmd, [vr.object_pose(vr.mechanism.fk(q)) for q in q0], atol=1e-12)
    np.testing.assert_allclose(T_act, T_cmd, atol=1e-10)
    assert gm.rotation_angles(T_cmd[:, :3, :3], T_act[:, :3, :3]).max() < 1e-7


def test_rotation_angles_are_pinocchios_log3():
    rng = np.random.default_rng(3)
    R_ref = np.array([pin.exp3(rng.normal(size=3)) for _ in range(200)])
    w = rng.normal(size=(200, 3))
    w *= rng.uniform(1e-9, np.pi - 1e-6, (200, 1)) / np.linalg.norm(w, axis=1, keepdims=True)
    R = R_ref @ np.array([pin.exp3(v) for v in w])
    np.testing.assert_allclose(gm.rotation_angles(R_ref, R), np.linalg.norm(w, axis=1), rtol=1e-6, atol=1e-12)


def test_base2_in_base1_from_odometry_is_the_controllers():
    """The odometry through the arm mount, as ControllerSetup.closure_from_odometry builds it (age 0)."""
    sc = load_scenario(SIM)
    rng = np.random.default_rng(5)
    xyt = np.column_stack([rng.uniform(1.0, 2.0, 20), rng.uniform(-0.5, 0.5, 20), rng.uniform(-np.pi, np.pi, 20)])
    t = np.arange(20) * 0.01
    T, pairing = gm.base2_in_base1(sc, Series(t, xyt, ['x', 'y', 'theta']), t)
    expected = [inverse(sc.arm1.T_world_base) @ planar_pose(*p) @ sc.mobile_base.model.T_base_mount for p in xyt]
    np.testing.assert_allclose(T, expected, atol=1e-12)
    np.testing.assert_allclose(T, [inverse(sc.arm1.T_world_base) @ sc.mobile_base.model.mount_pose(*p) for p in xyt],
                               atol=1e-12)
    assert np.all(pairing == 0.0)


# ---- bags ----

@pytest.fixture(scope='module')
def consistent_bag(tmp_path_factory, sim_motion):
    path = tmp_path_factory.mktemp('grasp') / 'consistent'
    _write_bag(path, SIM, sim_motion, recorder_stall=True)
    return path


def test_a_consistent_run_scores_zero_at_every_joint_state(consistent_bag, sim_motion, tmp_path):
    """Arm 2 on the driving base, stamps on every stream: the recomputed grasp is the commanded one."""
    assert plots.main([str(consistent_bag), '--out', str(tmp_path)]) == 0
    m = json.loads((tmp_path / 'metrics.json').read_text())
    assert m['grasp_samples'] == _scored_count(sim_motion[0])
    assert m['grasp_position_max_m'] < 1e-6 and m['grasp_orientation_max_rad'] < 1e-6, m
    s = m['grasp_scoring']
    assert s['time_base'] == 'header stamps' and s['base2_in_base1'] == '/base/odom, interpolated'
    assert s['arm2_pairing_max_s'] == pytest.approx(ARM2_PHASE_NS / 1e9, abs=1e-9)
    # by receive times the recorder's burst pairs samples measured up to 100 ms apart: large, and wrong
    assert s['by_log_times']['position_max_m'] > 1e-3
    summary = plots.summary(m)
    assert summary[0].startswith('figures (simulation run): ')
    assert summary[1].startswith(f"grasp error at every joint state ({m['grasp_samples']} of arm 1, ")
    assert summary[2].startswith("task error at the controller's ")


def test_joint_states_in_another_order_are_taken_by_name(consistent_bag):
    run, sc = run_from_bag(consistent_bag), load_scenario(SIM)
    before = gm.grasp_errors(run, sc)
    arm2 = run.joints['arm2']
    order = np.random.default_rng(2).permutation(len(arm2.names))
    run.joints['arm2'] = Series(arm2.t, arm2.values[:, order], [arm2.names[i] for i in order], arm2.stamps)
    after = gm.grasp_errors(run, sc)
    assert after.time_base == 'stamps'
    np.testing.assert_array_equal(after.position_m, before.position_m)


def test_an_excursion_between_two_controller_states_is_seen(tmp_path, sim_motion):
    """A 200 ms stall of the controller while arm 2 is pushed off: the ticks see nothing, every joint state does."""
    bag = tmp_path / 'stall'
    _write_bag(bag, SIM, sim_motion, excursion_m=EXCURSION_M)
    run = run_from_bag(bag)
    m = plots.metrics(run, scenario=load_scenario(SIM))
    assert m['task_max_at_ticks_m'] == 0.0 and m['closure_max_at_ticks_m'] < 1e-9       # blind
    assert m['grasp_position_max_m'] == pytest.approx(EXCURSION_M, rel=1e-2)
    assert STALL_S[0] <= m['grasp_scoring']['position_max_at_s'] < STALL_S[1]
    e = gm.grasp_errors(run, load_scenario(SIM))
    pushed = e.position_m > 0.5 * EXCURSION_M
    assert np.count_nonzero(pushed) == pytest.approx(0.2 * 500, abs=2)                  # all 100 states of the stall
    # the RMS carries the excursion too: 100 of the samples at 3 mm
    assert m['grasp_position_rms_m'] == pytest.approx(EXCURSION_M * np.sqrt(100 / m['grasp_samples']), rel=0.05)


def test_without_stamps_the_log_times_pair_the_samples(tmp_path, sim_motion):
    bag = tmp_path / 'unstamped'
    _write_bag(bag, SIM, sim_motion, stamps=False)
    m = gm.grasp_metrics(run_from_bag(bag), load_scenario(SIM), plots.SETTLE_S)
    assert m['grasp_scoring']['time_base'] == 'log times' and 'by_log_times' not in m['grasp_scoring']
    assert m['grasp_position_max_m'] < 1e-6 and m['grasp_samples'] == _scored_count(sim_motion[0])


def test_a_mobile_base_without_odometry_is_reported_not_raised(tmp_path, sim_motion, capsys):
    bag = tmp_path / 'no_odom'
    _write_bag(bag, SIM, sim_motion, odometry=False)
    assert plots.main([str(bag), '--out', str(tmp_path / 'plots')]) == 0
    m = json.loads((tmp_path / 'plots' / 'metrics.json').read_text())
    assert 'grasp_position_rms_m' not in m and '/base/odom' in m['grasp_not_scored']
    assert plots.summary(m)[1].startswith('grasp error at every joint state: not scored: no /base/odom')
    assert 'task_rms_at_ticks_m' in m                       # the rest of the metrics still there


def test_missing_pieces_are_reasons():
    sc = load_scenario(EXP2)
    run = RunData(name='empty')
    assert 'no scenario' in gm.grasp_metrics(run, None, 1.0)['grasp_not_scored']
    assert 'mechanism_reference' in gm.grasp_metrics(run, sc, 1.0)['grasp_not_scored']
    run.mechanism_reference = Series(np.array([0.0, 1.0]), np.zeros((2, 3)), ['x', 'y', 'z'])
    assert 'no /arm1/joint_states' in gm.grasp_metrics(run, sc, 1.0)['grasp_not_scored']
    t = np.arange(10) * 0.002
    run.joints = {arm: Series(t, np.tile(sc.arm1.q_init, (10, 1)), sc.arm1.model.joint_names)
                  for arm in ('arm1', 'arm2')}
    assert 'after 1.00 s' in gm.grasp_metrics(run, sc, 1.0)['grasp_not_scored']
    run.joints['arm2'] = Series(t, np.zeros((10, 6)), [])
    assert '6 positions' in gm.grasp_metrics(run, sc, 0.0)['grasp_not_scored']


def test_vm_sim_runs_score_every_step_as_vm_sim_does(tmp_path):
    """Fixed bases, ideal arms: the grasp position error is vm-sim's own task error, step by step (plus its
    closure error, ~3e-7 m here, and the CSV's rounding: hence 1e-3)."""
    assert vm_sim([str(EXP1), '--duration', '3', '--out', str(tmp_path), '--quiet']) == 0
    sim_m = json.loads((tmp_path / 'metrics.json').read_text())
    m = gm.grasp_metrics(RunData.from_sim_dir(tmp_path), load_scenario(EXP1), plots.SETTLE_S)
    assert m['grasp_samples'] == 1000 and m['grasp_scoring']['time_base'] == 'log times'
    assert m['grasp_position_rms_m'] == pytest.approx(sim_m['task_rms_m'], rel=1e-3)
    assert m['grasp_position_max_m'] == pytest.approx(sim_m['task_max_m'], rel=1e-3)


def test_a_minute_of_joint_states_is_scored_whole():
    """30 000 joint states per arm (60 s at 500 Hz) with odometry: every one after the settle is scored."""
    sc = load_scenario(SIM)
    rng = np.random.default_rng(1)
    t = np.arange(30_000) * 0.002
    run = RunData(name='minute', mechanism_reference=Series(t[::10], rng.normal(0, 0.1, (3000, 3)), ['x', 'y', 'z']),
                  base_odom=Series(t[::5], np.tile([1.5, 0.0, np.pi], (6000, 1)), ['x', 'y', 'theta']))
    run.joints = {key: Series(t, np.tile(arm.q_init, (30_000, 1)) + rng.normal(0, 1e-3, (30_000, 7)),
                              arm.model.joint_names) for key, arm in (('arm1', sc.arm1), ('arm2', sc.arm2))}
    m = gm.grasp_metrics(run, sc, plots.SETTLE_S)
    assert m['grasp_samples'] == 29_500
