"""The FRI link knows its one KRC and its real cycle: a second source holds the arm, a lying cycle
time is capped by the arrival rate, a silent KRC is said once, safety parameters have bounds.

Real UDP sockets on 127.0.0.1 and the fake KRC of test_fri_bridge (measurements built with the
project's codec, vm_fri_mock.fri). No timing figures are asserted: only what the remote guarantees
(no answer to a second source; no motion while it sends and for the hold after it; steps no longer
than the arrival rate allows; one log line per episode).
"""

from __future__ import annotations

import os
import socket
import subprocess
import time

import numpy as np
import pytest
from test_fri_bridge import BIN, DQ_MAX, DT, F32, N, Q_MAX, Q_MIN, FakeKrc, to_cmd, wait_for
from vm_fri_mock.bridge import BridgeConfigError, CommandGuard, FriRemote, KrlHandshake, RemoteConfig
from vm_fri_mock.bridge.remote import CYCLE_TOLERANCE

HOLD_S = 0.3                 # [s] the remotes' source_fault_hold_s here (1 s by default)
FOREVER_NS = 10**12          # a command stamped this far ahead never goes stale


@pytest.fixture
def remotes():
    """Factory: ``make(**RemoteConfig kwargs)`` -> a started FriRemote on a free port; stopped after."""
    made: list[FriRemote] = []

    def make(**config) -> FriRemote:
        config.setdefault('source_fault_hold_s', HOLD_S)
        made.append(FriRemote(RemoteConfig(port=0, **config), CommandGuard(Q_MIN, Q_MAX, DQ_MAX)).start())
        return made[-1]
    yield make
    for remote in made:
        remote.stop()


@pytest.fixture
def krcs():
    """Factory: ``make(remote_port)`` -> a FakeKrc; closed after."""
    made: list[FakeKrc] = []

    def make(port: int) -> FakeKrc:
        made.append(FakeKrc(port))
        return made[-1]
    yield make
    for krc in made:
        krc.close()


def _commanding(remote: FriRemote, krc: FakeKrc) -> np.ndarray:
    """The KRC in CMD and moving on a fresh command; the position commanded last [rad]."""
    for _ in range(3):
        krc.exchange()
    to_cmd(krc)
    remote.submit_velocity(np.full(N, 0.1), stamp_ns=time.monotonic_ns() + FOREVER_NS)
    q0 = krc.exchange().cmd.jnt_pos
    q1 = krc.exchange().cmd.jnt_pos
    assert (q1 > q0).all() and remote.status().command_mode
    return q1


def _address(krc: FakeKrc) -> str:
    return f'127.0.0.1:{krc.port}'


# ---- a second source ------------------------------------------------------------------------------

@pytest.mark.parametrize('krc_port', ['configured', 'latched'])
def test_a_second_source_holds_the_arm_while_it_sends_and_for_the_hold_after(remotes, krcs, krc_port):
    krc = krcs(0)
    remote = remotes(krc_port=krc.port if krc_port == 'configured' else 0)
    krc.remote = ('127.0.0.1', remote.port)
    q_moving = _commanding(remote, krc)
    second = krcs(remote.port)
    held = []
    for _ in range(20):                        # the second source's measurement reaches the socket first
        second.send()
        held.append(krc.exchange().cmd.jnt_pos)
    assert second.receive(0.2) is None         # never answered
    np.testing.assert_array_equal(np.ptp(held, axis=0), 0.0)   # not one step while it sends ...
    np.testing.assert_array_equal(held[0], q_moving)           # ... from the first of its measurements on
    s = remote.status()
    assert not s.command_mode and s.source_faults == 1
    assert s.foreign_measurements == s.foreign == 20
    assert _address(krc) in s.source_fault and _address(second) in s.source_fault, s.source_fault
    assert s.krc_source == _address(krc) and s.foreign_source == _address(second)
    # quiet now: the arm moves again, never before the hold after the last foreign measurement
    last_foreign = second.sent_at[-1]
    while np.array_equal(krc.exchange().cmd.jnt_pos, held[-1]):
        assert time.monotonic() - last_foreign < 30.0, 'the arm never moved again'
    assert time.monotonic() - last_foreign >= HOLD_S
    s = remote.status()
    assert s.command_mode and s.source_fault == '' and s.source_faults == 1


def test_noise_from_another_source_is_foreign_but_no_fault(remotes, krcs):
    remote = remotes()
    krc = krcs(remote.port)
    q = _commanding(remote, krc)
    noise = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i in range(20):                    # nothing that decodes as a measurement
            noise.sendto(b'\0' * (i * 50), ('127.0.0.1', remote.port))
            q_next = krc.exchange().cmd.jnt_pos
            assert (q_next > q).all()          # still moving
            q = q_next
    finally:
        noise.close()
    s = remote.status()
    assert s.foreign == 20 and s.foreign_measurements == s.source_faults == 0
    assert s.command_mode and s.source_fault == ''


def test_a_sender_latched_before_the_real_krc_is_not_served_silently(remotes, krcs):
    """A replay (a second launch, a stray mock) that spoke first is latched; the real KRC then
    speaks: that is the same fault -- the arm holds and both are named -- for as long as both send."""
    remote = remotes()
    early = krcs(remote.port)
    _commanding(remote, early)                 # latched, in CMD, moving
    real = krcs(remote.port)
    held = []
    for _ in range(20):
        real.send()
        held.append(early.exchange().cmd.jnt_pos)
    assert real.receive(0.2) is None           # the real KRC is not answered in its place either
    np.testing.assert_array_equal(np.ptp(held, axis=0), 0.0)
    s = remote.status()
    assert not s.command_mode and s.source_faults == 1 and s.foreign_measurements == 20
    assert s.krc_source == _address(early) and s.foreign_source == _address(real)
    assert _address(early) in s.source_fault and _address(real) in s.source_fault


# ---- the declared cycle against the arrival rate ----------------------------------------------------

def _steps(remote: FriRemote, krc: FakeKrc, dq: np.ndarray, n: int) -> np.ndarray:
    """|step| of the commanded position over ``n`` command cycles at velocity ``dq`` [rad]."""
    for _ in range(12):                        # monitor mode: the remote measures the cycle
        krc.exchange()
    to_cmd(krc)
    remote.submit_velocity(dq, stamp_ns=time.monotonic_ns() + FOREVER_NS)
    qs = [krc.exchange().cmd.jnt_pos for _ in range(n + 1)]
    return np.abs(np.diff(qs, axis=0))


def test_a_krc_declaring_100_ms_while_sending_every_2_ms_gets_2_ms_steps(remotes, krcs):
    remote = remotes()
    krc = krcs(remote.port)
    krc.msr.intf.desired_msr_sample_time = krc.msr.intf.desired_cmd_sample_time = 0.1   # a lie
    krc.period_s = DT
    steps = _steps(remote, krc, 10.0 * DQ_MAX, 100)   # asks for more than the limit: dq_max it is
    sent_every_s = max(DT, float(np.median(np.diff(krc.sent_at))))   # (longer on a loaded machine)
    worst = (steps / (DQ_MAX * sent_every_s)).max()
    print(f'\n[cycle check] declared 0.1 s, sent every {sent_every_s * 1e3:.2f} ms: largest step '
          f'{worst:.2f} x dq_max x interval (the declaration would make {0.1 / sent_every_s:.0f} x)')
    assert worst <= 1.5
    assert (steps > 0.0).all()                 # it moves, at the rate the measurements come
    s = remote.status()
    assert s.cycle_time_capped > 0 and s.cmd_sample_time_s == pytest.approx(0.1)
    assert s.arrival_interval_s < 0.1 / 10


def test_a_correctly_declared_cycle_is_integrated_as_declared(remotes, krcs):
    remote = remotes()
    krc = krcs(remote.port)
    dq = 0.5 * DQ_MAX
    steps = _steps(remote, krc, dq, 100)       # sent no faster than declared: every step is dq dt
    np.testing.assert_allclose(steps, np.broadcast_to(dq * float(F32(DT)), steps.shape), rtol=1e-3, atol=1e-6)
    s = remote.status()
    assert s.cycle_time_capped == 0 and s.arrival_interval_s >= DT / CYCLE_TOLERANCE


def test_no_step_before_the_cycle_is_measured(remotes, krcs):
    """The first measurement already in CMD (the remote started while the KRC commands): no interval
    yet, so no step -- the position it is given comes back; the next one moves."""
    remote = remotes()
    krc = krcs(remote.port)
    remote.submit_velocity(np.full(N, 0.5), stamp_ns=time.monotonic_ns() + FOREVER_NS)
    to_cmd(krc)
    first = krc.exchange().cmd.jnt_pos
    np.testing.assert_array_equal(first, krc.measurement().data.cmd_jnt_pos.astype(F32))
    assert (krc.exchange().cmd.jnt_pos > first).all()


# ---- bounds of the safety parameters ---------------------------------------------------------------

@pytest.mark.parametrize('make, name, value, bound', [
    (lambda v: CommandGuard(Q_MIN, Q_MAX, DQ_MAX, v), 'command_timeout_s', 1e9, '0.2'),
    (lambda v: CommandGuard(Q_MIN, Q_MAX, DQ_MAX, v), 'command_timeout_s', 0.2001, '0.2'),
    (lambda v: RemoteConfig(source_fault_hold_s=v), 'source_fault_hold_s', 0.0, '10'),
    (lambda v: RemoteConfig(jnt_stiffness=v), 'jnt_stiffness', [6000.0], '5000'),
    (lambda v: RemoteConfig(jnt_damping=v), 'jnt_damping', [1.5], '1.0'),
    (lambda v: KrlHandshake(request_timeout_s=v), 'krl.request_timeout_s', 1e9, '30'),
    (lambda v: KrlHandshake(rearm_s=v), 'krl.rearm_s', 60.0, '5'),
])
def test_a_safety_value_beyond_its_bound_is_refused_naming_value_and_bound(make, name, value, bound):
    with pytest.raises(BridgeConfigError) as info:
        make(value)
    err = info.value
    assert err.name == name and err.value == value and bound in err.reason, str(err)
    assert name in str(err) and repr(value) in str(err)


def test_a_watchdog_of_seconds_exits_the_bridge_with_2_naming_the_bound():
    result = subprocess.run([str(BIN / 'vm-fri-bridge'), '--ros-args', '-r', '__ns:=/arm1', '-p', 'port:=0',
                             '-p', 'command_timeout_s:=1e9'], capture_output=True, text=True, timeout=60,
                            env=dict(os.environ))
    out = result.stdout + result.stderr
    assert result.returncode == 2, out
    assert 'command_timeout_s' in out and '1000000000.0' in out and '0.2' in out, out


# ---- the node: one ERROR per second-source episode, one WARNING per silence --------------------------

class LogTap:
    """The node's logger, each call also kept as (level, text)."""

    def __init__(self, logger) -> None:
        self.logger, self.lines = logger, []

    def __getattr__(self, level: str):
        def log(text: str, **kwargs):
            self.lines.append((level, text))
            return getattr(self.logger, level)(text, **kwargs)
        return log

    def said(self, level: str, needle: str) -> list[str]:
        return [text for lvl, text in self.lines if lvl == level and needle in text]


def test_node_logs_a_second_source_once_per_episode_and_a_silent_krc_once_per_silence(ros):
    from rclpy.parameter import Parameter
    from vm_fri_mock.fri_bridge_node import SILENT_WARN_S, FriBridgeNode

    ctx, add = ros
    node = add(FriBridgeNode(context=ctx, namespace='/arm1', parameter_overrides=[
        Parameter('port', value=0), Parameter('status_rate_hz', value=50.0)]))
    tap = LogTap(node.get_logger())
    node.get_logger = lambda: tap
    published = []
    node.msgs.pubs['fri_status'] = type('P', (), {'publish': lambda self, m: published.append(m)})()
    krc, second = FakeKrc(node.remote.port), FakeKrc(node.remote.port)
    hold_s = node.remote.config.source_fault_hold_s
    try:
        for _ in range(5):
            krc.exchange()
        for episode in (1, 2):
            for _ in range(10):
                second.send()
                krc.exchange()
            wait_for(lambda: len(tap.said('error', 'second FRI source')) == episode, what=f'the ERROR of {episode}')
            quiet = len(tap.said('info', 'is quiet'))
            wait_for(lambda: krc.exchange() and len(tap.said('info', 'is quiet')) > quiet, 10 * hold_s + 10,
                     'the end of the episode')
        errors = tap.said('error', 'second FRI source')
        assert len(errors) == 2, errors            # once per episode, not per datagram (20 sent)
        assert all(_address(krc) in e and _address(second) in e for e in errors), errors
        faulted = [m.status[0] for m in published if m.status[0].level == m.status[0].ERROR
                   and 'two FRI sources' in m.status[0].message]
        assert faulted and all({kv.key: kv.value for kv in st.values}['command_mode'] == 'false' for st in faulted)
        # the KRC falls silent: one WARNING per silence
        for silence in (1, 2):
            krc.exchange()
            wait_for(lambda: len(tap.said('warning', f'KRC at {_address(krc)} silent for')) == silence,
                     SILENT_WARN_S + 10, f'silence {silence} said')
            age = node.remote.status().last_measurement_age_s
            wait_for(lambda: node.remote.status().last_measurement_age_s > age + 0.2, what='more silent statuses')
        assert len(tap.said('warning', 'silent for')) == 2, tap.lines
    finally:
        krc.close()
        second.close()


def test_node_refuses_safety_values_beyond_their_bounds(ros):
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter
    from vm_fri_mock.fri_bridge_node import FriBridgeNode

    ctx, _ = ros
    for name, value in (('command_timeout_s', 1e9), ('stale_after_s', 5.0), ('krl.request_timeout_s', 1e9),
                        ('compliance.ramp_s', 1e9), ('compliance.hold_s', -1.0), ('limits.velocity_scale', 1.5),
                        ('limits.dq_max', [10.0] * N), ('limits.q_max', [4.0] * N), ('jnt_damping', [2.0])):
        overrides = [Parameter('port', value=0), Parameter(name, value=value)]
        if name.startswith('compliance'):
            overrides.append(Parameter('compliance.enabled', value=True))
        with pytest.raises(ParameterException, match=name.replace('.', r'\.')):
            FriBridgeNode(context=ctx, namespace='/arm1', parameter_overrides=overrides)


def test_the_measured_cycle_ignores_jitter_and_stalls_but_not_a_false_declaration():
    """The estimator alone, on synthetic kernel stamps [ns] (no sockets): what it guarantees for the
    three cases of the remote -- an honest KRC late by up to a cycle, a stall, a faster actual cycle."""
    from vm_fri_mock.bridge.remote import _ArrivalInterval
    rng = np.random.default_rng(7)
    cycle_ns = 2_000_000
    honest = _ArrivalInterval()                # on a 2 ms grid, each arrival up to 0.95 cycle late
    estimates = [honest.update(seq & 0xFFFF, seq * cycle_ns + int(rng.uniform(0, 0.95) * cycle_ns))
                 for seq in range(65_000, 70_000)]          # (across the u16 wrap)
    assert estimates[0] is None
    assert min(estimates[1:]) * CYCLE_TOLERANCE >= 2e-3      # never capped: integrated as declared
    stalled = _ArrivalInterval()               # every 2 ms, a 20 ms stall every 50 (then back on time)
    stamps = np.cumsum([cycle_ns + (20_000_000 if i % 50 == 49 else 0) for i in range(1000)])
    estimates = [stalled.update(i, int(t)) for i, t in enumerate(stamps)]
    assert max(estimates[20:]) <= 2e-3 * 1.01               # the stall does not lengthen the steps after it
    lost = _ArrivalInterval()                  # every 4th measurement lost: measured per sequence step
    estimates = [lost.update(i, i * cycle_ns) for i in range(200) if i % 4]
    assert estimates[-1] == pytest.approx(2e-3)
    duplicate = _ArrivalInterval()
    duplicate.update(1, cycle_ns)
    assert duplicate.update(1, 2 * cycle_ns) is None        # a duplicate is no interval
    assert duplicate.update(2, cycle_ns) is None            # a stamp that did not advance restarts
    assert duplicate.update(3, 2 * cycle_ns) == pytest.approx(2e-3)
