"""Reference trajectories: value and time derivative at time t, anchored at where the motion starts.

Every trajectory starts at rest and blends in with a quintic ramp, so reference velocities are
continuous from t = 0 (no step in the feed-forward when the controller starts).

* ``WoolWinding``  -- the virtual mechanism's task of the paper: a circle in x-y plus a smooth
  back-and-forth translation along z, in the T0 frame (task coordinates x0 = q0 = (x, y, z)).
* ``PhasedMotion`` -- piecewise quintic moves in task coordinates with named phases
  (experiment 2: grasp, hold, move along z, release).
* ``BaseCircle``   -- the mobile base driving a circle on the floor (x, y, theta in the world).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from vm_control.errors import ConfigError


def quintic(u: float) -> tuple[float, float]:
    """s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] and ds/du; 0 before, 1 after."""
    if u <= 0.0:
        return 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2


def ramped_phase(t: float, ramp_s: float) -> tuple[float, float]:
    """Phi(t) = integral of a quintic speed ramp (0 -> 1 over ramp_s) and its derivative s(t)."""
    if t <= 0.0:
        return 0.0, 0.0
    if ramp_s <= 0.0:
        return t, 1.0
    if t >= ramp_s:
        return ramp_s / 2.0 + (t - ramp_s), 1.0
    u = t / ramp_s
    return ramp_s * u ** 4 * (2.5 - 3.0 * u + u * u), quintic(u)[0]


@dataclass(frozen=True)
class WoolWinding:
    """Circle of ``radius`` [m] in x-y once per ``period_s``, z back and forth over ``z_amplitude`` [m]."""

    radius: float = 0.05
    period_s: float = 4.0
    z_amplitude: float = 0.05
    z_period_s: float = 20.0
    ramp_s: float = 1.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        for name in ('period_s', 'z_period_s'):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f'wool_winding.{name}: must be > 0, got {getattr(self, name)}')
        if not (self.radius >= 0.0 and self.ramp_s >= 0.0) or not np.isfinite([self.radius, self.ramp_s]).all():
            raise ConfigError(f'wool_winding: radius and ramp_s must be finite and >= 0, got {self.radius}, {self.ramp_s}')
        if not np.isfinite(self.z_amplitude):
            raise ConfigError(f'wool_winding.z_amplitude: must be finite, got {self.z_amplitude}')
        # angular rates [rad/s] of the circle and of the z motion, computed once
        object.__setattr__(self, '_w', (-1.0 if self.clockwise else 1.0) * 2.0 * math.pi / self.period_s)
        object.__setattr__(self, '_wz', 2.0 * math.pi / self.z_period_s)

    @property
    def dim(self) -> int:
        """Task coordinates it drives: x, y, z."""
        return 3

    def sample(self, t: float, x_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Task reference (x, y, z) [m] and its velocity [m/s] at t [s] after the start."""
        Phi, s = ramped_phase(t, self.ramp_s)
        w, wz, r, a = self._w, self._wz, self.radius, self.z_amplitude
        phi, dphi = w * Phi, w * s
        c, sn = math.cos(phi), math.sin(phi)
        x = x_start + np.array([r * (c - 1.0), r * sn, a * (1.0 - math.cos(wz * Phi)) / 2.0])
        v = np.array([-r * sn * dphi, r * c * dphi, a * wz * math.sin(wz * Phi) * s / 2.0])
        return x, v


@dataclass(frozen=True)
class Phase:
    name: str
    duration_s: float
    delta: np.ndarray       # displacement in task coordinates over the phase (zeros: hold)

    def __post_init__(self) -> None:
        if self.delta is not None:      # None only while the scenario reader fills in holds
            object.__setattr__(self, 'delta', np.array(self.delta, dtype=float).reshape(-1))


@dataclass(frozen=True)
class PhasedMotion:
    """Quintic moves by ``delta`` over each phase, one after the other; hold after the last."""

    phases: Sequence[Phase] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not self.phases:
            raise ConfigError('phased trajectory: needs at least one phase, got none')
        for ph in self.phases:
            if not ph.duration_s > 0.0:
                raise ConfigError(f'phased trajectory: phase {ph.name!r} duration_s must be > 0, got {ph.duration_s}')
            if len(ph.delta) != len(self.phases[0].delta):
                raise ConfigError(f'phased trajectory: phase {ph.name!r} delta has {len(ph.delta)} values, '
                                  f'the first phase has {len(self.phases[0].delta)}')
            if not np.all(np.isfinite(ph.delta)):
                raise ConfigError(f'phased trajectory: phase {ph.name!r} delta must be finite, got {ph.delta.tolist()}')

    @property
    def dim(self) -> int:
        return len(self.phases[0].delta)

    @property
    def duration_s(self) -> float:
        return float(sum(ph.duration_s for ph in self.phases))

    def phase_at(self, t: float) -> str:
        """Name of the phase at t (the last one after the end)."""
        start = 0.0
        for ph in self.phases:
            if t < start + ph.duration_s:
                return ph.name
            start += ph.duration_s
        return self.phases[-1].name

    def sample(self, t: float, x_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.array(x_start, dtype=float)
        v = np.zeros_like(x)
        start = 0.0
        for ph in self.phases:
            u = (t - start) / ph.duration_s
            s, ds = quintic(u)
            x = x + s * ph.delta
            if 0.0 < u < 1.0:
                v = ds / ph.duration_s * ph.delta
            start += ph.duration_s
        return x, v


@dataclass(frozen=True)
class BaseCircle:
    """Planar base pose (x, y, theta) [m, m, rad] on a circle of ``radius`` once per ``period_s``.

    The circle passes through the start pose; its centre lies at ``center_direction`` [rad, world]
    from it. ``heading``: 'fixed' keeps theta (the XR4000 is holonomic), 'tangent' turns with the path.
    """

    radius: float = 0.1
    period_s: float = 30.0
    center_direction: float = np.pi / 2.0
    heading: str = 'fixed'
    ramp_s: float = 2.0

    def __post_init__(self) -> None:
        if self.heading not in ('fixed', 'tangent'):
            raise ConfigError(f"base circle: heading must be 'fixed' or 'tangent', got {self.heading!r}")
        if not self.period_s > 0.0 or not 0.0 <= self.radius < np.inf:
            raise ConfigError(f'base circle: needs period_s > 0 and radius >= 0, got {self.period_s}, {self.radius}')
        if not (np.isfinite(self.center_direction) and 0.0 <= self.ramp_s < np.inf):
            raise ConfigError(f'base circle: needs a finite center_direction and ramp_s >= 0, '
                              f'got {self.center_direction}, {self.ramp_s}')

    def sample(self, t: float, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, y, theta) and its world-frame rate (vx, vy, omega) at t [s]."""
        Phi, s = ramped_phase(t, self.ramp_s)
        w = 2.0 * np.pi / self.period_s
        a0 = self.center_direction + np.pi          # angle of the start point seen from the centre
        cx = start[0] + self.radius * np.cos(self.center_direction)
        cy = start[1] + self.radius * np.sin(self.center_direction)
        a, da = a0 + w * Phi, w * s
        theta, dtheta = (start[2], 0.0) if self.heading == 'fixed' else (start[2] + w * Phi, da)
        pose = np.array([cx + self.radius * np.cos(a), cy + self.radius * np.sin(a), theta])
        rate = np.array([-self.radius * np.sin(a) * da, self.radius * np.cos(a) * da, dtheta])
        return pose, rate


@dataclass(frozen=True)
class BaseStill:
    """A base that does not move."""

    def sample(self, t: float, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array(start, dtype=float), np.zeros(3)
