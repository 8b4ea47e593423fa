"""The quintic blends every trajectory of the suite starts with, so reference velocities are continuous.

Used by the base's circle (here, base_motion), the task trajectories and the supervisor's fade-in
(vm_control). Plain floats: no numpy.
"""

from __future__ import annotations

__all__ = ['quintic', 'ramped_phase']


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
