"""The FRI remote in its own process: the KRC's answers never wait for the ROS side, nothing is lost.

Real UDP sockets on 127.0.0.1, a real child process, the fake KRC of test_fri_bridge. No timing
asserts: what is checked is that every measurement is answered while the node's side is stalled
or stopped, and that every record reaches the node, in order.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from test_fri_bridge import DQ_MAX, Q_MAX, Q_MIN, FakeKrc, wait_for
from vm_fri_mock.bridge import CommandGuard, RemoteConfig, RemoteProcess
from vm_fri_mock.fri import FriState

BIN = os.path.dirname(sys.executable)


class Node:
    """What a node does with the handle: keep every record and status; optionally stall once."""

    def __init__(self, stall_at: int | None = None, stall_s: float = 0.0) -> None:
        self.records, self.statuses, self.exits = [], [], []
        self.stall_at, self.stall_s = stall_at, stall_s
        self.polls = 0

    def on_record(self, record) -> None:
        if len(self.records) == self.stall_at:
            time.sleep(self.stall_s)          # the ROS side stuck in a publish
        self.records.append(record)

    def start(self, **config) -> RemoteProcess:
        return RemoteProcess(RemoteConfig(port=0, **config), CommandGuard(Q_MIN, Q_MAX, DQ_MAX), None,
                             on_record=self.on_record, on_status=self.statuses.append,
                             poll_commands=self._poll, on_exit=self.exits.append).start()

    def _poll(self) -> None:
        self.polls += 1


def _answered(krc: FakeKrc) -> set[int]:
    return {a.head.refl_seq_count for a in krc.answers}


def test_every_measurement_is_answered_while_the_node_side_stalls_and_no_record_is_lost():
    node = Node(stall_at=50, stall_s=0.5)     # 250 cycles of 2 ms without the node reading
    remote = node.start()
    krc = FakeKrc(remote.port)
    try:
        krc.run(400)
        assert set(krc.sent) <= _answered(krc), f'unanswered: {sorted(set(krc.sent) - _answered(krc))[:10]}'
        wait_for(lambda: len(node.records) == 400, what='every record after the stall')
        assert [r.seq for r in node.records] == list(range(400))
        assert remote.lost_records == 0
        np.testing.assert_array_equal(node.records[-1].q, krc.msr.data.msr_jnt_pos.astype(np.float32))   # FRI: float32
        assert node.records[0].dq is None and node.records[1].dq is not None
    finally:
        remote.stop()
        krc.close()
    assert node.exits == []                    # asked to stop: not reported as an exit


def test_stop_hands_over_every_record_and_a_last_status_that_counts_them():
    node = Node()
    remote = node.start()
    krc = FakeKrc(remote.port)
    try:
        krc.run(300)
    finally:
        remote.stop()
        krc.close()
    assert len(node.records) == 300 == len(set(krc.sent))
    last = node.statuses[-1]
    assert last.measurements == last.answers == 300
    assert node.polls > 0


def test_commands_reach_the_arm_and_a_rejected_one_holds_it():
    node = Node()
    remote = node.start()
    krc = FakeKrc(remote.port)
    try:
        krc.msr.intf.state = FriState.CMD
        q0 = krc.exchange().cmd.jnt_pos.copy()
        remote.submit_velocity(np.full(7, 0.1), time.monotonic_ns())
        wait_for(lambda: (krc.exchange().cmd.jnt_pos > q0 + 1e-5).all(), what='the command to move the arm')
        remote.reject(ValueError('NaN at joint 3'))
        wait_for(lambda: krc.exchange() and remote.status().rejected_commands == 1, what='the rejection counted')
        assert remote.status().last_error == 'NaN at joint 3'
        held = krc.exchange().cmd.jnt_pos.copy()
        for _ in range(5):                    # the arm holds where it was
            np.testing.assert_array_equal(krc.exchange().cmd.jnt_pos, held)
    finally:
        remote.stop()
        krc.close()


def test_a_port_in_use_is_an_os_error_and_no_process_is_left():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(('127.0.0.1', 0))
        before = _children()
        with pytest.raises(OSError):
            RemoteProcess(RemoteConfig(port=taken.getsockname()[1]), CommandGuard(Q_MIN, Q_MAX, DQ_MAX), None,
                          on_record=print, on_status=print, poll_commands=lambda: None, on_exit=print)
        assert _children() == before


def _children(pid: int | None = None) -> set[int]:
    pid = os.getpid() if pid is None else pid
    kids: set[int] = set()
    for tid in os.listdir(f'/proc/{pid}/task'):
        with open(f'/proc/{pid}/task/{tid}/children') as f:
            kids |= {int(c) for c in f.read().split()}
    return kids


@pytest.fixture
def bridge_process():
    """A vm-fri-bridge process on a free port with a fake KRC answered by it; (process, KRC)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([os.path.join(BIN, 'vm-fri-bridge'), '--ros-args', '-r', '__ns:=/arm1',
                             '-p', f'port:={port}'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    krc = FakeKrc(port)
    try:
        deadline = time.monotonic() + 60.0
        while True:   # until the process has bound its port
            krc.send()
            if krc.receive(0.2) is not None:
                break
            assert proc.poll() is None, proc.stdout.read()
            assert time.monotonic() < deadline, 'the bridge process never answered'
        yield proc, krc
    finally:
        krc.close()
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
        proc.wait(20)
        proc.stdout.close()


def test_a_bridge_process_answers_asks_for_command_mode_and_exits_cleanly_on_sigterm(bridge_process):
    proc, krc = bridge_process
    krc.run(100)
    wait_for(lambda: len(krc.answers) >= 100, what='answers')
    assert krc.exchange().krl.int_data[0] == 1            # auto_command: it asks KRL for command mode
    proc.terminate()
    assert proc.wait(20) == 0, 'the bridge did not exit cleanly on SIGTERM'


def test_a_stopped_bridge_node_still_answers_every_measurement(bridge_process):
    proc, krc = bridge_process
    os.kill(proc.pid, signal.SIGSTOP)          # the ROS side frozen (a debugger, a stall in DDS)
    try:
        krc.answers.clear()
        krc.sent.clear()
        krc.run(300)
        assert set(krc.sent) <= _answered(krc)
    finally:
        os.kill(proc.pid, signal.SIGCONT)
    proc.terminate()
    assert proc.wait(30) == 0


def test_the_fri_process_ends_with_its_bridge_node_even_when_killed(bridge_process):
    proc, krc = bridge_process
    fri = _children(proc.pid)
    assert len(fri) == 1, 'one FRI process per bridge'
    (fri_pid,) = fri
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(20)
    wait_for(lambda: not os.path.exists(f'/proc/{fri_pid}') or _zombie(fri_pid), 20.0, 'the FRI process to end')
    krc.send()
    assert krc.receive(0.5) is None, 'no one may answer for a dead bridge'


def _zombie(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] == 'Z'
    except OSError:
        return True


def test_a_command_flood_never_holds_up_an_answer():
    """Commands submitted as fast as a thread can, beside the node's own: every measurement is
    still answered and every record handed over (the FRI process drains a bounded number per answer)."""
    node = Node()
    remote = node.start()
    krc = FakeKrc(remote.port)
    stop = threading.Event()

    def flood():
        while not stop.is_set():
            remote.submit_velocity(np.zeros(7), time.monotonic_ns())

    t = threading.Thread(target=flood, daemon=True)
    t.start()
    try:
        krc.run(300)
        assert set(krc.sent) <= _answered(krc)
        wait_for(lambda: len(node.records) == 300, what='every record')
    finally:
        stop.set()
        t.join(5.0)
        remote.stop()
        krc.close()


def test_a_second_source_reaches_the_nodes_status_and_record_as_no_command_mode():
    """The fault is the FRI process's to find; the node learns it from the status (and the records'
    command_mode) that the process sends at once on the change, while the arm already holds."""
    node = Node()
    remote = node.start()
    krc, second = FakeKrc(remote.port), FakeKrc(remote.port)
    try:
        krc.msr.intf.state = FriState.CMD
        q0 = krc.exchange().cmd.jnt_pos.copy()
        remote.submit_velocity(np.full(7, 0.1), time.monotonic_ns() + 10**12)   # fresh for the test's life
        wait_for(lambda: (krc.exchange().cmd.jnt_pos > q0 + 1e-5).all() and node.records[-1].command_mode,
                 what='moving in command mode')
        q_moving = krc.exchange().cmd.jnt_pos.copy()
        second.send()
        q_held = krc.exchange().cmd.jnt_pos
        np.testing.assert_array_equal(q_held, q_moving)      # held from the first foreign measurement on
        wait_for(lambda: node.statuses and node.statuses[-1].source_fault, what='the fault in the status')
        s = node.statuses[-1]
        assert not s.command_mode and s.source_faults == 1 and s.foreign_source == f'127.0.0.1:{second.port}'
        assert not node.records[-1].command_mode
        np.testing.assert_array_equal(krc.exchange().cmd.jnt_pos, q_held)
    finally:
        remote.stop()
        krc.close()
        second.close()
