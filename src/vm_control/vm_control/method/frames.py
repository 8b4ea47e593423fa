"""Small pose helpers: planar poses, rigid inverses, the quaternion error.

The 4x4 from xyz/rpy, which the FRI driver side reads as well, is vm_description.frames.pose.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def planar_pose(x: float, y: float, theta: float, z: float = 0.0) -> np.ndarray:
    """4x4 of a planar pose on the floor: translation (x, y, z), rotation theta [rad] about z."""
    c, s = np.cos(theta), np.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform without a general matrix inverse."""
    Ti = np.eye(4)
    R = T[:3, :3]
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def orientation_error(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Quaternion orientation error [rad], expressed in the frame both rotations are given in.

    ``2 sign(w) vec(Q_ref Q^-1)``: the vector part of the error quaternion, on the short way
    round, scaled so that it equals the rotation vector for small errors (Siciliano et al. 3.7.3).
    """
    R_err = R_ref.dot(R.T)
    # plain floats: a dozen numpy calls on 3x3 values cost more than the arithmetic
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R_err.ravel().tolist()
    trace = r00 + r11 + r22
    if trace > -0.9:
        # w = sqrt(1 + trace) / 2 >= 0.16 and R - R^T = 4 w S(vec): no quaternion object needed
        two_w = math.sqrt(1.0 + trace)
        return np.array([(r21 - r12) / two_w, (r02 - r20) / two_w, (r10 - r01) / two_w])
    q = pin.Quaternion(R_err)
    vec = np.array([q.x, q.y, q.z])
    return 2.0 * vec if q.w >= 0.0 else -2.0 * vec


def pose_error(T_ref: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """(position error [m], orientation error angle [rad]) between two poses."""
    dp = float(np.linalg.norm(T_ref[:3, 3] - T[:3, 3]))
    c = (np.trace(T_ref[:3, :3] @ T[:3, :3].T) - 1.0) / 2.0
    return dp, float(np.arccos(np.clip(c, -1.0, 1.0)))
