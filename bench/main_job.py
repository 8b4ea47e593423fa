"""The main job's timing and accuracy figures in one run, beside the machine's own (issue 9).

Runs first the machine alone (bench/machine_stalls.py's periodic SCHED_FIFO thread and lone rclpy
500 Hz timer, ``--idle-seconds``), then ``vm-launch`` of the paper's simulation scenario with
recording on (``--seconds``, 60 by default), as a user's ``bash scripts/main.sh`` does. From 8 s
into the run (after start-up) every process of the suite is sampled from /proc: CPU time per
process and per thread, and
for the controller's tick thread (named vm-ticks) the time it spent runnable but waiting for a CPU
Then the bag alone gives the rest: command and joint-state rates, joint states recorded against
the measurements the bridges answered (their last fri_status), safety stops, the FRI link (drops
out of command mode, the worst quality seen), trajectory time against wall time, and the grasp of
arm 2 in arm 1's flange frame at every joint state (vm-plot's metrics.json).

Each figure is printed with its target; the idle machine's figures are printed first, as the
baseline the suite's are read against.

Usage: .venv/bin/python bench/main_job.py [--seconds 60] [--idle-seconds 20] [--keep DIR]
Loopback only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private ROS_DOMAIN_ID (random unless set).
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from _common import loopback, run_arguments  # noqa: E402
loopback()

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'config' / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
TICK_S = 1.0 / os.sysconf('SC_CLK_TCK')
FADE_IN_DONE_S = 2.0      # [s] of trajectory time: the commands' fade-in (resume_ramp_s) is over
sys.path.insert(0, str(REPO / 'bench'))


def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return None


def _stat_fields(text: str) -> list[str]:
    return text[text.rindex(')') + 2:].split()


def process_name(pid: int) -> str:
    """The suite's name of a process: its executable and, for a bridge, the namespace."""
    cmd = (_read(f'/proc/{pid}/cmdline') or '').split('\0')
    exe = next((pathlib.Path(c).name for c in cmd if pathlib.Path(c).name.startswith('vm-')), cmd[0])
    ns = next((c.split(':=')[1].strip('/') for c in cmd if c.startswith('__ns:=')), '')
    return f'{ns}/{exe}' if ns else exe


def sample(pid: int) -> dict[int, tuple[float, float, str]]:
    """tid -> (CPU [s], runnable-wait [s], thread name) of every thread of ``pid``."""
    out = {}
    try:
        tids = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return out
    for tid in tids:
        stat, sched = _read(f'/proc/{pid}/task/{tid}/stat'), _read(f'/proc/{pid}/task/{tid}/schedstat')
        if stat is None or sched is None:
            continue
        f = _stat_fields(stat)
        name = stat[stat.index('(') + 1:stat.rindex(')')]
        out[int(tid)] = ((int(f[11]) + int(f[12])) * TICK_S, int(sched.split()[1]) * 1e-9, name)
    return out


def children(pid: int) -> list[int]:
    found = []
    for tid in os.listdir(f'/proc/{pid}/task'):
        text = _read(f'/proc/{pid}/task/{tid}/children') or ''
        found += [int(c) for c in text.split()]
    return found


def descendants(pid: int) -> list[tuple[int, int]]:
    """(pid, parent pid) of every process below ``pid``, parents first."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop(0)
        try:
            kids = children(parent)
        except OSError:
            continue
        found += [(kid, parent) for kid in kids]
        todo += kids
    return found


class Sampler(threading.Thread):
    """Samples the suite's processes every ``period_s``; keeps the first and last sample of each."""

    def __init__(self, launch_pid: int, until_s: float, period_s: float = 1.0, warm_up_s: float = 8.0) -> None:
        super().__init__(daemon=True)
        self.launch_pid, self.period_s, self.warm_up_s = launch_pid, period_s, warm_up_s
        self.until = time.monotonic() + until_s       # the suite's shutdown (threads ending) is not sampled
        self.first: dict[int, tuple[float, dict]] = {}
        self.last: dict[int, tuple[float, dict]] = {}
        self.names: dict[int, str] = {}
        self.stop = threading.Event()

    def run(self) -> None:
        if self.stop.wait(self.warm_up_s):      # start-up (imports, discovery) is not the steady state
            return
        while not self.stop.wait(self.period_s) and time.monotonic() < self.until:
            now = time.monotonic()
            for pid, parent in descendants(self.launch_pid) if os.path.exists(f'/proc/{self.launch_pid}') else []:
                threads = sample(pid)
                if not threads:
                    continue
                if pid not in self.names:   # a node's own helper process (the bridge's FRI process) by its parent
                    comm = (_read(f'/proc/{pid}/comm') or '?').strip()
                    self.names[pid] = process_name(pid) if parent == self.launch_pid else \
                        f'{self.names.get(parent, parent)}:{comm}'

                self.first.setdefault(pid, (now, threads))
                self.last[pid] = (now, threads)

    def figures(self) -> dict:
        """Per process: CPU share [% of one core] over its sampled span, per thread; the main
        thread's runnable-wait share."""
        out = {}
        for pid, (t1, last) in self.last.items():
            t0, first = self.first[pid]
            span = t1 - t0
            if span < 5.0:
                continue
            threads = {}
            for tid, (cpu, wait, name) in last.items():
                c0, w0, _ = first.get(tid, (0.0, 0.0, name))
                threads[tid] = (100 * (cpu - c0) / span, 100 * (wait - w0) / span, name)
            # the thread that runs the control ticks: vm-ticks where there is one, else the main thread
            ticks = next((t for t in threads.values() if t[2] == 'vm-ticks'), threads.get(pid, (0, 0, '')))
            figure = {'cpu': sum(c for c, _, _ in threads.values()), 'threads': threads,
                      'main_wait': ticks[1], 'main_cpu': ticks[0], 'span_s': span}
            name = self.names[pid]
            if name not in out or out[name]['span_s'] < span:   # a short-lived namesake (a probe) is not the node
                out[name] = figure
        return out


def machine_alone(seconds: float) -> dict:
    """bench/machine_stalls.py's figures: FIFO thread gaps of >= 3 periods per minute, lone rclpy timer rate."""
    import machine_stalls as ms
    period = 0.002
    late, _ = ms.lateness(seconds, period, 50)
    gaps = int(np.count_nonzero(late + period >= 3 * period))   # as machine_stalls.report counts them
    ticks = ms.rclpy_timer_ticks(seconds, period)
    return {'fifo_gaps_per_min': gaps * 60.0 / seconds, 'fifo_late_max_ms': float(late.max() * 1e3),
            'rclpy_timer_hz': (len(ticks) - 1) / (ticks[-1] - ticks[0]) if len(ticks) > 1 else 0.0,
            'python_mloops_per_s': python_speed()}


def python_speed(seconds: float = 2.0) -> float:
    """[million loop iterations / s] of a bare Python loop: this host's speed drifts by the hour
    (the same suite measured 159 % and 184 % of a core three hours apart), so say how fast it was."""
    end, n = time.perf_counter() + seconds, 0
    while time.perf_counter() < end:
        for _ in range(10_000):
            pass
        n += 1
    return n * 10_000 / seconds / 1e6


def bag_figures(bag: pathlib.Path, plots: pathlib.Path) -> dict:
    from rclpy.serialization import deserialize_message
    from vm_control.bag import BagReader
    from vm_msgs_py.topics import CONTROLLER_ERROR_FIELDS, msg_class
    fields = [n for n, _ in CONTROLLER_ERROR_FIELDS]
    out: dict = {'rates_hz': {}, 'counts': {}, 'fri': {}}
    times: dict[str, list[int]] = {}
    errors, statuses = [], {}
    with BagReader(bag) as reader:
        for rec in reader.iter_messages():
            times.setdefault(rec.topic, []).append(rec.log_time_ns)
            if rec.topic == '/vm_controller/errors':
                errors.append((rec.log_time_ns, list(deserialize_message(rec.data, msg_class(rec.type)).data)))
            elif rec.topic.endswith('/fri_status'):
                status = deserialize_message(rec.data, msg_class(rec.type)).status[0]
                values = {kv.key: kv.value for kv in status.values}
                statuses.setdefault(rec.topic.split('/')[1], []).append(values)
    for topic, t in times.items():
        t = np.asarray(t)
        out['counts'][topic] = len(t)
        if len(t) > 1:
            out['rates_hz'][topic] = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)
    for arm, values in statuses.items():
        order = ['UNACCEPTABLE', 'BAD', 'OK', 'PERFECT']
        running = [v for v in values if v.get('command_mode') == 'true']
        out['fri'][arm] = {'answers': int(values[-1]['answers']), 'measurements': int(values[-1]['measurements']),
                           'command_drops': int(values[-1]['command_drops']),
                           'worst_quality_in_command_mode': min((v['quality'] for v in running),
                                                                key=order.index, default='NONE')}
    if errors:
        t = np.array([e[0] for e in errors]) * 1e-9
        rows = np.array([e[1] for e in errors])
        out['safety_stops'] = int(rows[-1, fields.index('safety_stops')])
        out['rejected_inputs'] = int(rows[-1, fields.index('rejected_inputs')])
        if rows.shape[1] > fields.index('trajectory_time'):
            tau = rows[:, fields.index('trajectory_time')]
            moving = tau > FADE_IN_DONE_S     # the fade-in advances the trajectory slower by design
            if moving.sum() > 10:
                tm, taum = t[moving], tau[moving]
                out['trajectory_vs_wall'] = (taum[-1] - taum[0]) / (tm[-1] - tm[0])
            out['bridged_ticks'] = int(rows[-1, fields.index('bridged_ticks')])
    metrics = json.loads((plots / 'metrics.json').read_text())
    out['metrics'] = metrics
    return out


def main() -> int:
    ap = run_arguments(__doc__, seconds=60.0, seconds_help='main job duration',
                       keep='run directory to keep (default: a temp dir)')
    ap.add_argument('--idle-seconds', type=float, default=20.0, help='[s] machine-alone measurement (0: skip)')
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM:=VALUE',
                    help='passed to vm-launch --set (repeatable), to measure a variant')
    ap.add_argument('--threads', action='store_true', help='also print each process\'s threads (CPU, runnable-wait)')
    args = ap.parse_args()

    if args.idle_seconds > 0:
        print(f'[main_job] the machine alone, {args.idle_seconds:g} s (bench/machine_stalls.py) ...', flush=True)
        idle = machine_alone(args.idle_seconds)
        print(f"[main_job] machine alone: SCHED_FIFO 2 ms thread {idle['fifo_gaps_per_min']:.0f} gaps >= 3 periods "
              f"per minute (latest wake {idle['fifo_late_max_ms']:.1f} ms late); lone rclpy 500 Hz timer "
              f"{idle['rclpy_timer_hz']:.0f} Hz; bare Python loop {idle['python_mloops_per_s']:.1f} M/s", flush=True)
    run_dir = args.keep or pathlib.Path(tempfile.mkdtemp(prefix='vm-main-job-')) / 'run'
    launch = [str(REPO / '.venv' / 'bin' / 'vm-launch'), str(SCENARIO), '--duration', f'{args.seconds:g}',
              '--record', str(run_dir), *(x for item in args.set for x in ('--set', item))]
    print(f'[main_job] {" ".join(launch)}', flush=True)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    log = run_dir.parent / f"{run_dir.name}.log"
    with open(log, 'w') as out:
        proc = subprocess.Popen(launch, stdout=out, stderr=subprocess.STDOUT, cwd=REPO)
        sampler = Sampler(proc.pid, until_s=args.seconds)
        sampler.start()
        code = proc.wait()
        sampler.stop.set()
    if code != 0:
        print(f'[main_job] vm-launch exited {code}; its output: {log}', file=sys.stderr)
        return 1
    procs = sampler.figures()
    fig = bag_figures(run_dir, run_dir / 'plots')
    m = fig['metrics']

    def row(name: str, value: str, target: str) -> None:
        print(f'  {name:<58} {value:<34} target {target}')

    print(f'[main_job] {args.seconds:g} s main job, recording on ({run_dir}):')
    total = sum(p['cpu'] for p in procs.values())
    whole = next((line.split(': ')[1].split(' %')[0] for line in log.read_text().splitlines()
                  if 'CPU of the whole launch' in line), '?')
    row('whole-suite CPU (one core = 100 %), steady state', f'{total:.0f} % (' + ', '.join(
        f'{n} {p["cpu"]:.0f}' for n, p in sorted(procs.items(), key=lambda kv: -kv[1]['cpu'])) + ')', '<= 120 %')
    row('  the same over the whole run, start-up included (vm-launch)', f'{whole} %', '')
    if args.threads:
        for n, p in sorted(procs.items(), key=lambda kv: -kv[1]['cpu']):
            busy = sorted(p['threads'].values(), key=lambda t: -t[0])
            print(f'    {n}: ' + ', '.join(f'{name} {cpu:.1f} (wait {wait:.1f})' for cpu, wait, name in busy if cpu >= 0.3))
    ctrl = procs.get('vm-controller')
    if ctrl:
        row('controller tick thread waiting runnable', f'{ctrl["main_wait"]:.1f} % of wall time '
            f'(its CPU {ctrl["main_cpu"]:.0f} %)', '<= 15 %')
    for arm in ('arm1', 'arm2'):
        rate = fig['rates_hz'].get(f'/{arm}/velocity_controller/commands', 0.0)
        row(f'commands in the bag, {arm}', f'{rate:.1f} Hz', '>= 485 Hz')
    for arm, f in sorted(fig['fri'].items()):
        js = fig['counts'].get(f'/{arm}/joint_states', 0)
        # the last fri_status is up to 0.1 s older than the last joint state: compare within that
        row(f'joint states in the bag / answered by the bridge, {arm}',
            f"{js} / {f['answers']} ({100 * js / max(f['answers'], 1):.2f} %)", '100 %')
        row(f'FRI {arm}: answered, drops out of command mode, worst quality',
            f"{100 * f['answers'] / max(f['measurements'], 1):.2f} %, {f['command_drops']}, "
            f"{f['worst_quality_in_command_mode']}", '100 %, 0, >= OK')
    row('safety stops', f"{fig.get('safety_stops')} (bridged ticks {fig.get('bridged_ticks')})", '0')
    if 'trajectory_vs_wall' in fig:
        row(f'trajectory time vs wall clock (from trajectory time {FADE_IN_DONE_S:g} s)', f"{100 * (fig['trajectory_vs_wall'] - 1):+.2f} %", 'within 1 %')
    if 'grasp_samples' in m:
        row('grasp of arm 2 off the commanded circle, every joint state',
            f"RMS {m['grasp_position_rms_m'] * 1e3:.3f} mm, max {m['grasp_position_max_m'] * 1e3:.3f} mm "
            f"({m['grasp_samples']} samples)", 'RMS <= 0.3 mm, max <= 2 mm')
        row('relative orientation of the grasps, every joint state',
            f"max {m['grasp_orientation_max_rad'] * 1e3:.3f} mrad", '<= 2 mrad')
    else:
        print(f"  grasp not scored: {m.get('grasp_not_scored')}")
    print(f'[main_job] bag and plots: {run_dir}; vm-launch output: {log}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
