"""vm_control.method.controller on the paper's simulation scenario: start finds q0 from the measured
configuration, ideal tracking keeps the chain closed and the task on its reference, a push on arm 1
is corrected, and misuse is refused."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIG
from vm_description.ramps import quintic

from vm_control.method.controller import Gains, VmController
from vm_control.errors import ConfigError
from vm_control.method.scenario import Scenario, load_scenario
from vm_control.method.trajectories import Phase, PhasedMotion

SIM = CONFIG / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'


@pytest.fixture()
def sc() -> Scenario:
    return load_scenario(SIM)


def measured_task(controller: VmController, q1: np.ndarray, q2: np.ndarray, T_ref: np.ndarray) -> np.ndarray:
    """The task value that the arms' real configuration and the real base pose imply."""
    mechanism = controller.vr.mechanism
    q0 = controller.measured_q0(q1, q2, T_ref)
    return mechanism.task_value(q0, mechanism.fk(q0))


def run(sc: Scenario, controller: VmController, q1: np.ndarray, q2: np.ndarray, t0: float, steps: int):
    """Ideal tracking (q += dq dt) for ``steps`` periods from t0; per-step errors before each command."""
    dt = 1.0 / sc.controller.rate_hz
    closure, task, commands = [], [], []
    for k in range(steps):
        t = t0 + k * dt
        T_ref, V_ref = sc.closure_reference(t)
        st = controller.step(t, q1, q2, T_ref, V_ref, dt)
        closure.append(st.closure_error_m)
        task.append(np.linalg.norm(st.x0_ref - measured_task(controller, q1, q2, T_ref)))
        commands.append(np.concatenate([st.dq1, st.dq0, st.dq2]))
        q1, q2 = q1 + st.dq1 * dt, q2 + st.dq2 * dt
    return q1, q2, np.array(closure), np.array(task), np.array(commands)


def test_start_recovers_q0_init_from_the_measured_configuration(sc: Scenario) -> None:
    q1, q2 = sc.initial_configuration()
    T_ref, _ = sc.closure_reference(0.0)
    # the initial configuration does close the chain at q0_init
    vr = sc.virtual_robot
    np.testing.assert_allclose(vr.fk(vr.join(q1, sc.q0_init, q2)), T_ref, atol=1e-9)
    controller = sc.make_controller()
    q0 = controller.start(q1, q2, T_ref)
    np.testing.assert_allclose(q0, sc.q0_init, atol=1e-9)
    np.testing.assert_allclose(controller.x0_start, sc.q0_init, atol=1e-9)   # the task is anchored there
    # with a guess as well, and start returns a copy, not the controller's state
    q0 = controller.start(q1, q2, T_ref, q0_guess=sc.q0_init + 0.05)
    np.testing.assert_allclose(q0, sc.q0_init, atol=1e-9)
    q0[0] += 1.0
    assert controller.q0[0] != q0[0]


def test_ideal_tracking_keeps_closure_and_task(sc: Scenario) -> None:
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    controller.start(q1, q2, sc.closure_reference(0.0)[0])
    q1_end, q2_end, closure, task, commands = run(sc, controller, q1, q2, 0.0, 400)
    assert np.all(np.isfinite(commands))
    assert closure.max() < 1e-4, closure.max()
    assert task.max() < 1e-4, task.max()
    # the trajectory starts at rest: the first command is (almost) zero, and it does move later
    assert np.abs(commands[0]).max() < 1e-6
    assert np.abs(commands[-1]).max() > 1e-2
    assert np.linalg.norm(q1_end - q1) > 1e-3 and np.linalg.norm(q2_end - q2) > 1e-3


def test_arms_stay_within_their_limits_while_tracking(sc: Scenario) -> None:
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    controller.start(q1, q2, sc.closure_reference(0.0)[0])
    _, _, _, _, commands = run(sc, controller, q1, q2, 0.0, 200)
    vr = sc.virtual_robot
    assert np.all(np.abs(commands) <= vr.dq_max * (1 + 1e-9))


def test_closure_error_after_a_push_on_arm_1_decays(sc: Scenario) -> None:
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    controller.start(q1, q2, sc.closure_reference(0.0)[0])
    q1, q2, _, _, _ = run(sc, controller, q1, q2, 0.0, 50)
    # push arm 1: the joint offset that moves its flange by 1 cm sideways
    J1 = sc.virtual_robot.arm1.jacobian(q1)
    q1_pushed = q1 + np.linalg.pinv(J1) @ np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.0])
    moved = sc.virtual_robot.arm1.fk(q1_pushed)[:3, 3] - sc.virtual_robot.arm1.fk(q1)[:3, 3]
    assert np.linalg.norm(moved) == pytest.approx(0.01, rel=0.02)
    dt = 1.0 / sc.controller.rate_hz
    _, _, closure, _, commands = run(sc, controller, q1_pushed, q2, 50 * dt, 400)
    assert np.all(np.isfinite(commands))
    assert closure[0] > 5e-3                                   # the push is seen
    assert closure[100] < 0.1 * closure[0]                     # gain 20 1/s: exp(-20 * 0.2 s) = 0.02
    assert closure[-1] < 1e-4
    windows = closure[::20]
    decaying = windows[windows > 1e-5]                        # down to the tracking floor (~1e-6 m)
    assert decaying.size >= 5 and np.all(np.diff(decaying) < 0.0)   # monotone, no overshoot


def resume_after_hold(sc: Scenario, hold_s: float, closure_ramp_s: float, resume_ramp_s: float = 0.5):
    """Track 2 s (the base under way), hold the arms for hold_s while the base drives on, resume with
    quintic fades as the supervisor's; closure errors and commands from the hold on."""
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    controller.start(q1, q2, sc.closure_reference(0.0)[0])
    dt = 1.0 / sc.controller.rate_hz
    q1, q2, _, _, _ = run(sc, controller, q1, q2, 0.0, int(2.0 / dt))
    t_wall, tau = 2.0 + hold_s, 2.0           # the trajectory time waits during the hold, the base does not
    closure, commands = [], []
    for k in range(int(1.0 / dt)):
        fade_t, fade_c = (quintic(k * dt / ramp)[0] if ramp > 0 else 1.0 for ramp in (resume_ramp_s, closure_ramp_s))
        T_ref, V_ref = sc.closure_reference(t_wall + k * dt)
        st = controller.step(tau, q1, q2, T_ref, V_ref, dt, fade_t, fade_c)
        tau += fade_t * dt
        closure.append(st.closure_error_m)
        commands.append(np.concatenate([st.dq1, st.dq2]))
        q1, q2 = q1 + st.dq1 * dt, q2 + st.dq2 * dt
    return np.array(closure), np.array(commands)


def test_closure_fades_in_faster_than_the_task_after_a_hold_while_the_base_drives(sc: Scenario) -> None:
    slow, slow_cmd = resume_after_hold(sc, 0.04, closure_ramp_s=0.5)     # everything over the task's ramp
    fast, fast_cmd = resume_after_hold(sc, 0.04, closure_ramp_s=0.05)
    assert fast[0] == pytest.approx(slow[0])              # the same hold: the base's drift
    assert fast[0] > 5e-4
    assert fast.max() < 0.5 * slow.max(), (fast.max(), slow.max())
    assert fast[100] < 0.2 * slow[100]                     # 0.2 s after the hold
    for cmd in (fast_cmd, slow_cmd):     # both start from zero, without a jump (a 25-tick quintic: 7.5 % per tick)
        assert np.abs(cmd[0]).max() == 0.0
        assert np.abs(np.diff(cmd, axis=0)).max() < 0.1 * np.abs(cmd).max()


def test_no_fade_leaves_the_step_as_it_was(sc: Scenario) -> None:
    a, b = sc.make_controller(), sc.make_controller()
    q1, q2 = sc.initial_configuration()
    T_ref, V_ref = sc.closure_reference(1.0)
    for c in (a, b):
        c.start(q1, q2, sc.closure_reference(0.0)[0])
    sa = a.step(1.0, q1, q2, T_ref, V_ref, 0.002)
    sb = b.step(1.0, q1, q2, T_ref, V_ref, 0.002, 1.0, 1.0)
    np.testing.assert_array_equal(sa.dq1, sb.dq1)
    np.testing.assert_array_equal(sa.dq2, sb.dq2)


FIELDS = ('dq1', 'dq2', 'dq0', 'q0', 'x0_ref', 'x0', 'T_b1_b2', 'e_p', 'e_o')


def test_a_step_keeps_its_arrays_and_sigma_min_after_later_steps(sc: Scenario) -> None:
    """Callers keep ControlStep arrays across steps: no step writes into an earlier one's arrays."""
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    controller.start(q1, q2, sc.closure_reference(0.0)[0])
    rng = np.random.default_rng(8)
    dt = 0.002
    kept = []
    for k in range(30):
        T_ref, V_ref = sc.closure_reference(1.0 + k * dt)
        noise = 0.02 * rng.normal(size=7) if k % 3 == 0 else 0.0       # some steps saturate
        st = controller.step(1.0 + k * dt, q1 + noise, q2, T_ref, V_ref, dt)
        kept.append((st, {f: getattr(st, f).copy() for f in FIELDS}))
    for st, copies in kept:
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(st, f), copies[f], err_msg=f)
    # sigma_min, read late, is that of its own step's weighted Jacobian
    st = kept[-1][0]
    J_e = controller._J_e
    assert st.sigma_min == pytest.approx(np.linalg.svd(J_e * np.sqrt(controller.ik.w_inv), compute_uv=False).min(),
                                         rel=1e-9)
    assert kept[0][0].sigma_min != st.sigma_min and st.damping == 0.0


def test_strict_priority_tracks_as_well(sc: Scenario) -> None:
    sc.controller.priority = 'strict'
    controller = sc.make_controller()
    assert controller.ik.priority == 'strict'
    q1, q2 = sc.initial_configuration()
    controller.start(q1, q2, sc.closure_reference(0.0)[0])
    _, _, closure, task, commands = run(sc, controller, q1, q2, 0.0, 200)
    assert np.all(np.isfinite(commands))
    assert closure.max() < 1e-4 and task.max() < 1e-4


def test_step_before_start_raises(sc: Scenario) -> None:
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    T_ref, V_ref = sc.closure_reference(0.0)
    with pytest.raises(RuntimeError, match=r'step before start\(\)'):
        controller.step(0.0, q1, q2, T_ref, V_ref, 0.002)


def test_start_validates_the_measured_configuration(sc: Scenario) -> None:
    controller = sc.make_controller()
    q1, q2 = sc.initial_configuration()
    T_ref, _ = sc.closure_reference(0.0)
    with pytest.raises(ValueError, match=r'^q1: expected shape \(7,\)'):
        controller.start(q1[:6], q2, T_ref)
    q2_bad = q2.copy()
    q2_bad[3] = np.nan
    with pytest.raises(ValueError, match=r'^q2: expected finite values'):
        controller.start(q1, q2_bad, T_ref)


def test_trajectory_of_the_wrong_dimension_is_refused(sc: Scenario) -> None:
    controller = sc.make_controller()
    wrong = PhasedMotion((Phase('move', 1.0, np.zeros(2)),))
    with pytest.raises(ConfigError, match=r"trajectory has 2 task coordinates, the mechanism task 'joints' has 3"):
        VmController(sc.virtual_robot, wrong, controller.ik, controller.limits)


@pytest.mark.parametrize('name', ['task_kp', 'closure_kp', 'closure_ko'])
@pytest.mark.parametrize('value', [-1.0, np.nan, np.inf])
def test_bad_gains(name: str, value: float) -> None:
    with pytest.raises(ConfigError, match=f'gains.{name}: must be a finite value >= 0'):
        Gains(**{name: value})
