"""The controller node's parameters: declared from the scenario, overridden by ROS, checked once.

``scenario_file`` (required) gives robots, grasps, mechanism and trajectory; every controller
setting of the scenario is a parameter with the scenario's value as default, so a params file or
``-p name:=value`` can change it. Nested names follow ROS 2 params files (``gains.task_kp``).
"""

from __future__ import annotations

import numpy as np
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from vm_control.method.control_loop import ControllerSetup
from vm_control.method.controller import Gains, NullSpaceSettings
from vm_control.errors import ConfigError
from vm_control.method.ik import DampingSettings
from vm_control.method.scenario import load_scenario
from vm_msgs_py.params import declare

# [s] Fast DDS announces a participant 5 times at 0.1 s, then every 3 s, and a participant hears of the
# ones created before it only at their next announcement: a launch's endpoints have all matched about
# 3 s after its last process started, and a match stalls its writer's stream for ~0.34 s.
DISCOVERY_SETTLE_S = 4.0
# SCHED_FIFO above this would compete with the kernel's own real-time threads (watchdogs, migration: 99)
MAX_REALTIME_PRIORITY = 80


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
