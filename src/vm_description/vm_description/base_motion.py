"""The mobile base's motion on the floor: pose (x, y, theta) in the world and its rate at time t.

What the offline simulation and the controller's scenario (vm_control) and the base mock
(vm_fri_mock) all drive, anchored at the start pose and starting at rest (quintic speed ramp).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vm_description.errors import ConfigError
from vm_description.ramps import ramped_phase

__all__ = ['BaseCircle', 'BaseStill']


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
