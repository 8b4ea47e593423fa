"""The Nomad XR4000 as a holonomic planar base: pose (x, y, theta) on the floor and its twist. No ROS.

The base is part of the cell (DESIGN.md, "The cell's safety contract"): it moves only while the cell's
controller is alive and running the task. The controller says so by a heartbeat, the motion enable
(:meth:`BaseMock.enable`, ``/base/motion_enable`` in the node), modelled on ros2_control
diff_drive_controller's ``cmd_vel_timeout``: the base may move while the newest enable is true and no
older than ``heartbeat_timeout_s``; otherwise it is *held* (see Hold below). Before the first true
enable it stays at ``start`` and the circle's clock does not run: no drift before the task. With
``heartbeat_required=False`` (a mock run alone) the base is enabled from the start.

Modes of :class:`BaseMock` (while enabled):

* ``still``   -- stays at ``start``;
* ``circle``  -- drives :class:`vm_description.base_motion.BaseCircle` exactly (the trajectory the offline
  simulation uses), its clock starting at the first enable: pose = ``circle.sample(t - t_enable, start)``
  (``t_enable`` = 0 without a required heartbeat); limits are not applied (check
  :attr:`BaseMock.circle_peak` against them);
* ``cmd_vel`` -- follows a base-frame velocity command (vx, vy, wz) [m/s, m/s, rad/s], clamped to
  ``limits`` (linear speed norm, |wz|), reached with bounded acceleration (world frame, norm), and
  ramped to zero when the newest command is older than ``cmd_timeout_s``.

Pause (modes ``circle`` and ``still``): a command (:meth:`BaseMock.command`, an *override*) or a hold
takes the base from its circle or still pose and the base follows a target velocity exactly as in
``cmd_vel`` mode: the command, or zero while held. A zero target (the controller's stop when it loses
an arm, or a hold) decelerates the base to rest within the acceleration limits, not at once: a real base
cannot stop at once, and a velocity step would break "twist = derivative of the pose" in the odometry
the controller closes its loop on. The circle's clock pauses meanwhile. Once the base is enabled, no
command has arrived for ``cmd_timeout_s`` and the base is at rest, the pause ends and the circle resumes
at the phase where it paused, re-anchored at the rest pose: the whole circle is shifted by (rest pose -
circle pose at the pause), so the resumed motion is the same circle displaced by the pause's travel (no
path back to plan, and the pose stays the exact integral of the twist; each pause moves the centre by
its own travel -- the controller follows odometry, not the centre). The circle's clock restarts with the
circle's quintic speed ramp, lengthened if need be to :attr:`BaseMock.resume_ramp_s` so that the
acceleration stays within ``limits`` (when the circle itself does): no velocity step on resuming. From
phase 0 (the first enable) the circle's own start ramp is the only one. A non-finite command is refused
(counted in :attr:`BaseMock.rejected`) and acts as a zero command received at that time: the base stops.

Hold: commands too are followed only while enabled -- whoever sends them, nothing moves the base without
a live controller. When the enable goes false or stale the base decelerates to rest as for a zero command
(mode ``cmd_vel`` too) and stays there until enabled again. At speed v the base travels at most
v (heartbeat_timeout_s + one step) + v^2 / (2 limits.linear_acceleration) after the last true enable
(3.9 mm at the scenario's circle, 0.1 m in 20 s, with 10 ms steps and the default limits).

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
from vm_description.ramps import ramped_phase

from vm_fri_mock.errors import FriError

__all__ = ['HEARTBEAT_TIMEOUT_BOUNDS_S', 'MODES', 'BaseConfigError', 'BaseLimits', 'BaseMock', 'BaseState',
           'OdomNoise', 'world_to_base']

MODES = ('still', 'circle', 'cmd_vel')
# [s] allowed heartbeat.timeout_s: at least two of the controller's 20 ms enable periods (one late message must
# not hold the base), at most 1 s (31 mm of drift at the scenario's circle after the controller died)
HEARTBEAT_TIMEOUT_BOUNDS_S = (0.04, 1.0)
_QUINTIC_PEAK = 1.875   # max of ds/du of the quintic ramp s(u) = 10u^3 - 15u^4 + 6u^5 (at u = 1/2)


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
    """Limits of commanded motion (mode cmd_vel, overrides) and of resuming the circle. The XR4000 has no
    published numbers: assumptions."""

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


def _heartbeat_timeout(value: float) -> float:
    low, high = HEARTBEAT_TIMEOUT_BOUNDS_S
    value = float(value)
    if not low <= value <= high:
        raise BaseConfigError('heartbeat.timeout_s', value, f'expected {low:g} <= timeout <= {high:g} [s]')
    return value


class BaseMock:
    """A holonomic planar base.

    Args:
        mode: 'still' | 'circle' | 'cmd_vel'.
        start: (x, y, theta) at t = 0 [m, m, rad].
        circle: the circle of mode 'circle' (BaseCircle defaults if None).
        limits: limits of commanded motion and of the circle's resume (not of the circle itself).
        cmd_timeout_s: a command older than this [s] stops the base (decelerating within limits); in
            modes 'circle' and 'still' the override then ends, once at rest (see the module docstring).
        noise: odometry noise (none if None).
        heartbeat_timeout_s: a true enable older than this [s] holds the base (HEARTBEAT_TIMEOUT_BOUNDS_S).
        heartbeat_required: False: enabled from the start, no enable needed (the mock run alone).

    Raises:
        BaseConfigError naming the offending setting.
    """

    def __init__(self, mode: str = 'still', start: Sequence[float] = (0.0, 0.0, 0.0),
                 circle: Optional[BaseCircle] = None, limits: BaseLimits = BaseLimits(),
                 cmd_timeout_s: float = 0.5, noise: Optional[OdomNoise] = None,
                 heartbeat_timeout_s: float = 0.05, heartbeat_required: bool = True) -> None:
        if mode not in MODES:
            raise BaseConfigError('mode', mode, f'expected one of {MODES}')
        start_a = np.array(start, dtype=float)
        if start_a.shape != (3,) or not np.isfinite(start_a).all():
            raise BaseConfigError('start', start, 'expected finite (x, y, theta)')
        self.mode, self.start, self.limits = mode, start_a, limits
        self.circle = circle if circle is not None else BaseCircle()
        self.cmd_timeout_s = _positive('cmd_vel.timeout_s', cmd_timeout_s)
        self.heartbeat_timeout_s = _heartbeat_timeout(heartbeat_timeout_s)
        self.heartbeat_required = bool(heartbeat_required)
        self.noise = noise or OdomNoise()
        self._rng = np.random.default_rng(self.noise.seed)
        self._pose = start_a.copy()
        self._v_world = np.zeros(3)        # (vx, vy, wz) in odom
        self._t_s: Optional[float] = None
        self._cmd: Optional[np.ndarray] = None
        self._cmd_t_s = -math.inf
        self.commands = 0
        self.rejected = 0                  # non-finite or wrong-size commands refused
        self.timeouts = 0                  # fresh -> stale transitions of the command
        self.overrides = 0                 # pauses in which a command took the base from its circle / still pose
        self.holds = 0                     # enabled -> held transitions (the wait for the first enable not counted)
        self.enable_value: Optional[bool] = None   # the newest enable (None: none yet)
        self._enable_t_s = -math.inf
        self._enabled = False              # at the newest step
        self._started = False              # enabled at a step so far
        self._stale = True
        # waiting for the first enable is a pause at phase 0: the circle's clock has not started
        self._paused = self.heartbeat_required and mode != 'cmd_vel'
        self._commanded = False            # a command drove the base in the current pause
        self._tau_s = 0.0                  # circle time [s] of the pose last driven by the circle
        self._resume: Optional[tuple[float, float, float]] = None   # (t_s, tau_s, ramp_s) of the newest resume
        self._offset = np.zeros(3)         # (x, y, theta) shift of the circle by the resumes so far

    @property
    def paused(self) -> bool:
        """True while the circle's clock is paused (modes 'circle', 'still'): from a fresh command or a hold
        until the base rests, enabled, with no fresh command."""
        return self._paused

    @property
    def held(self) -> bool:
        """True if the newest step found no live enable: the base decelerates to rest or stays there."""
        return not self._enabled

    @property
    def started(self) -> bool:
        """True from the first step that found the base enabled (motion may have begun)."""
        return self._started

    @property
    def resume_ramp_s(self) -> float:
        """[s] speed ramp of the circle's clock on resuming: ``circle.ramp_s``, or longer if the limits need it.

        Resuming at full speed, the world acceleration is the ramp's tangential part (<= 1.875 v / T)
        beside the circle's centripetal r w^2; its norm stays <= limits.linear_acceleration (if the
        circle's own r w^2 does), and the heading's (<= 1.875 w / T) <= limits.angular_acceleration.
        """
        v, w_theta = self.circle_peak
        lim = self.limits
        room = lim.linear_acceleration ** 2 - (v * 2.0 * math.pi / self.circle.period_s) ** 2
        a_tangential = math.sqrt(room) if room > 0.0 else lim.linear_acceleration
        return max(self.circle.ramp_s, _QUINTIC_PEAK * v / a_tangential,
                   _QUINTIC_PEAK * w_theta / lim.angular_acceleration)

    @property
    def circle_peak(self) -> tuple[float, float]:
        """(peak linear speed [m/s], angular speed [rad/s]) of the circle after its ramp."""
        w = 2.0 * math.pi / self.circle.period_s
        return self.circle.radius * w, (w if self.circle.heading == 'tangent' else 0.0)

    def command(self, twist_base: Sequence[float], t_s: float) -> None:
        """Newest velocity command (vx, vy, wz) [m/s, m/s, rad/s] in the base frame, received at ``t_s``.

        Raises:
            BaseConfigError (as value error) for a non-finite or wrong-size command, counted in ``rejected``;
            it stands for a zero command at ``t_s``: the base stops.
        """
        v = np.array(twist_base, dtype=float)
        if v.shape != (3,) or not np.isfinite(v).all():
            self._cmd, self._cmd_t_s = np.zeros(3), float(t_s)
            self.rejected += 1
            raise BaseConfigError('cmd_vel', twist_base, 'expected finite (vx, vy, wz); the base stops')
        self._cmd, self._cmd_t_s = v, float(t_s)
        self.commands += 1

    def enable(self, on: bool, t_s: float) -> None:
        """Newest motion enable (the controller's heartbeat), received at ``t_s`` [s]: true = the cell's
        controller runs the task, the base may move until ``heartbeat_timeout_s`` after it; false = hold."""
        self.enable_value, self._enable_t_s = bool(on), float(t_s)

    def step(self, t_s: float) -> BaseState:
        """Advance to time ``t_s`` [s since start] and return the state there."""
        dt = 0.0 if self._t_s is None else max(0.0, t_s - self._t_s)
        self._t_s = t_s
        self._update_enabled(t_s)
        self._update_stale(t_s)
        following = self._enabled and self._fresh(t_s)   # commands count only while enabled
        if self.mode != 'cmd_vel' and (following or not self._enabled):
            self._paused = True                # the circle's clock pauses at self._tau_s
            self.overrides += int(following and not self._commanded)
            self._commanded = self._commanded or following
        if self.mode == 'cmd_vel' or self._paused:
            if dt > 0.0:
                self._follow(self._cmd if following else np.zeros(3), dt)
            if self._paused and self._enabled and not following and not self._v_world.any():
                self._end_pause(t_s)
        elif self.mode == 'circle':
            self._pose, self._v_world = self._on_circle(t_s)
        twist = world_to_base(self._pose[2], self._v_world)
        pose_r, twist_r = self._pose.copy(), twist.copy()
        if self.noise.any:
            n = self.noise
            pose_r += self._rng.normal(0.0, 1.0, 3) * (n.position, n.position, n.heading)
            twist_r += self._rng.normal(0.0, 1.0, 3) * (n.linear_velocity, n.linear_velocity, n.angular_velocity)
        return BaseState(t_s, self._pose.copy(), twist, pose_r, twist_r)

    def _update_enabled(self, t_s: float) -> None:
        """Whether the base may move at t_s: a true enable no older than the timeout, or no heartbeat required."""
        enabled = not self.heartbeat_required or (
            self.enable_value is True and t_s - self._enable_t_s <= self.heartbeat_timeout_s)
        self.holds += int(self._enabled and not enabled)
        self._started = self._started or enabled
        self._enabled = enabled

    def _update_stale(self, t_s: float) -> None:
        stale = not self._fresh(t_s)
        self.timeouts += int(stale and not self._stale)
        self._stale = stale

    def _end_pause(self, t_s: float) -> None:
        """At rest, enabled, no fresh command: re-anchor the circle here and resume its clock (ramped,
        unless it never ran: from phase 0 the circle's own start ramp is the ramp)."""
        self._paused = self._commanded = False
        self._resume = (t_s, self._tau_s, self.resume_ramp_s if self._tau_s > 0.0 else 0.0)
        self._offset = self._pose - self.circle.sample(self._tau_s, self.start)[0]

    def _on_circle(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Pose and world rate on the (re-anchored) circle at t_s; the circle's clock runs ramped after a resume."""
        tau, dtau = t_s, 1.0                   # no pause yet (no heartbeat required): BaseCircle exactly
        if self._resume is not None:
            t_resume, tau_resume, ramp_s = self._resume
            phase, dtau = ramped_phase(t_s - t_resume, ramp_s)
            tau = tau_resume + phase
        self._tau_s = tau
        pose, rate = self.circle.sample(tau, self.start)
        return np.asarray(pose, float) + self._offset, np.asarray(rate, float) * dtau

    def _fresh(self, t_s: float) -> bool:
        return self._cmd is not None and t_s - self._cmd_t_s <= self.cmd_timeout_s

    def _follow(self, target_base: np.ndarray, dt: float) -> None:
        """One step of dt [s] towards the base-frame velocity ``target_base``, within the limits."""
        lim = self.limits
        target = np.array(target_base, dtype=float)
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
