"""The compliance policy of experiment 1 (paper §5.1): pushed -> compliant at once, then stiff again, slowly.

"When the torque was above threshold value, the robot instantly became compliant. After the
perturbation, stiffness became gradually high again. This gradual change of the stiffness
prevented the movements of the robot."

:class:`CompliancePolicy` is called once per FRI cycle with the estimated external joint torques
(``msr.data.est_ext_jnt_trq``) and returns the joint stiffness to command:

* any joint with ``|tau_ext| > torque_threshold`` (or a NaN estimate) -> every joint drops to
  ``low_stiffness`` in that very cycle;
* once all torques are back below the threshold for ``hold_s``, the stiffness rises linearly back
  to ``nominal_stiffness`` in ``ramp_s`` (from low to nominal), monotone, never overshooting;
* a new push during the ramp drops it at once again.

Pure numpy, no ROS.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from vm_fri_mock.bridge.command_guard import _vector
from vm_fri_mock.bridge.errors import BridgeConfigError

__all__ = ['CompliancePolicy']


class CompliancePolicy:
    """Stiffness schedule driven by the external torque estimate.

    Args:
        nominal_stiffness: joint stiffness when nobody pushes [Nm/rad], one value or ``n``.
        low_stiffness: stiffness while pushed [Nm/rad], 0 <= low <= nominal.
        torque_threshold: |external torque| that counts as a push [Nm], > 0, one value or ``n``.
        ramp_s: time of the rise from low to nominal [s], >= 0 (0: straight back).
        hold_s: time the torques must stay below threshold before the rise starts [s], >= 0.
        n: number of joints.

    Raises:
        BridgeConfigError naming the offending argument (with its ROS parameter name).
    """

    def __init__(self, nominal_stiffness: Sequence[float] | float, low_stiffness: Sequence[float] | float,
                 torque_threshold: Sequence[float] | float, ramp_s: float = 2.0, hold_s: float = 0.0,
                 n: int = 7) -> None:
        self.nominal = _vector('jnt_stiffness', nominal_stiffness, n)
        self.low = _vector('compliance.low_stiffness', low_stiffness, n)
        self.threshold = _vector('compliance.torque_threshold', torque_threshold, n)
        if not ((0.0 <= self.low) & (self.low <= self.nominal)).all():
            raise BridgeConfigError('compliance.low_stiffness', low_stiffness,
                                    f'expected 0 <= low <= nominal stiffness {self.nominal.tolist()} [Nm/rad]')
        if not (self.threshold > 0.0).all():
            raise BridgeConfigError('compliance.torque_threshold', torque_threshold, 'expected > 0 [Nm]')
        if not 0.0 <= ramp_s < np.inf:
            raise BridgeConfigError('compliance.ramp_s', ramp_s, 'expected a finite time >= 0 [s]')
        if not 0.0 <= hold_s < np.inf:
            raise BridgeConfigError('compliance.hold_s', hold_s, 'expected a finite time >= 0 [s]')
        self.ramp_s = float(ramp_s)
        self.hold_s = float(hold_s)
        self._rate = (self.nominal - self.low) / ramp_s if ramp_s > 0.0 else None   # [Nm/rad/s]
        self._stiffness = self.nominal.copy()
        self._quiet_s = np.inf      # time since the last push [s]
        self.pushed = False         # the last call saw a torque above threshold
        self.drops = 0              # push onsets (calls where the torque crossed above threshold)

    @property
    def stiffness(self) -> np.ndarray:
        """The stiffness of the last call [Nm/rad] (a copy)."""
        return self._stiffness.copy()

    @property
    def compliant(self) -> bool:
        """True while the stiffness is below nominal (dropped or still rising)."""
        return bool((self._stiffness < self.nominal).any())

    def reset(self) -> None:
        """Back to nominal stiffness, as if nobody had ever pushed."""
        self._stiffness = self.nominal.copy()
        self._quiet_s = np.inf
        self.pushed = False

    def __call__(self, ext_torque: np.ndarray, dt_s: float) -> np.ndarray:
        """The stiffness [Nm/rad] to command this cycle, given ``ext_torque`` [Nm] and the cycle time [s]."""
        pushed = not (np.abs(ext_torque) <= self.threshold).all()   # NaN counts as a push
        if pushed:
            if not self.pushed:
                self.drops += 1
            self._stiffness = self.low.copy()
            self._quiet_s = 0.0
        else:
            if dt_s > 0.0:
                self._quiet_s += dt_s
            if self._quiet_s >= self.hold_s and (self._stiffness < self.nominal).any():
                if self._rate is None:
                    self._stiffness = self.nominal.copy()
                else:
                    ramp_dt = min(dt_s, self._quiet_s - self.hold_s)   # the rise starts at hold_s exactly
                    self._stiffness = np.minimum(self._stiffness + self._rate * max(ramp_dt, 0.0), self.nominal)
        self.pushed = pushed
        return self._stiffness.copy()
