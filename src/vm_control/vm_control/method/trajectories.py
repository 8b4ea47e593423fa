"""Reference trajectories: value and time derivative at time t, anchored at where the motion starts.

Every trajectory starts at rest and blends in with a quintic ramp, so reference velocities are
continuous from t = 0 (no step in the feed-forward when the controller starts).

* ``WoolWinding``  -- the virtual mechanism's task of the paper: a circle in x-y plus a smooth
  back-and-forth translation along z, in the T0 frame (task coordinates x0 = q0 = (x, y, z)).
* ``PhasedMotion`` -- piecewise quintic moves in task coordinates with named phases
  (experiment 2: grasp, hold, move along z, release).

The mobile base's circle (``BaseCircle``, ``BaseStill``) and the quintic blends live in
vm_description (base_motion, ramps): the base mock drives the same circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from vm_description.ramps import quintic, ramped_phase

from vm_control.errors import ConfigError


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

    def phase_window(self, name: str) -> tuple[float, float]:
        """[s] (start, end) of the phase called ``name`` in trajectory time. Raises: KeyError."""
        start = 0.0
        for ph in self.phases:
            if ph.name == name:
                return start, start + ph.duration_s
            start += ph.duration_s
        raise KeyError(name)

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
