"""The virtual mechanism: the held object (or the task) as a serial mechanism of its own joints q0.

Built as a Pinocchio model from a list of joints (prismatic, revolute, helical on any axis, each
after a fixed offset), so ``T0*(q0)`` and its Jacobian come from the same algorithms as the arms'.
The *task* of the mechanism is what the controller tracks in the rows ``J0*`` of the extended
Jacobian:

* ``joints``   -- x0 = q0, J0 = I (the paper's choice for 3 prismatic joints, eq. 29-30);
* ``position`` -- x0 = position of the mechanism tip in its base frame, J0 = the linear rows of
  its Jacobian (for mechanisms whose joints are not Cartesian coordinates).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pinocchio as pin

from vm_control.errors import ConfigError, ConfigurationError

JOINT_TYPES = ('prismatic', 'revolute', 'helical')
TASK_KINDS = ('joints', 'position')
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _rigid_transform(T, what: str) -> np.ndarray:
    """A float (4, 4) copy of ``T``. Raises: ConfigError unless it is a finite rigid transform."""
    T_arr = np.array(T, dtype=float)
    if (T_arr.shape != (4, 4) or not np.all(np.isfinite(T_arr)) or not np.allclose(T_arr[3], [0, 0, 0, 1])
            or not np.allclose(T_arr[:3, :3] @ T_arr[:3, :3].T, np.eye(3), atol=1e-9)
            or np.linalg.det(T_arr[:3, :3]) < 0.0):
        raise ConfigError(f'{what}: expected a finite 4x4 rigid transform (rotation, translation), got {T!r}')
    return T_arr


@dataclass(frozen=True)
class MechanismJoint:
    """One joint of a virtual mechanism.

    ``offset`` is the fixed placement of the joint frame in the previous joint's frame (4x4);
    ``pitch`` [m/rad] is used by helical joints only; limits are optional [m or rad].
    """

    name: str
    type: str
    axis: np.ndarray
    offset: np.ndarray = field(default_factory=lambda: np.eye(4))
    pitch: float = 0.0
    lower: float = -np.inf
    upper: float = np.inf

    def __post_init__(self) -> None:
        if self.type not in JOINT_TYPES:
            raise ConfigError(f'mechanism joint {self.name!r}: type must be one of {JOINT_TYPES}, got {self.type!r}')
        try:
            axis = np.asarray(self.axis, dtype=float)
        except (TypeError, ValueError):
            axis = np.zeros(0)
        norm = np.linalg.norm(axis) if axis.shape == (3,) else 0.0
        if axis.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
            raise ConfigError(f'mechanism joint {self.name!r}: axis must be a non-zero 3-vector, got {self.axis!r}')
        object.__setattr__(self, 'axis', axis / norm)
        object.__setattr__(self, 'offset', _rigid_transform(self.offset, f'mechanism joint {self.name!r}: offset'))
        if self.type == 'helical' and not (np.isfinite(self.pitch) and self.pitch != 0.0):
            raise ConfigError(f'mechanism joint {self.name!r}: a helical joint needs a finite non-zero pitch [m/rad], '
                              f'got {self.pitch}')
        if not self.lower < self.upper:
            raise ConfigError(f'mechanism joint {self.name!r}: lower limit {self.lower} must be below upper {self.upper}')

    def pinocchio_joint(self) -> pin.JointModel:
        if self.type == 'prismatic':
            return pin.JointModelPrismaticUnaligned(self.axis)
        if self.type == 'revolute':
            return pin.JointModelRevoluteUnaligned(self.axis)
        return pin.JointModelHelicalUnaligned(self.axis, self.pitch)


class VirtualMechanism:
    """``T0*(q0)`` of a chain of virtual joints, its 6 x n0 Jacobian and the task map x0(q0), J0."""

    def __init__(self, model: pin.Model, tip_frame: str = 'tip', task: str = 'joints') -> None:
        if model.nq == 0:
            raise ConfigError(f'virtual mechanism {model.name!r}: it needs at least one joint, got none')
        if model.nq != model.nv:
            raise ConfigError(f'virtual mechanism {model.name!r}: only 1-DOF joints (prismatic, revolute, '
                              f'helical) are supported, got nq={model.nq} != nv={model.nv}')
        if task not in TASK_KINDS:
            raise ConfigError(f'virtual mechanism: task must be one of {TASK_KINDS}, got {task!r}')
        if not model.existFrame(tip_frame):
            raise ConfigError(f'virtual mechanism {model.name!r}: no frame {tip_frame!r} '
                              f'(frames: {[f.name for f in model.frames]})')
        self.model = model
        self.data = model.createData()
        self.task = task
        self.joint_names = list(model.names)[1:]
        self.tip_frame_id = model.getFrameId(tip_frame)
        self.n0 = model.nq
        self.q_lower = np.array(model.lowerPositionLimit, dtype=float)
        self.q_upper = np.array(model.upperPositionLimit, dtype=float)
        self.task_dim = self.n0 if task == 'joints' else 3
        self._identity = np.eye(self.n0)

    @classmethod
    def from_joints(cls, joints: Sequence[MechanismJoint], task: str = 'joints',
                    tip_offset: np.ndarray | None = None) -> 'VirtualMechanism':
        """Chain the joints in order, each after its fixed offset; a ``tip`` frame at the end."""
        if len(joints) == 0:
            raise ConfigError('virtual mechanism: it needs at least one joint, got none')
        names = [j.name for j in joints]
        if len(set(names)) != len(names):
            raise ConfigError(f'virtual mechanism: joint names must be unique, got {names}')
        model = pin.Model()
        model.name = 'virtual_mechanism'
        parent = 0
        for joint in joints:
            parent = model.addJoint(parent, joint.pinocchio_joint(), pin.SE3(joint.offset), joint.name,
                                    np.array([np.inf]), np.array([np.inf]),
                                    np.array([joint.lower]), np.array([joint.upper]))
        tip = pin.SE3(np.eye(4) if tip_offset is None else _rigid_transform(tip_offset, 'virtual mechanism: tip_offset'))
        model.addFrame(pin.Frame('tip', parent, tip, pin.FrameType.OP_FRAME))
        return cls(model, 'tip', task)

    @classmethod
    def from_urdf(cls, path: str, tip_frame: str = 'tip', task: str = 'joints') -> 'VirtualMechanism':
        """A mechanism described in a URDF (its root link is the mechanism base)."""
        if not pathlib.Path(path).is_file():
            raise ConfigError(f'virtual mechanism URDF {path}: no such file')
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError, OSError) as exc:
            raise ConfigError(f'virtual mechanism URDF {path}: does not load: {exc}') from exc
        return cls(model, tip_frame, task)

    def check_q(self, q0: np.ndarray, name: str = 'q0') -> np.ndarray:
        q0 = np.asarray(q0, dtype=float).reshape(-1)
        if q0.shape != (self.n0,):
            raise ConfigurationError(name, f'expected {self.n0} values, got {q0.shape[0]}')
        if not np.all(np.isfinite(q0)):
            raise ConfigurationError(name, f'non-finite value in {q0.tolist()}')
        return q0

    def fk(self, q0: np.ndarray) -> np.ndarray:
        """Pose of the mechanism tip in its base frame, ``T0*(q0)`` (4x4)."""
        return self.fk_jacobian(self.check_q(q0))[0]

    def jacobian(self, q0: np.ndarray) -> np.ndarray:
        """(6, n0): tip linear and angular velocity in the mechanism base frame."""
        return self.fk_jacobian(self.check_q(q0))[1]

    def fk_jacobian(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both from one kinematics pass; no validation (hot path)."""
        pin.computeJointJacobians(self.model, self.data, q0)
        oMtip = pin.updateFramePlacement(self.model, self.data, self.tip_frame_id)
        # reshape: for one joint pinocchio returns the 6 x 1 Jacobian as a flat (6,) array
        J = pin.getFrameJacobian(self.model, self.data, self.tip_frame_id, _LWA).reshape(6, self.n0)
        return oMtip.homogeneous, J

    def task_at(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x0, J0) of the task at q0; for the 'joints' task no kinematics are needed (hot path)."""
        if self.task == 'joints':
            return q0, self._identity
        T0s, J6 = self.fk_jacobian(q0)
        return T0s[:3, 3].copy(), J6[:3]

    def task_jacobian(self, J6: np.ndarray) -> np.ndarray:
        """J0 of the task rows, from the 6 x n0 tip Jacobian."""
        if self.task == 'joints':
            return np.eye(self.n0)
        return J6[:3]

    def inverse(self, T_target: np.ndarray, q0_guess: np.ndarray | None = None,
                iterations: int = 50, tol: float = 1e-12) -> np.ndarray:
        """q0 whose tip pose is closest to ``T_target`` (damped Gauss-Newton on the 6-D log error).

        Used to find the initial q0 from a measured configuration. With fewer than 6 joints the
        pose is generally not reachable and the result is the least-squares fit.
        """
        q0 = np.zeros(self.n0) if q0_guess is None else self.check_q(q0_guess, 'q0_guess').copy()
        oMdes = pin.SE3(np.asarray(T_target, dtype=float))
        for _ in range(iterations):
            T, J = self.fk_jacobian(q0)
            oMtip = pin.SE3(T)
            # error twist in the base frame (LOCAL_WORLD_ALIGNED at the tip)
            err_local = pin.log6(oMtip.actInv(oMdes)).vector
            err = np.concatenate([oMtip.rotation @ err_local[:3], oMtip.rotation @ err_local[3:]])
            step = np.linalg.lstsq(J, err, rcond=None)[0]
            q0 = q0 + step
            q0 = np.clip(q0, self.q_lower, self.q_upper)
            if float(step @ step) < tol:
                break
        return q0

    def task_value(self, q0: np.ndarray, T0s: np.ndarray) -> np.ndarray:
        """x0 of the task: q0 itself, or the tip position [m] of ``T0s = T0*(q0)``."""
        return q0.copy() if self.task == 'joints' else T0s[:3, 3].copy()
