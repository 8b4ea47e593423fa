"""Is a joint state one the robot can be in, and is it recent? The controller's input check. No ROS.

A finite joint state can still be impossible: outside the robot's joint limits (a1 = 5 rad against
2.97, or 1e300), or farther from the last good state than the joint can move in the time between
their stamps -- older stamps included: a state stamped just before the newest good one cannot be far
from it either (a republished, altered state is often stamped so). Taken as true, such a state drives
the arm at full speed towards nothing; so :meth:`JointStateCheck.check` refuses it (the node then
counts it and holds both arms, as for NaN).
And a state stamped long ago, or in the future, is no news about the arm now:
:meth:`JointStateCheck.stamp_problem` says so (the node then does not take it as fresh).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vm_control.errors import VmError

__all__ = ['ImplausibleStateError', 'JointStateCheck']


class ImplausibleStateError(VmError, ValueError):
    """A joint state no robot can be in; the message names the joint, the value and the bound."""


@dataclass
class JointStateCheck:
    """Plausibility of one arm's joint states against its limits (one instance per arm).

    Args:
        q_lower, q_upper: joint limits [rad] (the URDF's).
        dq_max: joint speed limits [rad/s].
        margin_rad: how far outside the limits a measurement may be (encoder noise, the KRC's own
            soft limits lie inside the URDF's) [rad].
        speed_factor: how much faster than dq_max two samples may imply (a velocity estimate from two
            samples is noisy; real motion never exceeds dq_max) [1].
        slack_rad: absolute slack on a jump, for samples a few µs apart [rad].
        max_age_s: a state stamped longer ago than this is stale [s].
        future_s: a state stamped later than now by more than this is from the future [s].
    """

    q_lower: np.ndarray
    q_upper: np.ndarray
    dq_max: np.ndarray
    margin_rad: float = 0.05
    speed_factor: float = 1.5
    slack_rad: float = 1e-3
    max_age_s: float = 0.05
    future_s: float = 0.01
    _q_last: np.ndarray | None = None
    _t_last_s: float | None = None

    def check(self, q: np.ndarray, stamp_s: float) -> None:
        """Accept ``q`` [rad] measured at ``stamp_s`` [s] as the newest good state, or refuse it.

        Raises: ImplausibleStateError (the last good state stays the reference).
        """
        low, high = q < self.q_lower - self.margin_rad, q > self.q_upper + self.margin_rad
        if low.any() or high.any():
            i = int(np.flatnonzero(low | high)[0])
            bound = self.q_lower[i] if low[i] else self.q_upper[i]
            raise ImplausibleStateError(f'joint {i} at {q[i]:.6g} rad, outside its limit {bound:.4g} rad '
                                        f'by more than {self.margin_rad:g} rad')
        if self._q_last is not None:          # newer or older: no farther than the joint moves between the stamps
            dt = abs(stamp_s - self._t_last_s)
            reach = self.dq_max * self.speed_factor * dt + self.slack_rad
            jump = np.abs(q - self._q_last)
            over = jump > reach
            if over.any():
                i = int(np.flatnonzero(over)[0])
                when = 'after' if stamp_s >= self._t_last_s else 'before'
                raise ImplausibleStateError(
                    f'joint {i} is {jump[i]:.4g} rad from the newest good state, stamped {dt:.4g} s {when} it: '
                    f'faster than it can move ({self.dq_max[i]:.3g} rad/s)')
        if self._t_last_s is None or stamp_s >= self._t_last_s:
            self._q_last, self._t_last_s = q, stamp_s

    def stamp_problem(self, stamp_s: float, now_s: float) -> str:
        """'' when a state stamped ``stamp_s`` [s] is recent at ``now_s`` [s] (same clock), else why not.
        Stamp 0 is no time at all (an unstamped message), never fresh."""
        if stamp_s == 0.0:
            return 'unstamped (header stamp 0): no news about when it was measured'
        age = now_s - stamp_s
        if age > self.max_age_s:
            return f'stamped {age:.3f} s ago (stale after {self.max_age_s:g} s)'
        if age < -self.future_s:
            return f'stamped {-age:.3f} s in the future (tolerance {self.future_s:g} s): clocks not in sync?'
        return ''
