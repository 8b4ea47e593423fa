"""Extended-Jacobian inverse kinematics with a damped weighted generalised inverse (paper eqs. 23-28).

    q_r_dot = J_e# (x_e_dot - J_e xi) + xi ,   J# = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1

which is ``J_e# x_e_dot + N_e xi`` with ``N_e = I - J_e# J_e``. Beyond the paper:

* damping that grows continuously as the smallest singular value of ``J W^-1/2`` falls below a
  threshold (Nakamura-Hanafusa / Chiaverini): bounded velocities, no jumps through singularities;
* joint position and velocity limits by saturation in the null space (Flacco et al., SNS): a joint
  that would leave its bounds is frozen at its bound (its weight set to zero) and the others redo
  the task; what is still out of bounds after that is scaled uniformly, so bounds always hold;
* a strict-priority variant: the closure rows first, the mechanism task in their null space.

The small dense algebra calls LAPACK directly (scipy.linalg.lapack): numpy.linalg's per-call
overhead is larger than the 9 x 9 factorisations themselves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

PRIORITIES = ('extended', 'strict')


@dataclass(frozen=True)
class DampingSettings:
    """Damping lambda^2 = damping_max^2 (1 - (sigma_min / sigma_threshold)^2) below the threshold."""

    sigma_threshold: float = 0.04   # [-] smallest singular value of J W^-1/2 where damping starts
    damping_max: float = 0.04       # [-] lambda at sigma_min = 0


@dataclass
class IkResult:
    dq: np.ndarray          # (p,) joint velocities [rad/s or m/s]
    sigma_min: float        # smallest singular value of the (top-priority) weighted Jacobian
    damping: float          # lambda in use
    saturated: int          # joints frozen at a bound this step
    scale: float            # uniform scale applied at the end (1 = none)


def damping_for(sigma_min: float, settings: DampingSettings) -> float:
    """lambda^2 for a smallest singular value; continuous, 0 above the threshold."""
    if sigma_min >= settings.sigma_threshold:
        return 0.0
    ratio = sigma_min / settings.sigma_threshold
    return settings.damping_max ** 2 * (1.0 - ratio * ratio)


def damped_solve(J: np.ndarray, w_inv: np.ndarray, rhs: np.ndarray,
                 settings: DampingSettings) -> tuple[np.ndarray, float, float]:
    """y such that J y ~= rhs with min y^T W y, damped. Returns (y, sigma_min, lambda^2)."""
    JW = J * w_inv
    A = JW @ J.T
    eigenvalues = lapack.dsyevd(A, compute_v=0)[0]
    sigma_min = float(np.sqrt(max(eigenvalues[0], 0.0)))
    lam2 = damping_for(sigma_min, settings)
    if lam2 > 0.0:
        A = A + lam2 * np.eye(A.shape[0])
    c, x, info = lapack.dposv(A, rhs)
    if info != 0:   # singular and undamped (threshold 0): fall back to least squares
        x = np.linalg.lstsq(A, rhs, rcond=None)[0]
    return JW.T @ x, sigma_min, lam2


def damped_pinv(J: np.ndarray, w_inv: np.ndarray, settings: DampingSettings) -> tuple[np.ndarray, float, float]:
    """The full damped weighted inverse J# (p x m); for the strict-priority variant and for tests."""
    JW = J * w_inv
    A = JW @ J.T
    eigenvalues = lapack.dsyevd(A, compute_v=0)[0]
    sigma_min = float(np.sqrt(max(eigenvalues[0], 0.0)))
    lam2 = damping_for(sigma_min, settings)
    A = A + lam2 * np.eye(A.shape[0])
    c, X, info = lapack.dposv(A, JW)
    if info != 0:
        X = np.linalg.lstsq(A, JW, rcond=None)[0]
    return X.T, sigma_min, lam2


class ExtendedJacobianIk:
    """Solves one IK step for ``J_e = [J0*; J_r]`` (task rows first, then closure rows) with bounds on dq."""

    def __init__(self, p: int, n_task: int, weights: np.ndarray | None = None, priority: str = 'extended',
                 damping: DampingSettings = DampingSettings(), max_saturations: int | None = None) -> None:
        if priority not in PRIORITIES:
            raise ValueError(f'priority must be one of {PRIORITIES}, got {priority!r}')
        weights = np.ones(p) if weights is None else np.asarray(weights, dtype=float)
        if weights.shape != (p,) or not np.all(np.isfinite(weights)) or not np.all(weights > 0):
            raise ValueError(f'weights must be {p} positive finite values (the diagonal of W), got {weights}')
        self.p = p
        self.n_task = n_task
        self.w_inv = 1.0 / weights
        self.priority = priority
        self.damping = damping
        self.max_saturations = p if max_saturations is None else max_saturations

    def solve(self, J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> IkResult:
        """dq within [lo, hi] (lo <= 0 <= hi) for the extended task velocity v_e and free vector xi."""
        dq, sigma_min, lam2 = self._solve_once(J_e, v_e, xi, self.w_inv)
        if (dq <= hi).all() and (dq >= lo).all():     # the common case: no limit in the way
            return IkResult(dq=dq, sigma_min=sigma_min, damping=float(np.sqrt(lam2)), saturated=0, scale=1.0)
        w_inv = self.w_inv.copy()
        xi = xi.copy()
        fixed = np.zeros(self.p, dtype=bool)
        saturated = 0
        while saturated < self.max_saturations:
            excess = np.maximum(dq - hi, lo - dq)
            excess[fixed] = 0.0
            worst = int(np.argmax(excess))
            if excess[worst] <= 0.0:
                break
            # freeze the worst joint at its bound; the free joints redo the task around it
            fixed[worst] = True
            xi[worst] = hi[worst] if dq[worst] > hi[worst] else lo[worst]
            w_inv[worst] = 0.0
            saturated += 1
            if fixed.all():
                dq = xi.copy()
                break
            dq, _, _ = self._solve_once(J_e, v_e, xi, w_inv)
        scale = 1.0
        over_hi, over_lo = dq > hi, dq < lo
        if over_hi.any() or over_lo.any():
            ratios = np.concatenate([hi[over_hi] / dq[over_hi], lo[over_lo] / dq[over_lo]])
            scale = float(np.clip(ratios.min(), 0.0, 1.0))
            dq = np.clip(dq * scale, lo, hi)
        return IkResult(dq=dq, sigma_min=sigma_min, damping=float(np.sqrt(lam2)), saturated=saturated, scale=scale)

    def _solve_once(self, J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray,
                    w_inv: np.ndarray) -> tuple[np.ndarray, float, float]:
        if self.priority == 'extended':
            y, sigma_min, lam2 = damped_solve(J_e, w_inv, v_e - J_e @ xi, self.damping)
            return xi + y, sigma_min, lam2
        return self._solve_strict(J_e, v_e, xi, w_inv)

    def _solve_strict(self, J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray,
                      w_inv: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Closure first; the task with what the closure leaves: dq = dq1 + (J2 N1)# (v2 - J2 dq1), xi in both null spaces."""
        J_task, J_closure = J_e[:self.n_task], J_e[self.n_task:]
        v_task, v_closure = v_e[:self.n_task], v_e[self.n_task:]
        J1_pinv, sigma_min, lam2 = damped_pinv(J_closure, w_inv, self.damping)
        N1 = np.eye(self.p) - J1_pinv @ J_closure
        dq1 = J1_pinv @ (v_closure - J_closure @ xi) + xi
        y, _, _ = damped_solve(J_task @ N1, w_inv, v_task - J_task @ dq1, self.damping)
        return dq1 + y, sigma_min, lam2
