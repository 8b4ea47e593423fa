"""Pose helpers of the robot descriptions: homogeneous matrices from xyz/rpy, as URDF writes them."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ['pose']


def pose(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 from a translation [m] and roll-pitch-yaw [rad] (URDF convention: R = Rz(y) Ry(p) Rx(r))."""
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(*map(float, rpy))
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T
