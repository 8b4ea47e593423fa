"""The command guard: newest joint velocity command -> next commanded joint position, never unsafe.

Sits between the controller's velocity command and ``cmd.jnt_pos`` of the FRI answer. Per cycle
(:meth:`CommandGuard.step`) it

* replaces a command older than ``command_timeout_s`` (or none at all) by zero velocity: hold;
* clamps every joint velocity to ``[-dq_max, dq_max]`` [rad/s];
* clamps the integrated position to ``[q_min, q_max]`` [rad]. A position that is already outside
  (the guard was synced to a mirrored pose beyond the configured limits) is never pulled back
  in one step: such a joint may stay or move inwards, at most ``dq_max * dt`` per cycle;
* integrates ``q += dq * dt`` with the cycle time it is given (the KRC's declared one, at most
  what the measurements' arrival rate shows: vm_fri_mock.bridge.remote).

Hence, by construction, ``|q_next - q| <= dq_max * dt`` for every joint in every cycle: the guard
cannot send a jump. In monitor mode the owner calls :meth:`CommandGuard.sync` with the mirrored
position every cycle, so the first command-mode cycle starts exactly where the KRC stands.

:func:`check_velocity` validates an incoming command (length, numbers, finiteness);
:func:`robot_limits` gives the default limits from the robot's URDF with a margin, and
:func:`check_within_robot` refuses overrides beyond that URDF.
No ROS in here: plain numpy, testable alone.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from vm_fri_mock.bridge.errors import BridgeConfigError, BridgeError, CommandRejectedError

__all__ = [
    'DEFAULT_POSITION_MARGIN_RAD',
    'DEFAULT_VELOCITY_SCALE',
    'MAX_COMMAND_TIMEOUT_S',
    'CommandGuard',
    'check_velocity',
    'check_within_robot',
    'robot_limits',
]

DEFAULT_POSITION_MARGIN_RAD = float(np.deg2rad(2.0))   # [rad] kept off each hardware position limit
DEFAULT_VELOCITY_SCALE = 0.9                           # [1] fraction of the hardware velocity limit
MAX_COMMAND_TIMEOUT_S = 0.2                            # [s] the longest watchdog the guard accepts


def _vector(name: str, values: object, n: int) -> np.ndarray:
    """``values`` as a fresh float64 (n,) array; a single value is broadcast. Raises BridgeConfigError."""
    try:
        a = np.array(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise BridgeConfigError(name, values, f'expected {n} numbers') from None
    if a.size == 1:
        a = np.full(n, a[0])
    if a.shape != (n,):
        raise BridgeConfigError(name, values, f'expected 1 or {n} numbers, got {a.size}')
    if not np.isfinite(a).all():
        raise BridgeConfigError(name, values, 'expected finite numbers')
    return a


class CommandGuard:
    """Velocity integration with position/velocity clamps, a command watchdog and no jumps.

    Args:
        q_min, q_max: joint position limits [rad], (n,) each, q_min < q_max.
        dq_max: joint velocity limits [rad/s], (n,), > 0.
        command_timeout_s: a command older than this [s] is replaced by zero velocity (hold);
            0 < t <= MAX_COMMAND_TIMEOUT_S (0.2 s: a watchdog of seconds lets a dead controller's
            last command drive the arm for that long).

    Raises:
        BridgeConfigError naming the offending argument by its ROS parameter name (limits.q_min, ...).
    """

    def __init__(self, q_min: Sequence[float], q_max: Sequence[float], dq_max: Sequence[float],
                 command_timeout_s: float = 0.05) -> None:
        n = np.size(q_min)
        if n == 0:
            raise BridgeConfigError('limits.q_min', q_min, 'expected at least one joint')
        self.q_min = _vector('limits.q_min', q_min, n)
        self.q_max = _vector('limits.q_max', q_max, n)
        self.dq_max = _vector('limits.dq_max', dq_max, n)
        if not (self.q_min < self.q_max).all():
            raise BridgeConfigError('limits.q_max', q_max, f'every q_max must exceed q_min {self.q_min.tolist()}')
        if not (self.dq_max > 0.0).all():
            raise BridgeConfigError('limits.dq_max', dq_max, 'every velocity limit must be > 0 [rad/s]')
        if not 0.0 < command_timeout_s <= MAX_COMMAND_TIMEOUT_S:
            raise BridgeConfigError('command_timeout_s', command_timeout_s,
                                    f'expected 0 < timeout <= {MAX_COMMAND_TIMEOUT_S} [s]')
        self.n = n
        self.command_timeout_s = float(command_timeout_s)
        self._zero = np.zeros(n)
        self._neg_dq_max = -self.dq_max
        self._q: Optional[np.ndarray] = None
        self.holding = True                  # the last step used zero velocity (no fresh command)
        self.watchdog_cycles = 0             # steps that held because the command was missing or stale
        self.watchdog_trips = 0              # times a fresh command went stale (moving -> holding)
        self.velocity_clamped_cycles = 0     # steps that cut a velocity to dq_max
        self.position_clamped_cycles = 0     # steps that stopped a joint at a position limit

    @property
    def q(self) -> Optional[np.ndarray]:
        """The last commanded joint position [rad]; None before the first :meth:`sync`."""
        return self._q

    def sync(self, q: np.ndarray) -> np.ndarray:
        """Take ``q`` [rad] (the mirrored position in monitor mode) as the integrator state; return it."""
        self._q = np.array(q, dtype=np.float64)
        return self._q

    def step(self, dq: Optional[np.ndarray], age_s: float, dt_s: float) -> np.ndarray:
        """The next commanded position [rad] for velocity ``dq`` [rad/s] received ``age_s`` [s] ago.

        ``dq`` None (no command yet) or older than the timeout means hold. ``dt_s`` [s] is the
        cycle to integrate over (the KRC's command sample time, checked against the arrival rate by
        the remote); a non-positive one holds as well.

        Raises:
            BridgeError if called before :meth:`sync`.
        """
        q = self._q
        if q is None:
            raise BridgeError('CommandGuard.step before sync: no position to integrate from')
        if dq is None or not age_s <= self.command_timeout_s:
            dq = self._zero
            self.watchdog_cycles += 1
            if not self.holding:
                self.watchdog_trips += 1
            self.holding = True
        else:
            self.holding = False
        if ((q < self.q_min - IMPOSSIBLE_BEYOND_RAD) | (q > self.q_max + IMPOSSIBLE_BEYOND_RAD)).any():
            # synced to a mirror no arm can be at (a faulty KRC, a corrupted datagram): command a
            # position within the limits from the first command cycle on, held ones too. A joint just
            # outside (the margin band, a tracking error) is not clamped: it moves back inwards at
            # dq_max, no jump
            q = self._q = np.minimum(np.maximum(q, self.q_min), self.q_max)
            self.position_clamped_cycles += 1
        if not dt_s > 0.0:
            return q
        # velocities that keep q within [q_min, q_max] (q is inside by now, so 0 is always allowed)
        lo = (self.q_min - q) / dt_s
        hi = (self.q_max - q) / dt_s
        np.maximum(np.minimum(lo, 0.0, out=lo), self._neg_dq_max, out=lo)
        np.minimum(np.maximum(hi, 0.0, out=hi), self.dq_max, out=hi)
        dq_safe = np.minimum(np.maximum(dq, lo), hi)
        q_next = q + dq_safe * dt_s
        if dq is not self._zero and (dq_safe != dq).any():   # a limit acted: count it, and mind rounding
            velocity_cut = bool((np.abs(dq) > self.dq_max).any())
            self.velocity_clamped_cycles += velocity_cut
            self.position_clamped_cycles += bool((dq_safe != np.clip(dq, self._neg_dq_max, self.dq_max)).any())
            # (q_max - q) / dt * dt may overshoot q_max by an ulp
            q_next = np.minimum(np.maximum(q_next, np.minimum(self.q_min, q)), np.maximum(self.q_max, q))
        self._q = q_next
        return q_next


# [rad] beyond the limits by more than this, a synced position is taken as impossible (the margin
# kept off the URDF limits is 0.035 rad by default; no arm tracks 0.1 rad beyond its hardware limit)
IMPOSSIBLE_BEYOND_RAD = 0.1


def check_velocity(values: object, n: int) -> np.ndarray:
    """``values`` as a fresh float64 (n,) velocity command [rad/s].

    Raises:
        CommandRejectedError: not numbers, not exactly ``n`` of them, or NaN/inf among them.
    """
    try:
        dq = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise CommandRejectedError(f'expected {n} numbers [rad/s], got {type(values).__name__}', values) from None
    if dq.shape != (n,):
        raise CommandRejectedError(f'expected {n} joint velocities [rad/s], got shape {dq.shape}', values)
    if not np.isfinite(dq).all():
        bad = np.flatnonzero(~np.isfinite(dq)).tolist()
        raise CommandRejectedError(f'non-finite velocity at joint index {bad}: {dq.tolist()}', values)
    return dq


def robot_limits(robot: str = 'lwr4', position_margin_rad: float = DEFAULT_POSITION_MARGIN_RAD,
                 velocity_scale: float = DEFAULT_VELOCITY_SCALE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_min, q_max, dq_max) [rad, rad, rad/s] of ``robot`` (vm_description.robots.load_arm key or URDF path).

    The position range shrinks by ``position_margin_rad`` at each end, velocities scale by
    ``velocity_scale``. The URDF is the one source of the hardware numbers (LWR 4+: +-170/120 deg,
    112.5 deg/s, A4 180 deg/s).

    Raises:
        BridgeConfigError (bad margin or scale, unknown robot).
    """
    from vm_description.errors import ConfigError
    from vm_description.robots import load_arm

    try:
        arm = load_arm(robot)
    except ConfigError as err:
        raise BridgeConfigError('limits.robot', robot, str(err)) from None
    half_range = 0.5 * float(np.min(arm.q_upper - arm.q_lower))
    if not 0.0 <= position_margin_rad < half_range:
        raise BridgeConfigError('limits.position_margin', position_margin_rad,
                                f'expected 0 <= margin < {half_range:.3f} rad')
    if not 0.0 < velocity_scale <= 1.0:
        raise BridgeConfigError('limits.velocity_scale', velocity_scale, 'expected 0 < scale <= 1')
    return (np.array(arm.q_lower) + position_margin_rad, np.array(arm.q_upper) - position_margin_rad,
            np.array(arm.dq_max) * velocity_scale)


def check_within_robot(q_min: Sequence[float], q_max: Sequence[float], dq_max: Sequence[float],
                       robot: str = 'lwr4') -> None:
    """Refuse limits beyond ``robot``'s hardware (its URDF, no margin): an override may only narrow them.

    Raises:
        BridgeConfigError naming the parameter (limits.q_min, limits.q_max, limits.dq_max), its
        value and the hardware limit.
    """
    hw_min, hw_max, hw_dq = robot_limits(robot, 0.0, 1.0)
    for name, values, bound, sign in (('limits.q_min', q_min, hw_min, -1.0), ('limits.q_max', q_max, hw_max, 1.0),
                                      ('limits.dq_max', dq_max, hw_dq, 1.0)):
        # (a limit written with the URDF's own digits is not beyond it)
        if not (sign * _vector(name, values, bound.size) <= sign * bound + 1e-9).all():
            raise BridgeConfigError(name, values, f'beyond the {robot} hardware limits {np.round(bound, 4).tolist()}')
