"""``vm-controller``: node ``vm_controller`` -- the virtual-mechanism controller on ROS 2 topics.

Each tick (500 Hz on the monotonic clock, also under use_sim_time, run by a thread of its own: an
executor timer costs four times its CPU) takes both arms' ``joint_states``, their ``fri_status``
and the base's ``/base/odom`` from polled subscriptions (vm_msgs_py.polled: no executor callback
per message; the node's executor only serves parameters and services). Every state waiting
is checked -- finite, inside the robot's limits, no jump faster than the joint can move
(vm_control.method.state_check): a bad one is counted in ``rejected_inputs`` and holds both arms; one
stamped more than ``loss_after_s`` ago or from the future is not fresh (``stale_states``) -- and
the newest good one is the arm's state. A tick without a new state runs from the state predicted
by what it commanded: a gap shorter than ``loss_after_s`` is bridged (SafetySupervisor). It runs
``VmController.step``; publishes both arms' ``velocity_controller/commands`` (pre-serialized,
vm_msgs_py.serialized) and, every ``state_divider`` ticks, its own state (mechanism
reference/actual, closure reference/actual, errors). The scenario file gives robots, grasps,
mechanism, trajectory and controller settings; parameters override the controller settings.
The ``SafetySupervisor`` decides when commands may move the arms (the first time no sooner than
``discovery_settle_s`` after the node started: by then every DDS endpoint of a launch has matched, and
the stall a late match causes comes before the arms move). Where arm 2 rides on a base, the
controller is the base's heartbeat (``/base/motion_enable``: true while it runs the task, false
while it holds, at every change and every ``state_divider`` ticks): the base moves only while it
hears true, so it starts with the task and stops when the controller stops or dies. An arm its
bridge reports pushed and compliant (fri_status ``pushed``, ``compliant``, ``commanded_position``:
experiment 1) is run on what was commanded to it until it is back near that command
(``_compliance``): no windup, no ringing; a commanded position far from what the controller itself
commanded is no bridge's, and refused.

Every input has one producer (``producers.<arm>``: the arm's bridge, ``producers.base``: the base;
vm_msgs_py.producers): while any other publisher is on one of its topics, what is taken from it is
refused and counted (``rejected_inputs``), both arms and the base hold, and the log names every
producer.
"""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from vm_control.nodes.controller_setup import ControllerSetup, declare_and_build
from vm_control.errors import VmError
from vm_control.method.state_check import JointStateCheck
from vm_control.method.supervisor import SafetySupervisor
from vm_msgs_py.conversions import (arrays_to_joint_state, float64_array_to_msg, joint_state_to_arrays,
                                    matrix_to_pose_stamped, odometry_to_matrix_twist, rotation_to_quaternion,
                                    status_numbers)
from vm_msgs_py.node_runner import run_node
from vm_msgs_py.polled import PolledSubscription
from vm_msgs_py.producers import ProducerCheck
from vm_msgs_py.serialized import SerializedTemplate
from vm_msgs_py.tap import TapWriter
from vm_msgs_py.realtime import make_thread_realtime, name_this_thread, realtime_rest_of_process
from vm_msgs_py.errors import VmMsgsError
from vm_msgs_py.topics import CONTROLLER_ERROR_FIELDS, publisher_qos_profile, qos_profile, topic_name, topic_spec

_COMMAND_STATES = {'CMD', 'COMMAND', 'FRI_STATE_CMD', '2'}
_POOR_QUALITY = {'BAD', 'UNACCEPTABLE'}
# joint states kept between two ticks: every one is checked (a NaN is never overwritten unseen),
# the newest good one is used; 2 ms ticks see 1, a stalled tick a short backlog
STATE_DEPTH = 10
TICKS_THREAD = 'vm-ticks'      # the OS name of the thread that runs the control ticks


class ControllerNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('vm_controller', **kwargs)
        self.setup: ControllerSetup = declare_and_build(self)
        s = self.setup
        self.controller = s.controller
        self.period_s = 1.0 / s.rate_hz
        self.supervisor = SafetySupervisor(self.period_s, s.stale_cycles, s.resume_ramp_s, s.require_command_mode,
                                           closure_ramp_s=s.closure_ramp_s, loss_after_s=s.loss_after_s,
                                           not_before_s=time.monotonic() + s.discovery_settle_s)
        self.q = {}                   # the newest measured state of each arm [rad]
        self.q_pred = {}              # ... advanced by the commands sent since it arrived [rad]
        self.q_stamp_s = {'arm1': 0.0, 'arm2': 0.0}   # header stamp of each newest measured state [s]
        self.fresh: set[str] = set()  # arms whose state arrived since the last tick
        # arms pushed while their bridge holds them compliant (experiment 1): commanded, not tracked
        self.commanded: set[str] = set()
        self.pushed: set[str] = set()
        self.dq_sent = {}             # the last command of each arm [rad/s]
        self.rejected = 0             # joint states / odometry refused: malformed, non-finite, implausible
        self.stale_states = 0         # joint states not taken as fresh: stamped too long ago or in the future
        self.started = False
        self.tau_s = 0.0              # trajectory time: advances only while commands run
        self.last_tick_s: float | None = None
        self.ticks = 0
        self.commands_published = 0   # commands published to each arm (the bag is checked against it)
        self.last_reason = ''
        self.odom: tuple[np.ndarray, np.ndarray, float] | None = None
        self.step_s = 0.0

        self.cmd_pubs = {}
        self.cmd_taps: dict[str, TapWriter] = {}
        self.arms = (('arm1', s.scenario.arm1), ('arm2', s.scenario.arm2))
        self.state_subs: dict[str, PolledSubscription] = {}
        self.status_subs: dict[str, PolledSubscription] = {}
        self.odom_sub: PolledSubscription | None = None
        self.state_checks = {key: JointStateCheck(arm.model.q_lower, arm.model.q_upper, arm.model.dq_max,
                                                  max_age_s=s.loss_after_s) for key, arm in self.arms}
        for key, arm in self.arms:
            ns = arm.namespace
            self.supervisor.add_source(key, needs_command_mode=True)
            self.state_subs[key] = PolledSubscription(
                self, JointState, topic_name('joint_states', ns),
                qos_profile(topic_spec('joint_states').qos_kind, depth=STATE_DEPTH))
            self.status_subs[key] = PolledSubscription(self, DiagnosticArray, topic_name('fri_status', ns),
                                                       qos_profile(topic_spec('fri_status').qos_kind))
            self.cmd_pubs[key] = self.create_publisher(Float64MultiArray, topic_name('velocity_commands', ns),
                                                       publisher_qos_profile(topic_spec('velocity_commands').qos_kind))
            self.cmd_taps[key] = TapWriter(self, topic_name('velocity_commands', ns))   # the recorder's copy
        self.base_enable = None
        if s.use_odometry:
            self.supervisor.add_source('base', needs_command_mode=False, stale_after_s=s.odom_timeout_s)
            self.odom_sub = PolledSubscription(self, Odometry, topic_name('base_odom'),
                                               qos_profile(topic_spec('base_odom').qos_kind, depth=STATE_DEPTH))
            self.base_enable = self.create_publisher(Bool, topic_name('base_motion_enable'),
                                                     publisher_qos_profile(topic_spec('base_motion_enable').qos_kind))
        # (label, subscription's check): the one producer of every input (vm_msgs_py.producers)
        self.producer_checks = {(key, topic): ProducerCheck(self, subs[key].subscription, s.producers[key])
                                for key, _ in self.arms
                                for topic, subs in (('joint_states', self.state_subs), ('fri_status', self.status_subs))}
        if self.odom_sub is not None:
            self.producer_checks[('base', 'odom')] = ProducerCheck(self, self.odom_sub.subscription, s.producers['base'])
        self.enabled: bool | None = None  # the base's heartbeat last sent
        self.beats = 0
        self.holds = 0
        self.state_pubs = {key: self.create_publisher(cls, topic_name(key), qos_profile(topic_spec(key).qos_kind))
                           for key, cls in (('mechanism_reference', JointState), ('mechanism_actual', JointState),
                                            ('closure_reference', _pose_stamped()),
                                            ('closure_actual', _pose_stamped()),
                                            ('controller_errors', Float64MultiArray))}
        self.state_msgs = _StateMessages(s.task_names, s.base1_frame)
        # velocity perturbations of the scenario (paper 5.2): added in their task phase, published as applied
        self.perturbations = s.scenario.perturbations
        self.applied = {key: np.zeros(arm.model.nq) for key, arm in self.arms}
        if self.perturbations:
            names = [f'{key}/{j}' for key, arm in self.arms for j in arm.model.joint_names]
            self.perturbation_pub = self.create_publisher(JointState, topic_name('perturbation'),
                                                          qos_profile(topic_spec('perturbation').qos_kind))
            self.perturbation_msg = SerializedTemplate(
                arrays_to_joint_state(names, dq=np.zeros(len(names))),
                ('velocity',), stamp=True)
        # one serialized command per arm, refilled every tick (the layout stays: see vm_msgs_py.serialized)
        self.cmd_msgs = {key: SerializedTemplate(float64_array_to_msg(np.zeros(arm.model.nq)), ['data'])
                         for key, arm in self.arms}
        self.zero = {key: msg.bytes() for key, msg in self.cmd_msgs.items()}
        self.get_logger().info(f'{s.scenario.name}: {s.rate_hz:g} Hz, priority {s.priority}, '
                               f'closure reference from {"/base/odom" if s.use_odometry else "the scenario (fixed)"}')
        self.failure: BaseException | None = None    # what ended the control loop (vm_msgs_py.node_runner)
        self._stop_ticks = threading.Event()
        self._ticks_thread = threading.Thread(target=self._run_ticks, name=TICKS_THREAD, daemon=True)
        self._ticks_thread.start()

    # ---- the control loop ----
    def _run_ticks(self) -> None:
        """A tick every period on the monotonic clock (wall time also under use_sim_time: the arms
        keep it); a tick that comes late is not repeated, the next one is on the grid again."""
        name_this_thread(TICKS_THREAD)
        if self.setup.realtime_priority:
            refused = make_thread_realtime(self.setup.realtime_priority)
            if refused:
                self.get_logger().warning(f'control ticks keep normal scheduling: {refused}')
        period, stop, sleep, clock = self.period_s, self._stop_ticks, time.sleep, time.monotonic
        deadline = clock()
        try:
            while not stop.is_set():
                deadline += period
                now = clock()
                if deadline <= now:                # overran: skip to the next grid point
                    deadline += math.ceil((now - deadline) / period) * period
                sleep(deadline - now)
                if not stop.is_set():
                    self._tick()
        except Exception as exc:  # noqa: BLE001 -- reported by the process's main thread, which exits 1
            self.failure = exc
            self.get_logger().fatal(f'control loop failed: {type(exc).__name__}: {exc}')
            self._stop_motion()

    def _stop_motion(self) -> None:
        """Zero commands and a false motion enable: the bridges and the base hold at once, not at their watchdogs."""
        for key in self.cmd_pubs:
            self.cmd_pubs[key].publish(self.zero[key])
        if self.base_enable is not None:
            self.base_enable.publish(Bool(data=False))

    def _stop_loop(self) -> None:
        self._stop_ticks.set()
        if self._ticks_thread.is_alive() and threading.current_thread() is not self._ticks_thread:
            self._ticks_thread.join(timeout=2.0)

    # ---- inputs ----
    def _take(self, key: str, topic: str, sub: PolledSubscription) -> list:
        """Every message waiting on ``sub``, or none when its topic has another producer than its own
        (checked after the take: what was taken came while the check held); refused ones are counted."""
        taken = list(iter(sub.take, None))
        check = self.producer_checks[(key, topic)]
        problem = check.check()
        if self.supervisor.fault(f'{key} {topic}', problem):
            self._say_producer(problem, check)
        if problem and taken:
            if check.foreign:                 # another producer's messages among them: counted
                check.refuse(len(taken))
                self.rejected += len(taken)
            return []                         # (no producer named yet: a wait at start-up, not counted)
        return taken

    def _say_producer(self, problem: str, check: ProducerCheck) -> None:
        log = self.get_logger()
        if not problem:
            log.info(f'{check.topic}: served by {check.latched[0]} alone')
        elif check.foreign:
            log.error(f'{problem}: both arms and the base held (refused so far: {check.refused})')
        else:
            log.info(f'waiting for the producer: {problem}')

    def _take_joint_states(self) -> None:
        """Check every joint state that arrived since the last tick; the newest good one is the state."""
        taken = [(key, arm, got) for key, arm in self.arms
                 for got in self._take(key, 'joint_states', self.state_subs[key])]
        if not taken:
            return
        now_ns, mono_s = time.time_ns(), time.monotonic()
        clock_s = self.get_clock().now().nanoseconds * 1e-9      # after the takes: no stamp is newer
        for key, arm, got in taken:
            self._joint_state(key, arm, got.msg, mono_s - got.age_s(now_ns), clock_s)

    def _joint_state(self, key: str, arm, msg: JointState, arrival_s: float, clock_s: float) -> None:
        stamp = msg.header.stamp
        stamp_s = stamp.sec + stamp.nanosec * 1e-9
        try:
            q, _, _ = joint_state_to_arrays(msg, arm.model.joint_names)
            arm.model.check_q(q, f'{key} joint_states')
            self.state_checks[key].check(q, stamp_s)
        except (VmMsgsError, ValueError) as exc:      # ImplausibleStateError is a ValueError
            self.rejected += 1
            self.supervisor.rejected(key, f'bad joint state rejected: {exc}')
            self.get_logger().error(f'{key}: joint state rejected: {exc}', throttle_duration_sec=1.0)
            return
        problem = self.state_checks[key].stamp_problem(stamp_s, clock_s)
        if problem:                                   # no news about the arm now: not fresh
            self.stale_states += 1
            self.get_logger().error(f'{key}: joint state not taken as fresh: {problem}', throttle_duration_sec=1.0)
            return
        self.q[key] = q
        if key in self.commanded and key not in self.pushed and \
                float(np.abs(q - self.q_pred[key]).max()) < RETRACK_RAD:
            self.commanded.discard(key)           # back where it is commanded: tracked again
            self.get_logger().info(f'{key} back within {RETRACK_RAD} rad of its command: tracked again')
        if key not in self.commanded or key not in self.q_pred:
            self.q_pred[key] = q
        self.q_stamp_s[key] = stamp_s
        self.fresh.add(key)
        self.supervisor.arrived(key, arrival_s)

    def _take_status_and_odometry(self) -> None:
        for key, sub in self.status_subs.items():
            for got in self._take(key, 'fri_status', sub):
                self._fri_status(key, got.msg)
        if self.odom_sub is not None:
            now_ns, mono_s = time.time_ns(), time.monotonic()
            for got in self._take('base', 'odom', self.odom_sub):
                self._odometry(got.msg, mono_s - got.age_s(now_ns))

    def _fri_status(self, key: str, msg: DiagnosticArray) -> None:
        """The bridge's ``command_mode`` ('true' while the KRC is in CMD with drives on), else ``state``;
        an FRI ``quality`` below OK (BAD, UNACCEPTABLE) counts as out of command mode."""
        for status in msg.status:
            values = {kv.key.lower(): kv.value.strip() for kv in status.values}
            self._compliance(key, values.get('compliant', 'false').lower() == 'true',
                             values.get('pushed', 'false').lower() == 'true', values.get('commanded_position'))
            quality_ok = values.get('quality', 'OK').upper() not in _POOR_QUALITY
            if 'command_mode' in values:
                self.supervisor.command_mode(key, values['command_mode'].lower() == 'true' and quality_ok)
                return
            if 'state' in values:
                self.supervisor.command_mode(key, values['state'].upper() in _COMMAND_STATES and quality_ok)
                return

    def _compliance(self, key: str, compliant: bool, pushed: bool, commanded: str | None) -> None:
        """While a bridge's arm is pushed and compliant (experiment 1: the stiffness dropped), the
        controller closes its loop on what it commanded that arm (the bridge's ``commanded_position``,
        sent at once when the push starts), not on where the push moves it: the push is resisted by
        the arm's impedance alone, and the command does not wind up ahead of the pushed arm (which
        would spring past the task on release and ring). Once the push is over and the arm is back
        within RETRACK_RAD of its command, the measured state is taken again (``_joint_state``); the
        stiffness may still be rising then, and feedback takes up the lag of a soft arm."""
        if pushed:
            self.pushed.add(key)
        else:
            self.pushed.discard(key)
        if compliant and pushed:
            if key not in self.commanded:
                self.commanded.add(key)
                self.get_logger().info(f'{key} pushed, compliant: commanded, not tracked')
            q_cmd = status_numbers(commanded, len(self.q_pred[key])) if key in self.q_pred else None
            if q_cmd is not None and self._plausible_command(key, q_cmd):
                self.q_pred[key] = q_cmd
        elif not compliant and key in self.commanded:
            self.commanded.discard(key)
            if key in self.q:
                self.q_pred[key] = self.q[key]
            self.get_logger().info(f'{key} stiff again: tracked on its measured state')

    def _plausible_command(self, key: str, q_cmd: np.ndarray) -> bool:
        """The bridge's commanded position integrates this controller's own commands: far from where they
        took the arm (``q_pred``), it is no bridge's -- refused, counted, and both arms held."""
        off = float(np.abs(q_cmd - self.q_pred[key]).max())
        if off <= STATUS_COMMAND_TOLERANCE_RAD:
            return True
        self.rejected += 1
        why = (f'fri_status commanded_position {off:.3f} rad from what the controller commanded '
               f'(tolerance {STATUS_COMMAND_TOLERANCE_RAD} rad): not taken')
        self.supervisor.rejected(key, why)
        self.get_logger().error(f'{key}: {why}', throttle_duration_sec=1.0)
        return False

    def _odometry(self, msg: Odometry, arrival_s: float) -> None:
        try:
            T, twist = odometry_to_matrix_twist(msg)
        except VmMsgsError as exc:
            self.rejected += 1
            self.supervisor.rejected('base', f'bad odometry rejected: {exc}')
            self.get_logger().error(f'base: odometry rejected: {exc}', throttle_duration_sec=1.0)
            return
        self.odom = (T, twist, arrival_s)
        self.supervisor.arrived('base', arrival_s)

    # ---- the control cycle ----
    def _tick(self) -> None:
        now = time.monotonic()
        # a late tick integrates the time that passed (the trajectory keeps up with the wall clock),
        # up to the loss threshold: beyond it the supervisor has stopped the arms anyway
        dt = self.period_s if self.last_tick_s is None else min(max(now - self.last_tick_s, 0.2 * self.period_s),
                                                                 max(self.setup.loss_after_s, 5.0 * self.period_s))
        self.last_tick_s = now
        self._take_status_and_odometry()
        self._take_joint_states()
        for key in (self.q_pred.keys() - self.fresh) | (self.commanded & self.q_pred.keys()):
            # no new state, or a compliant arm: where the last commands took it
            self.q_pred[key] = self.q_pred[key] + self.dq_sent.get(key, 0.0) * dt
        self.fresh.clear()
        decision = self.supervisor.tick(now)
        self._heartbeat(decision.run)
        if not decision.run:
            self._hold(decision.reason, decision.changed)
            return
        if decision.changed:
            self.get_logger().info('both arms fresh and in command mode: commands fade in'
                                   + ('' if not self.started else ' (resuming)'))
        T_ref, V_ref = self._closure_reference(now)
        q1, q2 = self.q_pred['arm1'], self.q_pred['arm2']
        if not self.started:
            self.controller.start(q1, q2, T_ref, self.setup.scenario.q0_init)
            self.started = True
        t0 = time.perf_counter()
        st = self.controller.step(self.tau_s, q1, q2, T_ref, V_ref, dt, decision.scale, decision.closure_scale)
        self.step_s = time.perf_counter() - t0
        self.tau_s += decision.scale * dt
        if not (np.isfinite(st.dq1).all() and np.isfinite(st.dq2).all()):
            self.get_logger().error('controller produced a non-finite command: holding both arms')
            self._hold('non-finite command', True)
            return
        dq_cmd = {'arm1': st.dq1, 'arm2': st.dq2}
        if self.perturbations:
            self._perturb(dq_cmd)
        for key, dq in dq_cmd.items():
            msg = self.cmd_msgs[key]
            msg.fill('data', dq)
            self._command(key, msg.bytes())
            self.dq_sent[key] = dq
        self.ticks += 1
        if self.ticks % self.setup.state_divider == 0:
            self._publish_state(st, T_ref)

    def _perturb(self, dq_cmd: dict[str, np.ndarray]) -> None:
        """Add the perturbations active at this trajectory time to the commands; keep what was applied."""
        for applied in self.applied.values():
            applied[:] = 0.0
        for p in self.perturbations:
            v = p.value(self.tau_s)
            if v is not None:
                self.applied[p.arm] += v
        for key in dq_cmd:
            dq_cmd[key] = dq_cmd[key] + self.applied[key]

    def _command(self, key: str, data: bytes) -> None:
        self.cmd_pubs[key].publish(data)
        self.cmd_taps[key].add(data)
        self.commands_published += key == 'arm2'      # both arms get one each tick, arm 2 last

    def _heartbeat(self, run: bool) -> None:
        """The base's motion enable: at once when it changes, else every ``state_divider`` ticks."""
        if self.base_enable is None:
            return
        self.beats += 1
        if run != self.enabled or self.beats % self.setup.state_divider == 0:
            self.base_enable.publish(Bool(data=run))
            self.enabled = run

    def _hold(self, reason: str, changed: bool) -> None:
        self._command('arm1', self.zero['arm1'])
        self._command('arm2', self.zero['arm2'])
        self.dq_sent.clear()
        self.holds += 1
        if changed:
            self.get_logger().warning(f'safety stop, both arms held (zero velocity): {reason}')
        elif not self.started and reason.split(' (')[0] != self.last_reason.split(' (')[0]:
            self.get_logger().info(f'waiting, both arms held (zero velocity): {reason}')
        self.last_reason = reason

    def _closure_reference(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Pose of base 2 in base 1 and its velocity: fixed, or from the odometry (extrapolated to now)."""
        sc = self.setup.scenario
        if self.odom is None:
            return sc.closure_reference(0.0)
        T_odom_base, twist_body, stamp = self.odom
        return self.setup.closure_from_odometry(T_odom_base, twist_body, now - stamp)

    def _publish_state(self, st, T_ref: np.ndarray) -> None:
        stamp_ns = self.get_clock().now().nanoseconds
        q1, q2 = self.q['arm1'], self.q['arm2']   # measured: what the object really does
        x0_actual = self.controller.vr.mechanism.task_at(self.controller.measured_q0(q1, q2, T_ref))[0]
        errors = [float(np.linalg.norm(st.x0_ref - x0_actual)), st.closure_error_m, st.closure_error_rad,
                  st.sigma_min, st.damping, self.step_s, float(self.supervisor.stops), float(self.rejected),
                  self.tau_s, float(self.supervisor.bridged_ticks), float(self.stale_states),
                  self.q_stamp_s['arm1'], self.q_stamp_s['arm2'], float(self.commands_published)]
        m, p = self.state_msgs, self.state_pubs
        p['mechanism_reference'].publish(m.joints(m.mechanism_reference, st.x0_ref, stamp_ns))
        p['mechanism_actual'].publish(m.joints(m.mechanism_actual, x0_actual, stamp_ns))
        p['closure_reference'].publish(m.pose(m.closure_reference, T_ref, stamp_ns))
        p['closure_actual'].publish(m.pose(m.closure_actual, st.T_b1_b2, stamp_ns))
        m.errors.fill('data', errors)
        p['controller_errors'].publish(m.errors.bytes())
        if self.perturbations:
            msg = self.perturbation_msg
            msg.fill('velocity', np.concatenate([self.applied['arm1'], self.applied['arm2']]))
            msg.stamp(stamp_ns)
            self.perturbation_pub.publish(msg.bytes())


    def destroy_node(self) -> None:
        if hasattr(self, '_stop_ticks'):
            self._stop_loop()
            self._stop_motion()
        for tap in self.cmd_taps.values():
            tap.close()              # the recorder gets the last commands too
        for sub in (*self.state_subs.values(), *self.status_subs.values(), self.odom_sub):
            if sub is not None:
                sub.destroy()
        super().destroy_node()


def _pose_stamped():
    from geometry_msgs.msg import PoseStamped
    return PoseStamped


_POSE_FIELDS = tuple(f'pose.{part}' for part in ('position.x', 'position.y', 'position.z', 'orientation.x',
                                                 'orientation.y', 'orientation.z', 'orientation.w'))


class _StateMessages:
    """The node's state messages, serialized once and refilled (vm_msgs_py.serialized): five of them
    every ``state_divider`` ticks cost a tenth of the tick's CPU when built and serialized anew."""

    def __init__(self, task_names, frame_id: str) -> None:
        zeros = np.zeros(len(task_names))
        self.mechanism_reference, self.mechanism_actual = (
            SerializedTemplate(arrays_to_joint_state(task_names, zeros), ('position',), stamp=True) for _ in range(2))
        self.closure_reference, self.closure_actual = (
            SerializedTemplate(matrix_to_pose_stamped(np.eye(4), frame_id), stamp=True, scalars=_POSE_FIELDS)
            for _ in range(2))
        self.errors = SerializedTemplate(float64_array_to_msg(np.zeros(len(CONTROLLER_ERROR_FIELDS)),
                                                              labels=('errors',)), ('data',))

    @staticmethod
    def joints(template: SerializedTemplate, positions: np.ndarray, stamp_ns: int) -> bytes:
        template.fill('position', positions)
        template.stamp(stamp_ns)
        return template.bytes()

    @staticmethod
    def pose(template: SerializedTemplate, T: np.ndarray, stamp_ns: int) -> bytes:
        template.set_scalars((*T[:3, 3].tolist(), *rotation_to_quaternion(T)))
        template.stamp(stamp_ns)
        return template.bytes()


def _controller_process() -> ControllerNode:
    """The node of a vm-controller process: with ``realtime_priority``, its DDS threads real-time too,
    just below the executor thread (a state waiting in a preempted DDS thread is a stale state)."""
    node = ControllerNode()
    refused = realtime_rest_of_process(node.setup.realtime_priority)
    if refused:
        node.get_logger().warning(f'the DDS threads keep normal scheduling: {refused}')
    return node


# [rad] a pushed arm back this close to its command (every joint) is tracked on its measured state again
RETRACK_RAD = 0.005
# [rad] how far a bridge's commanded_position may be from what the controller commanded: the bridge's
# clamps and the status's delay (a few cycles at <= 2 rad/s: < 0.02 rad) fit; a forged q + 0.2 does not
STATUS_COMMAND_TOLERANCE_RAD = 0.05
# the tick thread must not wait a default 5 ms for the GIL whenever the executor thread has work
GIL_SWITCH_INTERVAL_S = 0.0005


def main(args: list[str] | None = None) -> int:
    return run_node(_controller_process, 'vm_controller', (VmError, VmMsgsError), args,
                    switch_interval_s=GIL_SWITCH_INTERVAL_S)


if __name__ == '__main__':
    sys.exit(main())
