"""ControlLoop, without ROS: the controller's cycle on arrays and simulated time, arms that track ideally."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import CONFIG
from vm_control.method.control_loop import (BridgeStatus, ControlLoop, ControllerSetup, RETRACK_RAD,
                                            STATUS_COMMAND_TOLERANCE_RAD)
from vm_control.method.scenario import load_scenario

PERIOD = 0.002


def make_loop(settle_s: float = 0.0, scenario: str = 'exp1_dual_lwr_wool') -> tuple[ControlLoop, list]:
    sc = load_scenario(CONFIG / 'scenarios' / f'{scenario}.yaml')
    said: list[tuple[str, str]] = []
    setup = ControllerSetup(
        scenario=sc, controller=sc.make_controller(), rate_hz=1.0 / PERIOD, priority=sc.controller.priority,
        stale_cycles=3, loss_after_s=0.05, resume_ramp_s=0.5, closure_ramp_s=0.05, require_command_mode=True,
        use_odometry=False, odom_timeout_s=0.1, state_divider=10, discovery_settle_s=settle_s, realtime_priority=0,
        producers={}, base1_frame='arm1_base', task_names=sc.task_names)
    return ControlLoop(setup, lambda level, text, _: said.append((level, text)), 0.0), said


class IdealArms:
    """Both arms follow their commands exactly; their states stamped at the simulated time."""

    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        self.q = dict(zip(('arm1', 'arm2'), loop.setup.scenario.initial_configuration()))
        self.t = 0.0

    def report(self, status: BridgeStatus | None = BridgeStatus(True)) -> None:
        for key, q in self.q.items():
            if status is not None:
                self.loop.bridge_status(key, status)
            self.loop.joint_state(key, q.copy(), self.t, self.t, self.t)

    def step(self, status: BridgeStatus | None = BridgeStatus(True)):
        self.report(status)
        tick = self.loop.tick(self.t)
        if tick.commands is not None:
            for key, dq in tick.commands.items():
                self.q[key] = self.q[key] + dq * PERIOD
        self.t += PERIOD
        return tick


def closure_error_m(loop: ControlLoop, arms: IdealArms) -> float:
    """How far the measured chain is from the closure reference (the grasp torn) [m]."""
    T_ref, _ = loop.closure_reference(arms.t)
    q0 = loop.controller.measured_q0(arms.q['arm1'], arms.q['arm2'], T_ref)
    T = loop.controller.vr.fk(np.concatenate([arms.q['arm1'], q0, arms.q['arm2']]))
    return float(np.linalg.norm(T[:3, 3] - T_ref[:3, 3]))


def test_nothing_moves_before_both_arms_report_and_discovery_settled_then_the_task_runs_closed():
    loop, _ = make_loop(settle_s=0.1)
    arms = IdealArms(loop)
    assert loop.tick(0.0).commands is None                     # no state yet
    held = [arms.step() for _ in range(40)]                    # 0.08 s < settle
    assert all(t.commands is None and 'discovery' in t.reason for t in held)
    ticks = [arms.step() for _ in range(1000)]
    first = next(i for i, t in enumerate(ticks) if t.run)
    assert ticks[first].changed and all(t.run for t in ticks[first:])
    assert arms.t - (1000 - first) * PERIOD >= 0.1 - PERIOD      # not before the settle time
    ticks = ticks[first:]
    speeds = [max(np.abs(dq).max() for dq in t.commands.values()) for t in ticks]
    assert speeds[0] < 1e-6 < speeds[-1]                         # faded in, then under way
    assert closure_error_m(loop, arms) < 1e-4
    assert sum(t.state is not None for t in ticks) == len(ticks) // 10      # every state_divider ticks


def test_an_implausible_state_holds_both_arms_is_counted_and_the_task_fades_back_in():
    loop, said = make_loop()
    arms = IdealArms(loop)
    for _ in range(400):
        arms.step()
    forged = arms.q['arm1'].copy()
    forged[0] += 0.3                                           # a jump no joint makes in 2 ms
    loop.joint_state('arm1', forged, arms.t - 0.001, arms.t, arms.t)     # stamped older: no way around the check
    tick = arms.step()
    assert tick.commands is None and 'jumped' not in tick.reason and 'from the newest good state' in tick.reason
    assert loop.rejected == 1 and loop.supervisor.stops == 1
    assert any(level == 'error' and 'arm1: bad joint state rejected' in text for level, text in said)
    back = [arms.step() for _ in range(300)]
    assert back[0].run and max(np.abs(dq).max() for dq in back[0].commands.values()) < 1e-6
    assert closure_error_m(loop, arms) < 1e-4


def test_a_fault_holds_whatever_arrives_until_cleared():
    loop, _ = make_loop()
    arms = IdealArms(loop)
    for _ in range(300):
        arms.step()
    assert loop.fault('arm1 joint_states', '2 producers on /arm1/joint_states')
    held = [arms.step() for _ in range(100)]
    assert all(t.commands is None for t in held) and held[0].changed
    assert held[-1].reason == 'arm1 joint_states: 2 producers on /arm1/joint_states'
    loop.fault('arm1 joint_states', '')
    assert arms.step().run


def test_a_pushed_compliant_arm_runs_on_its_command_and_a_far_commanded_position_is_refused():
    loop, said = make_loop()
    arms = IdealArms(loop)
    for _ in range(400):
        arms.step()
    commanded = loop.arms['arm1'].q_pred.copy()
    pushed = BridgeStatus(True, compliant=True, pushed=True, commanded_position=commanded)
    loop.bridge_status('arm1', pushed)
    for _ in range(10):                                         # the push moves the arm (1 rad/s), not the command
        arms.q['arm1'] = arms.q['arm1'] + 0.002
        tick = arms.step(status=None)
        assert tick.run and loop.arms['arm1'].commanded
    assert np.abs(loop.arms['arm1'].q_pred - commanded).max() < 1e-3   # run on the command, not the pushed state
    forged = BridgeStatus(True, compliant=True, pushed=True,
                          commanded_position=loop.arms['arm1'].q_pred + 4 * STATUS_COMMAND_TOLERANCE_RAD)
    loop.bridge_status('arm1', forged)
    assert arms.step(status=None).commands is None and loop.rejected == 1
    assert any('commanded_position' in text and 'not taken' in text for _, text in said)
    loop.bridge_status('arm1', BridgeStatus(True))              # the push is over, the arm stiff again
    assert not loop.arms['arm1'].commanded


def test_an_arm_back_near_its_command_after_a_push_is_tracked_again():
    loop, said = make_loop()
    arms = IdealArms(loop)
    for _ in range(300):
        arms.step()
    loop.bridge_status('arm1', BridgeStatus(True, compliant=True, pushed=True,
                                            commanded_position=loop.arms['arm1'].q_pred.copy()))
    arms.step(status=None)
    loop.bridge_status('arm1', BridgeStatus(True, compliant=True, pushed=False))   # released, still soft
    arms.q['arm1'] = loop.arms['arm1'].q_pred + 0.5 * RETRACK_RAD
    arms.step(status=None)
    assert not loop.arms['arm1'].commanded
    assert any('tracked again' in text for _, text in said)


@pytest.mark.parametrize('status', [BridgeStatus(False), BridgeStatus(None)])
def test_an_arm_out_of_command_mode_or_of_unknown_mode_moves_nothing(status):
    loop, _ = make_loop()
    arms = IdealArms(loop)
    ticks = [arms.step(status=status) for _ in range(50)]
    assert all(t.commands is None for t in ticks)


def test_a_fade_out_brings_the_task_to_rest_smoothly_while_the_closure_stays_closed():
    loop, _ = make_loop()
    arms = IdealArms(loop)
    for _ in range(1000):
        arms.step()
    tau = loop.tau_s
    loop.fade_out()
    ticks = [arms.step() for _ in range(int(0.5 / PERIOD) + 50)]       # resume_ramp_s 0.5 s, then some
    speeds = np.array([max(np.abs(dq).max() for dq in t.commands.values()) for t in ticks])
    assert all(t.run for t in ticks) and loop.faded_out
    assert np.abs(np.diff(speeds)).max() < 0.01 * speeds[0]          # no step on the way down
    assert speeds[-1] < 0.05 * speeds[0]        # the task's motion gone (the null space's slow pull to rest remains)
    assert loop.tau_s - tau < 0.5                                      # the task's time slowed to a stop
    assert closure_error_m(loop, arms) < 1e-4
