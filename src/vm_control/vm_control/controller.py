"""The virtual-mechanism controller: references and measurements in, joint velocities out.

Closed loop of the paper's section 3: feed-forward + P on positions, quaternion error on
orientation, for the mechanism-task rows and the closure rows; the IK of ``ik.py``; q0 integrated
here as controller state. Pure numpy + pinocchio: the ROS node converts messages and calls ``step``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vm_control.errors import ConfigError
from vm_control.frames import orientation_error
from vm_control.ik import ExtendedJacobianIk
from vm_control.limits import JointLimits
from vm_control.virtual_robot import VirtualRobot


@dataclass(frozen=True)
class Gains:
    """Proportional gains of the closed loop [1/s]."""

    task_kp: float = 20.0       # mechanism task rows
    closure_kp: float = 20.0    # closure rows, position
    closure_ko: float = 20.0    # closure rows, orientation (quaternion error)

    def __post_init__(self) -> None:
        for name in ('task_kp', 'closure_kp', 'closure_ko'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f'gains.{name}: must be a finite value >= 0 [1/s], got {value}')


@dataclass(frozen=True)
class NullSpaceSettings:
    """The free vector xi: pull to a rest posture plus joint-limit avoidance [1/s]."""

    rest_gain: float = 1.0
    limit_gain: float = 5.0


@dataclass
class ControlStep:
    """What one step computed: commands, the state it integrated and what it saw."""

    dq1: np.ndarray           # [rad/s] command to arm 1
    dq2: np.ndarray           # [rad/s] command to arm 2
    dq0: np.ndarray           # mechanism joint rates
    q0: np.ndarray            # mechanism joints after this step's integration
    x0_ref: np.ndarray        # task reference
    x0: np.ndarray            # task value of the controller's q0 (before integration)
    T_b1_b2: np.ndarray       # closure actual: FK of the virtual robot (measured q1, q2)
    e_p: np.ndarray           # closure position error [m], base 1
    e_o: np.ndarray           # closure orientation (quaternion) error [rad], base 1
    sigma_min: float
    damping: float
    saturated: int

    @property
    def closure_error_m(self) -> float:
        return float(np.sqrt(self.e_p @ self.e_p))

    @property
    def closure_error_rad(self) -> float:
        """Angle of the closure orientation error (e_o = 2 sin(angle/2) axis)."""
        return 2.0 * float(np.arcsin(min(np.sqrt(self.e_o @ self.e_o) / 2.0, 1.0)))


class VmController:
    """Tracks a mechanism-task trajectory while keeping the chain closed on the base-2 reference."""

    def __init__(self, vr: VirtualRobot, trajectory, ik: ExtendedJacobianIk, limits: JointLimits,
                 gains: Gains = Gains(), nullspace: NullSpaceSettings = NullSpaceSettings(),
                 q_rest: np.ndarray | None = None) -> None:
        if trajectory.dim != vr.mechanism.task_dim:
            raise ConfigError(f'trajectory has {trajectory.dim} task coordinates, the mechanism task '
                              f'{vr.mechanism.task!r} has {vr.mechanism.task_dim}')
        self.vr = vr
        self.trajectory = trajectory
        self.ik = ik
        self.limits = limits
        self.gains = gains
        self.nullspace = nullspace
        self.q_rest = q_rest
        self._rest_gain = np.full(vr.p, nullspace.rest_gain)
        self._rest_gain[vr.s0] = 0.0          # no posture pull on the virtual joints
        self._n_task = vr.mechanism.task_dim
        self._J_e = np.zeros((self._n_task + 6, vr.p))      # [J0*; J_r], J0* = [0 J0 0]
        self._v_e = np.zeros(self._n_task + 6)
        self.q0: np.ndarray | None = None
        self.x0_start: np.ndarray | None = None

    def start(self, q1: np.ndarray, q2: np.ndarray, T_b1_b2: np.ndarray,
              q0_guess: np.ndarray | None = None) -> np.ndarray:
        """Find q0 from the measured configuration and anchor the trajectory there (t = 0)."""
        q1 = self.vr.arm1.check_q(q1, 'q1')
        q2 = self.vr.arm2.check_q(q2, 'q2')
        self.q0 = self.measured_q0(q1, q2, T_b1_b2, q0_guess)
        self.x0_start = self.vr.mechanism.task_at(self.q0)[0].copy()
        if self.q_rest is None:
            self.q_rest = self.vr.join(q1, self.q0, q2)
        return self.q0.copy()

    def measured_q0(self, q1: np.ndarray, q2: np.ndarray, T_b1_b2: np.ndarray,
                    q0_guess: np.ndarray | None = None) -> np.ndarray:
        """The q0 that the measured arms and base pose imply (least squares for < 6 joints)."""
        T0s = self.vr.mechanism_pose_from(q1, q2, T_b1_b2)
        guess = self.q0 if q0_guess is None else q0_guess
        return self.vr.mechanism.inverse(T0s, guess)

    def step(self, t: float, q1: np.ndarray, q2: np.ndarray, T_ref: np.ndarray, V_ref: np.ndarray,
             dt: float, scale: float = 1.0, closure_scale: float | None = None) -> ControlStep:
        """One control cycle at trajectory time t [s]; integrates q0 over dt [s].

        ``T_ref``: reference pose of base 2 in base 1; ``V_ref``: its velocity (linear of the base-2
        origin, angular; both in base 1) as feed-forward. q1, q2 are trusted (validated upstream).
        ``scale`` (0..1) fades the task in after a stop (its feed-forward, as the trajectory time
        advances at ``scale``, and its share of the joint velocities); ``closure_scale`` (default
        ``scale``) fades in the closure rows, faster, so that a base that kept moving during the
        stop is caught up with at once. The joint velocities are the IK's for the two scaled row
        blocks; q0 integrates what is really commanded.
        """
        if self.q0 is None:
            raise RuntimeError('VmController.step before start(): q0 is unknown')
        vr, g, n = self.vr, self.gains, self._n_task
        J_e, v_e = self._J_e, self._v_e
        q_r = np.concatenate([q1, self.q0, q2])
        T, J_e[n:] = vr.kinematics(q_r)

        x0, J_e[:n, vr.s0] = vr.mechanism.task_at(self.q0)
        x0_ref, v0_ref = self.trajectory.sample(t, self.x0_start)
        v_e[:n] = scale * v0_ref + g.task_kp * (x0_ref - x0)

        e_p = T_ref[:3, 3] - T[:3, 3]
        e_o = orientation_error(T_ref[:3, :3], T[:3, :3])
        v_e[n:n + 3] = V_ref[:3] + g.closure_kp * e_p
        v_e[n + 3:] = V_ref[3:] + g.closure_ko * e_o
        closure_scale = scale if closure_scale is None else closure_scale
        fade = max(scale, closure_scale)        # the joint velocities' scale; row blocks relative to it
        if fade != 1.0 and fade > 0.0:
            v_e[:n] *= scale / fade
            v_e[n:] *= closure_scale / fade

        xi = self._rest_gain * (self.q_rest - q_r) + self.limits.avoidance(q_r, self.nullspace.limit_gain)
        lo, hi = self.limits.velocity_bounds(q_r)
        res = self.ik.solve(J_e, v_e, xi, lo, hi)
        if fade != 1.0:
            res.dq *= fade

        dq0 = res.dq[vr.s0]
        self.q0 = self.q0 + dq0 * dt
        return ControlStep(dq1=res.dq[vr.s1], dq2=res.dq[vr.s2], dq0=dq0, q0=self.q0, x0_ref=x0_ref,
                           x0=x0.copy(), T_b1_b2=T, e_p=e_p, e_o=e_o,
                           sigma_min=res.sigma_min, damping=res.damping, saturated=res.saturated)
