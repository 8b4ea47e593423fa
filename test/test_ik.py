"""vm_control.method.ik: the weighted generalised inverse against its closed form and its minimum-norm property,
the null space, damping through a singularity, joint bounds (SNS) and the two priorities."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vm_control.method.ik import (DampingSettings, ExtendedJacobianIk, SigmaMin, damped_pinv, damped_solve, damping_for,
                           eigenvalues_exceed, gram_damping, smallest_singular_value)

P, N_TASK, N_CLOSURE = 17, 3, 6         # the size of the paper's LWR + PA10 virtual robot
M = N_TASK + N_CLOSURE
NO_LIMITS = (np.full(P, -np.inf), np.full(P, np.inf))
HYPOTHESIS = settings(database=None, derandomize=True, deadline=None, max_examples=150)


def random_problem(seed: int, m: int = M, p: int = P) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A full-rank J (m x p), v, positive weights and a free vector xi."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(m, p)), rng.normal(size=m), rng.uniform(0.2, 5.0, p), rng.normal(size=p)


def closed_form_inverse(J: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """J# = W^-1 J^T (J W^-1 J^T)^-1 with numpy's general inverse."""
    W_inv = np.diag(1.0 / weights)
    return W_inv @ J.T @ np.linalg.inv(J @ W_inv @ J.T)


def solve(ik: ExtendedJacobianIk, J: np.ndarray, v: np.ndarray, xi: np.ndarray, lo=None, hi=None):
    lo, hi = NO_LIMITS if lo is None else (lo, hi)
    return ik.solve(J, v, xi, lo, hi)


# --- the generalised inverse -----------------------------------------------------------------

def test_random_problem_is_undamped() -> None:
    J, _, weights, _ = random_problem(0)
    sigma = np.linalg.svd(J / np.sqrt(weights), compute_uv=False)
    assert sigma.min() > 4 * DampingSettings().sigma_threshold


def test_solution_meets_the_task_exactly_and_equals_the_closed_form() -> None:
    for seed in range(10):
        J, v, weights, xi = random_problem(seed)
        res = solve(ExtendedJacobianIk(P, N_TASK, weights), J, v, xi)
        np.testing.assert_allclose(J @ res.dq, v, atol=1e-10)
        J_pinv = closed_form_inverse(J, weights)
        N = np.eye(P) - J_pinv @ J
        np.testing.assert_allclose(res.dq, J_pinv @ v + N @ xi, atol=1e-10)
        assert res.damping == 0.0 and res.saturated == 0 and res.scale == 1.0
        assert res.sigma_min == pytest.approx(np.linalg.svd(J / np.sqrt(weights), compute_uv=False).min(), rel=1e-9)


def test_damped_pinv_and_damped_solve_agree_with_the_closed_form() -> None:
    J, v, weights, _ = random_problem(1)
    J_pinv, sigma_min, lam2 = damped_pinv(J, 1.0 / weights, DampingSettings())
    np.testing.assert_allclose(J_pinv, closed_form_inverse(J, weights), atol=1e-11)
    assert lam2 == 0.0
    y, sigma_min_2, _ = damped_solve(J, 1.0 / weights, v, DampingSettings())
    np.testing.assert_allclose(y, J_pinv @ v, atol=1e-11)
    assert float(sigma_min_2) == float(sigma_min)


def test_solution_without_xi_has_the_least_weighted_norm() -> None:
    """Any other solution dq + n (J n = 0) has a larger W-norm."""
    for seed in range(5):
        J, v, weights, _ = random_problem(seed)
        dq = solve(ExtendedJacobianIk(P, N_TASK, weights), J, v, np.zeros(P)).dq
        null_basis = np.linalg.svd(J)[2][M:].T            # p x (p - m), J @ basis = 0
        rng = np.random.default_rng(100 + seed)
        norm = dq @ (weights * dq)
        for _ in range(20):
            other = dq + null_basis @ rng.normal(size=P - M)
            np.testing.assert_allclose(J @ other, v, atol=1e-10)
            assert other @ (weights * other) > norm
        # and it is W-orthogonal to the null space (the first-order optimality condition)
        np.testing.assert_allclose(null_basis.T @ (weights * dq), 0.0, atol=1e-10)


def test_null_space_term_does_not_change_the_task() -> None:
    J, v, weights, _ = random_problem(2)
    ik = ExtendedJacobianIk(P, N_TASK, weights)
    dq_0 = solve(ik, J, v, np.zeros(P)).dq
    rng = np.random.default_rng(3)
    for _ in range(10):
        xi = rng.normal(size=P) * 10.0
        dq = solve(ik, J, v, xi).dq
        np.testing.assert_allclose(J @ dq, v, atol=1e-9)
        assert np.linalg.norm(dq - dq_0) > 1e-3      # xi does act, in the null space only
        np.testing.assert_allclose(J @ (dq - dq_0), 0.0, atol=1e-9)


def test_xi_in_the_null_space_passes_unchanged() -> None:
    J, v, weights, _ = random_problem(4)
    null_vector = np.linalg.svd(J)[2][-1]
    ik = ExtendedJacobianIk(P, N_TASK, weights)
    np.testing.assert_allclose(solve(ik, J, np.zeros(M), null_vector).dq, null_vector, atol=1e-12)


# --- damping ---------------------------------------------------------------------------------

def test_damping_for_is_continuous_monotone_and_zero_above_the_threshold() -> None:
    s = DampingSettings(sigma_threshold=0.05, damping_max=0.03)
    assert damping_for(0.0, s) == pytest.approx(0.03 ** 2)
    assert damping_for(0.05, s) == 0.0
    assert damping_for(0.0500001, s) == 0.0 and damping_for(10.0, s) == 0.0
    sigmas = np.linspace(0.0, 0.1, 10001)
    lam2 = np.array([damping_for(x, s) for x in sigmas])
    assert np.all(np.diff(lam2) <= 0.0)                     # monotone non-increasing
    assert np.all(lam2[:5000] > 0.0)                        # damping below the threshold
    assert np.abs(np.diff(lam2)).max() <= 2 * 0.03 ** 2 / 5000   # Lipschitz: no jump (slope 2 dmax^2 / thr)


def sweep(settings: DampingSettings, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dq along a path on which one row of J is scaled from 0.3 through 0 to -0.3 (sigma_min sweeps through 0)."""
    J, v, _, _ = random_problem(5)
    scales = np.linspace(0.3, -0.3, 3001)
    dqs, sigmas = [], []
    for s in scales:
        J_s = J.copy()
        J_s[4] *= s
        y, sigma_min, _ = damped_solve(J_s, 1.0 / weights, v, settings)
        dqs.append(y)
        sigmas.append(float(sigma_min))
    return scales, np.array(dqs), np.array(sigmas)


def test_damped_velocities_stay_bounded_and_continuous_through_a_singularity() -> None:
    weights = np.random.default_rng(6).uniform(0.5, 2.0, P)
    settings = DampingSettings()
    _, v, _, _ = random_problem(5)
    scales, dqs, sigmas = sweep(settings, weights)
    assert sigmas.min() < 1e-6                               # the path does cross the singularity
    norms = np.linalg.norm(dqs, axis=1)
    # along the singular direction the gain is at most 1 / sigma_threshold (damping_max = threshold)
    assert norms.max() <= 1.5 * np.linalg.norm(v) / settings.sigma_threshold
    jumps = np.linalg.norm(np.diff(dqs, axis=0), axis=1)
    assert jumps.max() <= 0.02 * norms.max()

    # the same sweep undamped does blow up: the bounds above can fail
    _, dqs_undamped, _ = sweep(DampingSettings(sigma_threshold=0.0, damping_max=0.0), weights)
    norms_undamped = np.linalg.norm(dqs_undamped, axis=1)
    assert norms_undamped.max() > 20 * norms.max()


def test_damping_reported_in_the_result() -> None:
    J, v, weights, xi = random_problem(7)
    J[2] = J[1]                                               # rank deficient: sigma_min = 0
    res = solve(ExtendedJacobianIk(P, N_TASK, weights), J, v, xi)
    assert res.sigma_min < 1e-6
    assert res.damping == pytest.approx(DampingSettings().damping_max, rel=1e-6)
    assert np.all(np.isfinite(res.dq))


def near_singular_grams(seed: int, count: int) -> list[np.ndarray]:
    """Gram matrices J W^-1 J^T with sigma_min from 0 through far above the threshold, many close to it."""
    rng = np.random.default_rng(seed)
    threshold = DampingSettings().sigma_threshold
    grams = []
    for k in range(count):
        J = rng.normal(size=(M, P))
        U, S, Vt = np.linalg.svd(J, full_matrices=False)
        S[-1] = [0.0, threshold * (1.0 + rng.uniform(-1e-6, 1e-6)), rng.uniform(0.0, 2.0 * threshold),
                 10.0 ** rng.uniform(-9.0, 0.0)][k % 4]
        S[-2] = max(S[-2], S[-1])
        J = (U * S) @ Vt
        w_inv = 1.0 / rng.uniform(0.3, 3.0, P)
        grams.append((J * w_inv) @ J.T)
    return grams


def test_the_cholesky_test_agrees_with_the_eigenvalues() -> None:
    """A - t^2 I has a Cholesky factor exactly when sigma_min > t, but within rounding of the threshold."""
    threshold = DampingSettings().sigma_threshold
    for A in near_singular_grams(20, 400):
        sigma_min = smallest_singular_value(A)
        exceeds = eigenvalues_exceed(A.copy(), threshold ** 2)
        if abs(sigma_min - threshold) > 1e-9:
            assert exceeds == (sigma_min > threshold), sigma_min


def test_gram_damping_equals_the_exact_damping_and_reads_sigma_min_lazily() -> None:
    """lambda^2 from the Cholesky test equals damping_for(exact sigma_min), to rounding at the threshold."""
    settings = DampingSettings()
    for A in near_singular_grams(21, 400):
        exact = smallest_singular_value(A)
        sigma, lam2 = gram_damping(A, settings)
        assert lam2 == pytest.approx(damping_for(exact, settings), abs=1e-15)
        assert float(sigma) == exact                 # the same eigenvalue routine, read when asked
        assert lam2 <= settings.damping_max ** 2 * 1e-6 or exact < settings.sigma_threshold


def test_damping_is_continuous_across_the_threshold() -> None:
    """No jump where the Cholesky test switches: lambda^2 is ~0 on both sides of sigma_min = threshold."""
    settings = DampingSettings()
    J, _, _, _ = random_problem(22)
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    lam2 = []
    for s_min in settings.sigma_threshold * (1.0 + np.linspace(-1e-3, 1e-3, 201)):
        S[-1] = s_min
        J_s = (U * S) @ Vt
        lam2.append(gram_damping(J_s @ J_s.T, settings)[1])
    assert max(lam2) <= 2.1e-3 * settings.damping_max ** 2      # dmax^2 (1 - ratio^2) at ratio 1 - 1e-3
    assert np.all(np.diff(lam2) <= 0.0)


def test_sigma_min_is_computed_once_and_only_when_read() -> None:
    A = np.diag([4.0, 1.0, 9.0])
    sigma = SigmaMin(A)
    A[1, 1] = 100.0             # not read yet: the eigenvalues are those of the matrix when first asked
    assert float(sigma) == 2.0
    A[0, 0] = 0.0               # read once: the value stays
    assert float(sigma) == 2.0 and repr(sigma) == 'SigmaMin(2.0)'
    assert float(SigmaMin(value=0.5)) == 0.5


def test_unit_weights_give_the_same_result_as_explicit_ones() -> None:
    J, v, _, xi = random_problem(23)
    unit = solve(ExtendedJacobianIk(P, N_TASK), J, v, xi)
    near = solve(ExtendedJacobianIk(P, N_TASK, np.full(P, 1.0 + 1e-15)), J, v, xi)
    np.testing.assert_allclose(unit.dq, near.dq, rtol=1e-12, atol=1e-13)
    assert unit.sigma_min == pytest.approx(near.sigma_min, rel=1e-12)


# --- bounds (SNS) ----------------------------------------------------------------------------

@HYPOTHESIS
@given(seed=st.integers(0, 2 ** 32 - 1), m=st.integers(2, 12), bound_scale=st.floats(0.0, 3.0),
       zero_fraction=st.floats(0.0, 0.5), infinite_fraction=st.floats(0.0, 0.3),
       priority=st.sampled_from(['extended', 'strict']))
def test_result_always_within_bounds(seed: int, m: int, bound_scale: float, zero_fraction: float,
                                     infinite_fraction: float, priority: str) -> None:
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(m, P))
    if rng.uniform() < 0.3:
        J[0] = J[-1]                                           # sometimes singular
    v = rng.normal(size=m) * rng.uniform(0.1, 10.0)
    xi = rng.normal(size=P)
    lo = -rng.uniform(0.0, 1.0, P) * bound_scale
    hi = rng.uniform(0.0, 1.0, P) * bound_scale
    zero = rng.uniform(size=P) < zero_fraction
    lo[zero & (rng.uniform(size=P) < 0.5)] = 0.0                # a joint at a limit: one side closed
    hi[zero & (rng.uniform(size=P) >= 0.5)] = 0.0
    infinite = rng.uniform(size=P) < infinite_fraction
    lo[infinite], hi[infinite] = -np.inf, np.inf
    ik = ExtendedJacobianIk(P, min(N_TASK, m - 1), rng.uniform(0.2, 5.0, P), priority)
    res = ik.solve(J, v, xi, lo, hi)
    assert np.all(np.isfinite(res.dq))
    assert np.all(res.dq >= lo) and np.all(res.dq <= hi), (res.dq - lo, hi - res.dq)
    assert 0.0 <= res.scale <= 1.0


def sns_problem(seed: int, n_saturating: int):
    """Bounds that only ``n_saturating`` joints of the unconstrained solution violate (by 40 %)."""
    J, v, weights, xi = random_problem(seed)
    ik = ExtendedJacobianIk(P, N_TASK, weights)
    dq_free = solve(ik, J, v, xi).dq
    lo, hi = np.full(P, -1e3), np.full(P, 1e3)
    biggest = np.argsort(-np.abs(dq_free))[:n_saturating]
    for i in biggest:
        if dq_free[i] > 0:
            hi[i] = 0.6 * dq_free[i]
        else:
            lo[i] = 0.6 * dq_free[i]
    return ik, J, v, xi, lo, hi, biggest


@pytest.mark.parametrize('n_saturating', [1, 2, 4])
def test_few_saturated_joints_the_others_still_meet_the_task(n_saturating: int) -> None:
    for seed in range(8):
        ik, J, v, xi, lo, hi, biggest = sns_problem(seed, n_saturating)
        res = solve(ik, J, v, xi, lo, hi)
        assert 1 <= res.saturated <= n_saturating and res.scale == 1.0
        np.testing.assert_allclose(J @ res.dq, v, atol=1e-9)
        assert np.all(res.dq >= lo) and np.all(res.dq <= hi)
        # the frozen joints sit exactly at their bound (the others redistributed may no longer need to)
        at_bound = (res.dq == lo) | (res.dq == hi)
        assert np.count_nonzero(at_bound) == res.saturated
        assert at_bound[biggest[0]]                       # the worst one is always frozen
        assert set(np.flatnonzero(at_bound)) <= set(biggest)


def test_joint_with_both_bounds_zero_does_not_move_and_task_is_met() -> None:
    J, v, weights, xi = random_problem(9)
    lo, hi = np.full(P, -np.inf), np.full(P, np.inf)
    lo[[0, 5]] = hi[[0, 5]] = 0.0
    res = solve(ExtendedJacobianIk(P, N_TASK, weights), J, v, xi, lo, hi)
    assert res.dq[0] == 0.0 and res.dq[5] == 0.0
    np.testing.assert_allclose(J @ res.dq, v, atol=1e-9)


def test_infeasible_bounds_scale_the_motion_uniformly() -> None:
    """All joints tightly bounded: the task cannot be met, the result is scaled into the box."""
    J, v, weights, xi = random_problem(10)
    lo, hi = np.full(P, -1e-3), np.full(P, 1e-3)
    res = solve(ExtendedJacobianIk(P, N_TASK, weights), J, v * 100.0, xi, lo, hi)
    assert np.all(np.abs(res.dq) <= 1e-3)
    assert res.scale < 1.0 or res.saturated == P


def test_max_saturations_limits_the_loop_but_not_the_bounds() -> None:
    ik0, J, v, xi, lo, hi, _ = sns_problem(11, 4)
    ik = ExtendedJacobianIk(P, N_TASK, 1.0 / ik0.w_inv, max_saturations=1)
    res = solve(ik, J, v, xi, lo, hi)
    assert res.saturated == 1
    assert np.all(res.dq >= lo) and np.all(res.dq <= hi)


# --- priorities ------------------------------------------------------------------------------

def conflicting_problem(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Task rows that are combinations of the closure rows, with a velocity they cannot have."""
    rng = np.random.default_rng(seed)
    J_closure = rng.normal(size=(N_CLOSURE, P))
    v_closure = rng.normal(size=N_CLOSURE)
    mix = rng.normal(size=(N_TASK, N_CLOSURE))
    J_task = mix @ J_closure
    v_task = mix @ v_closure + rng.normal(size=N_TASK)       # inconsistent by O(1)
    return np.vstack([J_task, J_closure]), np.concatenate([v_task, v_closure]), rng.uniform(0.5, 2.0, P)


def test_strict_priority_meets_the_closure_exactly_despite_a_conflicting_task() -> None:
    for seed in range(5):
        J, v, weights = conflicting_problem(seed)
        xi = np.random.default_rng(seed).normal(size=P)
        strict = solve(ExtendedJacobianIk(P, N_TASK, weights, 'strict'), J, v, xi).dq
        extended = solve(ExtendedJacobianIk(P, N_TASK, weights, 'extended'), J, v, xi).dq
        assert np.all(np.isfinite(strict)) and np.all(np.isfinite(extended))
        closure_strict = np.linalg.norm(J[N_TASK:] @ strict - v[N_TASK:])
        closure_extended = np.linalg.norm(J[N_TASK:] @ extended - v[N_TASK:])
        assert closure_strict < 1e-9
        assert closure_extended > 1e-2                      # the extended variant compromises
        # and the compromise does reduce the task error compared with closure-only
        task_strict = np.linalg.norm(J[:N_TASK] @ strict - v[:N_TASK])
        task_extended = np.linalg.norm(J[:N_TASK] @ extended - v[:N_TASK])
        assert task_extended < task_strict


@pytest.mark.parametrize('seed', range(5))
def test_without_conflict_both_priorities_meet_the_task_and_agree(seed: int) -> None:
    J, v, weights, xi = random_problem(seed)
    results = {prio: solve(ExtendedJacobianIk(P, N_TASK, weights, prio), J, v, xi).dq
               for prio in ('extended', 'strict')}
    for dq in results.values():
        np.testing.assert_allclose(J @ dq, v, atol=1e-9)
    # both are J# v + N xi of the whole stack: the same vector
    np.testing.assert_allclose(results['strict'], results['extended'], atol=1e-9)


def test_strict_priority_respects_bounds_and_closure_with_few_saturations() -> None:
    ik_ext, J, v, xi, lo, hi, biggest = sns_problem(12, 2)
    ik = ExtendedJacobianIk(P, N_TASK, 1.0 / ik_ext.w_inv, 'strict')
    res = solve(ik, J, v, xi, lo, hi)
    assert np.all(res.dq >= lo) and np.all(res.dq <= hi)
    np.testing.assert_allclose(J @ res.dq, v, atol=1e-9)


# --- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize('weights', [np.zeros(P), -np.ones(P), np.ones(P - 1), np.ones(P + 1),
                                     np.r_[np.ones(P - 1), np.nan], np.r_[np.ones(P - 1), np.inf]])
def test_bad_weights(weights: np.ndarray) -> None:
    with pytest.raises(ValueError, match=f'weights must be {P} positive finite values'):
        ExtendedJacobianIk(P, N_TASK, weights)


def test_unknown_priority() -> None:
    with pytest.raises(ValueError, match=r"priority must be one of \('extended', 'strict'\), got 'lexicographic'"):
        ExtendedJacobianIk(P, N_TASK, priority='lexicographic')
