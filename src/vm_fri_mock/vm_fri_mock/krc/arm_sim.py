"""One simulated LWR 4 in FRI joint impedance mode: decoupled joint mass-spring-dampers and what a KRC measures.

Dynamics. The KRC decouples the arm's dynamics (and compensates gravity), so each joint i behaves as

    m_i ddq_i = k_i (q_cmd_i - q_i) - c_i dq_i + tau_add_i + tau_ext_i,      c_i = 2 d_i sqrt(k_i m_i)

with the commanded stiffness k [Nm/rad], normalised damping d (KRL default 0.7) and additional torque
tau_add [Nm]; tau_ext [Nm] is every external torque (fault pulses, pushes at the flange, the object
coupling). Inputs are held constant over a step and the step is integrated *exactly* (the 2x2 transition
matrix of each joint in closed form, for any k >= 0 and d >= 0), so it is stable and free of numerical
damping at every stiffness and step. A velocity perturbation dq_p [rad/s] (fault) is added to the joint
velocity: q += dq_p * dt after each step. The joints stop hard at the URDF position limits.

Effective inertia m_i [kg m^2]: the diagonal of the Pinocchio mass matrix at q_init plus an armature
(assumed reflected rotor inertia, 0.05 kg m^2 per joint by default), fixed for the run: the KRC's
decoupling makes the inertia each joint feels roughly constant, and a fixed m keeps the transition
matrices cacheable. ``inertia`` in the arm's config replaces it.

Measurements (what the msr datagram reports):
* msr_jnt_trq = k (q_cmd - q) - c dq + tau_add: the drive torque of the impedance law, gravity-free
  (the gravity torque g(q) is reported on its own in data.gravity).
* est_ext_jnt_trq = tau_ext, exactly (no estimation error modelled).
* est_ext_tcp_ft: the wrench at the flange origin that explains tau_ext, F = (J J^T)^-1 J tau_ext
  (J^T's pseudo-inverse, regularised by 1e-9 near singularities), expressed in the **flange frame**,
  ordered Fx Fy Fz Tz Ty Tx [N, Nm].
* jacobian: the flange Jacobian in the **base frame** (Pinocchio LOCAL_WORLD_ALIGNED), rows reordered
  to FRI's X Y Z RZ RY RX.
* msr_cart_pos: T_base_flange as 3x4 row-major; mass_matrix: M(q) (Pinocchio crba, the full symmetric
  matrix); gravity: g(q) [Nm] (Pinocchio, gravity -z of the base).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from vm_description.robots import ArmModel

__all__ = ['ArmSim', 'FRI_JACOBIAN_ROWS', 'impedance_transition']

FRI_JACOBIAN_ROWS = np.array([0, 1, 2, 5, 4, 3])   # Pinocchio's vx vy vz wx wy wz -> FRI's X Y Z RZ RY RX
FT_ORDER = np.array([0, 1, 2, 5, 4, 3])            # fx fy fz mx my mz -> Fx Fy Fz Tz Ty Tx
_REG_I = 1e-9 * np.eye(6)
_LOWER = np.tril_indices(7, -1)


def impedance_transition(k: np.ndarray, d: np.ndarray, m: np.ndarray, dt_s: float) -> tuple[np.ndarray, ...]:
    """Exact step of m ddq = -k q - 2 d sqrt(k m) dq + f (f constant), per joint, vectorised.

    Returns (p11, p12, p21, p22, g1): with the acceleration input b = f / m,
    q' = p11 q + p12 dq + g1 b and dq' = p21 q + p22 dq + p12 b. Valid for k >= 0, d >= 0 (under-,
    critically and over-damped; k = 0 is the double integrator).
    """
    w2 = k / m                                    # omega^2 [1/s^2]
    zw = d * np.sqrt(w2)                          # zeta * omega [1/s]
    s = zw * zw - w2                              # > 0 over-damped, < 0 under-damped
    r = np.sqrt(np.abs(s))
    t = dt_s
    with np.errstate(over='ignore', invalid='ignore'):
        cos_like = np.where(s > 0, np.cosh(r * t), np.cos(r * t))
        sin_like = np.where(s > 0, np.sinh(r * t) / np.where(r > 0, r, 1.0), t * np.sinc(r * t / np.pi))
    decay = np.exp(-zw * t)
    p12 = decay * sin_like                        # = integral of p22, the response of dq' to b
    p11 = decay * (cos_like + zw * sin_like)
    p22 = decay * (cos_like - zw * sin_like)
    p21 = -w2 * p12
    small = w2 * t * t < 1e-8
    g1 = np.where(small, 0.5 * t * t, (1.0 - p11) / np.where(small, 1.0, w2))
    return p11, p12, p21, p22, g1


class ArmSim:
    """State (q, dq) of one arm and its impedance step; kinematics cached for the current q.

    One pin.Data per instance (the ArmModel's): one ArmSim per ArmModel.
    """

    def __init__(self, model: ArmModel, q_init: np.ndarray, armature: np.ndarray | float = 0.05,
                 inertia: np.ndarray | None = None) -> None:
        """Raises: vm_description ConfigurationError if q_init is not 7 finite numbers."""
        self.model = model
        self.q = model.check_q(q_init, 'q_init')
        self.dq = np.zeros(model.nq)                   # [rad/s] impedance state
        self._zero = np.zeros(model.nq)
        self._zero.setflags(write=False)
        self.dq_perturb = self._zero                   # [rad/s] fault velocity added this step
        M = pin.crba(model.model, model.data, self.q)
        self.inertia = (np.array(inertia, dtype=np.float64) if inertia is not None
                        else np.diag(M).copy() + np.broadcast_to(armature, (model.nq,)))   # [kg m^2]
        self._key = None
        self._coef: tuple[np.ndarray, ...] = ()
        self.T_base_flange = np.eye(4)
        self.J = np.zeros((6, model.nq))               # Pinocchio order, base frame
        self._flange_id = model.model.getFrameId(model.flange_frame)
        self.update_kinematics()

    @property
    def velocity(self) -> np.ndarray:
        """[rad/s] the joint velocity including the fault perturbation."""
        return self.dq + self.dq_perturb

    def update_kinematics(self) -> None:
        """Flange pose and Jacobian at the current q (one Pinocchio pass, ~1.2 us)."""
        T, J = self.model.fk_jacobian(self.q)
        self.T_base_flange, self.J = T.copy(), J.copy()

    def step(self, dt_s: float, q_cmd: np.ndarray, stiffness: np.ndarray, damping: np.ndarray,
             tau_add: np.ndarray, tau_ext: np.ndarray, dq_perturb: np.ndarray | None = None) -> None:
        """Advance by dt_s [s] with the inputs held; updates the kinematics."""
        key = (dt_s, stiffness.tobytes(), damping.tobytes())
        if key != self._key:
            self._coef, self._key = impedance_transition(stiffness, damping, self.inertia, dt_s), key
        p11, p12, p21, p22, g1 = self._coef
        e = self.q - q_cmd                              # spring acts on the error; the input is the rest
        b = (tau_add + tau_ext) / self.inertia
        q = q_cmd + (p11 * e + p12 * self.dq + g1 * b)
        self.dq = p21 * e + p22 * self.dq + p12 * b
        if dq_perturb is not None:
            q = q + dq_perturb * dt_s
        self.dq_perturb = self._zero if dq_perturb is None else dq_perturb
        lo, hi = self.model.q_lower, self.model.q_upper
        if (q < lo).any() or (q > hi).any():            # hard stops: no velocity into the stop
            self.dq = np.where(((q <= lo) & (self.dq < 0)) | ((q >= hi) & (self.dq > 0)), 0.0, self.dq)
            q = np.clip(q, lo, hi)
        self.q = q
        self.update_kinematics()

    def impedance_torque(self, q_cmd: np.ndarray, stiffness: np.ndarray, damping: np.ndarray,
                         tau_add: np.ndarray) -> np.ndarray:
        """[Nm] k (q_cmd - q) - 2 d sqrt(k m) dq + tau_add: msr_jnt_trq (gravity-free)."""
        return stiffness * (q_cmd - self.q) - 2.0 * damping * np.sqrt(stiffness * self.inertia) * self.dq + tau_add

    def wrench_to_joint_torque(self, wrench_base: np.ndarray) -> np.ndarray:
        """[Nm] J^T w for a wrench (force [N], moment [Nm]) at the flange origin, in base axes."""
        return self.J.T @ wrench_base

    def tcp_ft(self, tau_ext: np.ndarray) -> np.ndarray:
        """est_ext_tcp_ft: the flange wrench explaining tau_ext, in the flange frame, Fx Fy Fz Tz Ty Tx."""
        if not tau_ext.any():
            return np.zeros(6)
        J = self.J
        _, w_base, info = lapack.dposv(J @ J.T + _REG_I, J @ tau_ext)   # numpy.linalg.solve: 4x the overhead
        if info != 0:
            return np.zeros(6)
        R = self.T_base_flange[:3, :3]
        return np.concatenate((R.T @ w_base[:3], R.T @ w_base[3:]))[FT_ORDER]

    def flange_pose(self, q: np.ndarray) -> np.ndarray:
        """(4, 4) T_base_flange at another configuration q (finite (7,), not checked); the cache is kept."""
        m, d = self.model.model, self.model.data
        pin.forwardKinematics(m, d, q)
        return pin.updateFramePlacement(m, d, self._flange_id).homogeneous

    def jacobian_fri(self) -> np.ndarray:
        """The (6, 7) base-frame Jacobian with rows X Y Z RZ RY RX."""
        return self.J[FRI_JACOBIAN_ROWS]

    def mass_gravity(self) -> tuple[np.ndarray, np.ndarray]:
        """(M(q) symmetric (7, 7) [kg m^2], g(q) (7,) [Nm]) from Pinocchio."""
        m, d = self.model.model, self.model.data
        M = pin.crba(m, d, self.q).copy()     # upper triangle only
        M[_LOWER] = M.T[_LOWER]
        return M, pin.computeGeneralizedGravity(m, d, self.q).copy()
