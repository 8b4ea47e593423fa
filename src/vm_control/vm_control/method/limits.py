"""Joint limits as velocity bounds and as a null-space pull, for the IK.

Inside a margin of width ``margin`` before a hard position limit, the velocity allowed towards
that limit falls linearly to zero at the limit; away from it the joint may always move at full
speed. Zero velocity is therefore always allowed, also for a joint that starts inside its margin
or beyond its limit, which can then only move back. With ``margin > dq_max * dt`` an Euler step
never crosses a limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_clip = np._core.umath.clip     # the ufunc: a third of np.clip's per-call cost on 17 values
_count_nonzero = np._core.multiarray.count_nonzero     # without the array-function dispatch
CLEAR = 1e-6    # [-] relative: "clear of a margin" keeps this share of the margin in hand against rounding


@dataclass(frozen=True)
class JointLimits:
    """Position limits [rad or m] and velocity limits [rad/s or m/s] of the virtual robot's joints."""

    lower: np.ndarray
    upper: np.ndarray
    dq_max: np.ndarray
    margin: np.ndarray      # [rad or m] width of the slow-down zone before each position limit

    def __post_init__(self) -> None:
        if not (np.all(self.margin > 0.0) and np.all(np.isfinite(self.margin))):
            raise ValueError(f'limit margins must be finite and > 0, got {self.margin}')
        # unbounded (virtual) joints still stop at a finite position limit: give the taper a finite slope
        object.__setattr__(self, '_slope', np.where(np.isfinite(self.dq_max), self.dq_max, 1e6) / self.margin)
        object.__setattr__(self, '_neg_dq_max', -self.dq_max)
        # where the avoidance starts; a range narrower than two margins pushes to its middle
        soft_lower, soft_upper = self.lower + self.margin, self.upper - self.margin
        narrow = soft_lower > soft_upper             # never true for an infinite limit
        middle = 0.5 * (np.where(narrow, self.lower, 0.0) + np.where(narrow, self.upper, 0.0))
        object.__setattr__(self, '_soft_lower', np.where(narrow, middle, soft_lower))
        object.__setattr__(self, '_soft_upper', np.where(narrow, middle, soft_upper))
        # clear of both margins, the bounds are +-dq_max and the avoidance 0, exactly; not so for a joint with
        # no speed limit but a finite position limit (its bound is a finite taper): never clear
        clear = self.margin * (1.0 + CLEAR)
        tapered = ~np.isfinite(self.dq_max) & (np.isfinite(self.lower) | np.isfinite(self.upper))
        object.__setattr__(self, '_clear_lower', np.where(tapered, np.inf, self.lower + clear))
        object.__setattr__(self, '_clear_upper', np.where(tapered, -np.inf, self.upper - clear))
        object.__setattr__(self, '_full_speed', (_read_only(-self.dq_max), _read_only(self.dq_max)))

    def velocity_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) with lo <= 0 <= hi: velocity limits, tapered to 0 at the position limits."""
        # dq_max * clip(distance / margin, 0, 1); infinite limits give infinite distance, hence dq_max
        return (_clip(self._slope * (self.lower - q), self._neg_dq_max, 0.0),
                _clip(self._slope * (self.upper - q), 0.0, self.dq_max))

    def avoidance(self, q: np.ndarray, gain: float) -> np.ndarray:
        """Null-space velocity [1/s * rad] pushing joints out of their margins, 0 elsewhere."""
        # clip(q, soft limits) - q = depth into the lower margin minus depth into the upper one
        return gain * (_clip(q, self._soft_lower, self._soft_upper) - q)

    def bounds_and_avoidance(self, q: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``velocity_bounds(q)`` and ``avoidance(q, gain)``, or None for an avoidance of exactly 0 (hot path).

        When every joint is clear of its margins, two comparisons replace the nine array operations:
        the bounds are then the constant (read-only) +-dq_max.
        """
        if _count_nonzero(q >= self._clear_lower) + _count_nonzero(q <= self._clear_upper) == 2 * q.shape[0]:
            return *self._full_speed, None
        return *self.velocity_bounds(q), self.avoidance(q, gain)

    def violations(self, q: np.ndarray, dq: np.ndarray, tol: float = 1e-9) -> int:
        """How many joints are beyond a position limit or a velocity limit."""
        beyond_position = (q < self.lower - tol) | (q > self.upper + tol)
        beyond_velocity = np.abs(dq) > self.dq_max * (1.0 + tol)
        return int(np.count_nonzero(beyond_position | beyond_velocity))


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a
