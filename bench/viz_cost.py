"""What the live view costs the suite (issue 13): the main job without ``--viz``, with ``--viz`` and no
viewer, and with ``--viz`` and a viewer watching every channel, in the same hour on this machine.

Each variant is ``vm-launch`` of the paper's simulation with recording on (``--seconds`` each, 30 by
default), sampled from /proc from 8 s in by bench/main_job.py's sampler (CPU per process, the
controller tick thread's runnable-wait) and scored from its bag (commands, safety stops, grasp
error at every joint state). The viewer is test/foxglove_viewer.py's real WebSocket client. Printed:
each variant's figures, and the controller's CPU and the suite's against the run without a view.

The variants run interleaved, ``--rounds`` times each (2 by default), so the spread between rounds
of one variant shows what differences between variants mean on this machine.

Usage: .venv/bin/python bench/viz_cost.py [--seconds 30] [--rounds 2] [--keep DIR]
Loopback only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private ROS_DOMAIN_ID (random unless set).
"""

from __future__ import annotations

import asyncio
import pathlib
import re
import subprocess
import sys
import threading
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'bench'))
sys.path.insert(0, str(REPO / 'test'))

from _common import run_arguments, run_dir  # noqa: E402
from main_job import SCENARIO, Sampler, bag_figures  # noqa: E402  (sets the loopback environment)

_URL = re.compile(r'Foxglove view of \S+ on (ws://[0-9.]+:\d+)')
VIEW_TOPICS = ['/scene/transforms', '/scene/entities', '/scene/errors']


def watch(log: pathlib.Path, seconds: float, received: list) -> None:
    """Find the view's URL in the launch's output, then watch every channel for ``seconds``."""
    from foxglove_viewer import ViewerLog, view
    deadline = time.monotonic() + 60.0
    url = None
    while url is None and time.monotonic() < deadline:
        match = _URL.search(log.read_text() if log.exists() else '')
        url = match.group(1) if match else None
        time.sleep(0.2)
    if url is None:
        return
    viewer = ViewerLog()
    asyncio.run(view(url, VIEW_TOPICS, viewer, seconds=seconds))
    received.extend(viewer.received)


def run_variant(name: str, extra: list[str], seconds: float, base: pathlib.Path, viewer: bool) -> dict:
    run_dir = base / name
    log = base / f'{name}.log'
    cmd = [str(REPO / '.venv' / 'bin' / 'vm-launch'), str(SCENARIO), '--duration', f'{seconds:g}',
           '--record', str(run_dir), *extra]
    print(f'[viz_cost] {name}: {" ".join(cmd)}', flush=True)
    received: list = []
    with open(log, 'w') as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=REPO)
        sampler = Sampler(proc.pid, until_s=seconds)
        sampler.start()
        watcher = threading.Thread(target=watch, args=(log, seconds + 5.0, received), daemon=True) if viewer else None
        if watcher:
            watcher.start()
        code = proc.wait()
        sampler.stop.set()
        if watcher:
            watcher.join(timeout=10.0)
    if code != 0:
        raise SystemExit(f'[viz_cost] {name}: vm-launch exited {code}; see {log}')
    procs = sampler.figures()
    fig = bag_figures(run_dir, run_dir / 'plots')
    transforms = [r for r in received if r.topic == '/scene/transforms']
    view_hz = (len(transforms) - 1) / (transforms[-1].received_s - transforms[0].received_s) if len(transforms) > 1 else 0.0
    ctrl = procs.get('vm-controller', {})
    return {'suite': sum(p['cpu'] for p in procs.values()), 'procs': procs,
            'controller': ctrl.get('cpu', float('nan')), 'tick_wait': ctrl.get('main_wait', float('nan')),
            'viz': procs.get('vm-viz', {}).get('cpu', 0.0),
            'commands_hz': min(fig['rates_hz'].get(f'/{a}/velocity_controller/commands', 0.0) for a in ('arm1', 'arm2')),
            'stops': fig.get('safety_stops'), 'grasp_rms_mm': 1e3 * fig['metrics'].get('grasp_position_rms_m', float('nan')),
            'grasp_max_mm': 1e3 * fig['metrics'].get('grasp_position_max_m', float('nan')), 'view_hz': view_hz}


def main() -> int:
    args = run_arguments(__doc__, seconds=30.0, seconds_help='per variant', rounds=2,
                         keep='directory for the runs (default: a temp dir)').parse_args()
    base = run_dir(args.keep, 'vm-viz-cost-')
    variants = [('no_view', [], False), ('view_no_viewer', ['--viz', '--viz-port', '0'], False),
                ('view_watched', ['--viz', '--viz-port', '0'], True)]
    runs: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
    for k in range(args.rounds):
        for name, extra, viewer in variants:
            runs[name].append(run_variant(f'{name}_{k + 1}', extra, args.seconds, base, viewer))
    print(f'[viz_cost] {args.seconds:g} s each, {args.rounds} rounds interleaved, recording on, steady state '
          f'from 8 s ({base}):')
    print(f"  {'variant':<18} {'suite CPU':>10} {'controller':>11} {'tick wait':>10} {'vm-viz':>7} "
          f"{'commands':>9} {'stops':>6} {'grasp RMS/max':>15} {'view':>8}")
    for name, rs in runs.items():
        for k, r in enumerate(rs, start=1):
            print(f"  {f'{name} {k}':<18} {r['suite']:>8.0f} % {r['controller']:>9.1f} % {r['tick_wait']:>8.1f} % "
                  f"{r['viz']:>5.1f} % {r['commands_hz']:>6.1f} Hz {r['stops']!s:>6} "
                  f"{r['grasp_rms_mm']:>6.3f}/{r['grasp_max_mm']:.3f} mm {r['view_hz']:>5.1f} Hz")

    def mean(name: str, key: str) -> float:
        return sum(r[key] for r in runs[name]) / len(runs[name])

    def spread(name: str, key: str) -> float:
        return max(r[key] for r in runs[name]) - min(r[key] for r in runs[name])

    for name in ('view_no_viewer', 'view_watched'):
        print(f"  {name}: controller CPU x{mean(name, 'controller') / mean('no_view', 'controller'):.2f} of no_view "
              f"(rounds of no_view differ by {spread('no_view', 'controller'):.1f} points); suite "
              f"{mean(name, 'suite') - mean('no_view', 'suite'):+.1f} points, {mean(name, 'viz'):.1f} of them vm-viz "
              f"(rounds of no_view differ by {spread('no_view', 'suite'):.1f})")
        threads = sorted(runs[name][-1]['procs'].get('vm-viz', {}).get('threads', {}).values(), key=lambda t: -t[0])
        print(f'    vm-viz threads: ' + ', '.join(f'{n} {c:.1f}' for c, _, n in threads if c >= 0.2))
    print('  targets: controller CPU unchanged (x1.00 within the run-to-run spread), commands >= 485 Hz, 0 stops, '
          'view >= 20 Hz')
    return 0


if __name__ == '__main__':
    sys.exit(main())
