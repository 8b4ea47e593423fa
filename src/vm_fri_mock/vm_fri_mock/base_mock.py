"""The Nomad XR4000 as a holonomic planar base: pose (x, y, theta) on the floor and its twist. No ROS.

Modes of :class:`BaseMock`:

* ``still``   -- stays at ``start``;
* ``circle``  -- drives :class:`vm_description.base_motion.BaseCircle` exactly (the trajectory the offline
  simulation uses): pose = ``circle.sample(t, start)``; limits are not applied (check
  :attr:`BaseMock.circle_peak` against them);
* ``cmd_vel`` -- follows a base-frame velocity command (vx, vy, wz) [m/s, m/s, rad/s], clamped to
  ``limits`` (linear speed norm, |wz|), reached with bounded acceleration (world frame, norm), and
  ramped to zero when the newest command is older than ``cmd_timeout_s``.

:meth:`BaseMock.step` returns a :class:`BaseState`: the true pose, the twist in the base frame (what
nav_msgs/Odometry carries: twist in child_frame_id), and the reported (odometry) values with
optional seeded white noise. Pose is integrated in the world frame; times in seconds since start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from vm_description.base_motion import BaseCircle

from vm_fri_mock.errors import FriError

__all__ = ['MODES', 'BaseConfigError', 'BaseLimits', 'BaseMock', 'BaseState', 'OdomNoise', 'world_to_base']

MODES = ('still', 'circle', 'cmd_vel')


class BaseConfigError(FriError, ValueError):
    """A base-mock setting is unusable. Carries ``name`` (the ROS parameter), ``value``, ``reason``."""

    def __init__(self, name: str, value: object, reason: str) -> None:
        super().__init__(f'{name} = {value!r}: {reason}')
        self.name, self.value, self.reason = name, value, reason


def _positive(name: str, value: float, zero_ok: bool = False) -> float:
    value = float(value)
    if not ((value >= 0.0) if zero_ok else (value > 0.0)) or not math.isfinite(value):
        raise BaseConfigError(name, value, f'expected a finite number {">=" if zero_ok else ">"} 0')
    return value


@dataclass(frozen=True)
class BaseLimits:
    """Velocity and acceleration limits of cmd_vel mode. The XR4000 has no published numbers: assumptions."""

    linear_velocity: float = 1.0         # [m/s] norm of (vx, vy); the URDF's planar velocity limit
    angular_velocity: float = 1.0        # [rad/s]
    linear_acceleration: float = 1.0     # [m/s^2] norm
    angular_acceleration: float = 2.0    # [rad/s^2]

    def __post_init__(self) -> None:
        for name in ('linear_velocity', 'angular_velocity', 'linear_acceleration', 'angular_acceleration'):
            _positive(f'limits.{name}', getattr(self, name))


@dataclass(frozen=True)
class OdomNoise:
    """Standard deviations of white noise on the reported odometry (0: exact)."""

    position: float = 0.0          # [m] on x and y
    heading: float = 0.0           # [rad]
    linear_velocity: float = 0.0   # [m/s] on vx and vy
    angular_velocity: float = 0.0  # [rad/s]
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ('position', 'heading', 'linear_velocity', 'angular_velocity'):
            _positive(f'noise.{name}', getattr(self, name), zero_ok=True)

    @property
    def any(self) -> bool:
        return bool(self.position or self.heading or self.linear_velocity or self.angular_velocity)


@dataclass(frozen=True)
class BaseState:
    """One sample: true pose (x, y, theta) [m, m, rad] in odom, twist (vx, vy, wz) in the base frame."""

    t_s: float
    pose: np.ndarray
    twist_base: np.ndarray
    reported_pose: np.ndarray
    reported_twist_base: np.ndarray


def world_to_base(theta: float, v_world: np.ndarray) -> np.ndarray:
    """(vx, vy, wz) in the world (odom) frame -> the same twist in the base frame at heading ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1], v_world[2]])


class BaseMock:
    """A holonomic planar base.

    Args:
        mode: 'still' | 'circle' | 'cmd_vel'.
        start: (x, y, theta) at t = 0 [m, m, rad].
        circle: the circle of mode 'circle' (BaseCircle defaults if None).
        limits: cmd_vel limits.
        cmd_timeout_s: a command older than this [s] stops the base (decelerating within limits).
        noise: odometry noise (none if None).

    Raises:
        BaseConfigError naming the offending setting.
    """

    def __init__(self, mode: str = 'still', start: Sequence[float] = (0.0, 0.0, 0.0),
                 circle: Optional[BaseCircle] = None, limits: BaseLimits = BaseLimits(),
                 cmd_timeout_s: float = 0.5, noise: Optional[OdomNoise] = None) -> None:
        if mode not in MODES:
            raise BaseConfigError('mode', mode, f'expected one of {MODES}')
        start_a = np.array(start, dtype=float)
        if start_a.shape != (3,) or not np.isfinite(start_a).all():
            raise BaseConfigError('start', start, 'expected finite (x, y, theta)')
        self.mode, self.start, self.limits = mode, start_a, limits
        self.circle = circle if circle is not None else BaseCircle()
        self.cmd_timeout_s = _positive('cmd_vel.timeout_s', cmd_timeout_s)
        self.noise = noise or OdomNoise()
        self._rng = np.random.default_rng(self.noise.seed)
        self._pose = start_a.copy()
        self._v_world = np.zeros(3)        # (vx, vy, wz) in odom
        self._t_s: Optional[float] = None
        self._cmd: Optional[np.ndarray] = None
        self._cmd_t_s = -math.inf
        self.commands = 0
        self.timeouts = 0                  # fresh -> stale transitions of the command
        self._stale = True

    @property
    def circle_peak(self) -> tuple[float, float]:
        """(peak linear speed [m/s], angular speed [rad/s]) of the circle after its ramp."""
        w = 2.0 * math.pi / self.circle.period_s
        return self.circle.radius * w, (w if self.circle.heading == 'tangent' else 0.0)

    def command(self, twist_base: Sequence[float], t_s: float) -> None:
        """Newest velocity command (vx, vy, wz) [m/s, m/s, rad/s] in the base frame, received at ``t_s``.

        Raises:
            BaseConfigError (as value error) for a non-finite or wrong-size command; the base stops.
        """
        v = np.array(twist_base, dtype=float)
        if v.shape != (3,) or not np.isfinite(v).all():
            self._cmd = None
            raise BaseConfigError('cmd_vel', twist_base, 'expected finite (vx, vy, wz); the base stops')
        self._cmd, self._cmd_t_s = v, float(t_s)
        self.commands += 1

    def step(self, t_s: float) -> BaseState:
        """Advance to time ``t_s`` [s since start] and return the state there."""
        dt = 0.0 if self._t_s is None else max(0.0, t_s - self._t_s)
        self._t_s = t_s
        if self.mode == 'circle':
            pose, v_world = self.circle.sample(t_s, self.start)
            self._pose, self._v_world = np.asarray(pose, float), np.asarray(v_world, float)
        elif self.mode == 'cmd_vel' and dt > 0.0:
            self._follow(t_s, dt)
        twist = world_to_base(self._pose[2], self._v_world)
        pose_r, twist_r = self._pose.copy(), twist.copy()
        if self.noise.any:
            n = self.noise
            pose_r += self._rng.normal(0.0, 1.0, 3) * (n.position, n.position, n.heading)
            twist_r += self._rng.normal(0.0, 1.0, 3) * (n.linear_velocity, n.linear_velocity, n.angular_velocity)
        return BaseState(t_s, self._pose.copy(), twist, pose_r, twist_r)

    def _follow(self, t_s: float, dt: float) -> None:
        lim = self.limits
        fresh = self._cmd is not None and t_s - self._cmd_t_s <= self.cmd_timeout_s
        if self._stale != (not fresh):
            self.timeouts += int(not fresh)
            self._stale = not fresh
        target = self._cmd.copy() if fresh else np.zeros(3)
        speed = math.hypot(target[0], target[1])
        if speed > lim.linear_velocity:
            target[:2] *= lim.linear_velocity / speed
        target[2] = min(max(target[2], -lim.angular_velocity), lim.angular_velocity)
        v_old = self._v_world
        w_max = lim.angular_acceleration * dt
        w_new = v_old[2] + min(max(target[2] - v_old[2], -w_max), w_max)
        theta_new = self._pose[2] + 0.5 * (v_old[2] + w_new) * dt
        # the linear target in the world at the heading the step ends with, so the base-frame twist is the command
        c, s = math.cos(theta_new), math.sin(theta_new)
        dv = np.array([c * target[0] - s * target[1] - v_old[0], s * target[0] + c * target[1] - v_old[1]])
        dv_norm, dv_max = math.hypot(dv[0], dv[1]), lim.linear_acceleration * dt
        if dv_norm > dv_max:
            dv *= dv_max / dv_norm
        self._v_world = np.array([v_old[0] + dv[0], v_old[1] + dv[1], w_new])
        self._pose = self._pose + 0.5 * (v_old + self._v_world) * dt   # trapezoid: exact for constant acceleration
        self._pose[2] = theta_new
