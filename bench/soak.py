"""Experiment 1 for ten minutes with recording: memory, crashes, the FRI link and the bag (issue 10).

Runs ``vm-launch config/scenarios/exp1_dual_lwr_wool.yaml --duration S --record DIR`` (``--minutes``,
10 by default) and samples every process of the suite from /proc every 10 s: resident memory (RSS)
and whether it still runs. Then vm-plot's metrics of the bag. Printed, each with its target:

* memory growth of each process from the end of the warm-up (``--warm-up``, 60 s) to the last
  sample [MB] (<= 5 MB), and the largest RSS;
* processes that ended before the launch did, and vm-launch's exit code (0 crashes, exit 0);
* FRI: measurements answered by each bridge (100 %), drops out of command mode;
* the bag's losses against the publishers' own counts (metrics.json ``losses``: 0), and the
  messages vm-plot had to skip (0).

Usage: .venv/bin/python bench/soak.py [--minutes 10] [--warm-up 60] [--keep DIR]
Loopback only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private ROS_DOMAIN_ID (random unless set).
"""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import tempfile
import time

from _common import loopback, run_arguments  # noqa: E402
loopback()

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'config' / 'scenarios' / 'exp1_dual_lwr_wool.yaml'
sys.path.insert(0, str(REPO / 'bench'))
from main_job import descendants, process_name  # noqa: E402


def rss_mb(pid: int) -> float | None:
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def main() -> int:
    ap = run_arguments(__doc__, keep='run directory to keep (default: a temp dir)')
    ap.add_argument('--minutes', type=float, default=10.0, help='[min] of experiment 1')
    ap.add_argument('--warm-up', type=float, default=60.0, help='[s] before the memory baseline')
    args = ap.parse_args()
    seconds = 60.0 * args.minutes
    run_dir = args.keep or pathlib.Path(tempfile.mkdtemp(prefix='vm-soak-')) / 'run'
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    log = run_dir.parent / f'{run_dir.name}.log'
    cmd = [str(REPO / '.venv' / 'bin' / 'vm-launch'), str(SCENARIO), '--duration', f'{seconds:g}', '--record', str(run_dir)]
    print(f'[soak] {" ".join(cmd)} (output: {log})', flush=True)
    samples: dict[int, list[tuple[float, float]]] = {}
    names: dict[int, str] = {}
    with open(log, 'w') as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=REPO)
        t0 = time.monotonic()
        while proc.poll() is None:
            now = time.monotonic() - t0
            if now < seconds:                        # the shutdown is not sampled
                for pid, parent in descendants(proc.pid):   # the bridges' FRI processes too
                    names.setdefault(pid, process_name(pid) if parent == proc.pid else f'{names.get(parent)}:fri-process')
                    mb = rss_mb(pid)
                    if mb is not None:
                        samples.setdefault(pid, []).append((now, mb))
            if int(now) % 60 == 0 and 1 < now < seconds:
                print(f'[soak] {now / 60:.0f} of {args.minutes:g} min', flush=True)
            time.sleep(10.0 if now < seconds - 10 else 1.0)
        code = proc.returncode
    print(f'[soak] vm-launch exited {code} after {time.monotonic() - t0:.0f} s')
    ended_early = [names[pid] for pid, s in samples.items() if s[-1][0] < seconds - 15.0]
    print(f'  processes that ended before the launch did: {ended_early or "none"}  (target: none)')
    worst = 0.0
    for pid, s in sorted(samples.items(), key=lambda kv: names[kv[0]]):
        base = [mb for t, mb in s if t >= args.warm_up]
        if len(base) < 2:
            continue
        growth = base[-1] - base[0]
        worst = max(worst, growth)
        print(f'  {names[pid]:<22} RSS {base[0]:.1f} -> {base[-1]:.1f} MB after the warm-up '
              f'(growth {growth:+.1f} MB, max {max(mb for _, mb in s):.1f} MB)')
    print(f'  largest growth {worst:+.1f} MB (target <= 5 MB)')
    plots = run_dir / 'plots'
    if not (plots / 'metrics.json').exists():
        subprocess.run([str(REPO / '.venv' / 'bin' / 'vm-plot'), str(run_dir), '--out', str(plots)],
                       stdout=subprocess.DEVNULL, check=False)
    m = json.loads((plots / 'metrics.json').read_text())
    for arm, f in sorted(m.get('fri', {}).items()):
        print(f"  FRI {arm}: {f['answers']}/{f['measurements']} answered "
              f"({100 * f['answers'] / max(f['measurements'], 1):.2f} %), {f['command_drops']} drops out of command mode "
              f'(target 100 %, 0)')
    lost = {f'{arm}/{kind}': c['lost'] for arm, kinds in m.get('losses', {}).items() for kind, c in kinds.items()}
    print(f'  lost from the bag against the publishers\' counts: {lost} (target 0 each); skipped by vm-plot: '
          f"{m.get('skipped_messages') or 'none'}; safety stops {m.get('safety_stops')}")
    return 0 if code == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
