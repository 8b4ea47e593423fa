"""``vm-controller``: node ``vm_controller`` -- the virtual-mechanism controller on ROS 2 topics.

Subscribes both arms' ``joint_states`` and ``fri_status`` and, when arm 2 rides on a base,
``/base/odom``; runs ``VmController.step`` on a timer (default 500 Hz); publishes both arms'
``velocity_controller/commands`` and, every ``state_divider`` ticks, its own state (mechanism
reference/actual, closure reference/actual, errors). The scenario file gives robots, grasps,
mechanism, trajectory and controller settings; parameters override the controller settings.
The ``SafetySupervisor`` decides when commands may move the arms.
"""

from __future__ import annotations

import array
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vm_control.controller_setup import ControllerSetup, declare_and_build
from vm_control.errors import VmError
from vm_control.supervisor import SafetySupervisor
from vm_msgs_py.conversions import (arrays_to_joint_state, float64_array_to_msg, joint_state_to_arrays,
                                    matrix_to_pose_stamped, odometry_to_matrix_twist)
from vm_msgs_py.node_runner import run_node
from vm_msgs_py.realtime import make_thread_realtime, realtime_rest_of_process
from vm_msgs_py.errors import VmMsgsError
from vm_msgs_py.topics import qos_profile, topic_name, topic_spec

_COMMAND_STATES = {'CMD', 'COMMAND', 'FRI_STATE_CMD', '2'}


class ControllerNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('vm_controller', **kwargs)
        self.setup: ControllerSetup = declare_and_build(self)
        s = self.setup
        self.controller = s.controller
        self.period_s = 1.0 / s.rate_hz
        self.supervisor = SafetySupervisor(self.period_s, s.stale_cycles, s.resume_ramp_s, s.require_command_mode,
                                           closure_ramp_s=s.closure_ramp_s)
        self.q = {}
        self.rejected = 0
        self.started = False
        self.tau_s = 0.0              # trajectory time: advances only while commands run
        self.last_tick_s: float | None = None
        self.ticks = 0
        self.last_reason = ''
        self.odom: tuple[np.ndarray, np.ndarray, float] | None = None
        self.step_s = 0.0

        self.cmd_pubs = {}
        for key, arm in (('arm1', s.scenario.arm1), ('arm2', s.scenario.arm2)):
            ns = arm.namespace
            self.supervisor.add_source(key, needs_command_mode=True)
            self.create_subscription(JointState, topic_name('joint_states', ns), self._joint_state_cb(key, arm),
                                     qos_profile(topic_spec('joint_states').qos_kind))
            self.create_subscription(DiagnosticArray, topic_name('fri_status', ns), self._status_cb(key),
                                     qos_profile(topic_spec('fri_status').qos_kind))
            self.cmd_pubs[key] = self.create_publisher(Float64MultiArray, topic_name('velocity_commands', ns),
                                                       qos_profile(topic_spec('velocity_commands').qos_kind))
        if s.use_odometry:
            self.supervisor.add_source('base', needs_command_mode=False, stale_after_s=s.odom_timeout_s)
            self.create_subscription(Odometry, topic_name('base_odom'), self._odom_cb,
                                     qos_profile(topic_spec('base_odom').qos_kind))
        self.state_pubs = {key: self.create_publisher(cls, topic_name(key), qos_profile(topic_spec(key).qos_kind))
                           for key, cls in (('mechanism_reference', JointState), ('mechanism_actual', JointState),
                                            ('closure_reference', _pose_stamped()),
                                            ('closure_actual', _pose_stamped()),
                                            ('controller_errors', Float64MultiArray))}
        self.zero = {key: float64_array_to_msg(np.zeros(arm.model.nq))
                     for key, arm in (('arm1', s.scenario.arm1), ('arm2', s.scenario.arm2))}
        # one message per arm, refilled every tick (the layout stays; ~10x cheaper than a new message)
        self.cmd_msgs = {key: float64_array_to_msg(np.zeros(arm.model.nq))
                         for key, arm in (('arm1', s.scenario.arm1), ('arm2', s.scenario.arm2))}
        self.timer = self.create_timer(self.period_s, self._tick)
        if s.realtime_priority:
            # the executor thread runs the ticks (and the timer thread the executor starts inherits it)
            refused = make_thread_realtime(s.realtime_priority)
            if refused:
                self.get_logger().warning(f'control ticks keep normal scheduling: {refused}')
        self.get_logger().info(f'{s.scenario.name}: {s.rate_hz:g} Hz, priority {s.priority}, '
                               f'closure reference from {"/base/odom" if s.use_odometry else "the scenario (fixed)"}')

    # ---- inputs ----
    def _joint_state_cb(self, key: str, arm):
        names = arm.model.joint_names

        def callback(msg: JointState) -> None:
            try:
                q, _, _ = joint_state_to_arrays(msg, names)
                arm.model.check_q(q, f'{key} joint_states')
            except (VmMsgsError, ValueError) as exc:
                self.rejected += 1
                self.supervisor.rejected(key, f'bad joint state rejected: {exc}')
                self.get_logger().error(f'{key}: joint state rejected: {exc}', throttle_duration_sec=1.0)
                return
            self.q[key] = q
            self.supervisor.arrived(key, time.monotonic())
        return callback

    def _status_cb(self, key: str):
        """The bridge's ``command_mode`` ('true' while the KRC is in CMD with drives on), else ``state``."""
        def callback(msg: DiagnosticArray) -> None:
            for status in msg.status:
                values = {kv.key.lower(): kv.value.strip() for kv in status.values}
                if 'command_mode' in values:
                    self.supervisor.command_mode(key, values['command_mode'].lower() == 'true')
                    return
                if 'state' in values:
                    self.supervisor.command_mode(key, values['state'].upper() in _COMMAND_STATES)
                    return
        return callback

    def _odom_cb(self, msg: Odometry) -> None:
        try:
            T, twist = odometry_to_matrix_twist(msg)
        except VmMsgsError as exc:
            self.rejected += 1
            self.supervisor.rejected('base', f'bad odometry rejected: {exc}')
            self.get_logger().error(f'base: odometry rejected: {exc}', throttle_duration_sec=1.0)
            return
        now = time.monotonic()
        self.odom = (T, twist, now)
        self.supervisor.arrived('base', now)

    # ---- the control cycle ----
    def _tick(self) -> None:
        now = time.monotonic()
        dt = self.period_s if self.last_tick_s is None else min(max(now - self.last_tick_s, 0.2 * self.period_s),
                                                                 5.0 * self.period_s)
        self.last_tick_s = now
        decision = self.supervisor.tick(now)
        if not decision.run:
            self._hold(decision.reason, decision.changed)
            return
        if decision.changed:
            self.get_logger().info('both arms fresh and in command mode: commands fade in'
                                   + ('' if not self.started else ' (resuming)'))
        T_ref, V_ref = self._closure_reference(now)
        q1, q2 = self.q['arm1'], self.q['arm2']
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
        for key, dq in (('arm1', st.dq1), ('arm2', st.dq2)):
            msg = self.cmd_msgs[key]
            msg.data = array.array('d', dq.tobytes())
            self.cmd_pubs[key].publish(msg)
        self.ticks += 1
        if self.ticks % self.setup.state_divider == 0:
            self._publish_state(st, T_ref)

    def _hold(self, reason: str, changed: bool) -> None:
        self.cmd_pubs['arm1'].publish(self.zero['arm1'])
        self.cmd_pubs['arm2'].publish(self.zero['arm2'])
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
        names = self.setup.task_names
        p = self.state_pubs
        p['mechanism_reference'].publish(arrays_to_joint_state(names, st.x0_ref, stamp_ns=stamp_ns))
        q1, q2 = self.q['arm1'], self.q['arm2']
        x0_actual = self.controller.vr.mechanism.task_at(self.controller.measured_q0(q1, q2, T_ref))[0]
        p['mechanism_actual'].publish(arrays_to_joint_state(names, x0_actual, stamp_ns=stamp_ns))
        frame = self.setup.base1_frame
        p['closure_reference'].publish(matrix_to_pose_stamped(T_ref, frame, stamp_ns))
        p['closure_actual'].publish(matrix_to_pose_stamped(st.T_b1_b2, frame, stamp_ns))
        errors = [float(np.linalg.norm(st.x0_ref - x0_actual)), st.closure_error_m, st.closure_error_rad,
                  st.sigma_min, st.damping, self.step_s, float(self.supervisor.stops), float(self.rejected)]
        p['controller_errors'].publish(float64_array_to_msg(np.array(errors), labels=('errors',)))


def _pose_stamped():
    from geometry_msgs.msg import PoseStamped
    return PoseStamped


def _controller_process() -> ControllerNode:
    """The node of a vm-controller process: with ``realtime_priority``, its DDS threads real-time too,
    just below the executor thread (a state waiting in a preempted DDS thread is a stale state)."""
    node = ControllerNode()
    refused = realtime_rest_of_process(node.setup.realtime_priority)
    if refused:
        node.get_logger().warning(f'the DDS threads keep normal scheduling: {refused}')
    return node


def main(args: list[str] | None = None) -> int:
    return run_node(_controller_process, 'vm_controller', (VmError, VmMsgsError), args)


if __name__ == '__main__':
    sys.exit(main())
