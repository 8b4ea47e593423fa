"""The virtual robot: arm 1, the virtual mechanism and arm 2 reversed, as one open chain.

    T(q_r) = T1(q1) . T0(q0) . T2(q2)^-1,   T0 = T01 . T0*(q0) . T02,   q_r = [q1; q0; q2]

from the base of arm 1 to the base of arm 2. Its Jacobian J_r is the closed form of the paper's
eq. 22 (which is right as printed; the typo is in eq. 16, whose R1 R2 R3 mean R1 R0 R2^T), built from
each part's own Jacobian in its own base frame; the tests check it against finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import pinocchio as pin
from vm_description.robots import ArmModel

from vm_control.errors import ConfigError, ConfigurationError
from vm_control.method.mechanism import VirtualMechanism

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def rot_x(angle: float) -> np.ndarray:
    """Homogeneous rotation about x [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def _cross_matrix_product(a: np.ndarray, J: np.ndarray) -> np.ndarray:
    """a x J[:, k] for every column k, i.e. S(a) @ J, without building S."""
    return np.cross(a, J, axisa=0, axisb=0, axisc=0)


@dataclass
class ChainKinematics:
    """Everything one kinematics pass of the virtual robot yields (frames in the names)."""

    T_b1_b2: np.ndarray     # T(q_r): pose of base 2 in base 1
    J_r: np.ndarray         # (6, p) linear + angular, base-1 frame
    T_b1_f1: np.ndarray     # T1(q1)
    T_f1_o: np.ndarray      # T0 = T01 T0* T02: arm-2 flange in arm-1 flange
    T0s: np.ndarray         # T0*(q0) in the mechanism base frame
    J0s: np.ndarray         # (6, n0) Jacobian of T0* in the mechanism base frame
    T_b2_f2: np.ndarray     # T2(q2)


class VirtualRobot:
    """Kinematics of the closed dual-arm chain seen as one open chain with p = n1 + n0 + n2 joints."""

    def __init__(self, arm1: ArmModel, mechanism: VirtualMechanism, arm2: ArmModel,
                 T01: np.ndarray | None = None, T02: np.ndarray | None = None) -> None:
        self.arm1 = arm1
        self.mechanism = mechanism
        self.arm2 = arm2
        self.T01 = np.eye(4) if T01 is None else np.asarray(T01, dtype=float)
        self.T02 = rot_x(np.pi) if T02 is None else np.asarray(T02, dtype=float)
        self.n1, self.n0, self.n2 = arm1.nq, mechanism.n0, arm2.nq
        self.p = self.n1 + self.n0 + self.n2
        self.s1 = slice(0, self.n1)
        self.s0 = slice(self.n1, self.n1 + self.n0)
        self.s2 = slice(self.n1 + self.n0, self.p)
        self.q_lower = np.concatenate([arm1.q_lower, mechanism.q_lower, arm2.q_lower])
        self.q_upper = np.concatenate([arm1.q_upper, mechanism.q_upper, arm2.q_upper])
        self.dq_max = np.concatenate([arm1.dq_max, np.full(self.n0, np.inf), arm2.dq_max])
        self._R01 = self.T01[:3, :3]
        self._p02 = self.T02[:3, 3]
        self.chain_model = self._build_chain_model()
        self._chain_data = self.chain_model.createData()
        self._base2_frame = self.chain_model.getFrameId('base2')
        # chain-model joint order is q1, q0, q2 reversed (n0 >= 1: the slice's stop is never -1)
        self._to_chain = np.r_[np.arange(self.n1 + self.n0), np.arange(self.p - 1, self.n1 + self.n0 - 1, -1)]
        self._s10 = slice(0, self.n1 + self.n0)
        self._s2_reversed = slice(self.p - 1, self.n1 + self.n0 - 1, -1)

    def _build_chain_model(self) -> pin.Model:
        """Arm 1, the mechanism and arm 2 reversed, as one Pinocchio model from base 1 to base 2.

        Frames: ``arm1_flange``, ``mechanism_base`` (T01 after it), ``object`` (the mechanism tip,
        T0*), ``arm2_flange`` and ``base2``; joints keep their parts' limits.
        """
        chain = pin.Model()
        chain.name = 'virtual_robot'
        parent, placement = 0, pin.SE3.Identity()

        def add_joint(joint: pin.JointModel, name: str, part: pin.Model, i: int) -> int:
            iv = part.joints[i].idx_v
            return chain.addJoint(parent, joint, placement, name, part.effortLimit[iv:iv + 1],
                                  part.velocityLimit[iv:iv + 1], part.lowerPositionLimit[iv:iv + 1],
                                  part.upperPositionLimit[iv:iv + 1])

        def add_frame(name: str) -> None:
            chain.addFrame(pin.Frame(name, parent, placement, pin.FrameType.OP_FRAME))

        # arm 1 and the mechanism, forwards
        for prefix, part, tip_name, tip_id in (
                ('arm1', self.arm1.model, 'arm1_flange', self.arm1.model.getFrameId(self.arm1.flange_frame)),
                ('mechanism', self.mechanism.model, 'object', self.mechanism.tip_frame_id)):
            if prefix == 'mechanism':
                placement = placement * pin.SE3(self.T01)
                add_frame('mechanism_base')
            _check_tip_on_last_joint(part, tip_id)
            for i in range(1, part.njoints):
                placement = placement * part.jointPlacements[i]
                parent = add_joint(part.joints[i], f'{prefix}_{part.names[i]}', part, i)
                placement = pin.SE3.Identity()
            placement = part.frames[tip_id].placement
            add_frame(tip_name)
        # arm 2 backwards: T2^-1 = F^-1 J7(-q7) M7^-1 ... J1(-q1) M1^-1
        arm2 = self.arm2.model
        flange_id = arm2.getFrameId(self.arm2.flange_frame)
        _check_tip_on_last_joint(arm2, flange_id)
        placement = placement * pin.SE3(self.T02)
        add_frame('arm2_flange')
        placement = placement * arm2.frames[flange_id].placement.inverse()
        for i in range(arm2.njoints - 1, 0, -1):
            parent = add_joint(_reversed_joint(arm2, i), f'arm2_{arm2.names[i]}', arm2, i)
            placement = arm2.jointPlacements[i].inverse()
        add_frame('base2')
        return chain

    def check_q(self, q_r: np.ndarray, name: str = 'q_r') -> np.ndarray:
        q_r = np.asarray(q_r, dtype=float).reshape(-1)
        if q_r.shape != (self.p,):
            raise ConfigurationError(name, f'expected {self.p} values (n1={self.n1}, n0={self.n0}, '
                                           f'n2={self.n2}), got {q_r.shape[0]}')
        if not np.all(np.isfinite(q_r)):
            raise ConfigurationError(name, f'non-finite value at index {np.flatnonzero(~np.isfinite(q_r)).tolist()}')
        return q_r

    def split(self, q_r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return q_r[self.s1], q_r[self.s0], q_r[self.s2]

    def join(self, q1: np.ndarray, q0: np.ndarray, q2: np.ndarray) -> np.ndarray:
        return np.concatenate([q1, q0, q2])

    def fk(self, q_r: np.ndarray) -> np.ndarray:
        """(4, 4) pose of base 2 in base 1."""
        return self.kinematics(self.check_q(q_r))[0]

    def jacobian(self, q_r: np.ndarray) -> np.ndarray:
        """(6, p): linear velocity of the base-2 origin and angular velocity, base-1 frame (eq. 22)."""
        return self.kinematics(self.check_q(q_r))[1]

    def kinematics(self, q_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T(q_r), J_r) from the chain model in one pass; no validation (hot path)."""
        J_r = np.empty((6, self.p))
        return self.kinematics_into(q_r, J_r), J_r

    def kinematics_into(self, q_r: np.ndarray, J_r: np.ndarray) -> np.ndarray:
        """T(q_r), writing J_r into the given (6, p) array (e.g. rows of the extended Jacobian)."""
        model, data = self.chain_model, self._chain_data
        pin.computeJointJacobians(model, data, q_r[self._to_chain])
        T = pin.updateFramePlacement(model, data, self._base2_frame).homogeneous
        J = pin.getFrameJacobian(model, data, self._base2_frame, _LWA)
        # back from chain order: two slice copies are cheaper than a fancy-indexed gather
        J_r[:, self._s10] = J[:, self._s10]
        J_r[:, self.s2] = J[:, self._s2_reversed]
        return T

    def object_pose(self, T0s: np.ndarray) -> np.ndarray:
        """T0 = T01 T0* T02 (4x4), arm-2 flange in the arm-1 flange frame."""
        return self.T01 @ T0s @ self.T02

    def parts_kinematics(self, q_r: np.ndarray) -> ChainKinematics:
        """FK and J_r from the three parts' own kinematics (paper eqs. 4 and 22); no validation."""
        T1, J1 = self.arm1.fk_jacobian(q_r[self.s1])
        T0s, J0s = self.mechanism.fk_jacobian(q_r[self.s0])
        T2, J2 = self.arm2.fk_jacobian(q_r[self.s2])
        T0 = self.T01 @ T0s @ self.T02
        R1, x1 = T1[:3, :3], T1[:3, 3]
        R0, x0 = T0[:3, :3], T0[:3, 3]
        R2, x2 = T2[:3, :3], T2[:3, 3]

        # Jacobian of T0 in the arm-1 flange frame: rotate T0*'s by R01, shift to the T02 origin.
        Jv0s, Jw0s = J0s[:3], J0s[3:]
        Jw0 = self._R01 @ Jw0s
        Jv0 = self._R01 @ (Jv0s - _cross_matrix_product(T0s[:3, :3] @ self._p02, Jw0s))

        D = R1 @ R0 @ R2.T                  # rotation of base 2 in base 1
        Dx2 = D @ x2
        R1x0 = R1 @ x0
        p = x1 + R1x0 - Dx2                 # position of base 2 in base 1

        J = np.empty((6, self.p))
        Jv1, Jw1 = J1[:3], J1[3:]
        Jv2, Jw2 = J2[:3], J2[3:]
        # eq. 22, written with cross products: A Jw1 = -(p - x1) x Jw1, etc.
        J[:3, self.s1] = Jv1 - _cross_matrix_product(p - x1, Jw1)
        J[:3, self.s0] = R1 @ (Jv0 - _cross_matrix_product(-(R0 @ R2.T @ x2), Jw0))
        J[:3, self.s2] = D @ (_cross_matrix_product(-x2, Jw2) - Jv2)
        J[3:, self.s1] = Jw1
        J[3:, self.s0] = R1 @ Jw0
        J[3:, self.s2] = -D @ Jw2

        T = np.eye(4)
        T[:3, :3] = D
        T[:3, 3] = p
        return ChainKinematics(T_b1_b2=T, J_r=J, T_b1_f1=T1, T_f1_o=T0, T0s=T0s, J0s=J0s, T_b2_f2=T2)

    def mechanism_pose_from(self, q1: np.ndarray, q2: np.ndarray, T_b1_b2: np.ndarray) -> np.ndarray:
        """T0*(q0) implied by measured arm configurations and the pose of base 2 in base 1.

        T0 = T1^-1 T T2  =>  T0* = T01^-1 T0 T02^-1. Used to find q0 from a measured configuration.
        """
        T1 = self.arm1.fk(q1)
        T2 = self.arm2.fk(q2)
        T0 = np.linalg.solve(T1, T_b1_b2 @ T2)
        return np.linalg.solve(self.T01, T0) @ np.linalg.inv(self.T02)


def _reversed_joint(model: pin.Model, joint_id: int) -> pin.JointModel:
    """The joint that undoes joint ``joint_id`` for the same q: same kind, negated axis."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    S = np.asarray(data.joints[joint_id].S).reshape(-1)   # motion subspace in the joint frame: linear, angular
    linear, angular = S[:3], S[3:]
    if np.linalg.norm(angular) < 1e-12:
        return pin.JointModelPrismaticUnaligned(-linear / np.linalg.norm(linear))
    if np.linalg.norm(linear) < 1e-12:
        return pin.JointModelRevoluteUnaligned(-angular / np.linalg.norm(angular))
    raise ConfigError(f'{model.name}: joint {model.names[joint_id]} is neither revolute nor prismatic; '
                      'it cannot be reversed in the chain model')


def _check_tip_on_last_joint(model: pin.Model, frame_id: int) -> None:
    if model.frames[frame_id].parentJoint != model.njoints - 1:
        raise ConfigError(f'{model.name}: frame {model.frames[frame_id].name!r} must hang on the last joint '
                          'to chain the parts')
