"""Integration, live: a second ``vm-launch`` of a running scenario on the same ports and domain ends by
itself, at once and whole, and the first runs on unharmed.

The first launch (exp1, free FRI ports, --record) runs; 4 s after its KRC mock is up, a second launch of
the same scenario with the same ports starts. Its first node (the KRC mock) cannot bind its ports: the
second ends with exit 1 and one line naming the node and the port ("... port N in use: is another
launch running?"), and none of its other nodes (bridges, controller) starts, so the first cell never
sees a second producer. The first ends at its --duration with exit 0, and its summary shows 0 safety
stops and its grasp and closure figures as usual. Nothing is timed: the assertions are what the
launcher guarantees.
"""

from __future__ import annotations

import subprocess
import threading
import time

import pytest

from integration_support import SCENARIOS, cli_sets, free_udp_ports, port_sets
from node_fixtures import LAUNCH_TIMEOUT_MARGIN_S, vm_launch_command, wait_for

SCENARIO = 'exp1_dual_lwr_wool'
DURATION_S = 20.0
SECOND_AFTER_S = 4.0         # [s] after the first launch's KRC mock is up

pytestmark = pytest.mark.slow


def test_a_second_launch_on_the_same_ports_ends_by_itself_and_the_first_runs_on(tmp_path, ros_domain_id):
    p1, p2 = free_udp_ports(2)
    sets = cli_sets(port_sets(p1, p2))
    scenario = str(SCENARIOS[SCENARIO])
    first = subprocess.Popen([*vm_launch_command(), scenario, '--duration', f'{DURATION_S:g}',
                              '--record', str(tmp_path / 'first'), *sets],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: list[str] = []
    reader = threading.Thread(target=lambda: seen.extend(line.rstrip('\n') for line in first.stdout), daemon=True)
    reader.start()
    try:
        wait_for(lambda: any(line.startswith('[fri_mock] ') and ']: parameters: ' in line for line in seen), 60.0,
                 description="the first launch's KRC mock up")
        time.sleep(SECOND_AFTER_S)
        t_second = time.monotonic()
        second = subprocess.run([*vm_launch_command(), scenario, '--duration', '30', *sets], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, timeout=120)
        second_s = time.monotonic() - t_second
        assert first.wait(timeout=DURATION_S + LAUNCH_TIMEOUT_MARGIN_S + 60) == 0, '\n'.join(seen[-80:])
    finally:
        if first.poll() is None:
            first.kill()
    reader.join(timeout=10)
    out2 = second.stdout.splitlines()
    log2 = [line[len('[vm-launch] '):] for line in out2 if line.startswith('[vm-launch] ')]
    print(f'\n[second launch] exit {second.returncode} after {second_s:.1f} s; its last line: {log2[-1] if log2 else None}')
    assert second.returncode == 1, second.stdout
    assert log2[-1].startswith('FAILED: fri_mock: port ') and log2[-1].endswith(' in use: is another launch running?'), log2
    assert f'ERROR: {log2[-1][len("FAILED: "):]}' in log2, log2
    assert any(str(p) in log2[-1] for p in (p1 + 100, p2 + 100)), log2[-1]   # the mock's pinned ports
    started = [line.split(' (pid')[0][len('started '):] for line in log2 if line.startswith('started ')]
    assert started == ['fri_mock'], log2                               # nothing after the failed node
    assert 'not started (the launch ended first): arm1/fri_bridge, arm2/fri_bridge, vm_controller' in log2, log2
    assert 'Traceback' not in second.stdout

    log1 = [line[len('[vm-launch] '):] for line in seen if line.startswith('[vm-launch] ')]
    summary = log1[log1.index(next(line for line in log1 if line.startswith('summary of '))):]
    print('[first launch] ' + '\n[first launch] '.join(line for line in summary[:8]))
    print('[first launch] ' + next(line for line in log1 if line.startswith('log: ')))
    assert '  safety stops: 0, rejected inputs: 0' in summary, summary
    for start in ('  grasp error at every joint state (', "  task error at the controller's ",
                  "  closure error at the controller's state ticks: max "):
        assert any(line.startswith(start) for line in summary), (start, summary)
    assert 'all stopped cleanly' in log1, log1
    assert not [line for line in seen if 'producers on' in line], 'the first cell saw a second producer'
