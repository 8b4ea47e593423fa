"""Cost of the KRC mock's cycle (KrcServer.step for every arm) and of the FRI codec, and a bit-identity check.

The mock is built from a scenario's ``fri_mock`` parameters (``launch.nodes[...].parameters``, read the
way krc_mock_node.py reads them: the node's defaults, coupling, quality, faults_file), every arm's
measurements going to one local sink socket of this process (never to the scenario's ports, which a
running suite may own). A scripted, deterministic FRI remote answers every measurement in-process
(decode_msr -> command -> encode_cmd -> the endpoint's receive path): it mirrors in MON, asks for
command mode once the quality is OK, then moves every joint along a sine, lowers and ramps back its
stiffness, adds a torque, asks for a friStop and a friStart again, and (arm 1) jumps once so that the
KRC drops to MON and latches. It misses about one answer in 100 and answers some late. The mock's
monotonic clock is replaced by a simulated one (2 ms a cycle, answers 150..350 us after their
measurement), so a run depends on the seed only and its datagrams can be compared byte for byte.

Figures:

* per-cycle ``server.step()`` [us]: median, p99, mean over ``--cycles`` (time.perf_counter_ns around the
  call only; the scripted remote's work is outside), for each scenario; and the same plus the mock's
  receive path for the cycle's answers (``ArmEndpoint.on_datagram``: decode_cmd, quality, hand-over;
  the socket calls themselves are not in it);
* ``--parts``: the same cycle split into its parts (timing wrappers around the server's and the
  endpoints' methods), and ``--profile``: cProfile's top functions;
* codec: decode_msr, encode_msr, decode_cmd, encode_cmd per call [us] (median of 31 batches of 2000) on
  a datagram of the run;
* ``--live SECONDS``: the mock as it runs in vm-fri-mock, on the real clock (KrcServer.start(), its own
  thread, sockets and wake-ups), answered over UDP by steady scripted remotes (command mode, joints on a
  sine) in a child process; prints the CPU of the mock's thread [% of one core and us per cycle: its
  waits, receive path and step], the server's own work per step and each arm's state and latency.
  Offline and live costs differ about twofold on the 2-core test VM: after each 2 ms sleep the thread
  finds its caches cold, so what counts there is how much code and data a cycle touches.

Comparing two versions: the figures of one run vary by 10 % or more on a shared machine; run the
versions alternately, a few times each (e.g. an older tree first on PYTHONPATH).

Bit identity: ``--save FILE`` writes every datagram of every scenario (measurements as sent, after the
link faults, and the remote's commands) plus a float64 hash of each arm's state after each cycle, and
the mock configurations used; ``--compare FILE`` runs those same configurations again (scenario files
change under a running project) and reports, per scenario, the first differing datagram and the fields
that differ (names from shared/fri/FRI_LAYOUT.md), or that all are identical. Scenarios: ``sim``
(sim_lwr_pa10_mobile), ``exp1`` (its torque pulse moved to 1.0 s), ``exp2`` (compression coupling, its
velocity perturbation moved to 1.0 s), ``stress`` (sim's arms with a rotational spring coupling in 2
substeps, a force pulse and every link fault: loss both ways, delay with jitter, duplicates, detectable
and bit-flip corruption).

Usage::

    .venv/bin/python bench/krc_cycle.py                       # timing, 4000 cycles per scenario, + codec
    .venv/bin/python bench/krc_cycle.py --parts --profile     # where the time goes
    .venv/bin/python bench/krc_cycle.py --cycles 2000 --save /tmp/krc_before.pkl
    .venv/bin/python bench/krc_cycle.py --cycles 2000 --compare /tmp/krc_before.pkl
    .venv/bin/python bench/krc_cycle.py --live 20 --scenarios sim   # CPU of the running mock's thread
"""

from __future__ import annotations

import argparse
import copy
import cProfile
import hashlib
import heapq
import io
import pathlib
import pickle
import pstats
import select
import socket
import subprocess
import sys
import time
import types
from typing import Callable

import numpy as np
import yaml

import vm_fri_mock.krc.server as server_module
from vm_fri_mock.errors import FriCodecError
from vm_fri_mock.fri import (CMD_SIZE, MSR_SIZE, CmdDatagram, FriControl, FriQuality, FriState, JNT_IMP_FLAGS,
                             JNT_POS_FLAGS, decode_cmd, decode_msr, encode_cmd, encode_msr, next_seq)
from vm_fri_mock.krc import KrcServer
from vm_fri_mock.krc.config import ARM_DEFAULTS, TOP_DEFAULTS, QualityConfig
from vm_fri_mock.krc.coupling import COUPLING_DEFAULTS

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENARIOS = REPO / 'config' / 'scenarios'
CONFIG = REPO / 'config'
SCENARIO_FILES = {'sim': 'sim_lwr_pa10_mobile.yaml', 'exp1': 'exp1_dual_lwr_wool.yaml',
                  'exp2': 'exp2_dual_lwr_hold.yaml', 'stress': 'sim_lwr_pa10_mobile.yaml'}
FAULT_START_S = 1.0          # scenario faults are moved here so that a 2000-cycle run (4 s) sees them
STRESS_EXTRA = {
    'coupling': {'mode': 'spring', 'stiffness_n_m': 1500.0, 'damping_n_s_m': 40.0, 'rot_stiffness_nm_rad': 20.0,
                 'rot_damping_nm_s_rad': 1.0, 'substeps': 2},
    'faults': [
        {'type': 'force_pulse', 'arm': 'arm2', 'force_n': [5.0, -3.0, 8.0], 'moment_nm': [0.2, 0.0, -0.1],
         'start_s': 1.2, 'duration_s': 0.6},
        {'type': 'torque_pulse', 'arm': 'arm1', 'joint': 2, 'torque_nm': 4.0, 'start_s': 2.0, 'duration_s': 0.3},
        {'type': 'velocity_perturbation', 'arm': 'arm1', 'joints': [0, 5], 'amplitude_rad_s': [0.02, 0.01],
         'frequency_hz': 2.0, 'start_s': 2.5, 'duration_s': 1.0},
        {'type': 'packet_loss', 'probability': 0.01, 'direction': 'both', 'start_s': 0.5},
        {'type': 'delay', 'seconds': 0.0003, 'jitter_s': 0.0004, 'start_s': 3.0, 'duration_s': 0.5},
        {'type': 'duplicate', 'probability': 0.01, 'start_s': 0.5},
        {'type': 'corrupt', 'probability': 0.005, 'mode': 'detectable', 'start_s': 0.5},
        {'type': 'corrupt', 'probability': 0.005, 'mode': 'bitflip', 'start_s': 0.5},
    ]}

# Field names of the datagrams by byte offset (FRI_LAYOUT.md), for the identity report.
_MSR_FIELDS = [(0, 'head', 8), (8, 'krl.realData', 64), (72, 'krl.intData', 64), (136, 'krl.bool/fill', 4),
               (140, 'intf.timestamp', 4), (144, 'intf.state/quality', 4), (148, 'intf.sample times', 8),
               (156, 'intf.safetyLimits', 4), (160, 'intf.stat.answerRate', 4), (164, 'intf.stat.latency', 4),
               (168, 'intf.stat.jitter', 4), (172, 'intf.stat.missRate', 4), (176, 'intf.stat.missCounter', 4),
               (180, 'robot.power/control/error/warning', 8), (188, 'robot.temperature', 28),
               (216, 'data.msrJntPos', 28), (244, 'data.msrCartPos', 48), (292, 'data.cmdJntPos', 28),
               (320, 'data.cmdJntPosFriOffset', 28), (348, 'data.cmdCartPos', 48),
               (396, 'data.cmdCartPosFriOffset', 48), (444, 'data.msrJntTrq', 28), (472, 'data.estExtJntTrq', 28),
               (500, 'data.estExtTcpFT', 24), (524, 'data.jacobian', 168), (692, 'data.massMatrix', 196),
               (888, 'data.gravity', 28)]
_CMD_FIELDS = [(0, 'head', 8), (8, 'krl.realData', 64), (72, 'krl.intData', 64), (136, 'krl.bool/fill', 4),
               (140, 'cmd.cmdFlags', 4), (144, 'cmd.jntPos', 28), (172, 'cmd.cartPos', 48),
               (220, 'cmd.addJntTrq', 28), (248, 'cmd.addTcpFT', 24), (272, 'cmd.jntStiffness', 28),
               (300, 'cmd.jntDamping', 28), (328, 'cmd.cartStiffness', 24), (352, 'cmd.cartDamping', 24)]


# ---- the mock's configuration, as the node builds it -----------------------------------------------------
def node_parameters(name: str) -> dict:
    """The fri_mock node's parameters of scenario ``name`` (launch.nodes[...].parameters)."""
    data = yaml.safe_load((SCENARIOS / SCENARIO_FILES[name]).read_text(encoding='utf-8'))
    for node in data['launch']['nodes']:
        if node['name'] == 'fri_mock':
            return node.get('parameters', {})
    raise SystemExit(f'{name}: no fri_mock node in its launch section')


def krc_config(name: str, fault_start_s: float = FAULT_START_S) -> dict:
    """The KrcServer mapping of a scenario, built like KrcMockNode.__init__ (node defaults filled in).

    Every arm binds a free local port (its remote_port is set by Run); the scenario's faults start at
    ``fault_start_s`` (their durations kept).
    """
    params = node_parameters(name)
    config = {key: params.get(key, default) for key, default in TOP_DEFAULTS.items()}
    config['realtime_priority'] = 0
    config['arms'] = {}
    for arm in params.get('arms', ['arm1']):
        given = _flat(params.get(arm, {}))
        a = {key: given.get(key, default) for key, default in ARM_DEFAULTS.items()}
        a['base'] = {'xyz': a.pop('base.xyz'), 'rpy': a.pop('base.rpy')}
        a['local_port'] = 0
        config['arms'][arm] = a
    coupling = {key: params.get('coupling', {}).get(key, default) for key, default in COUPLING_DEFAULTS.items()}
    coupling['mode'] = params.get('coupling', {}).get('mode', 'none')
    if params.get('coupling', {}).get('rest_length_m') is not None:
        coupling['rest_length_m'] = params['coupling']['rest_length_m']
    config['coupling'] = coupling
    q, given = QualityConfig(), params.get('quality', {})
    config['quality'] = {'window': given.get('window', q.window),
                         'ok_miss_rate': given.get('ok_miss_rate', q.ok_miss_rate),
                         'bad_miss_rate': given.get('bad_miss_rate', q.bad_miss_rate),
                         'min_for_cmd': given.get('min_for_cmd', q.min_for_cmd.name)}
    config['faults'] = []
    if params.get('faults_file'):
        path = pathlib.Path(params['faults_file'].replace('$(config)', str(CONFIG)))
        for f in yaml.safe_load(path.read_text(encoding='utf-8'))['faults']:
            config['faults'].append({**f, 'start_s': fault_start_s})
    if name == 'stress':
        config['coupling'] = dict(STRESS_EXTRA['coupling'])
        config['faults'] = copy.deepcopy(STRESS_EXTRA['faults'])
    return config


def _flat(d: dict, prefix: str = '') -> dict:
    """{'base': {'xyz': ..}} -> {'base.xyz': ..}, the node's dotted parameter names."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f'{prefix}{k}.'))
        else:
            out[f'{prefix}{k}'] = v
    return out


# ---- a simulated clock and a scripted remote --------------------------------------------------------------
class SimClock:
    """The mock's monotonic clock in a bench run: it moves only when the bench says so."""

    def __init__(self) -> None:
        self.now_ns = 1_000_000_000

    def monotonic_ns(self) -> int:
        return self.now_ns


class ScriptedRemote:
    """A deterministic FRI remote for one arm (see the module docstring); answer() returns the command."""

    AMPLITUDE_RAD = 0.15 * np.array([1.0, 0.5, 0.8, 0.6, 1.0, 0.7, 1.0])
    FREQUENCY_HZ = 0.7

    def __init__(self, index: int, control: FriControl, cycle_s: float, steady: bool = False) -> None:
        """``steady``: only the mirror, the request and the sine (no stiffness change, torque, stop or jump)."""
        self.index, self.cycle_s, self.steady = index, cycle_s, steady
        self.cmd = CmdDatagram()
        self.cmd.cmd.cmd_flags = JNT_POS_FLAGS if control == FriControl.POSITION else JNT_IMP_FLAGS
        self.cmd.cmd.jnt_damping = np.full(7, 0.7)
        self.q_start: np.ndarray | None = None
        self.k_start = 0
        self.ack_until = -1          # cycles to answer with request 0 (acknowledge a latched error)
        self.malformed = 0

    def answer(self, data: bytes, k: int) -> bytes | None:
        """The command answering measurement ``data`` at cycle ``k``, or None (refused by the codec)."""
        try:
            msr = decode_msr(data)
        except FriCodecError:
            self.malformed += 1
            return None
        c, d = self.cmd.cmd, msr.data
        mirror = d.cmd_jnt_pos + d.cmd_jnt_pos_fri_offset
        latched = msr.krl.bool_data & 1
        if latched and self.ack_until < k:
            self.ack_until = k + 10
        stopping = 1500 <= k < 1520 and not self.steady
        request = 0 if (k <= self.ack_until or stopping) else int(msr.intf.quality >= FriQuality.OK)
        if msr.intf.state != FriState.CMD:
            c.jnt_pos, self.q_start, self.k_start = mirror, None, k
        else:
            if self.q_start is None:
                self.q_start, self.k_start = mirror.copy(), k
            t = (k - self.k_start) * self.cycle_s
            c.jnt_pos = self.q_start + self.AMPLITUDE_RAD * np.sin(2 * np.pi * self.FREQUENCY_HZ * t)
            if self.index == 0 and k == 1750 and not self.steady:
                c.jnt_pos = c.jnt_pos + 0.1                       # a jump: VELOCITY_LIMIT, drop and latch
        c.jnt_stiffness = np.full(7, 1000.0 if self.steady else self._stiffness(k))
        c.add_jnt_trq = np.zeros(7)
        if 600 <= k < 700 and not self.steady:
            c.add_jnt_trq[2] = 1.0
        self.cmd.krl.int_data = np.array([request] + [0] * 15, np.int32)
        h = self.cmd.head
        h.send_seq_count, h.refl_seq_count = next_seq(h.send_seq_count), msr.head.send_seq_count
        return encode_cmd(self.cmd)

    @staticmethod
    def _stiffness(k: int) -> float:
        """[Nm/rad] 1000, lowered to 300 at cycle 1200, ramped back over 200 cycles from 1400."""
        if 1200 <= k < 1400:
            return 300.0
        if 1400 <= k < 1600:
            return 300.0 + 700.0 * (k - 1400) / 200.0
        return 1000.0


def _answer_delay_ns(k: int, arm: int) -> int | None:
    """[ns] the answer's delay after its measurement at cycle k (None: no answer); some late (> 1 cycle)."""
    if (k * 7919 + arm * 13) % 101 == 0:
        return None
    if (k + arm) % 333 == 0:
        return 2_500_000
    return 150_000 + ((k * 37 + arm * 11) % 200) * 1000


# ---- one run ----------------------------------------------------------------------------------------------
class Run:
    """A KrcServer on the simulated clock with scripted remotes; step() is one timed cycle."""

    def __init__(self, config: dict, sink: socket.socket) -> None:
        """``config``: a krc_config() mapping; every arm's measurements go to ``sink``."""
        config = copy.deepcopy(config)
        for arm in config['arms'].values():
            arm['remote_port'] = sink.getsockname()[1]
        self.clock = SimClock()
        server_module.time = types.SimpleNamespace(monotonic_ns=self.clock.monotonic_ns)
        self.server = KrcServer(config)
        self.eps = list(self.server.endpoints.values())
        self.remotes = [ScriptedRemote(i, ep.config.control, self.server.cycle_s) for i, ep in enumerate(self.eps)]
        self.sink = sink
        self.cycle_ns = round(self.server.cycle_s * 1e9)
        self.k = 0
        self.receive_ns: list[int] = []                     # per cycle: the mock's receive path
        self.sent: list[tuple[int, int, bytes]] = []        # (cycle, arm, measurement bytes as sent)
        self.commands: list[tuple[int, int, bytes]] = []
        self.state_hashes: list[bytes] = []
        self._answers: list[tuple[int, int, int, bytes]] = []   # heap of (arrival ns, order, arm, command)
        self._order = 0
        self._outbox: list[tuple[int, bytes]] = []
        index = {ep.name: i for i, ep in enumerate(self.eps)}
        original_send = self.server._send

        def send(ep, data: bytes) -> None:
            self._outbox.append((index[ep.name], data))
            original_send(ep, data)

        self.server._send = send

    def close(self) -> None:
        self.server.close()
        server_module.time = time

    def cycle(self, record: bool) -> int:
        """Deliver due answers, run one step (timed), answer its measurements; returns the step's [ns]."""
        now = self.clock.now_ns
        self._outbox.clear()
        t0 = time.perf_counter_ns()
        self._deliver(now)
        self.receive_ns.append(time.perf_counter_ns() - t0)
        self.server._flush_delayed(now)               # delayed measurements now due (delay fault)
        t0 = time.perf_counter_ns()
        self.server.step()
        dt = time.perf_counter_ns() - t0
        self.server._flush_delayed(now)
        self._drain_sink()
        for arm, data in self._outbox:
            if record:
                self.sent.append((self.k, arm, data))
            delay = _answer_delay_ns(self.k, arm)
            if delay is None:
                continue
            cmd = self.remotes[arm].answer(data, self.k)
            if cmd is None:
                continue
            if record:
                self.commands.append((self.k, arm, cmd))
            self._order += 1
            heapq.heappush(self._answers, (now + delay, self._order, arm, cmd))
        if record:
            h = hashlib.blake2b(digest_size=16)
            for ep in self.eps:
                h.update(ep.sim.q.tobytes() + ep.sim.velocity.tobytes() + np.asarray(ep.tau_ext).tobytes())
            self.state_hashes.append(h.digest())
        self.k += 1
        self.clock.now_ns += self.cycle_ns
        return dt

    def _deliver(self, before_ns: int) -> None:
        """The answers that arrived before ``before_ns``, through each endpoint's receive path."""
        srv = self.server
        while self._answers and self._answers[0][0] < before_ns:
            t_ns, _, arm, cmd = heapq.heappop(self._answers)
            ep = self.eps[arm]
            t_s = srv.t_s
            ep.on_datagram(cmd, ep.remote, t_ns, lambda ep=ep: srv.faults.drop_incoming(ep.name, t_s, ep.stats))

    def _drain_sink(self) -> None:
        while True:
            try:
                self.sink.recv(4096)
            except BlockingIOError:
                return


def run_scenario(config: dict, cycles: int, record: bool, sink: socket.socket,
                 wrap: Callable[[Run], None] | None = None) -> tuple[np.ndarray, Run]:
    """Per-cycle step times [us] of a run of ``cycles`` cycles (plus its Run, closed)."""
    run = Run(config, sink)
    if wrap is not None:
        wrap(run)
    try:
        times = np.array([run.cycle(record) for _ in range(cycles)], dtype=np.float64) * 1e-3
    finally:
        run.close()
    return times, run


# ---- live: the mock's own thread on the real clock, the remotes in another process ------------------------
def answer_forever(n_arms: int, cycle_s: float) -> None:
    """The child of --live: one socket per arm (ports printed on stdout), each measurement answered at once
    by a steady scripted remote (command mode, every joint on its sine, as a controller keeps the arms moving)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n_arms)]
    for s in socks:
        s.bind(('127.0.0.1', 0))
    print(' '.join(str(s.getsockname()[1]) for s in socks), flush=True)
    remotes = [ScriptedRemote(i, FriControl.JNT_IMP, cycle_s, steady=True) for i in range(n_arms)]
    counts = [0] * n_arms
    index = {s.fileno(): i for i, s in enumerate(socks)}
    while True:
        readable, _, _ = select.select([*socks, sys.stdin], [], [], 1.0)
        if sys.stdin in readable and not sys.stdin.read(1):    # the parent closed the pipe, or died
            return
        for s in readable:
            if s is sys.stdin:
                continue
            i = index[s.fileno()]
            data, addr = s.recvfrom(4096)
            cmd = remotes[i].answer(data, counts[i])
            counts[i] += 1
            if cmd is not None:
                s.sendto(cmd, addr)


def live(name: str, seconds: float) -> None:
    """Run the scenario's mock for ``seconds`` on the real clock; print its thread's CPU and cycle timing."""
    config = krc_config(name)
    child = subprocess.Popen([sys.executable, __file__, '--answer', str(len(config['arms'])), str(config['cycle_s'])],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        ports = [int(p) for p in child.stdout.readline().split()]
        for arm, port in zip(config['arms'].values(), ports):
            arm['remote_port'] = port
        with KrcServer(config, log=lambda level, text: None) as server:
            server.start()
            time.sleep(2.0)                                  # link up, command mode
            clock = time.pthread_getcpuclockid(server._thread.ident)
            cpu0, wall0, n0 = time.clock_gettime_ns(clock), time.monotonic_ns(), server.timing.n
            time.sleep(seconds)
            cpu1, wall1, n1 = time.clock_gettime_ns(clock), time.monotonic_ns(), server.timing.n
            timing = server.timing.summary()
            states_now = {n: (ep.sm.state.name, ep.quality.quality.name, f'latency {ep.quality.latency_s * 1e6:.0f} us')
                          for n, ep in server.endpoints.items()}
    finally:
        child.stdin.close()
        child.terminate()
        child.wait(5)
    print(f'  {name}: mock thread CPU {100.0 * (cpu1 - cpu0) / (wall1 - wall0):5.1f} % of one core over {seconds:g} s, '
          f'{(cpu1 - cpu0) / max(n1 - n0, 1) / 1e3:6.1f} us per cycle (select, receive and step); '
          f'work per step median {timing.get("work_p50_us", float("nan")):.1f} us, p99 '
          f'{timing.get("work_p99_us", float("nan")):.1f} us; {states_now}')


# ---- figures ----------------------------------------------------------------------------------------------
def summary(us: np.ndarray) -> str:
    return (f'median {np.median(us):7.1f} us  p99 {np.percentile(us, 99):7.1f} us  mean {us.mean():7.1f} us  '
            f'max {us.max():7.1f} us')


def states(run: Run) -> str:
    st = [ep.stats for ep in run.eps]
    return ', '.join(f'{ep.name}: {ep.sm.state.name} switches {s.switches_to_cmd} drops {s.drops_to_mon} '
                     f'stops {s.stops_to_mon} malformed-at-remote {r.malformed}'
                     for ep, s, r in zip(run.eps, st, run.remotes))


def time_parts(run: Run) -> dict[str, list[int]]:
    """Wrap the cycle's parts with timers (instance attributes over the methods); returns name -> [ns].

    Indented names are parts of the one above them (ArmSim.step inside advance, finish inside measurement).
    """
    parts: dict[str, list[int]] = {}

    def timed(name: str, fn: Callable) -> Callable:
        parts.setdefault(name, [])                   # printed in this order: each part under its caller

        def wrapper(*args, **kwargs):
            t0 = time.perf_counter_ns()
            try:
                return fn(*args, **kwargs)
            finally:
                parts[name].append(time.perf_counter_ns() - t0)
        return wrapper

    srv = run.server
    srv.poll = timed('poll', srv.poll)
    for ep in run.eps:
        ep.quality.close_slot = timed('quality close_slot', ep.quality.close_slot)
        ep.sm.update = timed('state machine update', ep.sm.update)
    srv._advance = timed('advance (dynamics + external)', srv._advance)
    for ep in run.eps:
        ep.sim.step = timed('  ArmSim.step', ep.sim.step)
        ep.sim.update_kinematics = timed('    of which update_kinematics', ep.sim.update_kinematics)
    srv._update_external = timed('  update_external', srv._update_external)
    for ep in run.eps:
        ep.measurement = timed('measurement (incl. encode)', ep.measurement)
        ep.sim.flange_pose = timed('  flange_pose', ep.sim.flange_pose)
        ep.sim.mass_gravity = timed('  mass_gravity', ep.sim.mass_gravity)
        ep.sim.impedance_torque = timed('  impedance_torque', ep.sim.impedance_torque)
        if hasattr(ep._msr, 'finish'):                       # an MsrWriter (not in older versions)
            ep._msr.finish = timed('  MsrWriter.finish', ep._msr.finish)
    srv.faults.outgoing = timed('faults.outgoing', srv.faults.outgoing)
    srv._take_snapshot = timed('snapshot', srv._take_snapshot)
    return parts


def print_parts(parts: dict[str, list[int]], cycles: int) -> None:
    for name, ns in parts.items():
        print(f'    {name:34s} {sum(ns) / cycles / 1e3:7.1f} us per cycle')


def codec_times(run: Run) -> dict[str, float]:
    """Per-call [us] of the four codec functions on the last measurement / command of the run."""
    msr_bytes = next(d for _, _, d in reversed(run.sent) if len(d) == MSR_SIZE and _valid(d))
    cmd_bytes = run.commands[-1][2] if run.commands else encode_cmd(CmdDatagram())
    msr, cmd = decode_msr(msr_bytes), decode_cmd(cmd_bytes)
    calls = {'decode_msr': lambda: decode_msr(msr_bytes), 'encode_msr': lambda: encode_msr(msr),
             'decode_cmd': lambda: decode_cmd(cmd_bytes), 'encode_cmd': lambda: encode_cmd(cmd)}
    out = {}
    for name, fn in calls.items():
        batches = []
        for _ in range(31):
            t0 = time.perf_counter_ns()
            for _ in range(2000):
                fn()
            batches.append((time.perf_counter_ns() - t0) / 2000 / 1e3)
        out[name] = float(np.median(batches))
    return out


def _valid(data: bytes) -> bool:
    try:
        decode_msr(data)
    except FriCodecError:
        return False
    return True


# ---- bit identity -----------------------------------------------------------------------------------------
def record(run: Run, config: dict) -> dict:
    return {'config': config, 'sent': run.sent, 'commands': run.commands, 'state': run.state_hashes}


def differing_fields(a: bytes, b: bytes, table: list) -> list[str]:
    if len(a) != len(b):
        return [f'length {len(a)} != {len(b)}']
    x, y = np.frombuffer(a, np.uint8), np.frombuffer(b, np.uint8)
    bad = np.flatnonzero(x != y)
    names = []
    for off in bad:
        name = next(n for o, n, size in table if o <= off < o + size)
        if name not in names:
            names.append(name)
    return names


def compare(name: str, before: dict, after: dict) -> bool:
    ok = True
    for key, table in (('sent', _MSR_FIELDS), ('commands', _CMD_FIELDS)):
        a, b = before[key], after[key]
        if len(a) != len(b):
            print(f'  {name}: {key}: {len(a)} datagrams before, {len(b)} after')
            ok = False
        diffs = [(ra, rb) for ra, rb in zip(a, b) if ra != rb]
        if diffs:
            ok = False
            (k, arm, da), (_, _, db) = diffs[0]
            print(f'  {name}: {key}: {len(diffs)} of {len(a)} differ; first at cycle {k} arm {arm}: '
                  f'{differing_fields(da, db, table if len(da) in (MSR_SIZE, CMD_SIZE) else [(0, "bytes", 1 << 20)])}')
        else:
            print(f'  {name}: {key}: all {len(a)} datagrams bit-identical')
    sa, sb = before['state'], after['state']
    same = sum(x == y for x, y in zip(sa, sb))
    print(f'  {name}: float64 arm state (q, velocity, tau_ext) identical after {same} of {len(sa)} cycles')
    return ok and same == len(sa) == len(sb)


# ---- main -------------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--cycles', type=int, default=4000)
    ap.add_argument('--scenarios', nargs='+', default=list(SCENARIO_FILES), choices=list(SCENARIO_FILES))
    ap.add_argument('--parts', action='store_true', help='time the parts of the cycle (sim scenario)')
    ap.add_argument('--profile', action='store_true', help='cProfile of the sim scenario')
    ap.add_argument('--save', type=pathlib.Path, help='write the runs datagrams here')
    ap.add_argument('--compare', type=pathlib.Path, help='compare the runs with a --save file')
    ap.add_argument('--no-codec', action='store_true')
    ap.add_argument('--live', type=float, metavar='SECONDS', help='the mock on the real clock (see above)')
    ap.add_argument('--answer', nargs=2, help=argparse.SUPPRESS)   # the --live child: n_arms cycle_s
    args = ap.parse_args(argv)
    if args.answer:
        answer_forever(int(args.answer[0]), float(args.answer[1]))
        return 0
    if args.live:
        print(f'KRC mock live, {args.live:g} s per scenario:')
        for name in args.scenarios:
            live(name, args.live)
        return 0
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(('127.0.0.1', 0))
    sink.setblocking(False)
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    before = pickle.loads(args.compare.read_bytes()) if args.compare else {}
    configs = {name: before[name]['config'] if name in before else krc_config(name) for name in args.scenarios}
    recorded, last_run = {}, None
    print(f'KRC mock cycle (server.step, all arms), {args.cycles} cycles per scenario'
          f'{" (configurations of " + str(args.compare) + ")" if before else ""}:')
    for name in args.scenarios:
        us, run = run_scenario(configs[name], args.cycles, True, sink)
        recorded[name], last_run = record(run, configs[name]), (last_run or run)
        with_rx = us + np.array(run.receive_ns, dtype=np.float64) * 1e-3
        print(f'  {name:6s} step           {summary(us)}')
        print(f'  {"":6s} step + receive {summary(with_rx)}')
        print(f'         {states(run)}')
    if args.parts:
        parts: dict = {}
        us, _ = run_scenario(configs.get('sim') or krc_config('sim'), args.cycles, False, sink,
                             wrap=lambda r: parts.update({'p': time_parts(r)}))
        print(f'parts of the sim cycle (wrappers add ~0.3 us each; cycle {summary(us)}):')
        print_parts(parts['p'], args.cycles)
    if args.profile:
        prof = cProfile.Profile()
        run = Run(configs.get('sim') or krc_config('sim'), sink)
        try:
            prof.enable()
            for _ in range(args.cycles):
                run.cycle(False)
            prof.disable()
        finally:
            run.close()
        text = io.StringIO()
        pstats.Stats(prof, stream=text).sort_stats('tottime').print_stats(25)
        print(text.getvalue())
    if not args.no_codec and last_run is not None:
        print('FRI codec per call (median of 31 x 2000 calls):')
        for fn, t in codec_times(last_run).items():
            print(f'  {fn:10s} {t:6.2f} us')
    if args.save:
        args.save.write_bytes(pickle.dumps(recorded))
        print(f'saved {sum(len(r["sent"]) for r in recorded.values())} measurements to {args.save}')
    if args.compare:
        print(f'bit identity against {args.compare}:')
        results = [compare(n, before[n], recorded[n]) for n in recorded if n in before]
        print('IDENTICAL' if all(results) else 'DIFFERENT')
        return 0 if all(results) else 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
