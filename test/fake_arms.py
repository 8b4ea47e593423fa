"""Test stand-ins for the FRI bridges and the base: ideal joint-velocity tracking on ROS topics.

``FakeArm`` integrates the velocity commands it receives and publishes joint states and an FRI
status (state CMD unless told otherwise); ``FakeBase`` publishes the odometry of a BaseCircle.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vm_msgs_py.conversions import arrays_to_joint_state, msg_to_float64_array, se3_twist_to_odometry
from vm_msgs_py.topics import qos_profile, topic_name, topic_spec


class FakeArm(Node):
    """An arm behind its FRI bridge: named as the bridge is, the producer the controller serves."""

    def __init__(self, namespace: str, joint_names, q0: np.ndarray, rate_hz: float = 500.0, **kwargs) -> None:
        super().__init__('fri_bridge', namespace=namespace, **kwargs)
        self.names = list(joint_names)
        self.q = np.array(q0, dtype=float)
        self.dq = np.zeros_like(self.q)
        self.lock = threading.Lock()
        self.state = 'CMD'
        self.publishing = True
        self.inject_nan = False
        self.inject_q: dict[int, float] = {}   # joint index -> value published instead of the true one
        self.stamp_offset_s = 0.0              # [s] added to the header stamps
        self.commands: list[tuple[float, np.ndarray]] = []     # (monotonic time, command)
        self.js_pub = self.create_publisher(JointState, topic_name('joint_states', namespace),
                                            qos_profile(topic_spec('joint_states').qos_kind))
        self.status_pub = self.create_publisher(DiagnosticArray, topic_name('fri_status', namespace),
                                                qos_profile(topic_spec('fri_status').qos_kind))
        self.create_subscription(Float64MultiArray, topic_name('velocity_commands', namespace), self._command,
                                 qos_profile(topic_spec('velocity_commands').qos_kind))
        self.period = 1.0 / rate_hz
        self.last = time.monotonic()
        self.ticks = 0
        self.create_timer(self.period, self._tick)

    def _command(self, msg: Float64MultiArray) -> None:
        dq = msg_to_float64_array(msg)
        with self.lock:
            self.dq = dq
            self.commands.append((time.monotonic(), dq))

    def _tick(self) -> None:
        now = time.monotonic()
        with self.lock:
            if self.state == 'CMD':
                self.q = self.q + self.dq * min(now - self.last, 5 * self.period)
            q = self.q.copy()
        self.last = now
        self.ticks += 1
        if not self.publishing:
            return
        if self.inject_nan:
            q[2] = math.nan
        for i, value in self.inject_q.items():
            q[i] = value
        stamp_ns = self.get_clock().now().nanoseconds + int(self.stamp_offset_s * 1e9)
        msg = arrays_to_joint_state(self.names, q, stamp_ns=stamp_ns, check_finite=False)
        self.js_pub.publish(msg)
        if self.ticks % 10 == 0:
            status = DiagnosticStatus(name='fri', values=[KeyValue(key='state', value=self.state)])
            self.status_pub.publish(DiagnosticArray(status=[status]))


class FakeBase(Node):
    """Odometry at 100 Hz of a scenario's mobile base motion (odom frame = world)."""

    def __init__(self, mobile_base, rate_hz: float = 100.0, **kwargs) -> None:
        super().__init__('base_mock', **kwargs)
        self.mobile_base = mobile_base
        self.t0 = time.monotonic()
        self.pub = self.create_publisher(Odometry, topic_name('base_odom'), qos_profile(topic_spec('base_odom').qos_kind))
        self.create_timer(1.0 / rate_hz, self._tick)

    def _tick(self) -> None:
        (x, y, theta), (vx, vy, w) = self.mobile_base.motion.sample(time.monotonic() - self.t0, self.mobile_base.start)
        T = np.eye(4)
        c, s = math.cos(theta), math.sin(theta)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = (x, y)
        body = np.array([c * vx + s * vy, -s * vx + c * vy, 0.0, 0.0, 0.0, w])
        self.pub.publish(se3_twist_to_odometry(T, body, 'odom', 'base_link', self.get_clock().now().nanoseconds))
