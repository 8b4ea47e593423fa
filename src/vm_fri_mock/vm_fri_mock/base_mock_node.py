"""Node ``base_mock``: the Nomad XR4000 mock (vm_fri_mock.base_mock.BaseMock) behind ROS 2.

    vm-base-mock --ros-args -p mode:=circle -p circle.radius:=0.1 -p circle.period_s:=20.0
    vm-base-mock --ros-args -p heartbeat.required:=false     # alone, without a controller

Publishes nav_msgs/Odometry on ``/base/odom`` at ``rate_hz`` (100 Hz): frame_id ``odom``,
child_frame_id ``base_link``, pose in odom, twist in base_link (as nav_msgs requires); covariance
diagonals from the noise settings.

It moves only while the cell's controller runs the task: the controller publishes std_msgs/Bool on
``/base/motion_enable`` at its state rate (50 Hz), true while it commands the arms, false while it holds
them. While the newest enable is true and no older than ``heartbeat.timeout_s`` (0.1 s) the base is
enabled; otherwise it decelerates to rest within the acceleration limits and holds there, the circle's
clock paused (before the first true enable it stays at its start pose, the circle not started). A true
enable again resumes the circle as after an override (below). ``heartbeat.required: false`` enables the
base from the start: the mock alone, as before the heartbeat existed. The first enable is logged at INFO,
every hold once (WARNING if the heartbeat stopped while the base moved).

While enabled it follows geometry_msgs/Twist on ``/base/cmd_vel`` (linear.x, linear.y, angular.z in the
base frame; clamped to ``limits.*``, reached within the acceleration limits) in every mode. In mode
``cmd_vel`` only commands move it; with none for ``cmd_vel.timeout_s`` it decelerates to rest. In modes
``circle`` and ``still`` a command overrides the circle (or the still pose) for as long as commands keep
arriving -- a zero Twist decelerates the base to rest within the limits; the circle's clock pauses. With no command for ``cmd_vel.timeout_s`` the base comes to
rest, and the circle resumes from the phase where it paused, re-anchored at the rest pose (shifted by
the override's travel), its clock ramped up over ``circle.ramp_s`` or longer if the acceleration limits
need it: no jump in pose, phase or velocity. Both the override and the resume are logged once. A
non-finite Twist is refused (warned at most once a second, counted) and stops the base as a zero one
would. Each input has one producer (vm_msgs_py.producers): ``producers.motion_enable`` (default
``/vm_controller``) and ``producers.cmd_vel`` (default '': the first node that alone publishes it, latched);
a message while another publisher is on the topic is refused, counted and logged with every producer's
name, and the base holds. Names, types, QoS from vm_msgs_py.topics. Time: the node's clock, t = 0 at the first tick (or
the first message received); enables and commands are timed at their reception.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from vm_description.base_motion import BaseCircle
from vm_description.errors import ConfigError
from vm_msgs_py.conversions import se3_twist_to_odometry
from vm_msgs_py.node_runner import run_node
from vm_msgs_py.params import declare
from vm_msgs_py.producers import ProducerCheck
from vm_msgs_py.serialized import SerializedTemplate
from vm_msgs_py.topics import msg_class, publisher_qos_profile, qos_profile, topic_spec

from vm_fri_mock.base_mock import BaseConfigError, BaseLimits, BaseMock, OdomNoise


def _planar(x: float, y: float, theta: float) -> np.ndarray:
    """T_odom_base (4x4) of a planar pose."""
    T = np.eye(4)
    c, s = math.cos(theta), math.sin(theta)
    T[:2, :2] = [[c, -s], [s, c]]
    T[0, 3], T[1, 3] = x, y
    return T


class BaseMockNode(Node):
    """Raises rclpy ParameterException subclasses naming a bad parameter."""

    def __init__(self, **kwargs) -> None:
        super().__init__('base_mock', **kwargs)
        p = lambda name, default: declare(self, name, default)  # noqa: E731
        rate_hz = p('rate_hz', 100.0)
        self.frame_id, self.child_frame_id = p('frame_id', 'odom'), p('child_frame_id', 'base_link')
        circle_args = dict(radius=p('circle.radius', 0.1), period_s=p('circle.period_s', 30.0),
                           center_direction=p('circle.center_direction', math.pi / 2.0),
                           heading=p('circle.heading', 'fixed'), ramp_s=p('circle.ramp_s', 2.0))
        try:
            circle = BaseCircle(**circle_args)
        except ConfigError as err:
            raise InvalidParameterValueException('circle.*', circle_args, str(err)) from None
        try:
            self.noise = OdomNoise(p('noise.position', 0.0), p('noise.heading', 0.0),
                                   p('noise.linear_velocity', 0.0), p('noise.angular_velocity', 0.0),
                                   p('noise.seed', 0))
            limits = BaseLimits(p('limits.linear_velocity', 1.0), p('limits.angular_velocity', 1.0),
                                p('limits.linear_acceleration', 1.0), p('limits.angular_acceleration', 2.0))
            self.base = BaseMock(p('mode', 'circle'), (p('start.x', 0.0), p('start.y', 0.0), p('start.theta', 0.0)),
                                 circle, limits, p('cmd_vel.timeout_s', 0.5), self.noise,
                                 p('heartbeat.timeout_s', 0.1), p('heartbeat.required', True))
        except BaseConfigError as err:
            raise InvalidParameterValueException(err.name, err.value, err.reason) from None
        if not 0.0 < rate_hz <= 1000.0:
            raise InvalidParameterValueException('rate_hz', rate_hz, 'expected 0 < rate <= 1000 [Hz]')
        if self.base.mode == 'circle' and self.base.circle_peak[0] > limits.linear_velocity:
            self.get_logger().warning(f'the circle needs {self.base.circle_peak[0]:.3f} m/s, more than '
                                      f'limits.linear_velocity {limits.linear_velocity} (not applied to circles)')
        spec = topic_spec('base_odom')
        self.pub = self.create_publisher(msg_class(spec.msg_type), spec.pattern, publisher_qos_profile(spec.qos_kind))
        self.odom = self._odometry_template()
        spec = topic_spec('base_cmd_vel')
        sub = self.create_subscription(msg_class(spec.msg_type), spec.pattern, self._on_cmd_vel,
                                       qos_profile(spec.qos_kind))
        self.cmd_vel_check = ProducerCheck(self, sub, p('producers.cmd_vel', ''))
        spec = topic_spec('base_motion_enable')
        sub = self.create_subscription(msg_class(spec.msg_type), spec.pattern, self._on_enable,
                                       qos_profile(spec.qos_kind))
        self.enable_check = ProducerCheck(self, sub, p('producers.motion_enable', '/vm_controller'))
        self._producer_problems = {self.cmd_vel_check.topic: '', self.enable_check.topic: ''}
        self.t0_ns = None
        self._moving = False              # the newest odometry had a nonzero twist
        self.create_timer(1.0 / rate_hz, self._tick)
        gate = (f'moves only while {spec.pattern} is true (heartbeat.timeout_s {self.base.heartbeat_timeout_s:g} s)'
                if self.base.heartbeat_required else 'heartbeat.required false: moves without a controller')
        odom = topic_spec('base_odom').pattern
        self.get_logger().info(f'base mock: mode {self.base.mode}, {rate_hz:g} Hz on {odom}, {gate}')

    def _now_s(self) -> tuple[int, float]:
        now_ns = self.get_clock().now().nanoseconds
        if self.t0_ns is None:
            self.t0_ns = now_ns
        return now_ns, (now_ns - self.t0_ns) * 1e-9

    def _from_producer(self, check: ProducerCheck) -> bool:
        """Whether a message just taken comes from the topic's one producer; if not it is refused and
        counted, and the base holds as it does without a heartbeat (a second producer holds the cell)."""
        problem = check.check()
        if problem != self._producer_problems[check.topic]:
            self._producer_problems[check.topic] = problem
            if problem:
                self.get_logger().error(f'{problem}: the base holds (refused so far: {check.refused + 1})')
            else:
                self.get_logger().info(f'{check.topic}: served by {check.latched[0]} alone')
        if not problem:
            return True
        check.refuse()
        self.base.enable(False, self._now_s()[1])
        return False

    def _on_cmd_vel(self, msg) -> None:
        if not self._from_producer(self.cmd_vel_check):
            return
        try:
            self.base.command((msg.linear.x, msg.linear.y, msg.angular.z), self._now_s()[1])
        except BaseConfigError as err:
            self.get_logger().warning(f'{err} (rejected so far: {self.base.rejected})', throttle_duration_sec=1.0)

    def _on_enable(self, msg) -> None:
        if self._from_producer(self.enable_check):
            self.base.enable(msg.data, self._now_s()[1])

    def _tick(self) -> None:
        now_ns, t_s = self._now_s()
        paused, held, started, overrides = self.base.paused, self.base.held, self.base.started, self.base.overrides
        moving = self._moving
        state = self.base.step(t_s)
        self._moving = bool(np.any(state.twist_base))
        if (self.base.held != held or self.base.started != started) and self.base.heartbeat_required:
            self._log_enable(state.pose, moving, first=not started)
        if self.base.overrides != overrides or (self.base.paused != paused and self.base.started == started):
            self._log_pause(state.pose)
        (x, y, theta), (vx, vy, wz) = state.reported_pose, state.reported_twist_base
        if not all(math.isfinite(v) for v in (x, y, theta, vx, vy, wz)):
            self.get_logger().error('non-finite base state: odometry not published', throttle_duration_sec=1.0)
            return
        self.odom.set_scalars((x, y, math.sin(0.5 * theta), math.cos(0.5 * theta), vx, vy, wz))
        self.odom.stamp(now_ns)
        self.pub.publish(self.odom.bytes())

    def _odometry_template(self) -> SerializedTemplate:
        """The odometry message, serialized once: only the planar pose, twist and stamp change
        (a publish of the message itself cost most of this node's CPU at 100 Hz)."""
        msg = se3_twist_to_odometry(_planar(0.0, 0.0, 0.0), np.zeros(6), self.frame_id, self.child_frame_id)
        n = self.noise
        for cov, (lin, ang) in ((msg.pose.covariance, (n.position, n.heading)),
                                (msg.twist.covariance, (n.linear_velocity, n.angular_velocity))):
            cov[0] = cov[7] = lin ** 2
            cov[35] = ang ** 2
        return SerializedTemplate(msg, stamp=True, scalars=(
            'pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.z', 'pose.pose.orientation.w',
            'twist.twist.linear.x', 'twist.twist.linear.y', 'twist.twist.angular.z'))

    def _log_enable(self, pose: np.ndarray, moving: bool, first: bool) -> None:
        """Once per change of the heartbeat's verdict: the first start (INFO), each hold (WARNING if the
        heartbeat stopped while the base moved), each re-enable."""
        at, log = _at(pose), self.get_logger()
        if first:
            log.info(f'motion enabled (/base/motion_enable true): the base starts its {self.base.mode} mode at {at}')
        elif not self.base.held:
            log.info(f'motion enabled again at {at} (hold {self.base.holds} over)')
        elif self.base.enable_value is False:
            log.info(f'motion enable false (the controller holds): the base decelerates to rest from {at} '
                     f'(hold {self.base.holds})')
        else:
            (log.warning if moving else log.info)(
                f'no motion enable for {self.base.heartbeat_timeout_s:g} s: the base decelerates to rest from {at} '
                f'(hold {self.base.holds})')

    def _log_pause(self, pose: np.ndarray) -> None:
        """Once per override and once per resume of the circle (holds are logged by _log_enable)."""
        at, log = _at(pose), self.get_logger()
        if self.base.paused and not self.base.held:
            log.info(f'/base/cmd_vel overrides the {self.base.mode} mode at {at}: following it '
                     f'(override {self.base.overrides})')
        elif not self.base.paused and self.base.mode == 'circle':
            log.info(f'at rest at {at}, enabled, no /base/cmd_vel for {self.base.cmd_timeout_s:g} s: the circle '
                     f'resumes from its paused phase, re-anchored here, ramped over {self.base.resume_ramp_s:.2f} s')
        elif not self.base.paused:
            log.info(f'at rest at {at}, enabled, no /base/cmd_vel for {self.base.cmd_timeout_s:g} s: '
                     'the base holds still')


def _at(pose: np.ndarray) -> str:
    return f'({pose[0]:.3f} m, {pose[1]:.3f} m, {pose[2]:.3f} rad)'


def main(args=None) -> int:
    return run_node(BaseMockNode, 'base_mock', (), args)


if __name__ == '__main__':
    sys.exit(main())
