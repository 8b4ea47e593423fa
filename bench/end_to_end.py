"""End-to-end latency of the node suite: FRI measurement in -> the command that reacts to it out (issue 5).

The bench process plays the KRC of both arms itself, so one clock stamps both ends. It starts two
``vm-fri-bridge`` processes (``/arm1``, ``/arm2``, the parameters of the exp1 scenario's launch
section, a free port each, ``krc_host`` 127.0.0.1, ``krc_port`` = the bench's socket) and one
``vm-controller`` (scenario ``exp1_dual_lwr_wool.yaml``, ``rate_hz`` = the rate), then, per rate:

* KRC: every cycle (2 ms for 500 Hz, 1 ms for 1 kHz) one measurement datagram to each bridge
  (quality PERFECT, control JNT_IMP, drives on, desired msr/cmd sample time = the cycle). Both
  arms start in MON at the scenario's initial configuration (``initial_configuration()``: q1 as
  given, q2 closed by IK) and switch to CMD as soon as their bridge asks (cmd.krl.int_data[0] == 1);
  back to MON if a bridge withdraws the request (counted). In CMD the arm tracks ideally:
  ``msr_jnt_pos = cmd_jnt_pos = the last cmd.jnt_pos received`` (+ the probe offsets below).
* Phases: wait until both arms are in CMD and the controller moves them; ``--settle-seconds``
  (fade-in and trajectory ramp); ``--calib-seconds`` without probes (noise calibration); then the
  measurement window of ``--seconds`` with probes. CPU use is taken over the measurement window.
* Probe: at random times (seeded; every 0.3-0.7 s, shrunk a little when the window would give
  fewer than 32 probes) the measured position of one random joint of arm 1 steps by
  ``--step-mrad`` (5; sign alternating, so the offsets stay bounded) and stays offset for the
  rest of the run. The controller sees a closure error (~2.5 mm) and corrects it (closure gains
  20/s): the commanded positions of both arms change their rate in one cycle. 5 mrad, not 2:
  measured here, a 2 mrad step gives reactions of 1..6e-5 rad per cycle at 500 Hz (half at
  1 kHz), and the controller's own variation without probes (trajectory acceleration sampled by
  asynchronous ticks, catch-up after stalls) reaches 2..5e-5 rad on this machine; 5 mrad
  separates them by a factor >= 2 at both rates.

Detection rule. For each bridge, over its command datagrams in arrival order: the per-cycle
increment ``d_i = (jnt_pos_i - jnt_pos_(i-1)) / gap_i`` (gap = difference of the bridge's
send_seq_count, 1 unless a datagram was lost; the bridge integrates one cycle per answer) and
its change ``dd_i = d_i - d_(i-1)`` (7 joints). Answers where either increment is a hold (all 7
exactly 0: controller stopped or watchdog) or that straddle MON/CMD are left out. Calibration,
in the probe-free window: per bridge and joint the noise scale sigma_j = p99 of |dd_j| (at least
1.2e-7 rad, one float32 ulp at 1..2 rad; the smallest sigma_j found is that float32 rounding of
jnt_pos, the largest the controller's own variation); the score ``z_i = max_j |dd_ij| / sigma_j``;
threshold Z = ``--threshold-factor`` (3) x p99.9 of z over both bridges' calibration answers. A
probe is detected at the first datagram from either bridge, received after the stepped
measurement was sent and before min(sent + 250 ms, next probe), with z > Z; arm 1's direct
answers up to the stepped measurement are excluded (the bridge answers before it publishes the
state, so they cannot carry the reaction). Latency = arrival (kernel SO_TIMESTAMPNS) of that
datagram - time.time_ns() just before the stepped measurement's sendto (same clock). A probe is
*disturbed* when a hold answer (either bridge) lies between 250 ms before it and its detection
(or the end of its window): the controller was stopped by its supervisor or still fading in, so
the reaction is missing or scaled down; latency figures are given for the clean probes and, for
comparison, for every detected one. Printed with them: the reaction size at detection / Z, the
calibration max of z, and false alarms = datagrams beyond Z in the probe-free parts of the
measurement window.

Baseline (same run): the bridge alone, measurement -> its own answer (matched by
refl_seq_count): the fixed answer path; the fraction answered within the cycle; unanswered.
CPU: utime+stime of /proc/<pid>/stat over the measurement window, % of one core, for both bridges,
the controller and the bench itself. Also: controller safety stops (its log), hold answers, the
bench's own send period (stalls of the machine show there first).

Usage: .venv/bin/python bench/end_to_end.py [--seconds 40] [--rates 500 1000] [--seed 5]
About (seconds + 13) s per rate. Loopback only: every child gets
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private random ROS_DOMAIN_ID (1..100) per rate;
all FRI traffic is UDP on 127.0.0.1. The KRC loop runs SCHED_FIFO (``--realtime-priority``, 60 as
the scenario's KRC mock; ignored without the right), as a KRC cycle would; that does not shield it
from stalls of the whole machine (virtual CPUs descheduled), which the send period shows.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import gc
import json
import os
import pathlib
import random
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from vm_control.tools.launch_spec import apply_sets, node_command, read_launch
from vm_control.method.scenario import load_scenario
from vm_fri_mock.fri import (CMD_DATAGRAM_ID, CMD_SIZE, LBR_MNJ, FriControl, FriQuality, FriState, MsrDatagram,
                             decode_cmd, decode_msr, encode_msr)
from vm_msgs_py.realtime import make_thread_realtime

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'config' / 'scenarios' / 'exp1_dual_lwr_wool.yaml'
ARMS = ('arm1', 'arm2')

# byte offsets of shared/fri/FRI_LAYOUT.md (checked against the codec at start, see _check_layout)
MSR_HEAD, MSR_KRL_INT0, MSR_TIMESTAMP, MSR_STATE, MSR_JNT_POS, MSR_CMD_JNT_POS = 0, 72, 140, 144, 216, 292
CMD_HEAD, CMD_KRL_INT0, CMD_JNT_POS = 0, 72, 144
_U16X2, _U16X4, _U16 = struct.Struct('<2H'), struct.Struct('<4H'), struct.Struct('<H')
_I32, _F32, _F7 = struct.Struct('<i'), struct.Struct('<f'), struct.Struct('<7f')
_TIMESPEC = struct.Struct('@qq')
_SO_TIMESTAMPNS = getattr(socket, 'SO_TIMESTAMPNS', 35)
_ANC = socket.CMSG_SPACE(_TIMESPEC.size)
_POWER_ALL = 0x7F                  # a bit per drive, 7 drives on
_PR_SET_PDEATHSIG, _PR_SET_TIMERSLACK = 1, 29
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith('linux') else None
DETECT_WINDOW_S = 0.25             # [s] longest latency a probe may have
DISTURB_BEFORE_S = 0.25            # [s] a hold this long before a probe: the controller is still fading in
FLOAT32_FLOOR_RAD = 1.2e-7         # [rad] ~ one float32 ulp at 1..2 rad: the smallest noise scale
MIN_PROBES = 32
WAIT_TIMEOUT_S = 120.0             # [s] start-up: nodes up, both arms in CMD, controller moving
PORT_LINE = re.compile(r'FRI remote of (\w+) on [\d.]+:(\d+)')


# ---------------------------------------------------------------- processes

def _child_setup() -> None:
    if _LIBC is not None:           # no node outlives the bench
        _LIBC.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)


@dataclass
class Child:
    label: str
    cmd: list
    log_path: pathlib.Path
    popen: subprocess.Popen | None = None

    def start(self, env: dict) -> None:
        log = open(self.log_path, 'wb')
        self.popen = subprocess.Popen(self.cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                      env=env, start_new_session=True, preexec_fn=_child_setup)
        log.close()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def stop(self) -> None:
        """SIGINT (the nodes stop their spin loop), then SIGTERM, then SIGKILL -- this pid only."""
        if self.popen is None:
            return
        for sig, wait_s in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                return
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                return
            try:
                self.popen.wait(wait_s)
            except subprocess.TimeoutExpired:
                continue


def cpu_ticks(pid: int | str) -> int:
    """utime + stime of a process [clock ticks] (all its threads)."""
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return int(fields[11]) + int(fields[12])


def child_env(domain_id: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1',
               RCUTILS_LOGGING_BUFFERED_STREAM='0')
    return env


# ---------------------------------------------------------------- the fake KRC of one arm

class FakeArm:
    """One FRI link as the KRC sees it: socket, state, ideal position tracking, per-cycle records."""

    def __init__(self, name: str, q_init: np.ndarray, cycle_s: float, capacity: int) -> None:
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.addr: tuple | None = None
        self.state = FriState.MON
        self.q = [float(v) for v in np.asarray(q_init, np.float32)]   # the position the KRC holds / was told
        self.offset = [0.0] * LBR_MNJ                                # probe steps, added to msr_jnt_pos only
        self.refl = 0
        self.drops = 0
        self.bad = 0
        self.checked = False
        self.template = self._template(cycle_s)
        # per cycle (index = the bench's cycle counter)
        self.send_ns = np.zeros(capacity, np.int64)
        self.lat_ns = np.full(capacity, -1, np.int64)
        # per answer, in arrival order
        self.n_ans = 0
        self.ans_recv = np.zeros(capacity, np.int64)
        self.ans_sseq = np.zeros(capacity, np.int64)
        self.ans_cycle = np.zeros(capacity, np.int64)
        self.ans_q = np.zeros((capacity, LBR_MNJ))
        self.ans_cmd = np.zeros(capacity, np.bool_)     # the arm was in CMD when this answer came
        self.capacity = capacity

    def _template(self, cycle_s: float) -> bytearray:
        m = MsrDatagram()
        m.intf.state, m.intf.quality = FriState.MON, FriQuality.PERFECT
        m.intf.desired_msr_sample_time = m.intf.desired_cmd_sample_time = cycle_s
        m.intf.stat.answer_rate = 1.0
        m.robot.power, m.robot.control = _POWER_ALL, FriControl.JNT_IMP
        m.data.msr_jnt_pos = np.array(self.q)
        m.data.cmd_jnt_pos = np.array(self.q)
        return bytearray(encode_msr(m))

    def send(self, cycle: int, cycle_s: float) -> int:
        t, q, o = self.template, self.q, self.offset
        _U16X2.pack_into(t, MSR_HEAD, (cycle + 1) & 0xFFFF, self.refl)
        _I32.pack_into(t, MSR_KRL_INT0, int(self.state))          # $FRI_TO_INT[1] = $FRI_STATE
        _F32.pack_into(t, MSR_TIMESTAMP, cycle * cycle_s)
        _U16.pack_into(t, MSR_STATE, int(self.state))
        _F7.pack_into(t, MSR_JNT_POS, q[0] + o[0], q[1] + o[1], q[2] + o[2], q[3] + o[3], q[4] + o[4],
                      q[5] + o[5], q[6] + o[6])
        _F7.pack_into(t, MSR_CMD_JNT_POS, *q)
        now = time.time_ns()
        try:
            self.sock.sendto(t, self.addr)
        except OSError:
            self.bad += 1
        self.send_ns[cycle] = now
        return now

    def drain(self, cycle_now: int) -> None:
        sock = self.sock
        while True:
            try:
                buf, anc, _, _ = sock.recvmsg(CMD_SIZE + 1, _ANC)
            except (BlockingIOError, InterruptedError):
                return
            if anc:
                sec, nsec = _TIMESPEC.unpack(anc[0][2][:_TIMESPEC.size])
                recv_ns = sec * 1_000_000_000 + nsec
            else:
                recv_ns = time.time_ns()
            if len(buf) != CMD_SIZE:
                self.bad += 1
                continue
            sseq, refl, size, ident = _U16X4.unpack_from(buf, CMD_HEAD)
            if ident != CMD_DATAGRAM_ID or size != CMD_SIZE:
                self.bad += 1
                continue
            int0 = _I32.unpack_from(buf, CMD_KRL_INT0)[0]
            q = _F7.unpack_from(buf, CMD_JNT_POS)
            if not self.checked:            # the fast path reads what the codec reads
                full = decode_cmd(bytes(buf))
                assert np.array_equal(full.cmd.jnt_pos, np.array(q)) and full.krl.int_data[0] == int0 \
                    and full.head.refl_seq_count == refl, 'command datagram offsets disagree with the codec'
                self.checked = True
            c = cycle_now - (((cycle_now + 1) & 0xFFFF) - refl) % 0x10000
            if 0 <= c <= cycle_now and self.lat_ns[c] < 0:
                self.lat_ns[c] = recv_ns - self.send_ns[c]
            self.refl = sseq
            in_cmd = self.state == FriState.CMD
            if in_cmd:
                self.q = list(q)            # ideal tracking: the arm is where it was told to be
            i = self.n_ans
            if i < self.capacity:
                self.ans_recv[i], self.ans_sseq[i], self.ans_cycle[i], self.ans_cmd[i] = recv_ns, sseq, c, in_cmd
                self.ans_q[i] = q
                self.n_ans = i + 1
            # KRL: friStart when asked, friStop when the request is withdrawn
            if self.state == FriState.MON and int0 == 1:
                self.state = FriState.CMD
            elif self.state == FriState.CMD and int0 != 1:
                self.state = FriState.MON
                self.drops += 1


def _check_layout(arm: FakeArm) -> None:
    """The patched template decodes (codec) to what the bench meant to send."""
    arm.q = [0.1 * k for k in range(LBR_MNJ)]
    arm.offset = [0.001] * LBR_MNJ
    arm.state = FriState.CMD
    t = arm.template
    _U16X2.pack_into(t, MSR_HEAD, 7, 9)
    _I32.pack_into(t, MSR_KRL_INT0, 2)
    _U16.pack_into(t, MSR_STATE, 2)
    _F7.pack_into(t, MSR_JNT_POS, *[a + b for a, b in zip(arm.q, arm.offset)])
    _F7.pack_into(t, MSR_CMD_JNT_POS, *arm.q)
    m = decode_msr(bytes(t))
    assert m.head.send_seq_count == 7 and m.head.refl_seq_count == 9 and m.intf.state == FriState.CMD
    assert m.krl.int_data[0] == 2 and m.intf.quality == FriQuality.PERFECT and m.robot.control == FriControl.JNT_IMP
    assert np.allclose(m.data.msr_jnt_pos, np.array(arm.q) + 0.001, atol=1e-6)
    assert np.allclose(m.data.cmd_jnt_pos, arm.q, atol=1e-6) and not m.data.cmd_jnt_pos_fri_offset.any()


# ---------------------------------------------------------------- one rate

@dataclass
class RunResult:
    rate_hz: float
    cycle_s: float
    arms: dict
    children: dict
    cpu_pct: dict = field(default_factory=dict)
    marks: dict = field(default_factory=dict)          # phase -> first cycle index of it
    probes: list = field(default_factory=list)          # (cycle, joint, sign)
    cycles: int = 0
    late_cycles: int = 0
    error: str = ''


def run_rate(rate_hz: float, args, sc, spec, q_init: dict, workdir: pathlib.Path, rng: random.Random) -> RunResult:
    cycle_s = 1.0 / rate_hz
    cycle_ns = round(cycle_s * 1e9)
    total_s = WAIT_TIMEOUT_S + args.settle_seconds + args.calib_seconds + args.seconds + 5.0
    capacity = int(total_s * rate_hz) + 1000
    arms = {name: FakeArm(name, q_init[name], cycle_s, capacity) for name in ARMS}
    sets = [f'vm_controller.rate_hz:={float(rate_hz)!r}']   # a double: '500' would be refused (INTEGER)
    for name, arm in arms.items():
        sets += [f'{name}/fri_bridge.port:=0', f'{name}/fri_bridge.krc_host:=127.0.0.1',
                 f'{name}/fri_bridge.krc_port:={arm.port}']
    launch = apply_sets(spec, sets)
    rdir = workdir / f'{rate_hz:g}Hz'
    rdir.mkdir()
    children = {}
    for key, label in (('arm1', 'arm1/fri_bridge'), ('arm2', 'arm2/fri_bridge'), ('controller', 'vm_controller')):
        node = launch.node(label)
        children[key] = Child(label, node_command(node, rdir), rdir / f'{key}.log')
    res = RunResult(rate_hz, cycle_s, arms, children)
    domain = args.domain_id or random.SystemRandom().randint(1, 100)
    env = child_env(domain)
    print(f'\n=== {rate_hz:g} Hz: FRI cycle {cycle_s * 1e3:g} ms, vm_controller rate_hz {rate_hz:g}, '
          f'ROS_DOMAIN_ID {domain}, logs {rdir}', flush=True)
    try:
        for child in children.values():
            child.start(env)
        _wait_ports(res)
        _krc_loop(res, args, rng, cycle_ns)
    except Exception as exc:   # noqa: BLE001 -- report, stop the nodes, go on with the next rate
        res.error = f'{type(exc).__name__}: {exc}'
    finally:
        for key in ('controller', 'arm2', 'arm1'):
            children[key].stop()
        for arm in arms.values():
            arm.sock.close()
    return res


def _wait_ports(res: RunResult) -> None:
    deadline = time.monotonic() + 60.0
    while any(arm.addr is None for arm in res.arms.values()):
        for key, arm in res.arms.items():
            child = res.children[key]
            if not child.alive():
                raise RuntimeError(f'{child.label} exited with {child.popen.returncode}:\n{child.log()[-2000:]}')
            m = PORT_LINE.search(child.log())
            if m and arm.addr is None:
                arm.addr = ('127.0.0.1', int(m.group(2)))
        if time.monotonic() > deadline:
            raise RuntimeError('the bridges did not report their FRI ports within 60 s')
        time.sleep(0.05)


def _krc_loop(res: RunResult, args, rng: random.Random, cycle_ns: int) -> None:
    """The KRC cycle for both arms until the measurement window ends (one thread, select on both sockets)."""
    arms = list(res.arms.values())
    a1, a2 = arms
    socks = {arm.sock.fileno(): arm for arm in arms}
    fds = list(socks)
    cycle_s = res.cycle_s
    rt = make_thread_realtime(args.realtime_priority) if args.realtime_priority > 0 else 'off'
    if rt:
        print(f'  KRC loop keeps normal scheduling ({rt})')
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0)
    q_start = {arm.name: list(arm.q) for arm in arms}
    phase, t_phase = 'wait', time.monotonic()
    t_deadline = t_phase + WAIT_TIMEOUT_S
    lo, hi = args.probe_interval
    needed = (MIN_PROBES + 1) * 0.5 * (lo + hi)
    if args.seconds < needed:                   # keep >= MIN_PROBES in a short window
        lo, hi = lo * args.seconds / needed, hi * args.seconds / needed
    next_probe, sign = 0.0, 1.0
    cpu0 = cpu1 = None
    cycle = 0
    next_ns = time.monotonic_ns()
    next_check = 0.0
    gc.collect()
    gc.disable()                                # no collector pauses in the cycle (records live in numpy)
    try:
        while True:
            now_ns = time.monotonic_ns()
            if now_ns >= next_ns:
                if now_ns - next_ns > 5 * cycle_ns:     # a stall of the bench: restart the clock, count it
                    res.late_cycles += (now_ns - next_ns) // cycle_ns
                    next_ns = now_ns
                next_ns += cycle_ns
                now = now_ns * 1e-9
                if phase == 'probe' and now >= next_probe and now < t_phase + args.seconds - DETECT_WINDOW_S:
                    j = rng.randrange(LBR_MNJ)
                    a1.offset[j] += sign * args.step_mrad * 1e-3
                    res.probes.append((cycle, j, sign))
                    sign = -sign
                    next_probe = now + rng.uniform(lo, hi)
                a1.send(cycle, cycle_s)
                a2.send(cycle, cycle_s)
                cycle += 1
                if cycle >= a1.capacity - 2:
                    raise RuntimeError('record capacity exhausted')
                if now >= next_check:                   # phases, at most every 10 ms
                    next_check = now + 0.01
                    if phase == 'wait':
                        moving = all(arm.state == FriState.CMD and
                                     max(abs(a - b) for a, b in zip(arm.q, q_start[arm.name])) > 1e-6
                                     for arm in arms)
                        if moving:
                            phase, t_phase = 'settle', now
                            res.marks['moving'] = cycle
                        elif now > t_deadline:
                            states = {arm.name: arm.state.name for arm in arms}
                            raise RuntimeError(f'no motion within {WAIT_TIMEOUT_S:g} s (states {states})')
                    elif phase == 'settle' and now >= t_phase + args.settle_seconds:
                        phase, t_phase = 'calib', now
                        res.marks['calib'] = cycle
                    elif phase == 'calib' and now >= t_phase + args.calib_seconds:
                        phase, t_phase = 'probe', now
                        res.marks['probe'] = cycle
                        cpu0 = (now, {k: cpu_ticks(c.pid) for k, c in res.children.items()}, cpu_ticks('self'))
                        next_probe = now + rng.uniform(lo, hi)
                    elif phase == 'probe' and now >= t_phase + args.seconds:
                        res.marks['end'] = cycle
                        cpu1 = (now, {k: cpu_ticks(c.pid) for k, c in res.children.items()}, cpu_ticks('self'))
                        break
                    if int(now * 2) != int((now - 0.01) * 2):   # children alive, twice a second
                        for c in res.children.values():
                            if not c.alive():
                                raise RuntimeError(f'{c.label} exited with {c.popen.returncode}:\n'
                                                   f'{c.log()[-2000:]}')
                continue
            timeout = (next_ns - time.monotonic_ns()) * 1e-9
            if timeout > 0:
                ready, _, _ = select.select(fds, [], [], timeout)
            else:
                ready = fds
            for fd in ready:
                socks[fd].drain(cycle - 1)
    finally:
        gc.enable()
        res.cycles = cycle
        if rt is None:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    # the answers still in flight
    t_end = time.monotonic() + 0.02
    while time.monotonic() < t_end:
        ready, _, _ = select.select(fds, [], [], 0.005)
        for fd in ready:
            socks[fd].drain(cycle - 1)
    tck = os.sysconf('SC_CLK_TCK')
    span = cpu1[0] - cpu0[0]
    res.cpu_pct = {k: 100.0 * (cpu1[1][k] - cpu0[1][k]) / tck / span for k in res.children}
    res.cpu_pct['bench'] = 100.0 * (cpu1[2] - cpu0[2]) / tck / span


# ---------------------------------------------------------------- analysis

def _stats_ms(x_ns: np.ndarray) -> dict:
    if x_ns.size == 0:
        return {'n': 0}
    x = np.asarray(x_ns, float) * 1e-6
    return {'n': int(x.size), 'median_ms': float(np.median(x)), 'p99_ms': float(np.percentile(x, 99)),
            'max_ms': float(x.max()), 'min_ms': float(x.min())}


def _changes(arm: FakeArm) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per answer (arrival order): arrival [ns], dd = d_i - d_(i-1) (n, 7) [rad], hold flag, cycle answered.

    d_i = (jnt_pos_i - jnt_pos_(i-1)) / gap_i is the increment the answer i carries. dd is NaN where it
    says nothing about the controller: not both increments inside CMD, or either a hold (all 7
    increments exactly 0: the controller publishes zeros while stopped, the watchdog holds).
    """
    n = arm.n_ans
    recv, q, sseq, cyc = arm.ans_recv[:n], arm.ans_q[:n], arm.ans_sseq[:n], arm.ans_cycle[:n]
    gap = np.diff(sseq) % 0x10000
    gap[gap == 0] = 1
    d = np.diff(q, axis=0) / gap[:, None]                 # d[i-1] = increment arriving with answer i
    hold = np.zeros(n, bool)
    hold[1:] = (d == 0.0).all(axis=1)
    dd = np.full((n, LBR_MNJ), np.nan)
    dd[2:] = np.diff(d, axis=0)
    cmd = arm.ans_cmd[:n]
    valid = cmd & ~hold
    valid[1:] &= cmd[:-1] & ~hold[:-1]
    valid[:2] = False
    valid[2:] &= cmd[:-2]
    dd[~valid] = np.nan
    return recv, dd, hold, cyc


def _zscore(dd: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """max_j |dd_j| / sigma_j per answer; NaN where dd is."""
    a = np.abs(dd) / sigma
    bad = np.isnan(a[:, 0])
    a[np.isnan(a)] = 0.0
    z = a.max(axis=1)
    z[bad] = np.nan
    return z


def analyse(res: RunResult, args) -> dict:
    out = {'rate_hz': res.rate_hz, 'cycle_ms': res.cycle_s * 1e3, 'cpu_pct': res.cpu_pct}
    a1 = res.arms['arm1']
    c_cal, c_probe, c_end = res.marks['calib'], res.marks['probe'], res.marks['end']
    t_cal = a1.send_ns[c_cal]
    t_probe, t_end = a1.send_ns[c_probe], a1.send_ns[c_end - 1] + int(res.cycle_s * 1e9)
    ch = {name: _changes(arm) for name, arm in res.arms.items()}
    # calibration, probe-free: per bridge and joint the noise scale sigma_j (p99 of |dd_j|), then
    # z = max_j |dd_j| / sigma_j and the threshold = factor x p99.9 of z over both bridges
    z_of, z_cal, sigmas = {}, [], {}
    for name, (r, dd, _, _) in ch.items():
        w = (r >= t_cal) & (r < t_probe) & np.isfinite(dd[:, 0])
        if w.sum() < 100:
            raise RuntimeError(f'{name}: only {int(w.sum())} usable answers in the calibration window')
        sigma = np.maximum(np.percentile(np.abs(dd[w]), 99, axis=0), FLOAT32_FLOOR_RAD)
        sigmas[name] = sigma
        z_of[name] = _zscore(dd, sigma)
        z_cal.append(z_of[name][w])
    z_cal = np.concatenate(z_cal)
    p999 = float(np.percentile(z_cal, 99.9))
    thr = args.threshold_factor * p999
    out['calibration'] = {'answers': int(z_cal.size), 'z_p999': p999, 'z_max': float(z_cal.max()),
                          'z_threshold': thr,
                          'sigma_rad': {k: v.tolist() for k, v in sigmas.items()}}
    # every answer of the measurement window, both bridges, in arrival order
    rows = []
    for name, (r, _, hold, cyc) in ch.items():
        w = (r >= t_probe) & (r < t_end)
        rows += zip(r[w].tolist(), z_of[name][w].tolist(), [name] * int(w.sum()), cyc[w].tolist(),
                    hold[w].tolist())
    rows.sort()
    recv_all = np.array([x[0] for x in rows], np.int64)
    hold_t = np.array([x[0] for x in rows if x[4]], np.int64)
    probe_t = [int(a1.send_ns[c]) for c, _, _ in res.probes]
    bounds = [min(t + int(DETECT_WINDOW_S * 1e9), nxt) for t, nxt in zip(probe_t, probe_t[1:] + [t_end])]
    found = {'clean': ([], []), 'disturbed': ([], [])}
    counts = collections.Counter()
    for (c, _, _), t0, t1 in zip(res.probes, probe_t, bounds):
        i = int(np.searchsorted(recv_all, t0, side='right'))
        hit = None
        while i < len(rows) and rows[i][0] < t1:
            r, z, name, cyc, _ = rows[i]
            if z > thr and not (name == 'arm1' and cyc <= c):     # NaN compares False
                hit = (r, z)
                break
            i += 1
        t_stop = hit[0] if hit else t1
        lo_i, hi_i = np.searchsorted(hold_t, t0 - int(DISTURB_BEFORE_S * 1e9)), np.searchsorted(hold_t, t_stop)
        kind = 'disturbed' if hi_i > lo_i else 'clean'
        counts[kind] += 1
        if hit is not None:
            counts[kind + '_detected'] += 1
            found[kind][0].append(hit[0] - t0)
            found[kind][1].append(hit[1] / thr)
    lat_clean = np.array(found['clean'][0], np.int64)
    lat_all = np.array(found['clean'][0] + found['disturbed'][0], np.int64)
    size = found['clean'][1]
    out['probes'] = {'sent': len(res.probes), 'clean': counts['clean'], 'clean_detected': counts['clean_detected'],
                     'disturbed': counts['disturbed'], 'disturbed_detected': counts['disturbed_detected'],
                     'latency': _stats_ms(lat_clean), 'latency_all_detected': _stats_ms(lat_all),
                     'latency_cycles_median': float(np.median(lat_clean) * 1e-9 / res.cycle_s)
                     if lat_clean.size else None,
                     'reaction_over_threshold_median': float(np.median(size)) if size else None,
                     'reaction_over_threshold_min': float(np.min(size)) if size else None}
    # false alarms: the measurement window outside [probe, detection bound)
    quiet = np.ones(len(rows), bool)
    for t0, t1 in zip(probe_t, bounds):
        quiet[np.searchsorted(recv_all, t0):np.searchsorted(recv_all, t1)] = False
    z_quiet = np.array([x[1] for x in rows], float)[quiet] if rows else np.empty(0)
    z_quiet = z_quiet[np.isfinite(z_quiet)]
    out['false_alarms'] = {'answers': int(z_quiet.size), 'beyond_threshold': int((z_quiet > thr).sum())}
    # baseline: each measurement -> its own answer, measurement window
    base = {}
    for name, arm in res.arms.items():
        lat_c = arm.lat_ns[c_probe:c_end]
        answered = lat_c[lat_c >= 0]
        r, _, hold, _ = ch[name]
        in_win = (r >= t_probe) & (r < t_end)
        base[name] = {**_stats_ms(answered), 'sent': int(lat_c.size), 'unanswered': int((lat_c < 0).sum()),
                      'within_cycle_pct': 100.0 * float((answered < res.cycle_s * 1e9).sum()) / max(lat_c.size, 1),
                      'hold_answers': int(hold[in_win].sum()), 'answers_in_window': int(in_win.sum()),
                      'drops_out_of_cmd': arm.drops, 'bad_datagrams': arm.bad}
    both = np.concatenate([arm.lat_ns[c_probe:c_end] for arm in res.arms.values()])
    base['both'] = _stats_ms(both[both >= 0])
    out['baseline'] = base
    period = np.diff(a1.send_ns[c_probe:c_end])
    out['krc_send_period'] = {**_stats_ms(period), 'late_cycles_skipped': int(res.late_cycles),
                              'gaps_over_2_cycles': int((period > 2 * res.cycle_s * 1e9).sum())}
    logs = {k: c.log() for k, c in res.children.items()}
    out['controller_safety_stops'] = logs['controller'].count('safety stop')
    out['log_warnings'] = {k: [ln for ln in text.splitlines() if re.search(r'\b(WARN|ERROR|FATAL)\b', ln)][:3]
                           for k, text in logs.items()}
    return out


def _dump(res: RunResult, path: pathlib.Path) -> None:
    arrays = {'probes': np.array(res.probes, float).reshape(-1, 3),
              'marks': np.array([res.marks.get(k, -1) for k in ('moving', 'calib', 'probe', 'end')])}
    for name, arm in res.arms.items():
        n = arm.n_ans
        arrays.update({f'{name}_send_ns': arm.send_ns[:res.cycles], f'{name}_lat_ns': arm.lat_ns[:res.cycles],
                       f'{name}_recv': arm.ans_recv[:n], f'{name}_sseq': arm.ans_sseq[:n],
                       f'{name}_cycle': arm.ans_cycle[:n], f'{name}_q': arm.ans_q[:n], f'{name}_cmd': arm.ans_cmd[:n]})
    np.savez_compressed(path, **arrays)


def _ms(st: dict) -> str:
    if not st.get('n'):
        return 'none'
    return (f'median {st["median_ms"]:6.3f}  p99 {st["p99_ms"]:6.3f}  max {st["max_ms"]:7.3f}  '
            f'min {st["min_ms"]:6.3f} ms (n {st["n"]})')


def report(out: dict) -> None:
    c, p = out['calibration'], out['probes']
    print(f'  detection: z = max_j |d_i - d_(i-1)|_j / sigma_j, threshold z > {c["z_threshold"]:.1f} '
          f'(= factor x p99.9 {c["z_p999"]:.2f} of z over {c["answers"]} probe-free answers; calibration max '
          f'{c["z_max"]:.1f}); sigma_j {min(min(v) for v in c["sigma_rad"].values()):.2g}..'
          f'{max(max(v) for v in c["sigma_rad"].values()):.2g} rad')
    fa = out['false_alarms']
    print(f'  false alarms in the probe-free part of the window: {fa["beyond_threshold"]} of {fa["answers"]} answers')
    print(f'  probes: {p["sent"]} sent; clean {p["clean"]} (detected {p["clean_detected"]}), disturbed by a '
          f'controller stop/fade-in {p["disturbed"]} (detected {p["disturbed_detected"]}); reaction at detection '
          f'{p["reaction_over_threshold_median"] or 0:.1f} x threshold median '
          f'(min {p["reaction_over_threshold_min"] or 0:.2f})')
    print(f'  END TO END  msr(step) -> first reacting cmd, clean probes:  {_ms(p["latency"])}'
          + (f'  ({p["latency_cycles_median"]:.2f} cycles)' if p['latency_cycles_median'] else ''))
    print(f'              all detected probes:                       {_ms(p["latency_all_detected"])}')
    b = out['baseline']
    print(f'  BASELINE    msr -> its own answer (bridge alone), both:   {_ms(b["both"])}')
    for arm in ARMS:
        a = b[arm]
        print(f'    {arm}: {_ms(a)}; answered within the cycle {a["within_cycle_pct"]:.2f} % of {a["sent"]}, '
              f'unanswered {a["unanswered"]}; hold answers {a["hold_answers"]} of {a["answers_in_window"]}; '
              f'drops out of CMD {a["drops_out_of_cmd"]}')
    k = out['krc_send_period']
    print(f'  KRC (bench) send period: {_ms(k)}; gaps > 2 cycles {k["gaps_over_2_cycles"]}, '
          f'cycles skipped after stalls {k["late_cycles_skipped"]}')
    cpu = out['cpu_pct']
    print(f'  CPU [% of one core]: arm1 bridge {cpu["arm1"]:.1f}, arm2 bridge {cpu["arm2"]:.1f}, '
          f'vm_controller {cpu["controller"]:.1f}, bench (KRC) {cpu["bench"]:.1f}')
    print(f'  controller safety stops (its log, whole run): {out["controller_safety_stops"]}')
    for key, lines in out['log_warnings'].items():
        for ln in lines:
            print(f'    [{key}] {ln.strip()[:160]}')


def summary(results: list) -> None:
    def get(st: dict, key: str) -> str:
        return f'{st[key]:.3f}' if st.get('n') else '-'

    print('\n=== summary: latency [ms] (e2e: clean probes; all: every detected probe; base: bridge answer path), '
          'CPU [% of one core]')
    print(f'{"rate":>5} {"e2e med":>8} {"e2e p99":>8} {"e2e max":>8} {"det/clean/sent":>15} {"all med":>8} '
          f'{"all p99":>8} {"base med":>9} {"base p99":>9} {"in cycle":>9} {"cpu br1":>8} {"cpu br2":>8} '
          f'{"cpu ctl":>8} {"cpu krc":>8}')
    for out in results:
        p, b, cpu = out['probes'], out['baseline'], out['cpu_pct']
        lt, la = p['latency'], p['latency_all_detected']
        within = min(b['arm1']['within_cycle_pct'], b['arm2']['within_cycle_pct'])
        counts = f'{p["clean_detected"]}/{p["clean"]}/{p["sent"]}'
        print(f'{out["rate_hz"]:>5g} {get(lt, "median_ms"):>8} {get(lt, "p99_ms"):>8} {get(lt, "max_ms"):>8} '
              f'{counts:>15} {get(la, "median_ms"):>8} {get(la, "p99_ms"):>8} {get(b["both"], "median_ms"):>9} '
              f'{get(b["both"], "p99_ms"):>9} {within:>8.2f}% {cpu["arm1"]:>8.1f} {cpu["arm2"]:>8.1f} '
              f'{cpu["controller"]:>8.1f} {cpu["bench"]:>8.1f}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=40.0, help='measurement window per rate [s] (40)')
    parser.add_argument('--rates', type=float, nargs='+', default=[500.0, 1000.0],
                        help='controller rates [Hz]; the FRI cycle is 1/rate (500 1000)')
    parser.add_argument('--seed', type=int, default=5, help='probe times and joints (5)')
    parser.add_argument('--step-mrad', type=float, default=5.0, help='probe step of the measured position (5)')
    parser.add_argument('--probe-interval', type=float, nargs=2, default=[0.3, 0.7], metavar=('MIN', 'MAX'))
    parser.add_argument('--settle-seconds', type=float, default=2.5, help='after the motion starts [s] (2.5)')
    parser.add_argument('--calib-seconds', type=float, default=3.0, help='probe-free calibration [s] (3)')
    parser.add_argument('--threshold-factor', type=float, default=3.0, help='threshold / calibration p99.9 of z (3)')
    parser.add_argument('--realtime-priority', type=int, default=60, help='SCHED_FIFO of the KRC loop; 0: off')
    parser.add_argument('--domain-id', type=int, default=0, help='ROS_DOMAIN_ID of the nodes; 0: random 1..100')
    parser.add_argument('--scenario', type=pathlib.Path, default=SCENARIO)
    parser.add_argument('--json', type=pathlib.Path, help='also write the figures here')
    parser.add_argument('--dump', type=pathlib.Path, help='raw records per rate to DUMP_<rate>.npz (analysis)')
    parser.add_argument('--keep-logs', action='store_true', help='keep the nodes\' logs and parameter files')
    args = parser.parse_args()
    if args.seconds < 2 * DETECT_WINDOW_S or min(args.rates) <= 0 or args.calib_seconds < 0.5:
        parser.error('--seconds >= 0.5, --calib-seconds >= 0.5 and rates > 0 please')

    sc = load_scenario(args.scenario)
    spec = read_launch(sc.launch, sc.path, (sc.arm1.namespace, sc.arm2.namespace))
    q1, q2 = sc.initial_configuration()
    q_init = {'arm1': q1, 'arm2': q2}
    probe_arm = FakeArm('check', q1, 0.002, 1)
    _check_layout(probe_arm)
    probe_arm.sock.close()
    print(f'end-to-end latency: scenario {sc.name}, measurement window {args.seconds:g} s per rate, '
          f'probe {args.step_mrad:g} mrad on a random joint of arm 1, seed {args.seed}')
    rng = random.Random(args.seed)
    workdir = pathlib.Path(tempfile.mkdtemp(prefix='vm_e2e_'))
    results, failed = [], False
    for rate in args.rates:
        res = run_rate(rate, args, sc, spec, q_init, workdir, rng)
        if res.error or 'end' not in res.marks:
            failed = True
            print(f'  FAILED: {res.error or "incomplete run"}')
            for key, child in res.children.items():
                print(f'  --- {key} log tail:\n{child.log()[-1500:]}')
            continue
        if args.dump:
            _dump(res, args.dump.with_name(f'{args.dump.stem}_{rate:g}{args.dump.suffix or ".npz"}'))
        out = analyse(res, args)
        report(out)
        results.append(out)
    if results:
        summary(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    if args.keep_logs or failed:
        print(f'logs: {workdir}')
    else:
        import shutil
        shutil.rmtree(workdir, ignore_errors=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
