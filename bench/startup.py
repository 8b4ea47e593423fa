"""Start-up of the main job: when the arms first move, and whether a late DDS match stalls a stream
after that (a safety stop at start-up), with the controller waiting for discovery to settle
(``discovery_settle_s``, its default) and without (0).

Each round runs ``vm-launch`` of the paper's simulation for ``--seconds`` (12 by default) with
recording, once per variant, interleaved. From the launch output: the KRC mock's start and the
controller's first motion; from the bag: every silence of more than 80 ms in the arms' joint
states or the odometry (receive times), placed against the mock's start. Printed per run, then per
variant: the first motion's delay, the stalls that came after it, the safety stops.

Usage: .venv/bin/python bench/startup.py [--rounds 5] [--seconds 12] [--keep DIR]
Loopback only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private ROS_DOMAIN_ID (random unless set).
"""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

import numpy as np

from _common import loopback, run_arguments, run_dir

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENARIO = REPO / 'config' / 'scenarios' / 'sim_lwr_pa10_mobile.yaml'
GAP_S = 0.08
_MOCK = re.compile(r'\[(\d+\.\d+)\] \[fri_mock\]: KRC mock running')
_MOTION = re.compile(r'\[(\d+\.\d+)\] \[vm_controller\]: both arms fresh and in command mode: commands fade in\n')
_STOPS = re.compile(r'safety stops: (\d+)')


def run_once(bag: pathlib.Path, seconds: float, sets: list[str]) -> dict:
    from vm_control.metrics.run_data_bag import run_from_bag
    cmd = [str(REPO / '.venv' / 'bin' / 'vm-launch'), str(SCENARIO), '--duration', f'{seconds:g}', '--record', str(bag)]
    cmd += [arg for s in sets for arg in ('--set', s)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    out = done.stdout + done.stderr
    mock, motion, stops = _MOCK.search(out), _MOTION.search(out), _STOPS.search(out)
    if done.returncode != 0 or not (mock and motion and stops):
        raise SystemExit(f'[startup] {bag.name}: vm-launch exited {done.returncode}; its output ends:\n{out[-3000:]}')
    mock_s = float(mock.group(1))
    run = run_from_bag(bag)
    gaps = []
    for name, series in (('arm1', run.joints.get('arm1')), ('arm2', run.joints.get('arm2')), ('odom', run.base_odom)):
        if series is None:
            continue
        dt = np.diff(series.t)
        gaps += [(name, float(dt[i]), run.start_ns * 1e-9 + float(series.t[i]) - mock_s) for i in np.flatnonzero(dt > GAP_S)]
    return {'motion_s': float(motion.group(1)) - mock_s, 'gaps': gaps, 'stops': int(stops.group(1))}


def main() -> int:
    loopback()
    args = run_arguments(__doc__, rounds=5, seconds=12.0,
                         keep='directory for the runs (default: a temp dir)').parse_args()
    base = run_dir(args.keep, 'vm-startup-')
    from vm_control.nodes.controller_setup import DISCOVERY_SETTLE_S
    variants = {f'settle {DISCOVERY_SETTLE_S:g} s (default)': [],
                'settle 0 s': ['vm_controller.discovery_settle_s:=0.0']}
    results: dict[str, list[dict]] = {name: [] for name in variants}
    for k in range(args.rounds):
        for v, (name, sets) in enumerate(variants.items()):
            r = run_once(base / f'v{v}_{k + 1}', args.seconds, sets)
            results[name].append(r)
            gaps = ', '.join(f'{n} {1e3 * d:.0f} ms at {t:+.2f} s' for n, d, t in r['gaps']) or 'none'
            print(f'[startup] {name}, run {k + 1}: first motion {r["motion_s"]:.2f} s after the mock started; '
                  f'stops {r["stops"]}; silences > {1e3 * GAP_S:.0f} ms: {gaps}', flush=True)
    print(f'[startup] {args.rounds} runs each, {args.seconds:g} s, interleaved ({base}):')
    for name, rs in results.items():
        motion = [r['motion_s'] for r in rs]
        after = [(n, d) for r in rs for n, d, t in r['gaps'] if t >= r['motion_s']]
        print(f'  {name:<24} first motion {min(motion):.2f}-{max(motion):.2f} s after the mock; stalls after it: '
              f'{len(after)} (longest {1e3 * max((d for _, d in after), default=0.0):.0f} ms); '
              f'safety stops {sum(r["stops"] for r in rs)} in {len(rs)} runs')
    return 0


if __name__ == '__main__':
    sys.exit(main())
