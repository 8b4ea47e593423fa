"""Velocity perturbations added to an arm's joint commands during a phase of the task (paper 5.2).

Experiment 2 tests the hold's robustness with "velocity perturbations applied on the first four
joints" of arm 2 while the objects are held. They belong to the task, not to the clock: scheduled in
trajectory time from the start of a named phase of a phased trajectory, so that a run that starts
late or pauses for a safety stop still perturbs the hold and nothing else. The controller adds
them to its commands (a stop holds them with everything else) and publishes what it applied on
``/vm_controller/perturbation``, which is what Fig. 9's middle panel shows.

Scenario schema (a list under ``perturbations:``)::

    - {arm: arm2, joints: [0, 1, 2, 3], amplitude_rad_s: 0.03, frequency_hz: 1.0,
       phase: hold, start_s: 1.0, duration_s: 4.0}

``v = A sin(2 pi f (t - t_start))`` [rad/s] per listed joint (f = 0: a constant A); ``start_s`` is
counted from the phase's start, ``duration_s`` defaults to the rest of the phase, and the window must
lie inside the phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['VelocityPerturbation']


@dataclass(frozen=True)
class VelocityPerturbation:
    """``amplitude_rad_s`` on ``joints`` of ``arm`` between trajectory times ``t_start`` and ``t_end`` [s]."""

    arm: str
    joints: tuple[int, ...]
    amplitude_rad_s: np.ndarray     # one per listed joint [rad/s]
    frequency_hz: float
    phase: str
    t_start: float                  # [s] trajectory time
    t_end: float
    n_joints: int = 7

    def value(self, tau_s: float) -> np.ndarray | None:
        """The (n_joints,) velocity to add at trajectory time ``tau_s`` [rad/s]; None outside the window."""
        if not self.t_start <= tau_s < self.t_end:
            return None
        v = np.zeros(self.n_joints)
        w = 2.0 * math.pi * self.frequency_hz
        v[list(self.joints)] = self.amplitude_rad_s * (math.sin(w * (tau_s - self.t_start)) if w else 1.0)
        return v
