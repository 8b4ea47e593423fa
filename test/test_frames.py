"""vm_control.method.frames: the quaternion orientation error against pinocchio's quaternions, near pi as well."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from vm_control.method.frames import orientation_error


def quaternion_error(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    """2 sign(w) vec(Q_ref Q^-1) with pinocchio's quaternion of R_ref R^T."""
    q = pin.Quaternion(R_ref @ R.T)
    vec = np.array([q.x, q.y, q.z])
    return 2.0 * vec if q.w >= 0.0 else -2.0 * vec


def test_orientation_error_is_the_quaternion_error_for_any_pair() -> None:
    rng = np.random.default_rng(0)
    for k in range(500):
        R_ref = pin.exp3(rng.normal(size=3))
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = [rng.uniform(0.0, np.pi), np.pi - 10.0 ** rng.uniform(-9.0, 0.0), 10.0 ** rng.uniform(-9.0, 0.0)][k % 3]
        R = pin.exp3(angle * axis).T @ R_ref            # R_ref R^T = exp(angle axis)
        e = orientation_error(R_ref, R)
        np.testing.assert_allclose(e, quaternion_error(R_ref, R), atol=1e-12)
        assert abs(np.linalg.norm(e) - 2.0 * np.sin(angle / 2.0)) < 1e-12      # |e| = 2 sin(angle / 2)
    # small errors: the rotation vector itself
    v = np.array([1e-4, -2e-4, 3e-4])
    np.testing.assert_allclose(orientation_error(pin.exp3(v), np.eye(3)), v, rtol=1e-7)


def test_orientation_error_is_a_new_array_and_zero_for_equal_rotations() -> None:
    R = pin.exp3(np.array([0.3, -0.2, 0.1]))
    a, b = orientation_error(R, R), orientation_error(R, R)
    assert a is not b and a.shape == (3,)
    np.testing.assert_allclose(a, 0.0, atol=1e-15)
