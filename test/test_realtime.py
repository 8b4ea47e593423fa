"""Real-time scheduling of whole node processes: vm-fri-bridge and vm-fri-mock with realtime_priority
put their cyclic thread at that SCHED_FIFO priority and every other thread (executor, DDS) 5 below, so
that no thread holding the GIL the cyclic one needs waits behind ordinary processes. Real processes:
the test process itself must stay as it is. Where the user may not use SCHED_FIFO, the nodes say so."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from integration_support import free_udp_ports
from node_fixtures import fifo_allowed

BIN = pathlib.Path(sys.executable).parent


def thread_policies(pid: int) -> dict[int, tuple[int, int]]:
    """thread id -> (policy, priority) of every thread of a process."""
    out = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            out[int(tid)] = (os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority)
        except (ProcessLookupError, OSError):
            continue
    return out


def run_and_watch(cmd: list[str], ready) -> tuple[dict[int, tuple[int, int]], str, int]:
    """Start cmd, wait until ready(policies) (at most 60 s), stop it with SIGINT: (policies, output, exit code)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    policies: dict = {}
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            policies = thread_policies(proc.pid)
            if ready(policies):
                break
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=30)[0]
    return policies, out, proc.returncode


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
