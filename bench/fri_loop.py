"""The FRI loop at 1 ms and 2 ms: the KRC mock against the FRI bridge, and against a bare UDP echo (issue 4).

Per cycle time (default 1 ms, then 2 ms) two runs against the same KRC mock (vm_fri_mock.krc.KrcServer):

* **bridge**: the FRI bridge's remote loop (vm_fri_mock.bridge.FriRemote: codec, command guard,
  handshake) in command mode, for ``--seconds`` (default 60 s); a slow sine velocity command on A1
  is submitted at 50 Hz, as a controller would (``--hold``: none, the watchdog holds);
* **baseline**: a bare Python UDP echo for a quarter of that (at least 5 s): each measurement
  datagram is answered with one fixed 376-byte command whose header gets the measurement's
  send_seq_count as refl_seq_count (two bytes patched, no codec, no guard). Its jnt_pos mirrors the
  mock's start pose, so the mock stays in MON and counts nothing against it.

Figures, each measured after the link is up (bridge: CMD with quality >= OK; baseline: quality >= OK):

* answered within the cycle = rx_on_time / tx_msr of the mock's counters (an answer is on time when it
  reflects the measurement still open, i.e. it came before the next measurement; quality.py);
* reply latency median / p99 / max [us]. In-process: **the mock's view**, every answer: measurement
  created -> answer received by the mock's thread (the latency the quality model uses). With
  ``--processes`` the mock is a separate process and that view is not available: the bridge's own
  measure instead (kernel arrival of the measurement, SO_TIMESTAMPNS -> answer sent), read from its
  fri_status every 0.5 s, where it covers the last 1024 answers: the median of those medians and the
  worst window p99 are printed, and no max; the echo process measures the same way over every answer.
  In-process the bridge's own measure is printed too, for comparison;
* quality: the mock's quality sampled every 0.5 s: minimum, share of samples per level and a timeline
  (one letter per sample: P PERFECT, O OK, B BAD, U UNACCEPTABLE); drops to MON from the mock's counters;
* CPU [% of one core]. In-process both loops share this process, so the whole process is reported
  (time.process_time: mock + bridge, resp. mock + echo); with ``--processes`` each process's
  utime + stime from /proc/<pid>/stat (vm-fri-mock, vm-fri-bridge, the echo process);
* targets printed beside: >= 99.9 % answered in time at 1 ms, 100 % at 2 ms, quality never below OK.

Before the runs, 3 s of a thread sleeping 1 ms show how late this machine wakes a thread at all.

Usage::

    .venv/bin/python bench/fri_loop.py                   # 2 x (60 s bridge + 15 s echo): ~2.5 min
    .venv/bin/python bench/fri_loop.py --seconds 10      # a quick run (~40 s)
    .venv/bin/python bench/fri_loop.py --processes       # vm-fri-mock and vm-fri-bridge as node processes
    .venv/bin/python bench/fri_loop.py --realtime [PRIO] # SCHED_FIFO priority of the FRI threads (default 80)

UDP on 127.0.0.1 only (free ports). ``--processes`` starts rclpy here and in the nodes with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private ROS_DOMAIN_ID (random unless set).
"""

from __future__ import annotations

import argparse
import ast
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from _common import cpu_s, free_udp_port, loopback, stop_process  # noqa: E402
loopback()

import numpy as np
from vm_fri_mock.fri import (CMD_SIZE, JNT_IMP_FLAGS, MSR_SIZE, CmdDatagram, FriQuality, FriState,
                             encode_cmd)

Q_INIT = [0.2, 0.3, -0.1, -0.8, 0.1, 0.4, 0.0]      # [rad]
SAMPLE_S = 0.5                                     # [s] quality / status sampling period
COMMAND_HZ = 50.0                                  # [Hz] velocity commands to the bridge
COMMAND_AMPLITUDE = 0.2                            # [rad/s] on A1, 0.5 Hz sine
TARGET_ON_TIME = {0.001: 0.999, 0.002: 1.0}
BIN = Path(sys.executable).parent
LETTER = {FriQuality.PERFECT: 'P', FriQuality.OK: 'O', FriQuality.BAD: 'B', FriQuality.UNACCEPTABLE: 'U'}
_SO_TIMESTAMPNS = getattr(socket, 'SO_TIMESTAMPNS', 35)
_TIMESPEC = struct.Struct('@qq')


@dataclass
class Run:
    """What one run measured (counter deltas over the window, samples, CPU)."""

    kind: str                              # 'bridge' | 'echo'
    cycle_s: float
    window_s: float = 0.0
    tx: int = 0
    on_time: int = 0
    late: int = 0
    drops: int = 0
    drops_by_reason: dict = field(default_factory=dict)
    latency_us: np.ndarray | None = None   # every answer (see latency_view)
    latency_view: str = ''
    windows_us: list = field(default_factory=list)    # (median, p99) of the bridge's own 1024-answer windows
    quality: list = field(default_factory=list)       # FriQuality every SAMPLE_S
    cpu: dict = field(default_factory=dict)           # name -> [% of one core]
    notes: list = field(default_factory=list)
    load_average: float = 0.0                         # 1-min load average at the end of the window


# ---- the baseline: a bare UDP echo ---------------------------------------------------------------

def fixed_command() -> bytearray:
    """The one command the echo sends: request monitor mode, jnt_pos = the mock's start pose (a mirror)."""
    cmd = CmdDatagram()
    cmd.cmd.cmd_flags = JNT_IMP_FLAGS
    cmd.cmd.jnt_pos = np.array(Q_INIT)
    cmd.cmd.jnt_stiffness = np.full(7, 1000.0)
    cmd.cmd.jnt_damping = np.full(7, 0.7)
    data = bytearray(encode_cmd(cmd))
    assert len(data) == CMD_SIZE
    return data


class Echo:
    """Answers every datagram with the fixed command, refl_seq_count patched; optionally stamps each answer."""

    def __init__(self, port: int = 0, stamps: bool = False) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', port))
        self.sock.settimeout(0.1)
        self.stamps = stamps
        if stamps:
            self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
        self.arrival_ns: list[int] = []      # [ns, time.time_ns clock] kernel arrival of each measurement
        self.latency_ns: list[int] = []      # [ns] kernel arrival -> answer sent
        self.answers = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def run(self, realtime: int = 0) -> None:
        if realtime:
            from vm_msgs_py.realtime import make_thread_realtime
            refused = make_thread_realtime(realtime)
            if refused:
                print(f'echo: {refused}', file=sys.stderr)
        sock, out, buf = self.sock, fixed_command(), bytearray(MSR_SIZE + 1)
        anc = socket.CMSG_SPACE(_TIMESPEC.size)
        while not self._stop.is_set():
            try:
                if self.stamps:
                    data, ancillary, _, addr = sock.recvmsg(MSR_SIZE + 1, anc)
                    out[2:4] = data[0:2]
                else:
                    _, addr = sock.recvfrom_into(buf)
                    out[2:4] = buf[0:2]                    # refl_seq_count = the measurement's send_seq_count
                sock.sendto(out, addr)
            except TimeoutError:
                continue
            except OSError:
                break
            self.answers += 1
            if self.stamps and ancillary:
                sec, nsec = _TIMESPEC.unpack(ancillary[0][2][:_TIMESPEC.size])
                arrival = sec * 1_000_000_000 + nsec
                self.latency_ns.append(time.time_ns() - arrival)
                self.arrival_ns.append(arrival)

    def start(self, realtime: int = 0) -> Echo:
        self._thread = threading.Thread(target=self.run, args=(realtime,), name='echo', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.sock.close()


def echo_main(port: int, out: str, realtime: int) -> int:
    """``--echo-server``: the echo as a process; (arrival, latency) [ns] go to ``out`` (.npy) on SIGINT/SIGTERM."""
    echo = Echo(port, stamps=True)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    echo.start(realtime)
    stop.wait()
    echo.stop()
    np.save(out, np.array([echo.arrival_ns, echo.latency_ns], dtype=np.int64).reshape(2, -1))
    return 0


def scheduling_lateness(seconds: float = 3.0, period_s: float = 0.001) -> str:
    """How late a thread that sleeps ``period_s`` wakes up on this machine right now (no FRI at all)."""
    late, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        t = time.monotonic_ns()
        time.sleep(period_s)
        late.append((time.monotonic_ns() - t) * 1e-6 - period_s * 1e3)
    a = np.array(late)
    return (f'a sleep({period_s * 1e3:g} ms) wakes late by p50 {np.median(a):.2f} / p99 {np.percentile(a, 99):.2f} / '
            f'max {a.max():.1f} ms; {int((a > 1.0).sum())} of {a.size} wake-ups > 1 ms late')


# ---- in-process runs -------------------------------------------------------------------------------

class AnswerLog:
    """The mock's view of every answer: wraps one endpoint's QualityMonitor.on_answer (instrumentation only)."""

    def __init__(self, quality) -> None:
        from vm_fri_mock.krc import Answer
        self._inner, self._kinds = quality.on_answer, (Answer.ON_TIME, Answer.LATE)
        self.latency_s: list[float] = []
        self.recording = False
        quality.on_answer = self

    def __call__(self, refl: int, t_ns: int):
        kind, latency = self._inner(refl, t_ns)
        if self.recording and kind in self._kinds:
            self.latency_s.append(latency)
        return kind, latency


def mock_config(cycle_s: float, remote_port: int, realtime: int, local_port: int = 0) -> dict:
    return {'cycle_s': cycle_s, 'open_delay_s': 0.05, 'realtime_priority': realtime,
            'arms': {'arm1': {'q_init': Q_INIT, 'remote_port': remote_port, 'local_port': local_port}}}


def command(t_s: float) -> list[float]:
    return [COMMAND_AMPLITUDE * math.sin(math.pi * t_s)] + [0.0] * 6


def wait_until(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise SystemExit(f'fri_loop: timed out after {timeout_s:g} s waiting for {what}')
        time.sleep(0.02)


def run_inprocess(kind: str, cycle_s: float, seconds: float, realtime: int, move: bool) -> Run:
    from vm_fri_mock.bridge import CommandGuard, FriRemote, RemoteConfig, robot_limits
    from vm_fri_mock.krc import KrcServer

    run, events = Run(kind, cycle_s), []
    if kind == 'bridge':
        peer = FriRemote(RemoteConfig(port=0, realtime_priority=realtime), CommandGuard(*robot_limits()))
    else:
        peer = Echo()
    krc = KrcServer(mock_config(cycle_s, peer.port, realtime), log=lambda level, text: events.append(text))
    log = AnswerLog(krc.endpoints['arm1'].quality)
    try:
        if kind == 'echo':
            peer.start(realtime)
        else:
            peer.start()
        krc.start()

        def up():
            t = krc.snapshot().arms['arm1']
            return t.quality >= FriQuality.OK and (kind == 'echo' or t.state == FriState.CMD)
        wait_until(up, 60.0, f'the {kind} link up')
        if kind == 'bridge' and peer.realtime_error:
            run.notes.append(f'bridge: {peer.realtime_error}')
        st = krc.stats['arm1']
        c0 = (st.tx_msr, st.rx_on_time, st.rx_late, st.drops_to_mon, dict(st.drops_by_reason))
        cpu0, t0 = time.process_time(), time.monotonic()
        log.recording = True
        next_sample = t0 + SAMPLE_S
        while (now := time.monotonic()) < t0 + seconds:
            if kind == 'bridge' and move:
                peer.submit_velocity(command(now - t0))
            if now >= next_sample:
                next_sample += SAMPLE_S
                run.quality.append(krc.snapshot().arms['arm1'].quality)
                if kind == 'bridge':
                    s = peer.status()
                    if s.answer_latency_median_us is not None:
                        run.windows_us.append((s.answer_latency_median_us, s.answer_latency_p99_us))
            time.sleep(1.0 / COMMAND_HZ)
        log.recording = False
        run.window_s, run.load_average = time.monotonic() - t0, os.getloadavg()[0]
        run.cpu['process (mock + ' + ('bridge)' if kind == 'bridge' else 'echo)')] = \
            100.0 * (time.process_time() - cpu0) / run.window_s
        run.tx, run.on_time, run.late, run.drops = (st.tx_msr - c0[0], st.rx_on_time - c0[1], st.rx_late - c0[2],
                                                    st.drops_to_mon - c0[3])
        run.drops_by_reason = {k: v - c0[4].get(k, 0) for k, v in st.drops_by_reason.items() if v - c0[4].get(k, 0)}
        run.latency_us = np.array(log.latency_s) * 1e6
        run.latency_view = "mock's view"
        timing = krc.timing.summary()
        run.notes.append(f"mock cycle: period p99 {timing.get('period_p99_ms', 0):.2f} ms, max "
                         f"{timing.get('period_max_ms', 0):.1f} ms, cycles skipped {timing['cycles_skipped']}, "
                         f"resyncs {timing['resyncs']}, loop errors {krc.loop_errors}")
    finally:
        krc.close()
        peer.stop()
    return run


# ---- the two node processes --------------------------------------------------------------------------

class Observer:
    """A ROS node here: the mock's /fri_mock/status, the bridge's /arm1/fri_status, commands to the bridge."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Float64MultiArray
        from vm_msgs_py.topics import qos_profile
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('fri_loop_bench', context=self.context)
        self.mock: dict = {}
        self.bridge: dict = {}
        self.node.create_subscription(DiagnosticArray, '/fri_mock/status', self._on_mock, qos_profile('default'))
        self.node.create_subscription(DiagnosticArray, '/arm1/fri_status', self._on_bridge, qos_profile('default'))
        self._pub = self.node.create_publisher(Float64MultiArray, '/arm1/velocity_controller/commands',
                                               qos_profile('latest'))
        self._msg = Float64MultiArray
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_mock(self, msg) -> None:
        for s in msg.status:
            if s.name == 'fri_mock/arm1':
                self.mock = {kv.key: kv.value for kv in s.values}

    def _on_bridge(self, msg) -> None:
        self.bridge = {kv.key: kv.value for kv in msg.status[0].values}

    def counters(self) -> tuple:
        m = self.mock
        return (int(m['tx_msr']), int(m['rx_on_time']), int(m['rx_late']), int(m['drops_to_mon']),
                ast.literal_eval(m['drops_by_reason']))   # a dict's repr, written by the mock node

    def command(self, dq: list[float]) -> None:
        self._pub.publish(self._msg(data=dq))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def _stop_process(proc: subprocess.Popen, name: str, run: Run) -> None:
    code, out = stop_process(proc)
    if code != 0:
        run.notes.append(f'{name} exited {code}: {out.strip().splitlines()[-1:] if out else ""}')
    for line in (out or '').splitlines():
        if 'SCHED_FIFO' in line or 'normal scheduling' in line:
            run.notes.append(f'{name}: {line.strip()}')


def run_processes(kind: str, cycle_s: float, seconds: float, realtime: int, move: bool, obs: Observer) -> Run:
    run = Run(kind, cycle_s)
    port, krc_port = free_udp_port(), free_udp_port()
    env = dict(os.environ)
    rt = ['-p', f'realtime_priority:={realtime}']
    fd, latency_file = tempfile.mkstemp(suffix='.npy')
    os.close(fd)
    if kind == 'bridge':
        peer = subprocess.Popen([str(BIN / 'vm-fri-bridge'), '--ros-args', '-r', '__ns:=/arm1', '-p', f'port:={port}',
                                 '-p', f'krc_port:={krc_port}', *rt],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    else:
        peer = subprocess.Popen([sys.executable, __file__, '--echo-server', str(port), latency_file, str(realtime)],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(0.5)   # the peer binds its port (a measurement before that is a miss, nothing more)
    q_init = '[' + ', '.join(f'{q:.3f}' for q in Q_INIT) + ']'
    mock = subprocess.Popen([str(BIN / 'vm-fri-mock'), '--ros-args', '-p', f'cycle_s:={cycle_s}',
                             '-p', f'arm1.local_port:={krc_port}', '-p', f'arm1.remote_port:={port}',
                             '-p', f'arm1.q_init:={q_init}', '-p', 'status_period_s:=0.25', *rt],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    obs.mock, obs.bridge = {}, {}
    try:
        def up():
            for p, name in ((mock, 'vm-fri-mock'), (peer, kind)):
                if p.poll() is not None:
                    raise SystemExit(f'fri_loop: {name} exited {p.returncode}: {p.stdout.read()[-2000:]}')
            m = obs.mock
            return m.get('quality') in ('OK', 'PERFECT') and (kind == 'echo' or m.get('state') == 'CMD')
        wait_until(up, 90.0, f'the {kind} link up through the processes')
        time.sleep(0.3)                           # a fresh status after the switch
        c0, cpu0 = obs.counters(), (cpu_s(mock.pid), cpu_s(peer.pid))
        t0, wall0 = time.monotonic(), time.time_ns()
        next_sample = t0 + SAMPLE_S
        while (now := time.monotonic()) < t0 + seconds:
            if kind == 'bridge' and move:
                obs.command(command(now - t0))
            if now >= next_sample:
                next_sample += SAMPLE_S
                run.quality.append(FriQuality[obs.mock['quality']])
                b = obs.bridge
                if kind == 'bridge' and b.get('answer_latency_median_us'):
                    run.windows_us.append((float(b['answer_latency_median_us']), float(b['answer_latency_p99_us'])))
            time.sleep(1.0 / COMMAND_HZ)
        run.window_s, wall1, run.load_average = time.monotonic() - t0, time.time_ns(), os.getloadavg()[0]
        cpu1, c1 = (cpu_s(mock.pid), cpu_s(peer.pid)), obs.counters()
        run.cpu['vm-fri-mock'] = 100.0 * (cpu1[0] - cpu0[0]) / run.window_s
        run.cpu['vm-fri-bridge' if kind == 'bridge' else 'echo process'] = 100.0 * (cpu1[1] - cpu0[1]) / run.window_s
        run.tx, run.on_time, run.late, run.drops = (c1[i] - c0[i] for i in range(4))
        run.drops_by_reason = {k: v - c0[4].get(k, 0) for k, v in c1[4].items() if v - c0[4].get(k, 0)}
        m = obs.mock
        run.notes.append(f"mock cycle (last 8192): period p99 {m.get('timing.period_p99_ms')} ms, max "
                         f"{m.get('timing.period_max_ms')} ms; cycles skipped {m.get('timing.cycles_skipped')}, "
                         f"resyncs {m.get('timing.resyncs')} since start")
    finally:
        _stop_process(mock, 'vm-fri-mock', run)
        _stop_process(peer, 'vm-fri-bridge' if kind == 'bridge' else 'echo', run)
    if kind == 'echo':
        arrival_ns, latency_ns = np.load(latency_file)
        run.latency_us = latency_ns[(arrival_ns >= wall0) & (arrival_ns <= wall1)] * 1e-3
        run.latency_view = "echo's own: kernel arrival -> sent"
    os.unlink(latency_file)
    return run


# ---- the report ----------------------------------------------------------------------------------------

def _pct(x: float) -> str:
    return f'{100.0 * x:.3f} %'


def _latency(run: Run) -> tuple[str, float | None]:
    if run.latency_us is not None and run.latency_us.size:
        lat = run.latency_us
        med = float(np.median(lat))
        return (f'{med:7.0f} / {np.percentile(lat, 99):7.0f} / {lat.max():7.0f}  ({run.latency_view}, '
                f'{lat.size} answers)'), med
    if run.windows_us:
        w = np.array(run.windows_us)
        med = float(np.median(w[:, 0]))
        return f'{med:7.0f} / {w[:, 1].max():7.0f} / {"n/a":>7}  (bridge\'s own, 1024-answer windows)', med
    return 'n/a', None


def report(bridge: Run, echo: Run, processes: bool) -> None:
    cyc = bridge.cycle_s
    target = TARGET_ON_TIME.get(round(cyc, 4))
    print(f'\n=== cycle {cyc * 1e3:g} ms ' + '=' * 70)
    for run in (bridge, echo):
        name = (f'bridge ({"vm-fri-bridge" if processes else "FriRemote"})' if run.kind == 'bridge'
                else f'baseline (bare UDP echo{" process" if processes else ""})')
        frac = run.on_time / run.tx if run.tx else float('nan')
        verdict = ''
        if target is not None and run.kind == 'bridge':
            verdict = f'   [target >= {100 * target:g} %: {"met" if frac >= target else "MISSED"}]'
        print(f'{name}, {run.window_s:.1f} s')
        print(f'  answered within the cycle  {_pct(frac)}  ({run.on_time} of {run.tx} measurements; late '
              f'{run.late}){verdict}')
        text, _ = _latency(run)
        print(f'  reply latency [us] median / p99 / max  {text}')
        if run.kind == 'bridge' and run.windows_us and run.latency_us is not None:
            w = np.array(run.windows_us)
            print(f"  bridge's own measure (kernel arrival -> sent, 1024-answer windows): median "
                  f'{np.median(w[:, 0]):.0f}, worst window p99 {w[:, 1].max():.0f}')
        if run.quality:
            counts = {q: run.quality.count(q) for q in FriQuality}
            worst = min(run.quality)
            share = ', '.join(f'{q.name} {100 * n / len(run.quality):.1f} % ({n * SAMPLE_S:g} s)'
                              for q, n in sorted(counts.items(), reverse=True) if n)
            ok = '' if run.kind != 'bridge' else \
                f'   [target never below OK: {"met" if worst >= FriQuality.OK else "MISSED"}]'
            print(f'  quality ({len(run.quality)} samples, every {SAMPLE_S:g} s)  min {worst.name}; {share}{ok}')
            print(f'    {"".join(LETTER[q] for q in run.quality)}')
        print(f'  drops to MON  {run.drops}' + (f' {run.drops_by_reason}' if run.drops_by_reason else ''))
        print('  CPU [% of one core]  ' + ', '.join(f'{k} {v:.1f}' for k, v in run.cpu.items()))
        for note in run.notes:
            print(f'  {note}')
        print(f'  load average after the run {run.load_average:.2f} (2-core machine shared with other work)')
    _, b_med = _latency(bridge)
    _, e_med = _latency(echo)
    ratios = []
    if b_med and e_med:
        ratios.append(f'latency median {b_med / e_med:.2f}x')
    key_b = 'vm-fri-bridge' if processes else next(iter(bridge.cpu))
    key_e = 'echo process' if processes else next(iter(echo.cpu))
    if echo.cpu.get(key_e):
        ratios.append(f'CPU ({key_b} / {key_e}) {bridge.cpu[key_b] / echo.cpu[key_e]:.2f}x')
    if not processes:
        ratios.append(f'bridge - echo CPU {bridge.cpu[key_b] - echo.cpu[key_e]:.1f} % of a core')
    print('bridge / baseline  ' + '; '.join(ratios))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='[s] each bridge run (the echo: a quarter, >= 5 s)')
    parser.add_argument('--cycles', type=float, nargs='+', default=[0.001, 0.002], help='[s] mock cycle times')
    parser.add_argument('--processes', action='store_true', help='vm-fri-mock and vm-fri-bridge as node processes')
    parser.add_argument('--realtime', type=int, nargs='?', const=80, default=0, metavar='PRIO',
                        help='realtime_priority (SCHED_FIFO) of the FRI threads, default 80 when given')
    parser.add_argument('--hold', action='store_true', help='no velocity commands to the bridge (the watchdog holds)')
    parser.add_argument('--echo-server', nargs=3, metavar=('PORT', 'OUT', 'RT'), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo_server:
        return echo_main(int(args.echo_server[0]), args.echo_server[1], int(args.echo_server[2]))
    echo_s = max(args.seconds / 4.0, 5.0)
    mode = 'two node processes (vm-fri-mock, vm-fri-bridge)' if args.processes else \
        'in-process (KrcServer and FriRemote threads in this process)'
    print(f'FRI loop benchmark: {mode}; bridge {args.seconds:g} s, echo {echo_s:g} s per cycle; '
          f'realtime_priority {args.realtime}; commands {"none" if args.hold else "50 Hz sine on A1"}; '
          f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')
    print(f'this machine, before the runs: {scheduling_lateness()}')
    obs = None
    old_switch = sys.getswitchinterval()
    try:
        if args.processes:
            print(f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}, ROS_AUTOMATIC_DISCOVERY_RANGE LOCALHOST')
            obs = Observer()
        else:
            sys.setswitchinterval(2e-4)                  # as the bridge node does: both FRI threads share the GIL
        for cycle_s in args.cycles:
            runs = {}
            for kind, seconds in (('echo', echo_s), ('bridge', args.seconds)):
                if args.processes:
                    runs[kind] = run_processes(kind, cycle_s, seconds, args.realtime, not args.hold, obs)
                else:
                    runs[kind] = run_inprocess(kind, cycle_s, seconds, args.realtime, not args.hold)
            report(runs['bridge'], runs['echo'], args.processes)
    finally:
        sys.setswitchinterval(old_switch)
        if obs is not None:
            obs.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
