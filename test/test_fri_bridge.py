"""The FRI bridge against a fake KRC over real UDP sockets on 127.0.0.1: the loop object alone, then the node.

No timing asserts: waits are generous and conditions polled; the machine is shared.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from vm_fri_mock.bridge import (CommandGuard, CommandRejectedError, CompliancePolicy, FriRemote, KrlHandshake,
                                RemoteConfig)
from vm_fri_mock.bridge.command_guard import robot_limits
from vm_fri_mock.errors import FriCodecError
from vm_fri_mock.fri import (JNT_IMP_FLAGS, JNT_POS_FLAGS, MSR_SIZE, CmdDatagram, FriControl, FriQuality, FriState,
                             MsrDatagram, decode_cmd, decode_msr, encode_msr, next_seq)

N, DT = 7, 0.002
Q_MIN, Q_MAX, DQ_MAX = robot_limits()
BIN = Path(sys.executable).parent
F32 = np.float32


class FakeKrc:
    """The KRC side in a few lines: builds measurements with the codec, sends, reads the answers.

    In CMD it applies the answer as a KRC would: the commanded position becomes
    cmd_jnt_pos + cmd_jnt_pos_fri_offset (offset = jnt_pos - KRL position), and the arm follows it.
    Like a KRC it sends no faster than its cycle (``period_s``; None: the declared msr sample time,
    at most 0.1 s): the remote integrates no longer a step than the arrival rate shows.
    """

    def __init__(self, remote_port: int, q0=None, bind_host: str = '127.0.0.1') -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((bind_host, 0))
        self.sock.settimeout(2.0)
        self.remote = ('127.0.0.1', remote_port)
        self.msr = self.measurement(q0)
        self.sent: list[int] = []
        self.answers: list[CmdDatagram] = []
        self.period_s: float | None = None
        self.sent_at: list[float] = []          # [s] time.monotonic() just before each send

    @staticmethod
    def measurement(q0=None) -> MsrDatagram:
        """MON, quality PERFECT, joint impedance, drives on, 2 ms; the arm at ``q0``."""
        m = MsrDatagram()
        m.intf.state, m.intf.quality, m.robot.control, m.robot.power = \
            FriState.MON, FriQuality.PERFECT, FriControl.JNT_IMP, 0x7F
        m.intf.desired_msr_sample_time = m.intf.desired_cmd_sample_time = DT
        q0 = np.linspace(-0.5, 0.5, N) if q0 is None else np.asarray(q0, float)
        m.data.cmd_jnt_pos = q0.copy()
        m.data.msr_jnt_pos = q0.copy()
        m.data.msr_jnt_trq = np.arange(N) + 0.5
        return m

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def send(self) -> int:
        m = self.msr
        period_s = min(m.intf.desired_msr_sample_time, 0.1) if self.period_s is None else self.period_s
        if self.sent_at:
            time.sleep(max(0.0, self.sent_at[-1] + period_s - time.monotonic()))
        m.head.send_seq_count = next_seq(m.head.send_seq_count)
        m.intf.timestamp += m.intf.desired_msr_sample_time
        self.sent_at.append(time.monotonic())
        self.sock.sendto(encode_msr(m), self.remote)
        self.sent.append(m.head.send_seq_count)
        return m.head.send_seq_count

    def receive(self, timeout_s: float = 2.0) -> CmdDatagram | None:
        self.sock.settimeout(timeout_s)
        try:
            buf = self.sock.recv(2048)
        except TimeoutError:
            return None
        cmd = decode_cmd(buf)
        self.answers.append(cmd)
        if self.msr.intf.state == FriState.CMD:   # the KRC takes the command
            self.msr.data.cmd_jnt_pos_fri_offset = cmd.cmd.jnt_pos - self.msr.data.cmd_jnt_pos
            self.msr.data.msr_jnt_pos = cmd.cmd.jnt_pos.copy()
        return cmd

    def exchange(self) -> CmdDatagram:
        seq = self.send()
        while True:
            cmd = self.receive(5.0)
            assert cmd is not None, f'no answer to measurement {seq}'
            if cmd.head.refl_seq_count == seq:
                return cmd

    def run(self, n: int, period_s: float = DT) -> None:
        """Send ``n`` measurements every ``period_s`` while a thread collects answers."""
        done = threading.Event()

        def collect():
            while not done.is_set() or len(self.answers) < len(self.sent):
                if self.receive(0.5) is None and done.is_set():
                    return

        t = threading.Thread(target=collect, daemon=True)
        t.start()
        next_t = time.monotonic()
        for _ in range(n):
            self.send()
            next_t += period_s
            time.sleep(max(0.0, next_t - time.monotonic()))
        done.set()
        t.join(10.0)

    def close(self) -> None:
        self.sock.close()


def wait_for(condition, timeout_s: float = 10.0, what: str = 'condition') -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.005)


@pytest.fixture
def bridge(request):
    """A started FriRemote on a free port and a FakeKrc talking to it; kwargs via indirect params."""
    opts = dict(getattr(request, 'param', {}))
    timeout_s = opts.pop('command_timeout_s', 0.05)
    compliance = opts.pop('compliance', None)
    remote = FriRemote(RemoteConfig(port=0, **opts), CommandGuard(Q_MIN, Q_MAX, DQ_MAX, timeout_s), compliance)
    remote.start()
    krc = FakeKrc(remote.port)
    yield remote, krc
    krc.close()
    remote.stop()


def to_cmd(krc: FakeKrc) -> None:
    krc.msr.intf.state = FriState.CMD


# ---- the loop object, no ROS ----

def test_every_measurement_answered_with_its_sequence_number(bridge):
    remote, krc = bridge
    krc.msr.head.send_seq_count = 65400   # crosses the u16 wrap
    krc.run(300)
    wait_for(lambda: len(krc.answers) >= 300, what='300 answers')
    assert [a.head.refl_seq_count for a in krc.answers] == krc.sent
    own = [a.head.send_seq_count for a in krc.answers]
    assert all(next_seq(a) == b for a, b in zip(own, own[1:]))
    assert 0 in krc.sent
    wait_for(lambda: remote.answers == remote.measurements == 300, what='counters')
    s = remote.status()
    assert s.answer_latency_median_us > 0 and s.answer_latency_p99_us >= s.answer_latency_median_us
    assert s.malformed == s.foreign == 0


def test_monitor_mode_mirrors_exactly_and_asks_krl_for_command_mode(bridge):
    remote, krc = bridge
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.uniform(-2.0, 2.0, N).astype(F32).astype(float)
        b = rng.uniform(-0.1, 0.1, N).astype(F32).astype(float)
        krc.msr.data.cmd_jnt_pos, krc.msr.data.cmd_jnt_pos_fri_offset = a, b
        krc.msr.data.msr_jnt_pos = a + 0.3   # the measured position must NOT be mirrored
        remote.submit_velocity(np.ones(N))   # commands are ignored in monitor mode
        cmd = krc.exchange()
        np.testing.assert_array_equal(cmd.cmd.jnt_pos, (a + b).astype(F32).astype(float))
        assert cmd.cmd.cmd_flags == JNT_IMP_FLAGS
        np.testing.assert_allclose(cmd.cmd.jnt_stiffness, 1000.0)
        np.testing.assert_allclose(cmd.cmd.jnt_damping, 0.7, rtol=1e-6)
        np.testing.assert_array_equal(cmd.cmd.add_jnt_trq, 0.0)
        assert cmd.krl.int_data[0] == 1 and not cmd.krl.int_data[1:].any()
    assert not remote.status().command_mode and remote.status().requesting_command


@pytest.mark.parametrize('bridge', [dict(auto_command=False)], indirect=True)
def test_no_request_without_auto_command_nor_below_ok_quality(bridge):
    remote, krc = bridge
    assert krc.exchange().krl.int_data[0] == 0
    remote.auto_command = True
    krc.msr.intf.quality = FriQuality.BAD
    assert krc.exchange().krl.int_data[0] == 0
    krc.msr.intf.quality = FriQuality.OK
    assert krc.exchange().krl.int_data[0] == 1
    to_cmd(krc)
    krc.msr.intf.quality = FriQuality.BAD   # once commanding, BAD is still allowed
    assert krc.exchange().krl.int_data[0] == 1
    krc.msr.intf.quality = FriQuality.UNACCEPTABLE
    assert krc.exchange().krl.int_data[0] == 0


@pytest.mark.parametrize('bridge', [dict(handshake=KrlHandshake(request_timeout_s=0.1, rearm_s=0.05))], indirect=True)
def test_unanswered_request_and_forced_drop_are_acknowledged_with_a_zero(bridge):
    remote, krc = bridge
    assert krc.exchange().krl.int_data[0] == 1
    wait_for(lambda: krc.exchange().krl.int_data[0] == 0, what='request withdrawn after the timeout')
    wait_for(lambda: krc.exchange().krl.int_data[0] == 1, what='request repeated after rearm_s')
    assert remote.request_retries >= 1
    to_cmd(krc)
    assert krc.exchange().krl.int_data[0] == 1
    krc.msr.intf.state = FriState.MON          # the KRC drops out of CMD by itself
    assert krc.exchange().krl.int_data[0] == 0  # at once: acknowledge
    assert remote.command_drops == 1
    wait_for(lambda: krc.exchange().krl.int_data[0] == 1, what='request again after rearm_s')


def test_position_control_gets_jntpos_flags_only(bridge):
    remote, krc = bridge
    krc.msr.robot.control = FriControl.POSITION
    assert krc.exchange().cmd.cmd_flags == JNT_POS_FLAGS


def test_constant_velocity_integrates_with_the_cmd_sample_time(bridge):
    remote, krc = bridge
    krc.msr.intf.desired_cmd_sample_time = 0.004   # not the msr sample time: the command step counts
    krc.period_s = 0.004                           # (sent at the command cycle: no faster than declared)
    q0 = krc.exchange().cmd.jnt_pos
    to_cmd(krc)
    dq = np.array([0.1, -0.1, 0.2, -0.2, 0.3, 0.05, -0.05])
    for _ in range(50):
        remote.submit_velocity(dq)
        q = krc.exchange().cmd.jnt_pos
    np.testing.assert_allclose(q, q0 + 50 * 0.004 * dq, atol=1e-5)
    assert remote.status().command_mode


def test_clamps_at_velocity_and_position_limits(bridge):
    remote, krc = bridge
    krc.msr.data.cmd_jnt_pos = Q_MAX - 0.01
    q0 = krc.exchange().cmd.jnt_pos
    to_cmd(krc)
    remote.submit_velocity(np.full(N, 50.0))
    q1 = krc.exchange().cmd.jnt_pos
    np.testing.assert_allclose(q1 - q0, DQ_MAX * DT, rtol=1e-3)
    for _ in range(20):
        remote.submit_velocity(np.full(N, 50.0))
        q = krc.exchange().cmd.jnt_pos
        assert (q <= Q_MAX.astype(F32) + 1e-7).all()
    np.testing.assert_allclose(q, Q_MAX, atol=1e-6)
    s = remote.status()
    assert s.velocity_clamped_cycles >= 1 and s.position_clamped_cycles >= 1


@pytest.mark.parametrize('bridge', [dict(command_timeout_s=0.05)], indirect=True)
def test_watchdog_holds_position_after_the_timeout(bridge):
    remote, krc = bridge
    krc.exchange()
    to_cmd(krc)
    remote.submit_velocity(np.full(N, 0.1), stamp_ns=time.monotonic_ns() - 10**9)   # 1 s old: stale
    q0 = krc.exchange().cmd.jnt_pos
    np.testing.assert_array_equal(krc.exchange().cmd.jnt_pos, q0)
    remote.submit_velocity(np.full(N, 0.1), stamp_ns=time.monotonic_ns() + 10**12)   # "fresh" for ever
    assert (krc.exchange().cmd.jnt_pos > q0).all()
    remote.submit_velocity(np.full(N, 0.1))      # a real one, then silence
    time.sleep(0.2)
    q_held = krc.exchange().cmd.jnt_pos
    for _ in range(5):
        np.testing.assert_array_equal(krc.exchange().cmd.jnt_pos, q_held)
    s = remote.status()
    assert s.watchdog_holding and s.watchdog_trips == 1   # moving -> holding once


@pytest.mark.parametrize('bad', [[0.1] * 6, [0.1] * 8, [0.1] * 6 + [float('nan')], [float('inf')] * 7, 'x'])
def test_bad_command_rejected_counted_and_held(bridge, bad):
    remote, krc = bridge
    krc.exchange()
    to_cmd(krc)
    remote.submit_velocity(np.full(N, 0.1), stamp_ns=time.monotonic_ns() + 10**12)
    q0 = krc.exchange().cmd.jnt_pos
    with pytest.raises(CommandRejectedError):
        remote.submit_velocity(bad)
    assert remote.rejected_commands == 1
    q1 = krc.exchange().cmd.jnt_pos
    np.testing.assert_array_equal(krc.exchange().cmd.jnt_pos, q1)
    np.testing.assert_array_equal(q1, q0)   # the earlier, valid command no longer moves the arm


def test_datagrams_from_another_address_dropped_and_counted(bridge):
    remote, krc = bridge
    stranger = FakeKrc(remote.port, bind_host='127.0.0.2')
    try:
        for _ in range(5):
            stranger.send()
        assert stranger.receive(0.3) is None
        wait_for(lambda: remote.foreign == 5, what='5 foreign datagrams counted')
        krc.exchange()
        wait_for(lambda: remote.answers == 1, what='one answer counted')
        s = remote.status()            # valid measurements from elsewhere: a second source (test_fri_link_sources)
        assert s.foreign_measurements == 5 and s.source_faults == 1 and '127.0.0.2:' in s.source_fault
    finally:
        stranger.close()


def test_another_source_port_dropped_when_krc_port_is_set():
    krc = FakeKrc(0)
    remote = FriRemote(RemoteConfig(port=0, krc_port=krc.port), CommandGuard(Q_MIN, Q_MAX, DQ_MAX)).start()
    other = FakeKrc(remote.port)
    krc.remote = ('127.0.0.1', remote.port)
    try:
        other.send()
        assert other.receive(0.3) is None
        wait_for(lambda: remote.foreign == 1, what='foreign counted')
        krc.exchange()
    finally:
        other.close()
        krc.close()
        remote.stop()


def _fuzz_datagrams(n: int, seed: int = 2012) -> list[bytes]:
    """Random, truncated, oversized and bit-flipped datagrams, each one refused by decode_msr."""
    rng = np.random.default_rng(seed)
    valid = bytearray(encode_msr(FakeKrc.measurement()))
    out = []
    while len(out) < n:
        kind = len(out) % 4
        if kind == 0:
            d = rng.bytes(int(rng.integers(0, 2000)))
        elif kind == 1:
            d = bytes(valid[:int(rng.integers(0, MSR_SIZE))])
        elif kind == 2:
            d = bytes(valid) + rng.bytes(int(rng.integers(1, 9000)))
        else:
            b = bytearray(valid)
            where = rng.integers(0, 3)
            if where == 0:     # packet size / datagram id
                i = int(rng.integers(4, 8))
                b[i] ^= 1 << int(rng.integers(0, 8))
            elif where == 1:   # a float turned NaN/inf: exponent bits all ones
                i = 8 + 4 * int(rng.integers(0, 16)) if rng.random() < 0.2 else 216 + 4 * int(rng.integers(0, 175))
                b[i + 3] |= 0x7F
                b[i + 2] |= 0x80
            else:              # state / quality / control beyond the enums
                i = int(rng.choice([144, 146, 182]))
                b[i + 1] ^= 1 << int(rng.integers(0, 8))
            d = bytes(b)
        try:
            decode_msr(d)
        except FriCodecError:
            out.append(d)
    return out


def test_fuzz_ten_thousand_bad_datagrams_then_still_answers(bridge):
    remote, krc = bridge
    datagrams = _fuzz_datagrams(10_000)
    for start in range(0, len(datagrams), 40):   # batches the socket buffer holds, then wait
        for d in datagrams[start:start + 40]:
            krc.sock.sendto(d, krc.remote)
        done = min(start + 40, len(datagrams))
        wait_for(lambda done=done: remote.malformed >= done, what=f'fuzz batch at {start}')
    assert remote.malformed == 10_000 and remote.answers == 0 and remote.foreign == 0
    assert krc.receive(0.2) is None            # nothing of it was answered
    cmd = krc.exchange()
    assert cmd.head.refl_seq_count == krc.sent[-1]
    wait_for(lambda: remote.answers == 1, what='one answer counted')


def test_no_jump_at_the_switch_mon_to_cmd(bridge):
    remote, krc = bridge
    krc.msr.data.cmd_jnt_pos = np.full(N, 0.3)
    krc.msr.data.cmd_jnt_pos_fri_offset = np.full(N, 0.01)
    for _ in range(3):
        remote.submit_velocity(np.full(N, 50.0), stamp_ns=time.monotonic_ns() + 10**12)
        q_mon = krc.exchange().cmd.jnt_pos
    to_cmd(krc)
    qs = [q_mon] + [krc.exchange().cmd.jnt_pos for _ in range(10)]
    steps = np.abs(np.diff(qs, axis=0))
    assert (steps <= DQ_MAX * DT * 1.001 + 1e-6).all()
    np.testing.assert_allclose(qs[1], q_mon + DQ_MAX * DT, atol=1e-6)   # moves at once, smoothly


@pytest.mark.parametrize('bridge', [dict(compliance=CompliancePolicy(1000.0, 50.0, 10.0, ramp_s=0.1))],
                         indirect=True)
def test_compliance_drops_the_commanded_stiffness(bridge):
    remote, krc = bridge
    np.testing.assert_allclose(krc.exchange().cmd.jnt_stiffness, 1000.0)
    krc.msr.data.est_ext_jnt_trq = np.array([0, 0, 0, 12.0, 0, 0, 0])
    np.testing.assert_allclose(krc.exchange().cmd.jnt_stiffness, 50.0)
    krc.msr.data.est_ext_jnt_trq = np.zeros(N)
    ks = [krc.exchange().cmd.jnt_stiffness[0] for _ in range(60)]
    assert 50.0 < ks[0] < ks[20] < 1000.0 and ks[-1] == 1000.0
    assert remote.status().compliance_drops == 1


def test_measurement_velocity_by_finite_difference():
    got = []
    remote = FriRemote(RemoteConfig(port=0), CommandGuard(Q_MIN, Q_MAX, DQ_MAX), on_cycle=got.append).start()
    krc = FakeKrc(remote.port, q0=np.zeros(N))
    try:
        for i in range(3):
            krc.msr.data.msr_jnt_pos = np.full(N, 0.001 * i)
            krc.exchange()
        wait_for(lambda: len(got) == 3)
        assert got[0].dq_msr is None
        np.testing.assert_allclose(got[2].dq_msr, 0.001 / DT, rtol=1e-3)
        np.testing.assert_array_equal(got[2].msr.data.msr_jnt_pos, np.float32(0.002))
        assert got[0].changed and not got[2].changed
    finally:
        krc.close()
        remote.stop()


@pytest.fixture
def short_gil_switch():
    """The bridge node's GIL switch interval, for tests that run the remote beside other Python threads."""
    from vm_fri_mock.fri_bridge_node import GIL_SWITCH_INTERVAL_S
    before = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    yield
    sys.setswitchinterval(before)


def test_interoperates_with_the_krc_mock(short_gil_switch):
    """The other side's mock (vm_fri_mock.krc): it grants command mode, the arm follows, nothing refused."""
    krc_mod = pytest.importorskip('vm_fri_mock.krc.server')
    remote = FriRemote(RemoteConfig(port=0), CommandGuard(Q_MIN, Q_MAX, DQ_MAX)).start()
    config = {'cycle_s': DT, 'arms': {'arm1': {'remote_port': remote.port, 'q_init': [0.1] * N}}}
    dq = np.array([0.2, -0.2, 0.1, 0.2, -0.1, 0.2, 0.3])
    try:
        with krc_mod.KrcServer(config) as server:
            server.start()
            wait_for(lambda: remote.status().command_mode, 20.0, 'command mode granted by the mock')
            q0 = server.snapshot().arms['arm1'].q.copy()

            def moved_as_commanded():
                remote.submit_velocity(dq)
                time.sleep(0.01)
                moved = server.snapshot().arms['arm1'].q - q0
                return (np.sign(moved) == np.sign(dq)).all() and (np.abs(moved) > 0.02).all()
            wait_for(moved_as_commanded, 20.0, 'the mock arm to follow the velocity command')
            remote.hold()
            stats = server.stats['arm1']
            # only a late answer on a loaded machine may cost command mode; never the protocol
            assert set(stats.drops_by_reason) <= {'QUALITY'} and stats.switch_refusals == 0, stats.last_event
            assert stats.krl_bad_request == stats.rx_malformed == stats.rx_wrong_source == 0
            if stats.drops_to_mon == 0:
                assert stats.mirror_mismatch_mon == 0 and remote.command_drops == 0
            assert remote.malformed == remote.foreign == 0
    finally:
        remote.stop()


# ---- the node ----



def test_node_publishes_states_and_takes_commands(ros):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from vm_fri_mock.fri_bridge_node import FriBridgeNode
    from vm_msgs_py.conversions import float64_array_to_msg
    from vm_msgs_py.topics import qos_profile

    ctx, add = ros
    bridge = add(FriBridgeNode(context=ctx, namespace='/arm1', parameter_overrides=[
        Parameter('port', value=0), Parameter('command_timeout_s', value=0.2),
        Parameter('status_rate_hz', value=20.0),
        Parameter('producers.commands', value='/probe')]))   # the probe stands in for the controller
    probe = add(Node('probe', context=ctx))
    got = {'js': [], 'ext': [], 'w': [], 'st': []}
    probe.create_subscription(JointState, '/arm1/joint_states', got['js'].append, qos_profile('latest', 100))
    probe.create_subscription(JointState, '/arm1/external_joint_torques', got['ext'].append, qos_profile('sensor'))
    probe.create_subscription(WrenchStamped, '/arm1/external_wrench', got['w'].append, qos_profile('sensor'))
    probe.create_subscription(DiagnosticArray, '/arm1/fri_status', got['st'].append, qos_profile('default'))
    pub = probe.create_publisher(Float64MultiArray, '/arm1/velocity_controller/commands', qos_profile('latest'))
    krc = FakeKrc(bridge.remote.port)
    krc.msr.data.est_ext_jnt_trq = np.arange(N) * 0.25
    krc.msr.data.est_ext_tcp_ft = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])   # Fx Fy Fz Tz Ty Tx
    try:
        wait_for(lambda: bridge.count_subscribers('/arm1/joint_states') >= 1
                 and pub.get_subscription_count() >= 1, what='discovery')
        wait_for(lambda: (krc.exchange() and len(got['js']) >= 3 and got['w'] and got['ext']), what='joint_states')
        js = got['js'][-1]
        assert list(js.name) == ['a1', 'a2', 'e1', 'a3', 'a4', 'a5', 'a6']
        np.testing.assert_allclose(js.position, np.linspace(-0.5, 0.5, N), atol=1e-6)
        np.testing.assert_allclose(js.effort, np.arange(N) + 0.5)
        assert len(js.velocity) == N and js.header.stamp.sec > 0
        np.testing.assert_allclose(got['ext'][-1].effort, np.arange(N) * 0.25)
        w = got['w'][-1].wrench
        assert (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z) == (1, 2, 3, 6, 5, 4)
        assert got['w'][-1].header.frame_id == 'arm1_tcp'
        wait_for(lambda: got['st'], what='fri_status')
        values = {kv.key: kv.value for kv in got['st'][-1].status[0].values}
        assert values['state'] == 'MON' and values['command_mode'] == 'false'

        to_cmd(krc)
        q0 = krc.exchange().cmd.jnt_pos
        pub.publish(float64_array_to_msg(np.full(N, 0.2)))
        wait_for(lambda: (krc.exchange().cmd.jnt_pos > q0 + 1e-4).all(), what='the command to move jnt_pos')
        wait_for(lambda: {kv.key: kv.value for kv in got['st'][-1].status[0].values}['command_mode'] == 'true',
                 what='command_mode true in fri_status')
        # stop publishing: within the watchdog timeout the answers hold position
        time.sleep(0.4)
        q_held = krc.exchange().cmd.jnt_pos
        for _ in range(5):
            np.testing.assert_array_equal(krc.exchange().cmd.jnt_pos, q_held)
        # a NaN command is rejected, counted, and the arm holds
        pub.publish(float64_array_to_msg(np.full(N, np.nan), check_finite=False))
        # commands are taken when the KRC's next measurement is answered
        wait_for(lambda: krc.exchange() and bridge.remote.rejected_commands == 1, what='rejected NaN command')
        np.testing.assert_array_equal(krc.exchange().cmd.jnt_pos, q_held)
        # auto_command can be switched off at run time: the request goes to 0 (KRL: friStop)
        assert krc.exchange().krl.int_data[0] == 1
        assert bridge.set_parameters([Parameter('auto_command', value=False)])[0].successful
        wait_for(lambda: krc.exchange().krl.int_data[0] == 0, what='the request withdrawn')   # via the FRI process
        assert not bridge.set_parameters([Parameter('port', value=1)])[0].successful
        time.sleep(0.3)
        n_js = len(got['js'])
        time.sleep(0.3)   # no measurements, no joint_states; never more than one per measurement
        assert len(got['js']) == n_js <= bridge.remote.status().measurements
    finally:
        krc.close()


def test_node_without_namespace_or_with_bad_values_names_the_parameter(ros):
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter
    from vm_fri_mock.fri_bridge_node import FriBridgeNode

    ctx, _ = ros
    with pytest.raises(ParameterException, match='__ns'):
        FriBridgeNode(context=ctx)
    for name, value in (('jnt_stiffness', [1.0, 2.0]), ('min_command_quality', 'GREAT'),
                        ('limits.dq_max', [0.0] * 7), ('krl.index', 16), ('compliance.low_stiffness', 5000.0),
                        ('external_decimation', 0), ('krl.rearm_s', 0.0), ('command_timeout_s', 1e9)):
        overrides = [Parameter('port', value=0), Parameter(name, value=value)]
        if name.startswith('compliance'):
            overrides.append(Parameter('compliance.enabled', value=True))
        with pytest.raises(ParameterException, match=name.replace('.', r'\.')):
            FriBridgeNode(context=ctx, namespace='/arm1', parameter_overrides=overrides)


def test_param_file_holds_exactly_the_node_defaults(ros):
    from test_base_mock import check_param_file
    from vm_fri_mock.fri_bridge_node import FriBridgeNode
    check_param_file(ros[0], FriBridgeNode, 'fri_bridge.yaml', 'fri_bridge', overrides=[('port', 0)],
                     namespace='/arm1')


def test_external_estimates_decimated_joint_states_never(ros):
    from rclpy.parameter import Parameter
    from vm_fri_mock.bridge import CycleRecord
    from vm_fri_mock.fri_bridge_node import FriBridgeNode

    ctx, _ = ros
    node = FriBridgeNode(context=ctx, namespace='/arm1', parameter_overrides=[
        Parameter('port', value=0), Parameter('external_decimation', value=5)])
    try:
        sent = []
        node.msgs.pubs = {key: type('P', (), {'publish': lambda self, m, k=key: sent.append(k)})()
                          for key in node.msgs.pubs}
        z = np.zeros(N)
        for i in range(20):
            node.msgs.publish_cycle(CycleRecord(i, 10**9 + i, z, None if i == 0 else z, z, z, np.zeros(6), False, False))
        assert sent.count('joint_states') == 20
        assert sent.count('external_joint_torques') == sent.count('external_wrench') == 4
    finally:
        node.destroy_node()


@pytest.mark.parametrize('value, needle', [('abc', 'port'), ('70000', 'port')])
def test_bad_port_exits_non_zero_naming_it(value, needle):
    result = subprocess.run([str(BIN / 'vm-fri-bridge'), '--ros-args', '-r', '__ns:=/arm1', '-p', f'port:={value}'],
                            capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert result.returncode != 0
    assert needle in result.stderr + result.stdout


# ---- one KRC only (issue 10, item 1), cycle times in float32 (2), mirrors beyond the limits (4) ----

def _monitor_datagram(rng: np.random.Generator) -> MsrDatagram:
    """A valid monitor-mode measurement with a random mirror, as another local process could send it."""
    m = FakeKrc.measurement(rng.uniform(-3.0, 3.0, N))
    m.data.cmd_jnt_pos_fri_offset = rng.uniform(-2.0, 2.0, N)
    m.head.send_seq_count = int(rng.integers(0, 65536))
    return m


def test_a_second_sender_on_the_krcs_address_is_never_answered_nor_moves_the_arm(bridge):
    remote, krc = bridge
    krc.exchange()                                        # the first valid measurement: this KRC is latched
    wait_for(lambda: remote.status().krc_source == f'127.0.0.1:{krc.port}', what='the KRC latched')
    to_cmd(krc)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker.bind(('127.0.0.1', 0))
    attacker.settimeout(0.001)
    rng = np.random.default_rng(1010)
    sent, answered, qs = 0, 0, [krc.exchange().cmd.jnt_pos]
    try:
        for i in range(300):
            remote.submit_velocity(rng.uniform(-1.0, 1.0, N) * DQ_MAX)   # commands at up to the limits
            for _ in range(int(rng.integers(1, 4))):      # monitor-mode mirrors far from the arm, any seq
                attacker.sendto(encode_msr(_monitor_datagram(rng)), ('127.0.0.1', remote.port))
                sent += 1
            qs.append(krc.exchange().cmd.jnt_pos)
            try:
                attacker.recv(2048)
                answered += 1
            except TimeoutError:
                pass
        wait_for(lambda: remote.foreign == sent, what=f'{sent} foreign datagrams counted')
        s = remote.status()
    finally:
        attacker.close()
    steps = np.abs(np.diff(qs, axis=0))
    print(f'\n[one KRC] {sent} monitor-mode datagrams from another port: {answered} answered, '
          f'{remote.foreign} counted foreign; largest command step {(steps / (DQ_MAX * DT)).max():.3f} x dq_max*dt')
    assert answered == 0 and remote.foreign == sent
    assert (steps <= DQ_MAX * DT * 1.001 + 1e-9).all(), 'a command stepped faster than the joint can move'
    assert remote.status().krc_source == f'127.0.0.1:{krc.port}'
    # and it is a fault, not noise: the arm held from the first of them on, both sources named
    np.testing.assert_array_equal(steps, 0.0)
    assert s.foreign_measurements == sent and s.source_faults == 1 and not s.command_mode
    assert f'127.0.0.1:{krc.port}' in s.source_fault and s.foreign_source in s.source_fault


def test_the_first_valid_sender_is_the_krc_for_the_remotes_life(bridge):
    remote, krc = bridge
    early = FakeKrc(remote.port)
    try:
        early.sock.sendto(b'not a datagram', early.remote)   # malformed: latches nothing
        wait_for(lambda: remote.malformed == 1, what='the malformed datagram counted')
        early.exchange()                                  # the first valid measurement latches its sender
        krc.send()
        assert krc.receive(0.3) is None
        wait_for(lambda: remote.foreign == 1, what='the later sender counted foreign')
        s = remote.status()
        assert s.krc_source == f'127.0.0.1:{early.port}'
        # ... and the later one is not ignored silently: a second source, both named
        assert s.source_faults == 1 and f'127.0.0.1:{krc.port}' in s.source_fault
    finally:
        early.close()


@pytest.mark.parametrize('cycle_s', [0.001, 0.002, 0.01, 0.1])
def test_every_fri_cycle_time_up_to_100_ms_in_float32_integrates(bridge, cycle_s):
    remote, krc = bridge
    krc.msr.intf.desired_msr_sample_time = krc.msr.intf.desired_cmd_sample_time = cycle_s
    krc.exchange()
    to_cmd(krc)
    dq = np.full(N, 0.01)
    remote.submit_velocity(dq, stamp_ns=time.monotonic_ns() + 10**12)
    q0 = krc.exchange().cmd.jnt_pos
    q1 = krc.exchange().cmd.jnt_pos
    np.testing.assert_allclose(q1 - q0, dq * float(F32(cycle_s)), rtol=1e-6, atol=1e-7)
    assert remote.bad_cycle_time == 0


def test_a_cycle_time_beyond_100_ms_holds(bridge):
    remote, krc = bridge
    krc.msr.intf.desired_msr_sample_time = krc.msr.intf.desired_cmd_sample_time = float(np.nextafter(F32(0.1), F32(1)))
    krc.exchange()
    to_cmd(krc)
    remote.submit_velocity(np.full(N, 0.01), stamp_ns=time.monotonic_ns() + 10**12)
    q0, q1 = krc.exchange().cmd.jnt_pos, krc.exchange().cmd.jnt_pos
    np.testing.assert_array_equal(q0, q1)
    assert remote.bad_cycle_time >= 2


def test_a_mirror_beyond_the_limits_is_commanded_within_them_from_the_first_command_cycle(bridge):
    remote, krc = bridge
    rng = np.random.default_rng(44)
    for trial in range(20):
        far = rng.choice([-1.0, 1.0], N) * rng.choice([3.5, 10.0, 100.0, 1e3, 1e30], N)   # > the limits + 0.1 rad
        inside = rng.random(N) < 0.3                      # some joints at a plausible place
        far[inside] = rng.uniform(Q_MIN, Q_MAX)[inside]
        krc.msr.intf.state = FriState.MON
        krc.msr.data.cmd_jnt_pos, krc.msr.data.cmd_jnt_pos_fri_offset = far.astype(F32).astype(float), np.zeros(N)
        mirrored = krc.exchange().cmd.jnt_pos
        np.testing.assert_array_equal(mirrored, krc.msr.data.cmd_jnt_pos.astype(F32))   # monitor mode: the mirror
        to_cmd(krc)
        remote.submit_velocity(rng.uniform(-1.0, 1.0, N) * DQ_MAX)
        for _ in range(3):
            q = krc.exchange().cmd.jnt_pos
            assert (q >= Q_MIN.astype(F32) - 1e-6).all() and (q <= Q_MAX.astype(F32) + 1e-6).all(), (trial, q)
