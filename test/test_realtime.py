"""Real-time scheduling of whole node processes: vm-fri-bridge and vm-fri-mock with realtime_priority
put their cyclic thread at that SCHED_FIFO priority (the bridge's is in its FRI process) and every other
thread (executor, DDS, the FRI process's main thread) 5 below, so
that no thread holding the GIL the cyclic one needs waits behind ordinary processes. Real processes:
the test process itself must stay as it is. Where the user may not use SCHED_FIFO, the nodes say so."""

from __future__ import annotations

import os
import pathlib
import sys

import pytest

from integration_support import free_udp_ports
from node_fixtures import fifo_allowed, run_and_watch

BIN = pathlib.Path(sys.executable).parent


@pytest.mark.parametrize('name,priority', [('vm-fri-bridge', 50), ('vm-fri-mock', 60)])
def test_the_cyclic_thread_and_the_rest_of_the_process_run_sched_fifo(name, priority):
    port, remote = free_udp_ports(2)
    extra = ['-p', f'port:={port}'] if name == 'vm-fri-bridge' else ['-p', 'arms:=[arm1]', '-p', f'arm1.remote_port:={remote}']
    cmd = [str(BIN / name), '--ros-args', '-r', '__ns:=/arm1', '-p', f'realtime_priority:={priority}', *extra]
    allowed = fifo_allowed()
    own_policy = os.sched_getscheduler(0)

    def ready(policies) -> bool:
        return len(policies) > 3 and all(p == os.SCHED_FIFO for p, _ in policies.values()) and \
            any(prio == priority for _, prio in policies.values())

    # without the privilege: until the node's DDS threads exist (it is built), then its warning is out
    policies, out, code = run_and_watch(cmd, ready if allowed else lambda p: len(p) > 3)
    assert code == 0, out
    assert os.sched_getscheduler(0) == own_policy          # the test process is untouched
    if allowed:
        assert ready(policies), (policies, out)
        priorities = sorted({prio for _, prio in policies.values()})
        assert priorities == [priority - 5, priority], priorities   # the cyclic thread, and the rest 5 below
    else:
        assert 'keep normal scheduling' in out, out
