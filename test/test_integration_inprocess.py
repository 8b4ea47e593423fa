"""Integration, one process: the KRC mock, both FRI bridges, the base mock and the controller of each
scenario, built from its ``launch:`` section (as vm-launch would start them) and spun together on ONE
EventsExecutor in a background thread, the FRI loops of mock and bridges in their own threads.

Rates: one Python process shares one GIL among the mock's 2 ms FRI loop, two bridges' answer loops
and a 500 Hz controller; on this shared 2-core machine that measurably does not keep up (the
controller reached 60-130 Hz, late answers made the mock drop out of command mode). So the suite runs
here at a 5 ms FRI cycle and a 200 Hz controller (``--set`` overrides, as a user would); the full rates
are exercised by the multi-process test (test_integration_launch.py).

Targets, after a 1 s settle: task error RMS <= 1 mm, closure position error <= 2 mm (the controller's
/vm_controller/errors; on its 98th percentile, the maximum within 6 mm: see check_targets);
experiment 2: the tool distance (forward kinematics of both arms' measured joint
states, world frame from the scenario's base poses) within +-1 mm of its hold value in the hold phase.
A stall of the shared machine (the command stream silent for longer than 5 controller periods, where the
controller clamps its time step: the bridges go on with the last command, then hold it after 50 ms, while
trajectory time stands still) is not the controller's error: the samples of such a stall and of the 0.5 s
after it (10 time constants of the 20 /s gains) are left out, and so are those around a safety stop and,
in experiment 1, the person's push and the compliance ramp that follows it. The targets are judged on at
least 30 rows outside stalls: the sim and exp1 runs go on (up to a minute more) until they have them.
Figures are printed raw and filtered (run with -s to see them); nothing is timed.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest
import yaml

from integration_support import (CLOSURE_M, CLOSURE_RAD, REJECTED, STOPS, TASK, Probe, build_node,
                                 free_udp_ports, load_spec, outside, port_sets, rms, stall_windows)
from node_fixtures import WaitTimeout, wait_for
from vm_control.method.scenario import load_scenario

# vm_controller.realtime_priority 0: in one process its SCHED_FIFO tick thread would keep the GIL from
# the executor thread that serves the probe (the suite gives the controller a process of its own)
INPROCESS_SETS = ['fri_mock.cycle_s:=0.005', 'vm_controller.rate_hz:=200.0', 'vm_controller.realtime_priority:=0',
                  'fri_mock.truth_rate_hz:=0.0',                    # ground truth read from the server here
                  'arm1/fri_bridge.external_decimation:=50', 'arm2/fri_bridge.external_decimation:=50']
SETTLE_S = 1.0          # [s] after command mode, before the targets apply
STALL_S = 0.025         # [s] 5 periods at 200 Hz: the controller clamps its dt there, so a longer silence
                        # loses trajectory time while the bridges go on with the last command (up to 50 ms)
RECOVERY_S = 0.5        # [s] left out after a stall or safety stop
PUSH_EXCURSION_MAX_M = 0.040   # [m] the task's excursion under experiment 1's push (arm 1 at 550 Nm/rad)
SETTLED_AFTER_PUSH_M = 0.002   # [m] the task error from 1 s after the push on
PUSH_RECOVERY_S = 4.2   # [s] after the push: compliance.hold_s 0.2 + ramp_s 2.0 (fri_bridge.yaml) + 2 s settle
TASK_RMS_TARGET_M = 1e-3
CLOSURE_TARGET_M = 2e-3
TOOL_DISTANCE_BAND_M = 1e-3
MIN_VALID_SAMPLES = 30  # /vm_controller/errors rows left after filtering (20 Hz here: 1.5 s)

pytestmark = pytest.mark.slow      # seconds of real motion per test (still in the default run)


@pytest.fixture
def fast_gil_handoff():
    """The FRI threads must get the GIL back within a fraction of a cycle (what the nodes' mains set)."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(5e-4)
    yield
    sys.setswitchinterval(before)


class Suite:
    """The scenario's nodes in this process and a probe, on one EventsExecutor."""

    def __init__(self, scenario: str, ros_context, spin_nodes, params_dir) -> None:
        self.scenario = load_scenario(load_spec(scenario, []).scenario_path)
        p1, p2 = free_udp_ports(2)
        self.spec = load_spec(scenario, port_sets(p1, p2) + INPROCESS_SETS)
        self.nodes = {n.label: build_node(n, ros_context, params_dir) for n in self.spec.nodes}
        self.mock, self.controller = self.nodes['fri_mock'], self.nodes['vm_controller']
        self.mock_times: list[tuple[float, float]] = []     # (receive time of an errors row, mock time)
        self.probe = Probe(ros_context, on_error=lambda t: self.mock_times.append(
            (t, self.mock.server.snapshot().t_s)), status=())
        order = [self.controller, *(n for k, n in self.nodes.items() if k not in ('vm_controller', 'fri_mock')),
                 self.mock, self.probe]     # destroyed in this order after the test
        spin_nodes(*order, executor='events')
        wait_for(lambda: self.controller.loop.started, 40.0, description='both arms in command mode, the controller running')
        self.t_cmd = wait_for(lambda: self.probe.errors and self.probe.errors[0][0], 10.0,
                              description='the first controller error row')

    def mock_time_of(self, t: np.ndarray) -> np.ndarray:
        tr, tm = np.array(self.mock_times).T
        return np.interp(t, tr, tm)

    def excluded_windows(self, t_err: np.ndarray, errors: np.ndarray) -> list[tuple[float, float]]:
        """Stalls of the command stream and safety stops, each with the recovery after it."""
        t_cmd, _ = self.probe.series('commands', 'arm1', since=self.t_cmd)
        windows = stall_windows(t_cmd, STALL_S, RECOVERY_S)
        for i in np.flatnonzero(np.diff(errors[:, STOPS]) > 0):     # rows are published while running only
            windows.append((float(t_err[i]), float(t_err[i + 1] + RECOVERY_S)))
        return windows


    def judged(self, exclude=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(receive times, error rows, keep) after the settle; keep: outside stalls and ``exclude(t)``."""
        t, e = self.probe.series('errors', since=self.t_cmd + SETTLE_S)
        if len(t) == 0:
            return t, e, np.zeros(0, dtype=bool)
        keep = outside(t, self.excluded_windows(t, e))
        return t, e, keep if exclude is None else keep & ~exclude(t)

    def run_until_judgeable(self, exclude=None, enough=None, timeout_s: float = 60.0) -> None:
        """Go on running until MIN_VALID_SAMPLES rows lie outside stalls (and ``enough(t, keep)``): a
        machine that stalls often leaves out most rows of a fixed run, so the run is as long as it takes."""
        def judgeable() -> bool:
            t, _, keep = self.judged(exclude)
            return keep.sum() >= MIN_VALID_SAMPLES and (enough is None or enough(t, keep))
        try:
            wait_for(judgeable, timeout_s, interval_s=0.5)
        except WaitTimeout:
            pass                    # check_targets says how many rows there were


def figures(name: str, suite: Suite, t: np.ndarray, e: np.ndarray, keep: np.ndarray) -> dict:
    t_js, _ = suite.probe.series('joints', 'arm1', since=suite.t_cmd)
    t_cmd, _ = suite.probe.series('commands', 'arm1', since=suite.t_cmd)
    span = max(t_js[-1] - t_js[0], 1e-9)
    stats = {mock_arm: s.as_dict() for mock_arm, s in suite.mock.server.stats.items()}
    assert keep.any(), f'{name}: every sample fell in a stall of the machine: nothing to judge'
    out = dict(task_rms_raw=rms(e[:, TASK]), task_max_raw=float(e[:, TASK].max()),
               task_rms=rms(e[keep, TASK]), task_max=float(e[keep, TASK].max()),
               closure_max_m=float(e[keep, CLOSURE_M].max()), closure_max_m_raw=float(e[:, CLOSURE_M].max()),
               closure_p98_m=float(np.percentile(e[keep, CLOSURE_M], 98)),
               closure_max_rad=float(e[keep, CLOSURE_RAD].max()),
               worst_closure_at_s=float(t[keep][np.argmax(e[keep, CLOSURE_M])] - suite.t_cmd),
               safety_stops=int(e[-1, STOPS]),
               rejected=int(e[-1, REJECTED]), samples=len(e), kept=int(keep.sum()),
               joint_states_hz=(len(t_js) - 1) / span, commands_hz=(len(t_cmd) - 1) / span,
               krc_late_answers={a: s['rx_late'] for a, s in stats.items()},
               krc_drops_to_mon={a: s['drops_to_mon'] for a, s in stats.items()})
    print(f'\n[{name}] in one process (5 ms FRI cycle, 200 Hz controller):')
    for key, value in out.items():
        print(f'  {key}: {value:.4g}' if isinstance(value, float) else f'  {key}: {value}')
    return out


def faults(suite: Suite) -> list[dict]:
    """The fault list the scenario gives the KRC mock (times in mock time [s])."""
    path = suite.spec.node('fri_mock').parameters['faults_file']
    return yaml.safe_load(pathlib.Path(path).read_text())['faults']


def check_targets(out: dict) -> None:
    """The targets on the samples outside stalls: task RMS; closure on its 98th percentile, and its
    maximum within 3x: a stall of the mock's or one bridge's thread alone leaves the command stream
    running (so it is not excluded) and gives a single excursion of a few mm about once in 8 runs."""
    assert out['kept'] >= MIN_VALID_SAMPLES, f'too few samples outside stalls to judge: {out}'
    assert out['task_rms'] <= TASK_RMS_TARGET_M, out
    assert out['closure_p98_m'] <= CLOSURE_TARGET_M, out
    assert out['closure_max_m'] <= 3.0 * CLOSURE_TARGET_M, out
    assert out['rejected'] == 0, out


def test_sim_mobile_base_tracks_within_targets(ros_context, spin_nodes, tmp_path, fast_gil_handoff):
    suite = Suite('sim_lwr_pa10_mobile', ros_context, spin_nodes, tmp_path)
    wait_for(lambda: suite.probe.errors[-1][0] > suite.t_cmd + 10.0, 40.0, description='10 s of motion')
    suite.run_until_judgeable()
    t, e, keep = suite.judged()
    out = figures('sim_lwr_pa10_mobile', suite, t, e, keep)
    _, dq2 = suite.probe.series('commands', 'arm2', since=suite.t_cmd)
    assert np.abs(dq2).max() > 1e-3                  # arm 2 really was commanded
    check_targets(out)


def test_exp1_tracks_within_targets_outside_the_push_and_turns_compliant(ros_context, spin_nodes, tmp_path,
                                                                          fast_gil_handoff):
    suite = Suite('exp1_dual_lwr_wool', ros_context, spin_nodes, tmp_path)
    push, = [f for f in faults(suite) if f['type'] == 'torque_pulse']
    push_start, push_end = push['start_s'], push['start_s'] + push['duration_s'] + PUSH_RECOVERY_S
    end = push_end + 3.0                                   # [mock s] 3 s of motion after the recovery
    wait_for(lambda: suite.mock.server.snapshot().t_s > end, 60.0, description=f'mock time {end} s')

    def in_push_window(t: np.ndarray) -> np.ndarray:
        t_mock = suite.mock_time_of(t)
        return (t_mock >= push_start) & (t_mock <= push_end)
    suite.run_until_judgeable(in_push_window, lambda t, keep: (keep & (suite.mock_time_of(t) > push_end)).sum() >= 5)
    t, e, keep = suite.judged(in_push_window)
    t_mock = suite.mock_time_of(t)
    in_push = in_push_window(t)
    out = figures('exp1_dual_lwr_wool', suite, t, e, keep)
    compliance_drops = suite.nodes['arm1/fri_bridge'].remote.status().compliance_drops
    print(f'  push {push_start:g}-{push_start + push["duration_s"]:g} s mock time: task max '
          f'{e[in_push, TASK].max():.4g} m, closure max {e[in_push, CLOSURE_M].max():.4g} m; '
          f'arm 1 compliance drops {compliance_drops}; samples after the recovery {int((t_mock > push_end).sum())}')
    assert compliance_drops >= 1, 'the push did not make arm 1 compliant'
    # the paper's promise: compliant at once, stiff again gradually, "which prevented the movements of
    # the robot": the push is resisted (the task moves by the arm's low stiffness alone, ~30 mm) and
    # from 1 s after it the task is back on its reference, without ringing
    released = push['start_s'] + push['duration_s']
    settled = keep & (t_mock >= released + 1.0)
    assert e[in_push, TASK].max() <= PUSH_EXCURSION_MAX_M, 'the push was not resisted'
    assert settled.any() and e[settled, TASK].max() <= SETTLED_AFTER_PUSH_M, \
        f'the task rings after the push: {e[settled, TASK].max() * 1e3:.2f} mm from 1 s after it'
    after = keep & (t_mock > push_end)
    assert after.sum() >= 5 and rms(e[after, TASK]) <= TASK_RMS_TARGET_M, 'no recovery after the push'
    check_targets(out)


def test_exp2_holds_the_tool_distance_within_a_millimetre(ros_context, spin_nodes, tmp_path, fast_gil_handoff):
    suite = Suite('exp2_dual_lwr_hold', ros_context, spin_nodes, tmp_path)
    sc, probe = suite.scenario, suite.probe
    grasp, = [ph for ph in sc.trajectory.phases if ph.name == 'grasp']

    def release_started() -> bool:
        """the reference closed the tools by the grasp delta, held, and opens them again"""
        _, ref = probe.series('reference', since=suite.t_cmd)
        if len(ref) == 0:
            return False
        closed = ref[0, 2] + grasp.delta[2]           # the trajectory starts where the arms are
        return ref[:, 2].min() < closed + 1e-7 and ref[-1, 2] > closed + 1e-4
    wait_for(release_started, 60.0)
    suite.run_until_judgeable()                        # the release goes on while rows are collected
    t, e, keep = suite.judged()
    windows = suite.excluded_windows(t, e)
    out = figures('exp2_dual_lwr_hold', suite, t, e, keep)

    t_ref, ref = probe.series('reference', since=suite.t_cmd)
    grasp_z = ref[0, 2] + grasp.delta[2]               # [m] the tool distance the task holds
    holding = t_ref[np.abs(ref[:, 2] - grasp_z) < 1e-7]
    t1, q1 = probe.series('joints', 'arm1', since=holding[0])
    t2, q2 = probe.series('joints', 'arm2', since=holding[0])
    in_hold = t1 <= holding[-1]            # the hold: from the first to the last reference sample at the grasp
    t1, q1 = t1[in_hold], q1[in_hold]
    q2_at = np.column_stack([np.interp(t1, t2, q2[:, j]) for j in range(q2.shape[1])])
    p1 = np.array([(sc.arm1.T_world_base @ sc.arm1.model.fk(q))[:3, 3] for q in q1])
    p2 = np.array([(sc.arm2.T_world_base @ sc.arm2.model.fk(q))[:3, 3] for q in q2_at])
    distance = np.linalg.norm(p1 - p2, axis=1)
    hold_value = float(np.median(distance))
    deviation = np.abs(distance - hold_value)
    kept = outside(t1, windows)
    # the perturbation the controller applied: arm 2's joints 1-4 only, within the hold, at its amplitude
    spec, = sc.perturbations
    t_p, applied = probe.series('perturbation', since=suite.t_cmd)
    nonzero = np.abs(applied).max(axis=1) > 0.0
    assert nonzero.any(), 'no perturbation applied'
    n1 = sc.arm1.model.nq
    assert not applied[:, :n1].any() and not applied[:, n1 + 4:].any(), 'a joint other than arm 2\'s 1-4 perturbed'
    assert holding[0] <= t_p[nonzero].min() and t_p[nonzero].max() <= holding[-1] + 0.1, 'perturbed outside the hold'
    assert np.abs(applied).max() <= spec.amplitude_rad_s.max() + 1e-12
    print(f'  hold {holding[-1] - holding[0]:.2f} s, arm-2 perturbation applied {t_p[nonzero].min() - holding[0]:.2f}-'
          f'{t_p[nonzero].max() - holding[0]:.2f} s into it (peak {np.abs(applied).max():.4f} rad/s), '
          f'{len(t1)} joint-state pairs ({int(kept.sum())} kept): '
          f'tool distance {hold_value * 1e3:.3f} mm (reference {grasp_z * 1e3:.3f} mm), deviation max '
          f'{(deviation[kept].max() if kept.any() else np.nan) * 1e3:.3f} mm (raw {deviation.max() * 1e3:.3f} mm)')
    assert holding[-1] - holding[0] > 3.0 and len(t1) > 100, 'hold phase too short to judge'
    # outside stalls; where this machine's stalls leave 100 pairs or fewer of the hold, on all of them
    # (stricter: a stall's excursions count too)
    judged = kept if kept.sum() > 100 else np.ones_like(kept)
    assert deviation[judged].max() <= TOOL_DISTANCE_BAND_M
    assert abs(hold_value - grasp_z) <= 2e-3          # the objects are held where the task puts the tools
    check_targets(out)
