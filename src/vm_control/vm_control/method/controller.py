"""The virtual-mechanism controller: references and measurements in, joint velocities out.

Closed loop of the paper's section 3: feed-forward + P on positions, quaternion error on
orientation, for the mechanism-task rows and the closure rows; the IK of ``ik.py``; q0 integrated
here as controller state. Pure numpy + pinocchio: the ROS node converts messages and calls ``step``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vm_control.errors import ConfigError
from vm_control.method.frames import orientation_error
from vm_control.method.ik import ExtendedJacobianIk, SigmaMin
from vm_control.method.limits import JointLimits
from vm_control.method.virtual_robot import VirtualRobot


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


@dataclass(slots=True)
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
    sigma: SigmaMin           # the IK's sigma_min, evaluated when read
    damping: float
    saturated: int

    @property
    def sigma_min(self) -> float:
        return float(self.sigma)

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
        n = self._n_task = vr.mechanism.task_dim
        self._J_e = np.zeros((n + 6, vr.p))      # [J0*; J_r], J0* = [0 J0 0]
        self._J_r = self._J_e[n:]
        self._v_e = np.zeros(n + 6)
        # gains of the errors [x0_ref - x0; e_p; e_o] in v_e
        self._kp = np.array([gains.task_kp] * n + [gains.closure_kp] * 3 + [gains.closure_ko] * 3)
        self._v_task, self._v_closure = self._v_e[:n], self._v_e[n:]
        # the 'joints' task has the constant J0 = I: written once
        self._J0_constant = vr.mechanism.task == 'joints'
        if self._J0_constant:
            self._J_e[:n, vr.s0] = vr.mechanism.task_at(np.zeros(vr.n0))[1]
        self._q_r = np.empty(vr.p)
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
        vr, n, J_e = self.vr, self._n_task, self._J_e
        q_r = self._q_r             # internal: nothing that the step returns refers to it
        q_r[vr.s1], q_r[vr.s0], q_r[vr.s2] = q1, self.q0, q2
        T = vr.kinematics_into(q_r, self._J_r)
        x0, J0 = vr.mechanism.task_at(self.q0)
        if not self._J0_constant:
            J_e[:n, vr.s0] = J0
        x0_ref, v0_ref = self.trajectory.sample(t, self.x0_start)
        errors = self._errors(x0_ref, x0, T_ref, T)
        v_e = self._task_velocity(errors, v0_ref, V_ref, scale)
        closure_scale = scale if closure_scale is None else closure_scale
        fade = max(scale, closure_scale)        # the joint velocities' scale; row blocks relative to it
        if fade != 1.0 and fade > 0.0:
            v_e[:n] *= scale / fade
            v_e[n:] *= closure_scale / fade

        lo, hi, avoidance = self.limits.bounds_and_avoidance(q_r, self.nullspace.limit_gain)
        xi = self._rest_gain * (self.q_rest - q_r)
        if avoidance is not None:
            xi += avoidance
        res = self.ik.solve(J_e, v_e, xi, lo, hi)
        dq = res.dq
        if fade != 1.0:
            dq *= fade

        dq0 = dq[vr.s0]
        self.q0 = self.q0 + dq0 * dt
        return ControlStep(dq[vr.s1], dq[vr.s2], dq0, self.q0, x0_ref, x0.copy(), T, errors[n:n + 3], errors[n + 3:],
                           res.sigma, res.damping, res.saturated)

    def _errors(self, x0_ref: np.ndarray, x0: np.ndarray, T_ref: np.ndarray, T: np.ndarray) -> np.ndarray:
        """[x0_ref - x0; e_p; e_o] in a new array: the task error and the closure errors (base 1)."""
        n = self._n_task
        errors = np.empty(n + 6)
        np.subtract(x0_ref, x0, out=errors[:n])
        np.subtract(T_ref[:3, 3], T[:3, 3], out=errors[n:n + 3])
        errors[n + 3:] = orientation_error(T_ref[:3, :3], T[:3, :3])
        return errors

    def _task_velocity(self, errors: np.ndarray, v0_ref: np.ndarray, V_ref: np.ndarray, scale: float) -> np.ndarray:
        """v_e: feed-forward + P for both row blocks (the gains' product first, as the sums commute)."""
        np.multiply(self._kp, errors, out=self._v_e)
        self._v_task += v0_ref if scale == 1.0 else scale * v0_ref
        self._v_closure += V_ref
        return self._v_e
