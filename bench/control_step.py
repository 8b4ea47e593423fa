"""Cost of one full control step on the 17-joint problem (LWR 4 + 3-joint mechanism + PA10-7C).

Prints median and p99 [us] of, all measured in this run on the same configurations:

* vm        -- VmController.step in closed loop along the paper's simulation (the arms track the
               commands ideally, outside the timed region; the base drives its circle, as vm-sim): FK and J_r of the chain,
               task and closure errors, joint-limit bounds, the damped weighted extended-Jacobian
               solve, null space, q0 integration;
* vm+sigma  -- the same, reading ControlStep.sigma_min every step: the step evaluates sigma_min (an
               eigen-decomposition) only near a singularity, else when it is first read (the node reads
               it on every state message, sim.py every step outside its timing);
* vm-sat    -- the same step on inputs with 0.01 rad of noise per joint and step, so that the
               velocity bounds bind and the saturation loop re-solves (a worst case, for information);
* numpy     -- the bare linear algebra of the same step written the textbook way with numpy.linalg
               (SVD-based damped weighted pseudo-inverse, explicit null-space projector), given J_e;
* pink      -- pink's solve_ik on the same two-arm problem (closure as a frame task on base 2,
               mechanism task as a relative frame task, posture task), if pin-pink is installed.

Usage: .venv/bin/python bench/control_step.py [--steps N]
Targets (issue 2): vm <= 25 us median, <= 60 us p99 on the 2-core CI machine.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import numpy as np

from vm_control.method.scenario import load_scenario

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'config' / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'


def timed(fn, steps: int) -> np.ndarray:
    """Per-call times [us] of fn(k) for k in range(steps), after a short warm-up."""
    for k in range(min(200, steps)):
        fn(k)
    out = np.empty(steps)
    clock = time.perf_counter_ns
    for k in range(steps):
        t0 = clock()
        fn(k)
        out[k] = (clock() - t0) / 1e3
    return out


def closed_loop(controller, q1: np.ndarray, q2: np.ndarray, refs: list, dt: float, steps: int,
                read_sigma: bool = False) -> np.ndarray:
    """Times [us] of controller.step alone (plus reading sigma_min) while the arms track its
    commands ideally outside the timed region, after a 200-step warm-up."""
    out = np.empty(steps + 200)
    clock = time.perf_counter_ns
    for k in range(steps + 200):
        T, V = refs[k]
        t0 = clock()
        st = controller.step(k * dt, q1, q2, T, V, dt)
        if read_sigma:
            st.sigma_min
        out[k] = (clock() - t0) / 1e3
        q1, q2 = q1 + st.dq1 * dt, q2 + st.dq2 * dt
    return out[200:]


def numpy_step(J_e: np.ndarray, v_e: np.ndarray, xi: np.ndarray, w_inv: np.ndarray,
               sigma_threshold: float, damping_max: float) -> np.ndarray:
    """The textbook damped weighted pseudo-inverse with numpy.linalg: J# v + (I - J# J) xi."""
    W_inv_sqrt = np.diag(np.sqrt(w_inv))
    U, S, Vt = np.linalg.svd(J_e @ W_inv_sqrt, full_matrices=False)
    s_min = S[-1]
    lam2 = damping_max ** 2 * (1 - (s_min / sigma_threshold) ** 2) if s_min < sigma_threshold else 0.0
    J_pinv = W_inv_sqrt @ Vt.T @ np.diag(S / (S ** 2 + lam2)) @ U.T
    N = np.eye(J_e.shape[1]) - J_pinv @ J_e
    return J_pinv @ v_e + N @ xi


def pink_problem(sc, q_r: np.ndarray):
    """pink tasks equivalent to the vm step on the chain model, or None without pin-pink."""
    try:
        import pink
        from pink.tasks import FrameTask, PostureTask, RelativeFrameTask
    except ImportError:
        return None
    vr = sc.virtual_robot
    model = vr.chain_model.copy()
    model.velocityLimit[vr.s0] = 10.0          # pink's limits want finite virtual-joint speeds
    q_chain = q_r[vr._to_chain]
    configuration = pink.Configuration(model, model.createData(), q_chain)
    closure = FrameTask('base2', position_cost=1.0, orientation_cost=1.0)
    closure.set_target(configuration.get_transform_frame_to_world('base2'))
    task = RelativeFrameTask('object', 'mechanism_base', position_cost=1.0, orientation_cost=0.0)
    task.set_target(configuration.get_transform('object', 'mechanism_base'))
    posture = PostureTask(cost=1e-3)
    posture.set_target(q_chain)
    return pink, configuration, [closure, task, posture]


def report(name: str, us: np.ndarray, baseline_median: float | None = None) -> None:
    ratio = '' if baseline_median is None else f'   x{np.median(us) / baseline_median:5.2f} of vm'
    print(f'{name:8s} median {np.median(us):8.1f} us   p99 {np.percentile(us, 99):8.1f} us   '
          f'max {us.max():8.1f} us{ratio}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=20000)
    args = parser.parse_args()
    sc = load_scenario(SCENARIO)
    vr = sc.virtual_robot
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    T_ref, V_ref = sc.closure_reference(0.0)
    controller.start(q1, q2, T_ref, sc.q0_init)
    dt = 1.0 / sc.controller.rate_hz
    rng = np.random.default_rng(0)
    refs = [sc.closure_reference(k * dt) for k in range(args.steps + 200)]
    print(f'control step, {vr.p} joints (n1={vr.n1}, n0={vr.n0}, n2={vr.n2}), {args.steps} steps')
    vm_us = closed_loop(controller, q1, q2, refs, dt, args.steps)
    report('vm', vm_us)
    base = float(np.median(vm_us))
    reading = sc.make_controller()
    reading.start(q1, q2, T_ref, sc.q0_init)
    report('vm+sigma', closed_loop(reading, q1, q2, refs, dt, args.steps, read_sigma=True), base)

    noisy = sc.make_controller()
    noisy.start(q1, q2, refs[0][0], sc.q0_init)
    q1s = q1 + 0.01 * rng.standard_normal((args.steps + 200, vr.n1))
    q2s = q2 + 0.01 * rng.standard_normal((args.steps + 200, vr.n2))
    report('vm-sat', timed(lambda k: noisy.step(k * dt, q1s[k], q2s[k], *refs[k], dt), args.steps), base)

    J_e, v_e = controller._J_e.copy(), controller._v_e.copy()
    xi = 0.01 * rng.standard_normal(vr.p)
    d = sc.controller.damping
    w_inv = controller.ik.w_inv
    report('numpy', timed(lambda k: numpy_step(J_e, v_e, xi, w_inv, d.sigma_threshold, d.damping_max),
                          args.steps), base)

    problem = pink_problem(sc, np.concatenate([q1, controller.q0, q2]))
    if problem is None:
        print('pink     not installed (pip install pin-pink daqp) -- skipped')
        return
    pink, configuration, tasks = problem

    def pink_step(k: int) -> None:
        configuration.update(configuration.q)
        pink.solve_ik(configuration, tasks, dt, solver='daqp', limits=[])

    report('pink', timed(pink_step, max(args.steps // 10, 100)), base)


if __name__ == '__main__':
    main()
