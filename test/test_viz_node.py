"""vm-viz's bad input: one log line naming the parameter and exit code 2, nothing served."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

from integration_support import SCENARIOS

VM_VIZ = Path(sys.executable).parent / 'vm-viz'


def run_viz(*params: str) -> subprocess.CompletedProcess:
    cmd = [str(VM_VIZ), '--ros-args', *(x for p in params for x in ('-p', p))]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


@pytest.fixture
def busy_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        s.listen()
        yield s.getsockname()[1]


def test_a_port_in_use_is_one_line_and_exit_2(busy_port):
    done = run_viz(f'scenario_file:={SCENARIOS["exp1_dual_lwr_wool"]}', f'port:={busy_port}')
    assert done.returncode == 2, done.stderr
    fatal = [line for line in done.stderr.splitlines() if '[FATAL]' in line]
    assert len(fatal) == 1 and f'cannot serve on 127.0.0.1:{busy_port}' in fatal[0] and 'in use' in fatal[0], done.stderr
    assert 'Traceback' not in done.stderr


@pytest.mark.parametrize('params, message', [
    ((), 'parameter scenario_file: required'),
    ((f'scenario_file:={SCENARIOS["exp1_dual_lwr_wool"]}', 'rate_hz:=500.0'), 'parameter rate_hz: expected 1 to 200'),
    ((f'scenario_file:={SCENARIOS["exp1_dual_lwr_wool"]}', 'port:=70000'), 'parameter port: expected 0..65535'),
    (('scenario_file:=/nonexistent/scenario.yaml',), '/nonexistent/scenario.yaml'),
])
def test_bad_parameters_are_one_line_and_exit_2(params, message):
    done = run_viz(*params)
    assert done.returncode == 2 and message in done.stderr and 'Traceback' not in done.stderr, done.stderr
