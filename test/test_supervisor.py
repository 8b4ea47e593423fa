"""SafetySupervisor: both arms fresh and in command mode, or nothing moves; fade-in after a stop."""

from __future__ import annotations

import numpy as np
import pytest
from vm_description.ramps import quintic

from vm_control.method.supervisor import SafetySupervisor

PERIOD = 0.002


def make(**kw) -> SafetySupervisor:
    sup = SafetySupervisor(PERIOD, **kw)
    sup.add_source('arm1', needs_command_mode=True)
    sup.add_source('arm2', needs_command_mode=True)
    return sup


def feed(sup, now, names=('arm1', 'arm2'), cmd=True):
    for n in names:
        sup.arrived(n, now)
        sup.command_mode(n, cmd)


def test_nothing_runs_before_both_arms_report_in_command_mode():
    sup = make()
    assert 'no state yet' in sup.tick(0.0).reason
    feed(sup, 0.0, ('arm1',))
    assert 'arm2: no state yet' in sup.tick(0.001).reason
    feed(sup, 0.002, cmd=False)
    assert 'not in command mode' in sup.tick(0.002).reason
    feed(sup, 0.004)
    d = sup.tick(0.004)
    assert d.run and d.changed and d.scale == 0.0


def test_the_first_run_waits_for_discovery_to_settle_and_a_resume_does_not():
    sup = make(not_before_s=4.0)
    feed(sup, 3.998)
    d = sup.tick(3.998)
    assert not d.run and 'DDS discovery settling' in d.reason
    feed(sup, 4.0)
    assert sup.tick(4.0).run
    sup.rejected('arm1', 'NaN')
    assert not sup.tick(4.002).run
    feed(sup, 4.004)
    assert sup.tick(4.004).run     # not_before_s is behind us: only the sources decide


def test_unknown_command_mode_is_not_command_mode():
    sup = make()
    sup.arrived('arm1', 0.0)
    sup.arrived('arm2', 0.0)
    assert 'command mode unknown' in sup.tick(0.0).reason
    sup2 = make(require_command_mode=False)
    sup2.arrived('arm1', 0.0)
    sup2.arrived('arm2', 0.0)
    assert sup2.tick(0.0).run


def test_a_short_gap_is_bridged_and_a_long_one_is_a_loss_by_ticks_and_time():
    sup = make(resume_ramp_s=0.0, loss_after_s=0.05)
    feed(sup, 0.0)
    assert sup.tick(0.0).run
    # arm2 silent: ticks 1, 2 on time; from 3 periods on its state is late and the gap bridged
    t = 0.0
    for k in range(1, 3):
        t = k * PERIOD
        sup.arrived('arm1', t)
        d = sup.tick(t)
        assert d.run and d.bridged == ()
    for k in range(4, 26):
        t = k * PERIOD
        sup.arrived('arm1', t)
        d = sup.tick(t)
        assert d.run and d.bridged == ('arm2',), k
    assert sup.bridged_ticks == 22 and sup.stops == 0
    t = 0.0525                        # 25 ticks and more than 50 ms: lost, both arms stop
    sup.arrived('arm1', t)
    d = sup.tick(t)
    assert not d.run and d.changed and 'arm2: state lost' in d.reason and sup.stops == 1
    feed(sup, 0.054)                  # back: no longer late
    d = sup.tick(0.054)
    assert d.run and d.bridged == ()


def test_loss_needs_the_ticks_too():
    """50 ms of wall time but only a few ticks (a stalled controller): not a loss."""
    sup = make(resume_ramp_s=0.0, loss_after_s=0.05)
    feed(sup, 0.0)
    assert sup.tick(0.0).run
    sup.arrived('arm1', 0.08)
    d = sup.tick(0.08)
    assert d.run and d.bridged == ('arm2',)


def test_a_burst_of_catch_up_ticks_is_not_a_loss():
    """Ticks that come back to back after a stalled executor: the time test keeps the arm fresh."""
    sup = make(resume_ramp_s=0.0)
    feed(sup, 1.0)
    for _ in range(10):
        assert sup.tick(1.0 + 1e-5).run


def test_a_stalled_executor_is_not_a_loss_when_states_were_queued():
    sup = make(resume_ramp_s=0.0)
    feed(sup, 0.0)
    sup.tick(0.0)
    feed(sup, 0.5)          # the states queued during the stall arrive first
    assert sup.tick(0.5).run


def test_rejected_message_stops_at_once_until_a_good_one():
    sup = make(resume_ramp_s=0.0)
    feed(sup, 0.0)
    assert sup.tick(0.0).run
    sup.rejected('arm1', 'NaN in q')
    d = sup.tick(0.0005)
    assert not d.run and 'arm1: NaN in q' in d.reason
    feed(sup, 0.001)
    assert sup.tick(0.001).run


def test_a_fault_holds_whatever_arrives_until_it_is_cleared_then_fades_in():
    sup = make(resume_ramp_s=0.01)
    feed(sup, 0.0)
    assert sup.tick(0.0).run
    assert sup.fault('arm1 commands', '2 producers on /arm1/velocity_controller/commands')
    assert not sup.fault('arm1 commands', '2 producers on /arm1/velocity_controller/commands')   # no change
    for k in range(1, 50):                          # good states keep coming: still held
        feed(sup, k * PERIOD)
        d = sup.tick(k * PERIOD)
        assert not d.run and d.reason == 'arm1 commands: 2 producers on /arm1/velocity_controller/commands'
    assert sup.stops == 1
    assert sup.fault('arm1 commands', '')
    feed(sup, 0.1)
    d = sup.tick(0.1)
    assert d.run and d.changed and d.scale == 0.0   # fades in again


def test_fade_in_advances_at_most_one_period_per_tick_through_a_stall():
    sup = make(resume_ramp_s=0.5)
    feed(sup, 0.0)
    assert sup.tick(0.0).scale == 0.0
    feed(sup, 0.1)                    # the controller's next tick comes 100 ms late
    late = sup.tick(0.1).scale
    assert late == pytest.approx(quintic(PERIOD / 0.5)[0], rel=1e-12)
    feed(sup, 0.1 + 0.5 * PERIOD)     # an early tick advances by what really passed
    assert sup.tick(0.1 + 0.5 * PERIOD).scale == pytest.approx(quintic(1.5 * PERIOD / 0.5)[0], rel=1e-12)


def test_rejected_message_holds_one_tick_even_if_a_good_one_follows_before_it():
    sup = make(resume_ramp_s=0.0)
    feed(sup, 0.0)
    assert sup.tick(0.0).run
    sup.rejected('arm1', 'NaN in q')
    feed(sup, 0.0003)                 # the bridge's next good state, before the controller's tick
    d = sup.tick(0.0005)
    assert not d.run and 'arm1: NaN in q' in d.reason
    assert sup.tick(0.0006).run       # the good state already came: back at the next tick
    sup.rejected('arm1', 'NaN in q')
    assert not sup.tick(0.0007).run
    assert not sup.tick(0.0008).run   # no good state since: still held
    feed(sup, 0.0009)
    assert sup.tick(0.001).run


def test_fade_in_is_a_continuous_quintic_from_zero_to_one():
    sup = make(resume_ramp_s=0.5, closure_ramp_s=0.05)
    decisions = []
    for k in range(400):
        t = k * PERIOD
        feed(sup, t)
        decisions.append(sup.tick(t))
    scales = np.array([d.scale for d in decisions])
    assert scales[0] == 0.0 and scales[-1] == 1.0
    assert np.all(np.diff(scales) >= 0.0) and np.abs(np.diff(scales)).max() < 0.01
    assert scales[125] == pytest.approx(0.5, abs=1e-9)
    closure = np.array([d.closure_scale for d in decisions])     # the closure's: 10x faster
    assert closure[0] == 0.0 and closure[12] < 0.5 < closure[13] and np.all(closure[25:] == 1.0)
    assert np.all(np.diff(closure) >= 0.0) and np.all(closure >= scales)


def test_odometry_source_has_its_own_timeout():
    sup = make(resume_ramp_s=0.0)
    sup.add_source('base', needs_command_mode=False, stale_after_s=0.1)
    feed(sup, 0.0)
    sup.arrived('base', 0.0)
    t = 0.0
    for k in range(1, 40):           # 78 ms without odometry at 500 Hz: still fresh
        t = k * PERIOD
        feed(sup, t)
        assert sup.tick(t).run
    for k in range(40, 51):          # 50 ticks and 0.1 s without odometry: stale
        t = k * PERIOD
        feed(sup, t)
        sup.tick(t)
    t = 0.11
    feed(sup, t)
    assert 'base: state lost' in sup.tick(t).reason
