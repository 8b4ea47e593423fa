"""The controller node's parameters: declared from the scenario, overridden by ROS, checked once.

``scenario_file`` (required) gives robots, grasps, mechanism and trajectory; every controller
setting of the scenario is a parameter with the scenario's value as default, so a params file or
``-p name:=value`` can change it. Nested names follow ROS 2 params files (``gains.task_kp``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from vm_control.method.controller import Gains, NullSpaceSettings, VmController
from vm_control.errors import ConfigError
from vm_control.method.frames import inverse
from vm_control.method.ik import DampingSettings
from vm_control.method.scenario import Scenario, load_scenario
from vm_msgs_py.params import declare

# [s] Fast DDS announces a participant 5 times at 0.1 s, then every 3 s, and a participant hears of the
# ones created before it only at their next announcement: a launch's endpoints have all matched about
# 3 s after its last process started, and a match stalls its writer's stream for ~0.34 s.
DISCOVERY_SETTLE_S = 4.0
# SCHED_FIFO above this would compete with the kernel's own real-time threads (watchdogs, migration: 99)
MAX_REALTIME_PRIORITY = 80


@dataclass
class ControllerSetup:
    scenario: Scenario
    controller: VmController
    rate_hz: float
    priority: str
    stale_cycles: int
    loss_after_s: float            # [s] an arm's state gap up to this is bridged, beyond it a loss
    resume_ramp_s: float
    closure_ramp_s: float
    require_command_mode: bool
    use_odometry: bool
    odom_timeout_s: float
    state_divider: int
    discovery_settle_s: float      # [s] after the node's start, no motion before every DDS match is made
    realtime_priority: int         # SCHED_FIFO priority of the tick thread (0: normal scheduling)
    producers: dict[str, str]      # 'arm1', 'arm2', 'base' -> the node whose states the controller takes
    base1_frame: str
    task_names: list[str]
    _frames_cache: tuple | None = None

    def closure_from_odometry(self, T_odom_base: np.ndarray, twist_body: np.ndarray,
                              age_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Pose of base 2 in base 1 and its velocity from the base odometry (odom frame = world).

        The pose is extrapolated over ``age_s`` with the measured twist (odometry comes at 100 Hz,
        the controller runs at 500 Hz); the twist (body frame, nav_msgs convention) becomes the
        linear velocity of the arm mount and the angular velocity, both in base 1. Runs every tick:
        the constant frames are computed once (``_frames``).
        """
        T_b1_w, R_b1_w, T_base_mount = self._frames()
        R = T_odom_base[:3, :3]
        v_w, w_w = R @ twist_body[:3], R @ twist_body[3:]
        T = T_odom_base.copy()
        if age_s > 0.0:
            T[:3, 3] += v_w * age_s
            angle = w_w[2] * age_s
            if angle:
                c, s = np.cos(angle), np.sin(angle)
                T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R
        T_w_mount = T @ T_base_mount
        (rx, ry, rz), (wx, wy, wz) = (T_w_mount[:3, 3] - T[:3, 3]).tolist(), w_w.tolist()
        v_mount = v_w + np.array([wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx])   # w x r (np.cross: 10x)
        V = np.empty(6)
        V[:3], V[3:] = R_b1_w @ v_mount, R_b1_w @ w_w
        return T_b1_w @ T_w_mount, V

    def _frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T_base1_world, R_base1_world, T_base_mount): constant for the run."""
        if self._frames_cache is None:
            sc = self.scenario
            T_w_b1 = sc.arm1.T_world_base
            self._frames_cache = (inverse(T_w_b1), T_w_b1[:3, :3].T.copy(), sc.mobile_base.model.T_base_mount)
        return self._frames_cache


def declare_and_build(node: Node) -> ControllerSetup:
    """Declare every parameter, read them, build the controller.

    Raises:
        ConfigError: the scenario or a parameter value is unusable (the message names it).
    """
    path = node.declare_parameter('scenario_file', Parameter.Type.STRING).value
    if not path:
        raise ConfigError('parameter scenario_file: required (path of a config/scenarios/*.yaml file)')
    sc = load_scenario(path)
    c = sc.controller

    def param(name: str, default):
        try:
            return declare(node, name, default)
        except InvalidParameterValueException as exc:
            raise ConfigError(f'parameter {exc.args[-1] if exc.args else exc}') from exc

    weights = np.asarray(param('weights', c.weights.tolist()), dtype=float)
    try:
        sc.override_controller(
            rate_hz=param('rate_hz', c.rate_hz),
            priority=param('priority', c.priority),
            gains=Gains(task_kp=param('gains.task_kp', c.gains.task_kp),
                        closure_kp=param('gains.closure_kp', c.gains.closure_kp),
                        closure_ko=param('gains.closure_ko', c.gains.closure_ko)),
            damping=DampingSettings(sigma_threshold=param('damping.sigma_threshold', c.damping.sigma_threshold),
                                    damping_max=param('damping.damping_max', c.damping.damping_max)),
            nullspace=NullSpaceSettings(rest_gain=param('nullspace.rest_gain', c.nullspace.rest_gain),
                                        limit_gain=param('nullspace.limit_gain', c.nullspace.limit_gain)),
            weights=weights,
            limit_margin=param('limit_margin', c.limit_margin))
    except ConfigError as exc:
        raise ConfigError(f'parameter {exc}') from exc
    checks = {
        'stale_cycles': (param('stale_cycles', 3), lambda v: v >= 1, 'an integer >= 1 [controller cycles]'),
        'loss_after_s': (param('loss_after_s', 0.05), lambda v: 0.0 < v <= 1.0, '> 0 and <= 1 [s]'),
        'resume_ramp_s': (param('resume_ramp_s', 0.5), lambda v: 0.0 <= v <= 10.0, '0 to 10 [s]'),
        'closure_ramp_s': (param('closure_ramp_s', 0.05), lambda v: 0.0 <= v <= 10.0, '0 to 10 [s]'),
        'odom_timeout_s': (param('odom_timeout_s', 0.1), lambda v: 0.0 < v <= 5.0, '> 0 and <= 5 [s]'),
        'state_divider': (param('state_divider', 10), lambda v: v >= 1, 'an integer >= 1 [ticks]'),
        'discovery_settle_s': (param('discovery_settle_s', DISCOVERY_SETTLE_S), lambda v: 0.0 <= v <= 60.0,
                               '0 to 60 [s]'),
        'realtime_priority': (param('realtime_priority', 0), lambda v: 0 <= v <= MAX_REALTIME_PRIORITY,
                              f'an integer 0..{MAX_REALTIME_PRIORITY} (SCHED_FIFO priority; 0: normal scheduling)'),
    }
    for name, (value, ok, expected) in checks.items():
        if not ok(value):
            raise ConfigError(f'parameter {name}: expected {expected}, got {value}')
    producers = {key: param(f'producers.{key}', f'/{arm.namespace}/fri_bridge')
                 for key, arm in (('arm1', sc.arm1), ('arm2', sc.arm2))}
    producers['base'] = param('producers.base', '/base_mock')
    for key, name in producers.items():
        if not name.startswith('/') or name.endswith('/') or ' ' in name:
            raise ConfigError(f'parameter producers.{key}: expected a fully qualified node name '
                              f'(/arm1/fri_bridge), got {name!r}')
    use_odometry = param('use_odometry', sc.mobile_base is not None)
    if use_odometry and sc.mobile_base is None:
        raise ConfigError(f'parameter use_odometry: true, but scenario {sc.name} puts arm 2 on no mobile base')
    return ControllerSetup(
        scenario=sc, controller=sc.make_controller(), rate_hz=sc.controller.rate_hz,
        priority=sc.controller.priority, stale_cycles=checks['stale_cycles'][0],
        loss_after_s=checks['loss_after_s'][0],
        resume_ramp_s=checks['resume_ramp_s'][0], closure_ramp_s=checks['closure_ramp_s'][0],
        require_command_mode=param('require_command_mode', True),
        use_odometry=use_odometry, odom_timeout_s=checks['odom_timeout_s'][0],
        state_divider=checks['state_divider'][0], discovery_settle_s=checks['discovery_settle_s'][0],
        realtime_priority=checks['realtime_priority'][0], producers=producers,
        base1_frame=param('base1_frame', f'{sc.arm1.namespace}_base'),
        task_names=sc.task_names)
