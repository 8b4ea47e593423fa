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
overhead is larger than the 9 x 9 factorisations themselves. For the same reason products are
``ndarray.dot`` (half the cost of ``@`` at this size, same BLAS call) and ``count_nonzero`` replaces
``all()``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

PRIORITIES = ('extended', 'strict')


@dataclass(frozen=True)
class DampingSettings:
    """Damping lambda^2 = damping_max^2 (1 - (sigma_min / sigma_threshold)^2) below the threshold."""

    sigma_threshold: float = 0.04   # [-] smallest singular value of J W^-1/2 where damping starts
    damping_max: float = 0.04       # [-] lambda at sigma_min = 0


def smallest_singular_value(A: np.ndarray) -> float:
    """sigma_min of J W^-1/2 from its Gram matrix A = J W^-1 J^T (the square root of A's least eigenvalue)."""
    return float(np.sqrt(max(lapack.dsyevd(A, compute_v=0)[0][0], 0.0)))


class SigmaMin:
    """sigma_min of a solve, from its Gram matrix when first read.

    The solve needs the value itself only near a singularity (see ``gram_damping``); elsewhere the
    eigenvalues, the dearest part of a step, are computed for whoever reads it, and at most once.
    """

    __slots__ = ('_gram', '_value')

    def __init__(self, gram: np.ndarray | None = None, value: float | None = None) -> None:
        self._gram = gram           # owned: no one writes to it after the solve
        self._value = value

    def __float__(self) -> float:
        if self._value is None:
            self._value = smallest_singular_value(self._gram)
            self._gram = None
        return self._value

    def __repr__(self) -> str:
        return f'SigmaMin({float(self)!r})'


@dataclass(slots=True)
class IkResult:
    dq: np.ndarray          # (p,) joint velocities [rad/s or m/s]
    sigma: SigmaMin         # smallest singular value of the (top-priority) weighted Jacobian, read lazily
    damping: float          # lambda in use
    saturated: int          # joints frozen at a bound this step
    scale: float            # uniform scale applied at the end (1 = none)

    @property
    def sigma_min(self) -> float:
        return float(self.sigma)


def damping_for(sigma_min: float, settings: DampingSettings) -> float:
    """lambda^2 for a smallest singular value; continuous, 0 above the threshold."""
    if sigma_min >= settings.sigma_threshold:
        return 0.0
    ratio = sigma_min / settings.sigma_threshold
    return settings.damping_max ** 2 * (1.0 - ratio * ratio)


@functools.lru_cache(maxsize=16)
def _scaled_identity(m: int, value: float) -> np.ndarray:
    identity = value * np.eye(m)
    identity.flags.writeable = False
    return identity


def eigenvalues_exceed(A: np.ndarray, floor: float) -> bool:
    """Whether every eigenvalue of the symmetric A exceeds floor: A - floor I has a Cholesky factor."""
    return lapack.dpotrf(A - _scaled_identity(A.shape[0], floor), overwrite_a=1)[1] == 0


def gram_damping(A: np.ndarray, settings: DampingSettings) -> tuple[SigmaMin, float]:
    """(sigma_min, lambda^2) for the Gram matrix A = J W^-1 J^T of a solve.

    sigma_min >= sigma_threshold, hence no damping, exactly when A - sigma_threshold^2 I is positive
    definite, which one Cholesky factorisation tells at an eighth of an eigen-decomposition's cost; the
    eigenvalues are needed now only otherwise. Rounding can misjudge the test only for sigma_min within
    ~m eps |A| / sigma_threshold of the threshold, where the exact lambda^2 is as small (it is continuous
    and 0 at the threshold).
    """
    threshold = settings.sigma_threshold
    if threshold <= 0.0 or settings.damping_max == 0.0 or eigenvalues_exceed(A, threshold * threshold):
        return SigmaMin(A), 0.0
    sigma_min = smallest_singular_value(A)
    return SigmaMin(value=sigma_min), damping_for(sigma_min, settings)


def _damped_gram_solve(A: np.ndarray, rhs: np.ndarray, lam2: float) -> np.ndarray:
    """x = (A + lambda^2 I)^-1 rhs by Cholesky; least squares if A is singular and undamped (threshold 0)."""
    if lam2 > 0.0:
        A = A + lam2 * np.eye(A.shape[0])
    x, info = lapack.dposv(A, rhs)[1:]
    if info != 0:
        x = np.linalg.lstsq(A, rhs, rcond=None)[0]
    return x


def damped_solve(J: np.ndarray, w_inv: np.ndarray | None, rhs: np.ndarray,
                 settings: DampingSettings) -> tuple[np.ndarray, SigmaMin, float]:
    """y such that J y ~= rhs with min y^T W y, damped (w_inv None: W = I). Returns (y, sigma_min, lambda^2)."""
    JW = J if w_inv is None else J * w_inv
    A = JW.dot(J.T)
    sigma, lam2 = gram_damping(A, settings)
    return JW.T.dot(_damped_gram_solve(A, rhs, lam2)), sigma, lam2


def damped_pinv(J: np.ndarray, w_inv: np.ndarray, settings: DampingSettings) -> tuple[np.ndarray, SigmaMin, float]:
    """The full damped weighted inverse J# (p x m); for the strict-priority variant and for tests."""
    JW = J * w_inv
    A = JW.dot(J.T)
    sigma, lam2 = gram_damping(A, settings)
    return _damped_gram_solve(A, JW, lam2).T, sigma, lam2


_count_nonzero = np._core.multiarray.count_nonzero     # without the array-function dispatch: a fifth of the cost


def _within(dq: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """lo <= dq <= hi everywhere (False for NaN)."""
    return _count_nonzero(dq <= hi) + _count_nonzero(dq >= lo) == 2 * dq.shape[0]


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
        self._w_inv_or_none = None if np.all(weights == 1.0) else self.w_inv     # W = I: J W^-1 = J, no product
        self.priority = priority
        self.damping = damping
        self.max_saturations = p if max_saturations is None else max_saturations

    def solve(self, J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> IkResult:
        """dq within [lo, hi] (lo <= 0 <= hi) for the extended task velocity v_e and free vector xi."""
        dq, sigma, lam2 = self._solve_once(J_e, v_e, xi, self._w_inv_or_none)
        if _within(dq, lo, hi):         # the common case: no limit in the way
            return IkResult(dq, sigma, math.sqrt(lam2), 0, 1.0)
        dq, saturated, scale = self._saturate(J_e, v_e, xi, lo, hi, dq)
        return IkResult(dq, sigma, math.sqrt(lam2), saturated, scale)

    def _saturate(self, J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  dq: np.ndarray) -> tuple[np.ndarray, int, float]:
        """Freeze the joints out of bounds one by one, then scale what is still out: (dq, saturated, scale)."""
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
            dq = self._solve_once(J_e, v_e, xi, w_inv)[0]
        scale = 1.0
        over_hi, over_lo = dq > hi, dq < lo
        if over_hi.any() or over_lo.any():
            ratios = np.concatenate([hi[over_hi] / dq[over_hi], lo[over_lo] / dq[over_lo]])
            scale = float(np.clip(ratios.min(), 0.0, 1.0))
            dq = np.clip(dq * scale, lo, hi)
        return dq, saturated, scale

    def _solve_once(self, J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray,
                    w_inv: np.ndarray | None) -> tuple[np.ndarray, SigmaMin, float]:
        if self.priority == 'extended':
            dq, sigma, lam2 = damped_solve(J_e, w_inv, v_e - J_e.dot(xi), self.damping)
            dq += xi
            return dq, sigma, lam2
        return self._solve_strict(J_e, v_e, xi, w_inv)

    def _solve_strict(self, J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray,
                      w_inv: np.ndarray | None) -> tuple[np.ndarray, SigmaMin, float]:
        """Closure first; the task with what the closure leaves: dq = dq1 + (J2 N1)# (v2 - J2 dq1), xi in both null spaces."""
        w_inv = self.w_inv if w_inv is None else w_inv
        J_task, J_closure = J_e[:self.n_task], J_e[self.n_task:]
        v_task, v_closure = v_e[:self.n_task], v_e[self.n_task:]
        J1_pinv, sigma, lam2 = damped_pinv(J_closure, w_inv, self.damping)
        N1 = np.eye(self.p) - J1_pinv @ J_closure
        dq1 = J1_pinv @ (v_closure - J_closure @ xi) + xi
        y = damped_solve(J_task @ N1, w_inv, v_task - J_task @ dq1, self.damping)[0]
        return dq1 + y, sigma, lam2
