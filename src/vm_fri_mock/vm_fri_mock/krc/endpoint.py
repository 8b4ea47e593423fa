"""One simulated arm behind its own UDP endpoint: its socket, receive path, state machine and measurement.

Receive path, per datagram: from remote_host:remote_port? (else rx_wrong_source, not decoded) ->
decode_cmd (FriCodecError: rx_malformed, by error class) -> rx_ok; the KRC's refl_seq_count becomes
this command's send_seq_count; the answer is classified by the quality monitor (ON_TIME, LATE,
DUPLICATE, UNKNOWN) and an on-time or late command newer (by refl_seq_count) than any taken before
becomes the one the next cycle acts on; older late ones are counted (rx_late) but not acted on.

The measurement: see arm_sim.py for the data fields and state_machine.py for the KRL values;
cmd_cart_pos is the flange pose at cmd_jnt_pos + offset, cmd_cart_pos_fri_offset is all zeros (joint
modes only), robot.temperature 30 degC, robot.power 0x7F except in OFF (0), timestamp = mock time [s].
"""

from __future__ import annotations

import socket
from typing import Callable

import numpy as np

from vm_description.robots import load_arm
from vm_fri_mock.errors import FriCodecError
from vm_fri_mock.fri import LBR_MNJ, CmdDatagram, FriState, MsrDatagram, decode_cmd, encode_msr, next_seq
from vm_fri_mock.krc.arm_sim import ArmSim
from vm_fri_mock.krc.config import ArmConfig, KrcConfig
from vm_fri_mock.krc.errors import KrcConfigError
from vm_fri_mock.krc.quality import RING as _RING
from vm_fri_mock.krc.quality import Answer, QualityMonitor
from vm_fri_mock.krc.state_machine import KrcStateMachine
from vm_fri_mock.krc.stats import ArmStats

__all__ = ['ArmEndpoint']

_POWER_ALL = 0x7F          # robot.power: one bit per drive
_TEMPERATURE_C = 30.0      # robot.temperature [degC]
_RCVBUF = 1 << 20          # [bytes] asked for; the kernel caps it at net.core.rmem_max


class ArmEndpoint:
    """Socket, simulation, state machine, quality and counters of one arm (driven by KrcServer)."""

    def __init__(self, arm: ArmConfig, krc: KrcConfig, log: Callable[[str, str], None]) -> None:
        """Binds the socket. Raises: vm_description ConfigError (robot file), KrcConfigError, OSError (bind)."""
        self.config, self.name = arm, arm.name
        self.stats = ArmStats()
        self.model = load_arm(arm.robot)
        if self.model.nq != LBR_MNJ:
            raise KrcConfigError(f'arms.{arm.name}.robot', arm.robot, f'FRI arms have {LBR_MNJ} joints, '
                                 f'this model {self.model.nq}')
        outside = np.flatnonzero((arm.q_init < self.model.q_lower) | (arm.q_init > self.model.q_upper))
        if outside.size:
            raise KrcConfigError(f'arms.{arm.name}.q_init', arm.q_init.tolist(),
                                 f'joint {int(outside[0])} outside the limits of {arm.robot}')
        self.sim = ArmSim(self.model, arm.q_init, arm.armature, arm.inertia)
        self.sm = KrcStateMachine(arm, self.model.q_lower, self.model.q_upper, self.model.dq_max,
                                  self.model.tau_max, krc.cycle_s, krc.limits, krc.quality, self.stats, log)
        self.quality = QualityMonitor(krc.quality)
        self.remote = (socket.gethostbyname(arm.remote_host), arm.remote_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
            self.sock.bind((arm.local_host, arm.local_port))
            self.sock.setblocking(False)
        except OSError:
            self.sock.close()
            raise
        self.seq = 0                           # send_seq_count of the last measurement
        self.remote_seq = 0                    # send_seq_count of the last valid command (msr refl)
        self.pending: CmdDatagram | None = None
        self._newest_refl = -1                 # refl_seq_count of the newest command taken
        self.tau_ext = np.zeros(self.model.nq)  # [Nm] external torque at the current state
        self.last_latency_s = float('nan')
        self._msr = MsrDatagram()
        self._msr.robot.control = arm.control
        self._msr.robot.temperature = np.full(LBR_MNJ, _TEMPERATURE_C)
        self._msr.intf.desired_msr_sample_time = self._msr.intf.desired_cmd_sample_time = krc.cycle_s
        self._buf = bytearray(65536)
        self._cart_key = b''

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def drain(self, now_ns: Callable[[], int], drop: Callable[[], bool]) -> int:
        """Receive every datagram waiting on the socket; returns how many. ``drop()``: the cmd-loss fault."""
        n = 0
        while True:
            try:
                size, addr = self.sock.recvfrom_into(self._buf)
            except (BlockingIOError, InterruptedError):
                return n
            except OSError:
                self.stats.rx_errors += 1
                return n
            n += 1
            self.on_datagram(bytes(memoryview(self._buf)[:size]), addr, now_ns(), drop)

    def on_datagram(self, data: bytes, addr: tuple, t_ns: int, drop: Callable[[], bool] = lambda: False) -> None:
        """Handle one received datagram (counted in exactly one of rx_ok / rx_malformed / rx_wrong_source)."""
        st = self.stats
        if addr[:2] != self.remote:
            st.rx_wrong_source += 1
            return
        try:
            cmd = decode_cmd(data)
        except FriCodecError as exc:
            st.rx_malformed += 1
            st.rx_malformed_by_error[type(exc).__name__] += 1
            return
        st.rx_ok += 1
        if drop():
            return
        self.remote_seq = cmd.head.send_seq_count
        refl = cmd.head.refl_seq_count
        kind, latency = self.quality.on_answer(refl, t_ns)
        if kind == Answer.ON_TIME:
            st.rx_on_time += 1
        elif kind == Answer.LATE:
            st.rx_late += 1
        elif kind == Answer.DUPLICATE:
            st.rx_duplicate += 1
            return
        else:
            st.rx_unknown_refl += 1
            return
        self.last_latency_s = latency
        newest_age = (self.seq - self._newest_refl) & 0xFFFF
        if self._newest_refl < 0 or newest_age > _RING or (self.seq - refl) & 0xFFFF < newest_age:
            self.pending, self._newest_refl = cmd, refl    # never act on one older than a command taken

    def take_pending(self) -> CmdDatagram | None:
        cmd, self.pending = self.pending, None
        return cmd

    def measurement(self, t_s: float, t_ns: int) -> bytes:
        """Encode the measurement of the current state (next send_seq_count) and open its quality slot."""
        self.seq = next_seq(self.seq)
        sim, sm, q, m = self.sim, self.sm, self.quality, self._msr
        m.head.send_seq_count, m.head.refl_seq_count = self.seq, self.remote_seq
        m.krl.int_data[0], m.krl.int_data[1] = int(sm.state), int(sm.last_reason)
        m.krl.bool_data = 1 if sm.latched else 0
        i = m.intf
        i.timestamp, i.state, i.quality = t_s, sm.state, q.quality
        i.stat.answer_rate, i.stat.miss_rate = q.answer_rate, q.miss_rate
        i.stat.latency, i.stat.jitter, i.stat.miss_counter = q.latency_s, q.jitter_s, q.miss_counter
        m.robot.power = 0 if sm.state == FriState.OFF else _POWER_ALL
        m.robot.error = int(sm.latched)
        d = m.data
        d.msr_jnt_pos = sim.q
        d.msr_cart_pos = sim.T_base_flange[:3].reshape(12)
        d.cmd_jnt_pos, d.cmd_jnt_pos_fri_offset = sm.krl_jnt_pos, sm.fri_offset
        target = sm.target
        key = target.tobytes()
        if key != self._cart_key:
            self._cart_key, d.cmd_cart_pos = key, sim.flange_pose(target)[:3].reshape(12)
        d.msr_jnt_trq = sim.impedance_torque(target, sm.stiffness, sm.damping, sm.tau_add)
        d.est_ext_jnt_trq = self.tau_ext
        d.est_ext_tcp_ft = sim.tcp_ft(self.tau_ext)
        d.jacobian = sim.jacobian_fri()
        d.mass_matrix, d.gravity = sim.mass_gravity()
        q.on_sent(self.seq, t_ns)
        self.stats.cycles += 1
        return encode_msr(m)

    def close(self) -> None:
        self.sock.close()
