"""The mobile-base mock: BaseMock alone (circle = BaseCircle, cmd_vel limits and timeout, cmd_vel overriding
the circle), then the node."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml
from conftest import CONFIG
from node_fixtures import wait_for
from vm_description.base_motion import BaseCircle
from vm_description.ramps import ramped_phase
from vm_fri_mock.base_mock import BaseConfigError, BaseLimits, BaseMock, OdomNoise, world_to_base

START = (1.5, 0.0, math.pi)
CIRCLE = BaseCircle(radius=0.1, period_s=20.0, center_direction=math.pi / 2, heading='fixed', ramp_s=2.0)
LIMITS = BaseLimits(linear_velocity=0.4, angular_velocity=0.5, linear_acceleration=0.8, angular_acceleration=1.0)
DT = 0.01


@pytest.mark.parametrize('heading', ['fixed', 'tangent'])
def test_circle_is_exactly_base_circle(heading):
    circle = BaseCircle(radius=0.2, period_s=10.0, center_direction=0.3, heading=heading, ramp_s=1.0)
    base = BaseMock('circle', START, circle)
    for t in np.arange(0.0, 12.0, 0.37):
        s = base.step(t)
        pose, rate = circle.sample(t, np.array(START))
        np.testing.assert_allclose(s.pose, pose, atol=1e-12)
        np.testing.assert_allclose(s.twist_base, world_to_base(pose[2], rate), atol=1e-12)
        np.testing.assert_array_equal(s.reported_pose, s.pose)


def test_twist_is_in_the_base_frame():
    # facing -x (theta = pi) and moving +y in the world is moving -y in the base frame
    np.testing.assert_allclose(world_to_base(math.pi, np.array([0.0, 1.0, 0.2])), [0.0, -1.0, 0.2], atol=1e-15)
    np.testing.assert_allclose(world_to_base(math.pi / 2, np.array([1.0, 0.0, 0.0])), [0.0, -1.0, 0.0], atol=1e-15)


def test_still_stays():
    base = BaseMock('still', START)
    for t in (0.0, 1.0, 5.0):
        s = base.step(t)
        np.testing.assert_array_equal(s.pose, START)
        np.testing.assert_array_equal(s.twist_base, 0.0)


def _drive(base: BaseMock, t0: float, t1: float, cmd=None, every: float = DT):
    out = []
    for t in np.arange(t0, t1, DT):
        if cmd is not None:
            base.command(cmd, t)
        out.append(base.step(t))
    return out


def test_cmd_vel_respects_velocity_and_acceleration_limits_and_stops_after_timeout():
    base = BaseMock('cmd_vel', START, limits=LIMITS, cmd_timeout_s=0.3)
    moving = _drive(base, 0.0, 3.0, cmd=(2.0, 1.0, 3.0))   # far beyond the limits
    stopping = _drive(base, 3.0, 5.0)                       # no more commands
    states = moving + stopping
    v = np.array([s.twist_base for s in states])
    speed = np.hypot(v[:, 0], v[:, 1])
    assert (speed <= LIMITS.linear_velocity * (1 + 1e-9)).all()
    assert (np.abs(v[:, 2]) <= LIMITS.angular_velocity * (1 + 1e-9)).all()
    # accelerations from the world-frame velocity
    vw = np.array([[*(np.array([[math.cos(s.pose[2]), -math.sin(s.pose[2])],
                                [math.sin(s.pose[2]), math.cos(s.pose[2])]]) @ s.twist_base[:2]), s.twist_base[2]]
                   for s in states])
    acc = np.diff(vw, axis=0) / DT
    assert (np.hypot(acc[:, 0], acc[:, 1]) <= LIMITS.linear_acceleration * (1 + 1e-6)).all()
    assert (np.abs(acc[:, 2]) <= LIMITS.angular_acceleration * (1 + 1e-6)).all()
    # it reached the limits while commanded, in the commanded direction
    assert speed[len(moving) - 1] == pytest.approx(LIMITS.linear_velocity)
    assert v[len(moving) - 1, 2] == pytest.approx(LIMITS.angular_velocity)
    direction = v[len(moving) - 1, :2] / speed[len(moving) - 1]
    np.testing.assert_allclose(direction, np.array([2.0, 1.0]) / math.hypot(2.0, 1.0), atol=1e-6)
    # after the timeout it decelerates to a stop and stays
    assert speed[-1] == 0.0 and v[-1, 2] == 0.0
    np.testing.assert_array_equal(stopping[-1].pose, stopping[-20].pose)
    assert base.timeouts == 1


def test_cmd_vel_pose_integrates_the_twist():
    base = BaseMock('cmd_vel', (0.0, 0.0, 0.0), limits=BaseLimits(10.0, 10.0, 1e6, 1e6), cmd_timeout_s=1.0)
    states = _drive(base, 0.0, 1.0 + DT / 2, cmd=(0.3, -0.2, 0.0))
    np.testing.assert_allclose(states[-1].pose, [0.3, -0.2, 0.0], atol=0.005)


def test_bad_cmd_vel_is_refused_and_stops():
    base = BaseMock('cmd_vel', START, limits=LIMITS)
    _drive(base, 0.0, 1.0, cmd=(0.2, 0.0, 0.0))
    with pytest.raises(BaseConfigError, match='cmd_vel'):
        base.command((math.nan, 0.0, 0.0), 1.0)
    s = _drive(base, 1.0, 2.0)[-1]
    np.testing.assert_array_equal(s.twist_base, 0.0)


def test_noise_is_seeded_and_off_by_default():
    noise = OdomNoise(position=0.01, heading=0.005, linear_velocity=0.02, angular_velocity=0.01, seed=42)
    a = [BaseMock('circle', START, CIRCLE, noise=noise).step(t) for t in (0.0,)]
    b = [BaseMock('circle', START, CIRCLE, noise=noise).step(t) for t in (0.0,)]
    np.testing.assert_array_equal(a[0].reported_pose, b[0].reported_pose)
    assert not np.array_equal(a[0].reported_pose, a[0].pose)
    base = BaseMock('circle', START, CIRCLE, noise=noise)
    states = [base.step(t) for t in np.arange(0, 20, DT)]
    err = np.array([s.reported_pose - s.pose for s in states])
    np.testing.assert_allclose(err.std(axis=0), [0.01, 0.01, 0.005], rtol=0.1)


def _world_rates(states) -> np.ndarray:
    """(vx, vy, wz) in odom of each state, from its base-frame twist and heading."""
    out = []
    for s in states:
        c, si = math.cos(s.pose[2]), math.sin(s.pose[2])
        out.append([c * s.twist_base[0] - si * s.twist_base[1], si * s.twist_base[0] + c * s.twist_base[1],
                    s.twist_base[2]])
    return np.array(out)


def _run(base: BaseMock, t0: float, t1: float, cmd=None):
    """Step every DT over [t0, t1), commanding ``cmd`` before each step; (states, overridden after each)."""
    states, flags = [], []
    for t in np.arange(t0, t1, DT):
        if cmd is not None:
            base.command(cmd, t)
        states.append(base.step(t))
        flags.append(base.overridden)
    return states, flags


# a circle that needs the limits: 0.31 m/s, 0.33 m/s^2 centripetal, a start ramp too short to resume with
FAST = dict(radius=0.3, period_s=6.0, center_direction=math.pi / 2, ramp_s=0.2)


@pytest.mark.parametrize('heading', ['fixed', 'tangent'])
def test_zero_twist_overrides_the_circle_stops_within_limits_and_the_circle_resumes_smoothly(heading):
    circle = BaseCircle(heading=heading, **FAST)
    base = BaseMock('circle', START, circle, LIMITS, cmd_timeout_s=0.3)
    before, f0 = _run(base, 0.0, 3.0)
    stop, f1 = _run(base, 3.0, 5.0, cmd=(0.0, 0.0, 0.0))     # the controller's stop, 50 commands a second
    after, f2 = _run(base, 5.0, 12.0)                        # silence: the circle takes over again
    states, flags = before + stop + after, np.array(f0 + f1 + f2)
    t = np.array([s.t_s for s in states])
    v = _world_rates(states)
    pose = np.array([s.pose for s in states])
    assert not flags[:len(before)].any() and flags[len(before):len(before) + len(stop)].all()
    assert base.overrides == 1 and not base.overridden and base.timeouts == 1
    # untouched before the override
    np.testing.assert_allclose(pose[len(before) - 1], circle.sample(t[len(before) - 1], np.array(START))[0],
                               atol=1e-12)
    # the stop: decelerating within the limits, at rest as soon as the limits allow
    v_peak, w_peak = base.circle_peak
    i_rest = len(before) + int(np.argmax(~np.abs(v[len(before):]).any(axis=1)))
    assert t[i_rest] - 3.0 <= max(v_peak / LIMITS.linear_acceleration, w_peak / LIMITS.angular_acceleration) + 2 * DT
    # no velocity step anywhere past the circle's own (unlimited) start ramp: not on stopping, nor on resuming
    acc = np.diff(v, axis=0) / DT
    past_ramp = t[1:] > circle.ramp_s + DT
    assert (np.hypot(acc[past_ramp, 0], acc[past_ramp, 1]) <= LIMITS.linear_acceleration * (1 + 1e-6)).all()
    assert (np.abs(acc[past_ramp, 2]) <= LIMITS.angular_acceleration * (1 + 1e-6)).all()
    # the odometry twist is the derivative of the pose (trapezoid: O(dt^2) on the circle, exact while stopping)
    fd = np.diff(pose, axis=0) / DT
    np.testing.assert_allclose(fd[past_ramp], 0.5 * (v[1:] + v[:-1])[past_ramp], atol=1e-4)
    # overridden and at rest: the pose is still, through the timeout, until the circle resumes
    i_resume = len(before) + len(stop) + int(np.argmin(flags[len(before) + len(stop):]))
    t_last_cmd = t[len(before) + len(stop) - 1]
    assert t_last_cmd + 0.3 - 1e-9 <= t[i_resume] <= t_last_cmd + 0.3 + DT + 1e-9
    np.testing.assert_array_equal(pose[i_rest:i_resume + 1], np.broadcast_to(pose[i_rest], (i_resume + 1 - i_rest, 3)))
    assert (v[i_rest:i_resume + 1] == 0.0).all()
    # resumed: the same circle from its paused phase, shifted to the rest pose, its clock ramped up
    tau_p, ramp = t[len(before) - 1], base.resume_ramp_s
    assert ramp > circle.ramp_s                               # lengthened: 0.2 s would break the limits
    offset = pose[i_resume] - circle.sample(tau_p, np.array(START))[0]
    for i in range(i_resume, len(states), 7):
        phase, dtau = ramped_phase(t[i] - t[i_resume], ramp)
        pose_c, rate_c = circle.sample(tau_p + phase, np.array(START))
        np.testing.assert_allclose(pose[i], pose_c + offset, atol=1e-9)
        np.testing.assert_allclose(v[i], rate_c * dtau, atol=1e-9)
    assert math.hypot(*v[-1, :2]) == pytest.approx(v_peak)    # back at full speed


def test_bad_twist_mid_circle_is_refused_counted_and_stops_the_base():
    base = BaseMock('circle', START, CIRCLE, LIMITS, cmd_timeout_s=0.3)
    _run(base, 0.0, 3.0)
    with pytest.raises(BaseConfigError, match='cmd_vel'):
        base.command((0.1, math.inf, 0.0), 3.0)
    assert base.rejected == 1 and base.commands == 0
    states, flags = _run(base, 3.0, 3.25)
    assert all(flags) and (states[-1].twist_base == 0.0).all()
    states, flags = _run(base, 3.25, 4.0)                    # the timeout ran out: the circle goes on
    assert not flags[-1] and np.abs(states[-1].twist_base).any()


def test_twist_moves_a_still_base_which_then_holds_where_it_stopped():
    base = BaseMock('still', START, limits=LIMITS, cmd_timeout_s=0.3)
    states, flags = _run(base, 0.0, 1.0, cmd=(0.2, 0.0, 0.3))
    assert all(flags) and states[-1].twist_base == pytest.approx([0.2, 0.0, 0.3])
    states, flags = _run(base, 1.0, 3.0)
    assert not flags[-1] and base.overrides == 1
    np.testing.assert_array_equal(states[-1].twist_base, 0.0)
    np.testing.assert_array_equal(states[-1].pose, states[-50].pose)
    assert states[-1].pose[0] < START[0] - 0.1                # facing -x: it drove -x and stays there


@pytest.mark.parametrize('make, name', [
    (lambda: BaseMock('spin'), 'mode'),
    (lambda: BaseMock('still', (0.0, 0.0)), 'start'),
    (lambda: BaseLimits(linear_velocity=0.0), 'limits.linear_velocity'),
    (lambda: OdomNoise(heading=-1.0), 'noise.heading'),
    (lambda: BaseMock('cmd_vel', cmd_timeout_s=0.0), 'cmd_vel.timeout_s'),
])
def test_bad_settings_name_the_parameter(make, name):
    with pytest.raises(BaseConfigError) as info:
        make()
    assert info.value.name == name


# ---- the node ----



def _params(**values):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


def test_node_odometry_at_100_hz_follows_base_circle(ros):
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from vm_fri_mock.base_mock_node import BaseMockNode
    from vm_msgs_py.conversions import odometry_to_matrix_twist, stamp_to_ns
    from vm_msgs_py.topics import qos_profile

    ctx, add = ros
    got = []
    probe = add(Node('probe', context=ctx))
    probe.create_subscription(Odometry, '/base/odom', got.append, qos_profile('latest', 1000))
    base = add(BaseMockNode(context=ctx, parameter_overrides=_params(**{
        'mode': 'circle', 'start.x': START[0], 'start.y': START[1], 'start.theta': START[2],
        'circle.radius': 0.1, 'circle.period_s': 4.0, 'circle.ramp_s': 0.5, 'circle.heading': 'tangent'})))
    wait_for(lambda: len(got) >= 5, description='first odometry')
    n0, t0 = len(got), time.monotonic()
    time.sleep(2.0)
    rate = (len(got) - n0) / (time.monotonic() - t0)
    assert 20.0 < rate < 250.0, rate      # ~100 Hz; loose, the machine is shared
    circle = BaseCircle(radius=0.1, period_s=4.0, center_direction=math.pi / 2, heading='tangent', ramp_s=0.5)
    msgs = list(got)
    for msg in msgs[::10]:
        assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
        t = (stamp_to_ns(msg.header.stamp) - base.t0_ns) * 1e-9
        pose, rate_w = circle.sample(t, np.array(START))
        T, twist = odometry_to_matrix_twist(msg)
        np.testing.assert_allclose(T[:2, 3], pose[:2], atol=1e-9)
        np.testing.assert_allclose(math.atan2(T[1, 0], T[0, 0]), math.remainder(pose[2], 2 * math.pi), atol=1e-9)
        np.testing.assert_allclose(twist[[0, 1, 5]], world_to_base(pose[2], rate_w), atol=1e-9)
    assert np.ptp([m.pose.pose.position.x for m in msgs]) > 0.01   # it did move


def test_node_cmd_vel_limits_and_timeout(ros):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from vm_fri_mock.base_mock_node import BaseMockNode
    from vm_msgs_py.topics import qos_profile

    ctx, add = ros
    got = []
    probe = add(Node('probe', context=ctx))
    probe.create_subscription(Odometry, '/base/odom', got.append, qos_profile('latest', 1000))
    pub = probe.create_publisher(Twist, '/base/cmd_vel', qos_profile('latest'))
    add(BaseMockNode(context=ctx, parameter_overrides=_params(**{
        'mode': 'cmd_vel', 'cmd_vel.timeout_s': 0.3, 'limits.linear_velocity': 0.25,
        'limits.linear_acceleration': 2.0})))
    wait_for(lambda: pub.get_subscription_count() >= 1, description='discovery')
    cmd = Twist()
    cmd.linear.x = 1.0
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        pub.publish(cmd)
        time.sleep(0.02)
    vx = [m.twist.twist.linear.x for m in got]
    assert max(vx) == pytest.approx(0.25) and max(vx) <= 0.25 + 1e-9
    wait_for(lambda: got[-1].twist.twist.linear.x == 0.0, description='stop after the timeout')
    x_stop = got[-1].pose.pose.position.x
    time.sleep(0.3)
    assert got[-1].pose.pose.position.x == x_stop and x_stop > 0.05


def test_node_zero_cmd_vel_stops_the_circle_which_then_resumes(ros):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from vm_fri_mock.base_mock_node import BaseMockNode
    from vm_msgs_py.conversions import stamp_to_ns
    from vm_msgs_py.topics import qos_profile

    a_max = 0.5
    ctx, add = ros
    got = []
    probe = add(Node('probe', context=ctx))
    probe.create_subscription(Odometry, '/base/odom', got.append, qos_profile('latest', 1000))
    pub = probe.create_publisher(Twist, '/base/cmd_vel', qos_profile('latest'))
    node = add(BaseMockNode(context=ctx, parameter_overrides=_params(**{
        'mode': 'circle', 'circle.radius': 0.1, 'circle.period_s': 4.0, 'circle.ramp_s': 1.0,
        'limits.linear_acceleration': a_max})))
    wait_for(lambda: pub.get_subscription_count() >= 1 and len(got) >= 5, description='discovery, odometry')
    time.sleep(1.2)                                           # past the circle's start ramp
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:                           # the controller's stop
        pub.publish(Twist())
        time.sleep(0.02)
    assert node.base.overridden and node.base.overrides == 1
    hold = [m.pose.pose.position.x for m in got[-20:]]
    assert hold == [hold[0]] * 20 and got[-1].twist.twist.linear.x == got[-1].twist.twist.linear.y == 0.0
    wait_for(lambda: not node.base.overridden, description='the circle resuming after cmd_vel.timeout_s')
    time.sleep(1.5)
    msgs = list(got)
    t = np.array([stamp_to_ns(m.header.stamp) - node.t0_ns for m in msgs]) * 1e-9   # as the node: ns since t0
    xy = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in msgs])
    v = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y] for m in msgs])   # heading fixed at 0: odom = base
    dt = np.diff(t)
    assert np.ptp(xy[-20:, 0]) > 1e-3                          # moving again
    # no velocity step beyond the limit, whatever the tick intervals were; twist = derivative of the pose
    assert (np.hypot(*np.diff(v, axis=0).T) <= a_max * dt * (1 + 1e-6) + 1e-12).all()
    even = dt < 0.05                                          # the machine is shared: stalls stretch some ticks
    fd = np.diff(xy, axis=0) / dt[:, None]
    np.testing.assert_allclose(fd[even], 0.5 * (v[1:] + v[:-1])[even], atol=1e-4)
    assert node.base.rejected == 0 and node.base.overrides == 1


def check_param_file(ctx, make, file: str, node_key: str, overrides=(), **kwargs) -> None:
    """config/params/<file>: every key is a declared parameter of ``make`` and carries the code's default."""
    values = yaml.safe_load((CONFIG / 'params' / file).read_text())[f'/**/{node_key}']['ros__parameters']
    node = make(context=ctx, parameter_overrides=_params(**dict(overrides)), **kwargs)
    try:
        for key, value in values.items():
            assert node.has_parameter(key), f'{file}: {key} is not a parameter of {node_key}'
            if key in dict(overrides):
                continue
            default = node.get_parameter(key).value
            if isinstance(value, str) or isinstance(default, str):
                assert value == default, key
            elif isinstance(value, list) and all(isinstance(v, str) for v in value):
                assert value == list(default), key
            else:   # one value stands for all joints
                np.testing.assert_allclose(np.broadcast_to(value, np.shape(default)), default, err_msg=key)
    finally:
        node.destroy_node()
    cli = ['--ros-args', '--params-file', str(CONFIG / 'params' / file)]
    for k, v in overrides:
        cli += ['-p', f'{k}:={v}']
    make(context=ctx, cli_args=cli, **kwargs).destroy_node()


def test_param_file_holds_exactly_the_node_defaults(ros):
    from vm_fri_mock.base_mock_node import BaseMockNode
    check_param_file(ros[0], BaseMockNode, 'base_mock.yaml', 'base_mock')
