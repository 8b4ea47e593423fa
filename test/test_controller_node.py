"""The controller node against ideal fake arms on real topics: tracking, safety stops, bad input."""

from __future__ import annotations

import math
import os
import pathlib
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from conftest import CONFIG
from fake_arms import FakeArm, FakeBase
from node_fixtures import fifo_allowed, run_and_watch
from vm_control.nodes.controller_node import GIL_SWITCH_INTERVAL_S, TICKS_THREAD, ControllerNode
from vm_control.errors import ConfigError
from vm_control.method.scenario import load_scenario
from vm_msgs_py.conversions import msg_to_float64_array
from vm_msgs_py.topics import qos_profile, topic_name, topic_spec

EXP1 = CONFIG / 'scenarios' / 'exp1_dual_lwr_wool.yaml'
SIM = CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'


class Rig:
    """Controller + two fake arms (+ fake base) spun on one executor in a background thread."""

    def __init__(self, scenario_path, **params) -> None:
        # as in vm-controller's process: the tick thread gets the GIL within 0.5 ms of asking, here
        # from the executor thread that serves the fake arms (restored in close)
        self.switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        sc = load_scenario(scenario_path)
        q1, q2 = sc.initial_configuration()
        overrides = [Parameter('scenario_file', value=str(scenario_path))]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.controller = ControllerNode(context=self.context, parameter_overrides=overrides)
        self.arms = {key: FakeArm(arm.namespace, arm.model.joint_names, q, context=self.context)
                     for key, arm, q in (('arm1', sc.arm1, q1), ('arm2', sc.arm2, q2))}
        self.nodes = [self.controller, *self.arms.values()]
        if sc.mobile_base is not None:
            self.nodes.append(FakeBase(sc.mobile_base, context=self.context))
        self.errors: list[np.ndarray] = []
        self.listener = rclpy.create_node('listener', context=self.context)
        self.listener.create_subscription(Float64MultiArray, topic_name('controller_errors'),
                                          lambda m: self.errors.append(msg_to_float64_array(m)),
                                          qos_profile(topic_spec('controller_errors').qos_kind))
        self.nodes.append(self.listener)
        self.executor = SingleThreadedExecutor(context=self.context)
        for n in self.nodes:
            self.executor.add_node(n)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def wait(self, predicate, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.01)
        raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(timeout=5)
        for n in self.nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=self.context)
        sys.setswitchinterval(self.switch_interval)


@pytest.fixture
def rig_factory():
    rigs = []

    def make(path, **params):
        rigs.append(Rig(path, **params))
        return rigs[-1]
    yield make
    for r in rigs:
        r.close()


def moving(arm: FakeArm) -> bool:
    with arm.lock:
        return bool(arm.commands) and np.abs(arm.commands[-1][1]).max() > 1e-6


def settled_rows(rig, count: int = 100) -> np.ndarray:
    """The controller's error rows to judge tracking on: from 2 s of trajectory time on (errors field
    8: past the start's fade-in and transient, however fast this machine runs the rig), leaving out
    1 s after each safety stop (field 6: a busy machine starves this process's own fake arms, and the
    stop's fade-in is not tracking); waits until ``count`` of them exist."""
    def judged() -> np.ndarray:
        rows = np.array(list(rig.errors))
        if len(rows) == 0:
            return rows
        stamps, stops = rows[:, 11], rows[:, 6]
        stops_1s_before = stops[np.clip(np.searchsorted(stamps, stamps - 1.0), 0, len(rows) - 1)]
        return rows[(rows[:, 8] >= 2.0) & (stops == stops_1s_before)]
    rig.wait(lambda: len(judged()) >= count, 90.0, f'{count} error rows to judge (trajectory time 2 s on)')
    return judged()


def test_tracks_the_task_and_keeps_the_chain_closed(rig_factory):
    rig = rig_factory(EXP1)
    rig.wait(lambda: moving(rig.arms['arm1']), 20.0, 'arm 1 to be commanded')
    errors = settled_rows(rig)
    task, closure_m, closure_rad = errors[:, 0], errors[:, 1], errors[:, 2]
    # RMS and 95th percentile: a scheduling stall of this shared machine makes single-sample spikes
    assert np.sqrt(np.mean(task ** 2)) < 1e-3 and np.percentile(closure_m, 95) < 2e-3, errors[-1]
    assert np.percentile(closure_rad, 95) < 1e-2, errors[-1]


def test_the_arms_first_move_once_discovery_has_settled(rig_factory):
    """Both arms report from the start, yet nothing moves until discovery_settle_s after the controller
    was created (every DDS match of a launch is made by then), and then the commands fade in."""
    created = time.monotonic()
    rig = rig_factory(EXP1, discovery_settle_s=1.5)
    rig.wait(lambda: moving(rig.arms['arm1']) and moving(rig.arms['arm2']), 20.0, 'both arms to be commanded')
    for arm in rig.arms.values():
        with arm.lock:
            t = np.array([t for t, _ in arm.commands])
            dq = np.array([c for _, c in arm.commands])
        first = int(np.flatnonzero(np.abs(dq).max(axis=1) > 0.0)[0])
        assert first > 100, 'held commands before the first motion: the arms reported all along'
        assert t[first] >= created + 1.5, f'moved {t[first] - created:.3f} s after the controller was created'
        assert np.all(dq[:first] == 0.0)


def test_tracks_with_the_base_driving_its_circle(rig_factory):
    rig = rig_factory(SIM)
    errors = settled_rows(rig)
    assert np.sqrt(np.mean(errors[:, 0] ** 2)) < 1e-3 and np.percentile(errors[:, 1], 95) < 2e-3, errors[-1]


LOSS_TICKS, STALE_TICKS, DELIVERY_TICKS = 25, 3, 5   # loss_after_s / 2 ms; stale_cycles; in flight


def test_losing_one_arm_stops_both_within_three_cycles_and_resumes(rig_factory):
    rig = rig_factory(EXP1)
    arm1, arm2 = rig.arms['arm1'], rig.arms['arm2']
    rig.wait(lambda: moving(arm1) and moving(arm2), 20.0, 'both arms to be commanded')
    time.sleep(0.5)
    arm1.publishing = False
    t_stop = time.monotonic()
    rig.wait(lambda: rig.controller.loop.supervisor.stops >= 1, 5.0, 'a safety stop')
    time.sleep(0.3)
    with arm2.lock:
        after = [c for t, c in arm2.commands if t > t_stop]
    # counted in commands (one a tick), not in this busy process's receive times: the loss is known
    # after loss_after_s (25 ticks of 2 ms without a state), both arms stop within 3 ticks of it, and
    # a few commands published before may still be on their way; from the first zero on, all are zero
    nonzero = [bool(np.any(c != 0.0)) for c in after]
    first_zero = nonzero.index(False) if False in nonzero else len(nonzero)
    assert first_zero < len(nonzero), 'no zero command after the loss'
    assert first_zero <= LOSS_TICKS + STALE_TICKS + DELIVERY_TICKS, f'{first_zero} moving commands after the loss'
    assert not any(nonzero[first_zero:]), 'a command moved again before the arm came back'
    # resume: fade in, no jump (commands grow from zero)
    n_before = len(arm2.commands)
    arm1.publishing = True
    rig.wait(lambda: moving(arm2), 10.0, 'commands to resume')
    time.sleep(0.3)
    with arm2.lock:
        resumed = [np.abs(c).max() for _, c in arm2.commands[n_before:]]
    first_moving = next(i for i, v in enumerate(resumed) if v > 0)
    steps = np.diff(resumed[first_moving:])
    assert resumed[first_moving] < 0.02 and np.abs(steps).max() < 0.02, resumed[first_moving:first_moving + 10]


def test_arm_leaving_command_mode_stops_both(rig_factory):
    rig = rig_factory(EXP1)
    arm1, arm2 = rig.arms['arm1'], rig.arms['arm2']
    rig.wait(lambda: moving(arm2), 20.0, 'arm 2 to be commanded')
    arm1.state = 'MON'
    rig.wait(lambda: rig.controller.loop.supervisor.stops >= 1, 5.0, 'a safety stop')
    time.sleep(0.2)
    with arm2.lock:
        assert np.all(arm2.commands[-1][1] == 0.0)


def test_nan_in_a_joint_state_moves_nothing_and_recovers(rig_factory):
    rig = rig_factory(EXP1)
    arm1, arm2 = rig.arms['arm1'], rig.arms['arm2']
    rig.wait(lambda: moving(arm2), 20.0, 'arm 2 to be commanded')
    arm1.inject_nan = True
    rig.wait(lambda: rig.controller.loop.rejected > 0, 5.0, 'a rejected joint state')
    time.sleep(0.2)
    with arm1.lock, arm2.lock:
        assert np.all(arm1.commands[-1][1] == 0.0) and np.all(arm2.commands[-1][1] == 0.0)
        assert np.all(np.isfinite(arm1.q)) and np.all(np.isfinite(arm2.q))
    arm1.inject_nan = False
    rig.wait(lambda: moving(arm2), 10.0, 'commands to resume after the NaN')


@pytest.mark.parametrize('joint,value', [(0, 5.0), (0, 1e300), (3, -1e300), (6, 2.0 * math.pi)])
def test_a_joint_state_outside_the_limits_moves_nothing_is_counted_and_recovers(rig_factory, joint, value):
    rig = rig_factory(EXP1)
    arm1, arm2 = rig.arms['arm1'], rig.arms['arm2']
    rig.wait(lambda: moving(arm2), 20.0, 'arm 2 to be commanded')
    arm1.inject_q = {joint: value}
    rig.wait(lambda: rig.controller.loop.rejected > 10, 5.0, 'rejected joint states')
    time.sleep(0.2)
    with arm1.lock, arm2.lock:
        assert np.all(arm1.commands[-1][1] == 0.0) and np.all(arm2.commands[-1][1] == 0.0)
        assert np.abs(arm1.commands[-1][1]).max() == 0.0
    arm1.inject_q = {}
    rig.wait(lambda: moving(arm2), 10.0, 'commands to resume')


def test_a_joint_state_that_jumps_faster_than_the_joint_can_move_is_refused(rig_factory):
    """0.3 rad between two samples 2 ms apart (150 rad/s), inside the limits: refused, both arms held, and
    no command afterwards is faster than before (taken as true, it drives joint 2 at full speed)."""
    rig = rig_factory(EXP1)
    arm1, arm2 = rig.arms['arm1'], rig.arms['arm2']
    rig.wait(lambda: moving(arm2), 20.0, 'arm 2 to be commanded')
    time.sleep(0.3)
    with arm1.lock, arm2.lock:
        q = arm1.q.copy()
        t_jump = time.monotonic()
        peak = max(np.abs(c).max() for arm in (arm1, arm2) for _, c in arm.commands[-100:])
    arm1.inject_q = {1: float(q[1] + 0.3)}
    rig.wait(lambda: rig.controller.loop.rejected > 0, 5.0, 'a rejected joint state')
    arm1.inject_q = {}
    time.sleep(0.3)
    with arm1.lock, arm2.lock:
        after = [c for arm in (arm1, arm2) for t, c in arm.commands if t > t_jump]
    assert any(np.all(c == 0.0) for c in after), 'both arms were not held'
    assert max(np.abs(c).max() for c in after) <= 1.5 * peak + 1e-6
    rig.wait(lambda: moving(arm2), 10.0, 'commands to resume')


@pytest.mark.parametrize('offset_s', [-10.0, 3600.0])
def test_a_state_stamped_long_ago_or_in_the_future_is_not_fresh(rig_factory, offset_s):
    rig = rig_factory(EXP1)
    arm1, arm2 = rig.arms['arm1'], rig.arms['arm2']
    rig.wait(lambda: moving(arm2), 20.0, 'arm 2 to be commanded')
    stops = rig.controller.loop.supervisor.stops
    arm1.stamp_offset_s = offset_s
    rig.wait(lambda: rig.controller.loop.supervisor.stops > stops, 5.0, 'a safety stop')
    time.sleep(0.2)
    with arm1.lock, arm2.lock:
        assert np.all(arm1.commands[-1][1] == 0.0) and np.all(arm2.commands[-1][1] == 0.0)
    assert rig.controller.loop.stale_states > 10 and 'state lost' in rig.controller.loop.last_reason
    arm1.stamp_offset_s = 0.0
    rig.wait(lambda: moving(arm2), 10.0, 'commands to resume')


def test_no_command_moves_before_both_arms_report(rig_factory):
    rig = rig_factory(EXP1)
    arm1 = rig.arms['arm1']
    rig.arms['arm2'].publishing = False
    time.sleep(1.0)
    with arm1.lock:
        assert arm1.commands and all(np.all(c == 0.0) for _, c in arm1.commands)


@pytest.mark.parametrize('params,match', [
    ({'rate_hz': 0.0}, 'rate_hz'),
    ({'priority': 'lexicographic'}, 'priority'),
    ({'gains.task_kp': -1.0}, 'task_kp'),
    ({'weights': [1.0, 2.0]}, 'weights'),
    ({'stale_cycles': 0}, 'stale_cycles'),
    ({'realtime_priority': 100}, 'realtime_priority'),
    ({'closure_ramp_s': -0.1}, 'closure_ramp_s'),
    ({'discovery_settle_s': -1.0}, 'discovery_settle_s'),
])
def test_bad_parameters_are_refused_naming_them(params, match):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        overrides = [Parameter('scenario_file', value=str(EXP1))] + [Parameter(k, value=v) for k, v in params.items()]
        with pytest.raises(ConfigError, match=match):
            ControllerNode(context=context, parameter_overrides=overrides)
    finally:
        rclpy.try_shutdown(context=context)


def test_missing_scenario_file_parameter_is_an_error():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(Exception, match='scenario_file'):
            ControllerNode(context=context)
    finally:
        rclpy.try_shutdown(context=context)


def test_integer_values_of_float_parameters_are_taken():
    """`--set vm_controller.gains.task_kp:=10` or `rate_hz: 250` in a params file: YAML gives ints."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = None
    try:
        overrides = [Parameter('scenario_file', value=str(EXP1)), Parameter('gains.task_kp', value=10),
                     Parameter('rate_hz', value=250), Parameter('weights', value=[1] * 17)]
        node = ControllerNode(context=context, parameter_overrides=overrides)
        assert node.setup.rate_hz == 250.0 and node.setup.scenario.controller.gains.task_kp == 10.0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_string_for_a_float_parameter_is_refused():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        overrides = [Parameter('scenario_file', value=str(EXP1)), Parameter('gains.task_kp', value='fast')]
        with pytest.raises(ConfigError, match='gains.task_kp: expected a number'):
            ControllerNode(context=context, parameter_overrides=overrides)
    finally:
        rclpy.try_shutdown(context=context)


def test_realtime_priority_puts_the_control_ticks_and_the_dds_threads_under_sched_fifo():
    """The vm-controller process's tick thread (named vm-ticks) runs SCHED_FIFO at the priority and
    every other thread (DDS delivers the joint states there) 5 below; or, where the user may not, all keep
    normal scheduling and it says so."""
    exe = pathlib.Path(sys.executable).parent / 'vm-controller'
    cmd = [str(exe), '--ros-args', '-p', f'scenario_file:={EXP1}', '-p', 'realtime_priority:=30']
    allowed = fifo_allowed()
    at_30: list[str] = []

    def all_fifo(policies) -> bool:
        if len(policies) <= 3 or not all(policy == os.SCHED_FIFO for policy, _ in policies.values()):
            return False
        top = [tid for tid, (_, prio) in policies.items() if prio == 30]
        at_30[:] = [_comm(tid) for tid in top]
        return at_30 == [TICKS_THREAD]

    # without the privilege: until the node's DDS threads exist (it is built), then its warning is out
    policies, out, code = run_and_watch(cmd, all_fifo if allowed else (lambda p: len(p) > 3))
    if allowed:
        assert at_30 == [TICKS_THREAD], (policies, at_30, out)
        assert sorted({prio for _, prio in policies.values()}) == [25, 30], policies
    assert code == 0, out
    assert ('control ticks keep normal scheduling: SCHED_FIFO 30 refused' in out) != allowed, out


def _comm(tid: int) -> str:
    """The OS name of thread ``tid`` (of any process: /proc/<tid> names the thread too)."""
    try:
        return pathlib.Path(f'/proc/{tid}/comm').read_text().strip()
    except OSError:
        return ''


def test_state_messages_are_what_the_conversions_build():
    """The controller's refilled state messages deserialize to what vm_msgs_py.conversions would build."""
    import pinocchio as pin
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from vm_control.nodes.controller_node import _StateMessages
    from vm_msgs_py.conversions import arrays_to_joint_state, float64_array_to_msg, matrix_to_pose_stamped
    from vm_msgs_py.topics import CONTROLLER_ERROR_FIELDS
    names = ['x', 'y', 'z']
    m = _StateMessages(names, 'arm1_base')
    rng = np.random.default_rng(3)
    for _ in range(20):
        stamp = int(rng.integers(0, 2**31 * 10**9))      # header stamps: int32 seconds
        x = rng.normal(size=3)
        assert deserialize_message(m.joints(m.mechanism_actual, x, stamp), JointState) == \
            arrays_to_joint_state(names, x, stamp_ns=stamp)
        T = pin.SE3.Random().homogeneous
        assert deserialize_message(m.pose(m.closure_reference, T, stamp), PoseStamped) == \
            matrix_to_pose_stamped(T, 'arm1_base', stamp)
        errors = rng.normal(size=len(CONTROLLER_ERROR_FIELDS))
        m.errors.fill('data', errors)
        assert deserialize_message(m.errors.bytes(), Float64MultiArray) == float64_array_to_msg(errors, ('errors',))
