"""The FRI remote in a process of its own, so nothing the ROS side does can delay an answer.

Why: the bridge node used to run :class:`~vm_fri_mock.bridge.remote.FriRemote`'s thread in the
node's process. rclpy's ``publish`` holds the GIL while Fast DDS writes, and that write can wait
on the writer's lock for tens, once 340 ms (py-spy and faulthandler dumps of the bridge during a
command flood and at start-up): every thread of the process waited with it, so the KRC got its
answer late, the link quality dipped below OK and the arms left command mode. A process has its
own GIL: here the FRI thread only ever waits for its UDP socket.

:class:`RemoteProcess` (the node's side) starts ``python -m vm_fri_mock.fri_process``
with two AF_UNIX SOCK_SEQPACKET socket pairs (ordered, reliable, one message per send):

* ``commands`` (node -> FRI process): ``C`` a velocity command with its receive time, ``R`` a
  rejected one (count it, hold). The FRI thread drains it without blocking right before each
  answer, as it took the ROS subscription before.
* ``link`` (both ways): the FRI process sends ``Y`` one record per answered measurement (what the
  node publishes: stamp, positions, velocity, torques, wrench, a sequence number so a lost record
  is counted) and ``S`` a :class:`RemoteStatus` at ``status_rate_hz`` and at once on a change; the
  node sends ``A`` auto_command changes. The FRI process never blocks on a send: a node that
  stalls finds its records queued (``BACKLOG`` of them, 10 s at 500 Hz) when it wakes up.

The FRI process ends when the node closes the link (or dies: the kernel closes it); it ignores
SIGINT so that a Ctrl-C to the process group lets the node stop it in order.
"""

from __future__ import annotations

import collections
import gc
import pickle
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from vm_fri_mock.bridge.command_guard import CommandGuard
from vm_fri_mock.bridge.compliance import CompliancePolicy
from vm_fri_mock.bridge.errors import BridgeConfigError, CommandRejectedError, RemoteProcessError
from vm_fri_mock.bridge.remote import Cycle, FriRemote, RemoteConfig, RemoteStatus
from vm_fri_mock.fri import LBR_MNJ
from vm_msgs_py.realtime import name_this_thread, realtime_rest_of_process

__all__ = ['CycleRecord', 'RemoteProcess', 'RemoteProcessError']

BACKLOG = 5000                  # records the FRI process keeps for a node that does not read
DRAIN_MAX = 64                  # command messages taken per answer
START_TIMEOUT_S = 60.0          # a loaded machine may take long to start a Python process
_HEAD = struct.Struct('<c3xIqB7x')                   # type, record seq, stamp [ns], flags
_N_VALUES = 4 * LBR_MNJ + 6                           # q, dq, tau, tau_ext (7 each), wrench (6)
_RECORD_SIZE = _HEAD.size + 8 * _N_VALUES
_COMMAND = struct.Struct(f'<c7xq{LBR_MNJ}d')          # 'C', receive time [monotonic ns], dq [rad/s]
_HAS_DQ, _CHANGED, _COMMAND_MODE = 1, 2, 4
_MAX_MESSAGE = 64 * 1024


@dataclass(frozen=True, slots=True)
class CycleRecord:
    """One answered measurement as the node publishes it (arrays are read-only views)."""

    seq: int                      # record number, from 0 (a gap is a record the node never got)
    stamp_ns: int                 # receive time [ns since epoch]
    q: np.ndarray                 # msr_jnt_pos [rad]
    dq: Optional[np.ndarray]      # measured velocity [rad/s]; None until two measurements
    tau: np.ndarray               # msr_jnt_trq [Nm]
    tau_ext: np.ndarray           # est_ext_jnt_trq [Nm]
    wrench: np.ndarray            # est_ext_tcp_ft, FRI order Fx Fy Fz Tz Ty Tx
    command_mode: bool
    changed: bool                 # state, quality, control or command request changed


def _decode_record(buf: bytes) -> CycleRecord:
    _, seq, stamp_ns, flags = _HEAD.unpack_from(buf)
    v = np.frombuffer(buf, np.float64, _N_VALUES, _HEAD.size)
    n = LBR_MNJ
    return CycleRecord(seq, stamp_ns, v[:n], v[n:2 * n] if flags & _HAS_DQ else None, v[2 * n:3 * n],
                       v[3 * n:4 * n], v[4 * n:], bool(flags & _COMMAND_MODE), bool(flags & _CHANGED))


class RemoteProcess:
    """The node's handle on the FRI process of one arm: submit commands, read records and status.

    Args mirror :class:`FriRemote`'s; ``on_record`` and ``on_status`` are called in the handle's
    own thread (``fri-link``, from :meth:`start`), in the order the FRI process sent them;
    ``poll_commands`` is called there too, on every record and every ``poll_s`` between records,
    to submit what arrived; ``on_exit`` there once if the FRI process ends unasked.

    Raises:
        BridgeConfigError naming a bad setting, OSError if the port cannot be bound,
        RemoteProcessError if the process does not start.
    """

    def __init__(self, config: RemoteConfig, guard: CommandGuard, compliance: Optional[CompliancePolicy],
                 on_record: Callable[[CycleRecord], None], on_status: Callable[[RemoteStatus], None],
                 poll_commands: Callable[[], None], on_exit: Callable[[str], None],
                 status_rate_hz: float = 10.0, poll_s: float = 6e-4) -> None:
        self.config = config
        self.on_record, self.on_status, self.poll_commands, self.on_exit = on_record, on_status, poll_commands, on_exit
        self.poll_s = poll_s
        self._auto = bool(config.auto_command)
        self.rejected_commands = 0
        self.undelivered_commands = 0      # dropped: the FRI process had not drained ~200 before them
        self.lost_records = 0              # records the FRI process dropped (a node stalled for BACKLOG)
        self.link_errors = 0               # exceptions of the callbacks, counted, never fatal
        self.last_error = ''
        self._status: Optional[RemoteStatus] = None
        self._next_seq = 0
        self._closing = False
        self._thread: Optional[threading.Thread] = None
        self._link, child_link = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._commands, child_commands = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._commands.setblocking(False)
        fds = (child_link.fileno(), child_commands.fileno())
        try:
            self._proc = subprocess.Popen([sys.executable, '-m', 'vm_fri_mock.fri_process', str(fds[0]), str(fds[1])],
                                          pass_fds=fds, stdin=subprocess.DEVNULL)
        finally:
            child_link.close()
            child_commands.close()
        try:
            self._link.send(pickle.dumps((config, guard, compliance, status_rate_hz)))
            self._link.settimeout(START_TIMEOUT_S)
            try:
                reply = pickle.loads(self._link.recv(_MAX_MESSAGE)[1:])
            except (TimeoutError, EOFError, pickle.UnpicklingError) as err:
                raise RemoteProcessError(f'the FRI process did not start: {err or type(err).__name__}') from None
            if reply[0] == 'config':
                raise BridgeConfigError(*reply[1:])
            if reply[0] == 'os':
                raise OSError(reply[1], reply[2])
            _, self.port, self.realtime_error = reply
        except BaseException:
            self.stop()
            raise
        self._link.settimeout(None)

    def start(self) -> RemoteProcess:
        """Start the ``fri-link`` thread (once): the callbacks run from here on; until then the
        FRI process answers and queues its records."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='fri-link', daemon=True)
            self._thread.start()
        return self

    # ---- the command side (the fri-link thread, or any one thread) ----

    def submit_velocity(self, dq: np.ndarray, received_mono_ns: int) -> None:
        """Forward a checked command (7 finite velocities [rad/s]) received at ``received_mono_ns``."""
        self._send_command(_COMMAND.pack(b'C', received_mono_ns, *dq))

    def reject(self, error: Exception) -> None:
        """The arm holds and the FRI process counts a command the node refused."""
        self.rejected_commands += 1
        self._send_command(b'R' + str(error).encode()[:4096])

    def _send_command(self, message: bytes) -> None:
        try:
            self._commands.send(message)
        except BlockingIOError:      # no measurements for a while: the watchdog holds the arm anyway
            self.undelivered_commands += 1
        except OSError as err:
            if not self._closing:
                self.link_errors += 1
                self.last_error = f'command to the FRI process: {err}'

    @property
    def auto_command(self) -> bool:
        return self._auto

    @auto_command.setter
    def auto_command(self, value: bool) -> None:
        self._auto = bool(value)
        self._link.send(b'A' + (b'1' if value else b'0'))

    def status(self) -> Optional[RemoteStatus]:
        """The newest status the FRI process sent (at status_rate_hz and on every change)."""
        return self._status

    # ---- lifecycle ----

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask the FRI process to stop answering and hand over what it holds (every record, the last
        status), read all of it, let it exit. Idempotent."""
        if self._closing:
            return
        self._closing = True
        try:
            self._link.send(b'Q')
        except OSError:
            pass                             # already gone
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)     # it reads until the FRI process closes the link
        for sock in (self._commands, self._link):
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        try:
            self._proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        self._commands.close()
        self._link.close()

    def _run(self) -> None:
        link, poll_s = self._link, self.poll_s
        link.settimeout(poll_s)
        while True:
            try:
                buf = link.recv(_MAX_MESSAGE)
            except TimeoutError:
                if not self._closing:
                    self._call(self.poll_commands)
                continue
            except OSError:
                buf = b''
            if not buf:
                if not self._closing:
                    code = self._proc.wait()
                    self.on_exit(f'the FRI process ended (exit code {code})')
                return
            kind = buf[:1]
            if kind == b'Y':
                if not self._closing:
                    self._call(self.poll_commands)  # first: the next answer gets the newest command
                record = _decode_record(buf)
                if record.seq != self._next_seq:
                    self.lost_records += (record.seq - self._next_seq) & 0xFFFFFFFF
                self._next_seq = record.seq + 1
                self._call(self.on_record, record)
            elif kind == b'S':
                self._status = pickle.loads(buf[1:])
                self._call(self.on_status, self._status)

    def _call(self, fn: Callable, *args) -> None:
        try:
            fn(*args)
        except Exception as err:   # noqa: BLE001 -- a publishing failure must not stop the link
            self.link_errors += 1
            self.last_error = f'{getattr(fn, "__name__", fn)}: {type(err).__name__}: {err}'


# ---------------------------------------------------------------- the FRI process


class _Sender:
    """Non-blocking sends on the link, queued (up to BACKLOG) while the node does not read.

    Corked until :meth:`uncork` sends the start-up reply: records of a KRC that was already sending
    follow it, none is lost."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.pending: collections.deque[bytes] = collections.deque(maxlen=BACKLOG)
        self.lock = threading.Lock()       # the FRI thread (records) and the main thread (status)
        self.corked = True

    def uncork(self, first: bytes) -> None:
        with self.lock:
            self.pending.appendleft(first)
            self.corked = False
        self.send(None)

    def send(self, message: Optional[bytes]) -> None:
        with self.lock:
            pending = self.pending
            if message is not None:
                pending.append(message)
            if self.corked:
                return
            try:
                while pending:
                    self.sock.send(pending[0])
                    pending.popleft()
            except BlockingIOError:
                pass                       # kept; sent with the next message

    def flush(self, timeout_s: float) -> None:
        """Send everything queued, waiting for the reader (the senders have stopped)."""
        self.sock.settimeout(timeout_s)
        try:
            while self.pending:
                self.sock.send(self.pending.popleft())
        except OSError:
            pass                           # the node is gone or does not read: nothing to hand to


class _FriProcess:
    """The remote, its hooks and the main thread's loop (auto_command, periodic status)."""

    def __init__(self, link: socket.socket, commands: socket.socket) -> None:
        self.link, self.commands = link, commands
        config, guard, compliance, status_rate_hz = pickle.loads(link.recv(_MAX_MESSAGE))
        self.period_s = 1.0 / status_rate_hz
        self.seq = 0
        self.record = bytearray(_RECORD_SIZE)
        self.values = np.frombuffer(self.record, np.float64, _N_VALUES, _HEAD.size)
        link.setblocking(False)
        self.sender = _Sender(link)
        self.remote = FriRemote(config, guard, compliance, on_cycle=self._on_cycle, take_commands=self._take_commands)

    def _take_commands(self) -> None:        # FRI thread, before each answer
        """What the node sent since the last answer, in order; at most DRAIN_MAX messages, so that
        a sender faster than this loop cannot keep the answer waiting (the node sends one command
        per poll; the rest waits for the next cycle, and the watchdog judges its age)."""
        remote, recv = self.remote, self.commands.recv
        for _ in range(DRAIN_MAX):
            try:
                msg = recv(_MAX_MESSAGE)
            except BlockingIOError:
                return
            if not msg:
                return
            if msg[:1] == b'C':
                _, received_ns, *dq = _COMMAND.unpack(msg)
                try:
                    remote.submit_velocity(dq, received_ns)
                except CommandRejectedError:
                    pass                     # counted and held by the remote
            else:
                remote.reject(ValueError(msg[1:].decode(errors='replace')))   # the node's words

    def _on_cycle(self, cycle: Cycle) -> None:   # FRI thread, after the answer went out
        data, v, n = cycle.msr.data, self.values, LBR_MNJ
        flags = (_HAS_DQ if cycle.dq_msr is not None else 0) | (_CHANGED if cycle.changed else 0) \
            | (_COMMAND_MODE if cycle.command_mode else 0)
        _HEAD.pack_into(self.record, 0, b'Y', self.seq & 0xFFFFFFFF, cycle.stamp_ns, flags)
        v[:n] = data.msr_jnt_pos
        if cycle.dq_msr is not None:
            v[n:2 * n] = cycle.dq_msr
        v[2 * n:3 * n] = data.msr_jnt_trq
        v[3 * n:4 * n] = data.est_ext_jnt_trq
        v[4 * n:] = data.est_ext_tcp_ft
        self.seq += 1
        self.sender.send(bytes(self.record))
        if cycle.changed:
            self._send_status()

    def _send_status(self) -> None:
        self.sender.send(b'S' + pickle.dumps(self.remote.status(), pickle.HIGHEST_PROTOCOL))

    def serve(self) -> bool:
        """Until the node asks to quit (True) or closes the link (False): its requests, and the
        status every period."""
        link, next_status = self.link, time.monotonic()
        poller = select.poll()                 # the link stays non-blocking: the FRI thread sends on it
        poller.register(link, select.POLLIN)
        while True:
            wait = next_status - time.monotonic()
            if wait <= 0.0:
                self.sender.send(None)         # what a stalled node left queued, without waiting for a cycle
                self._send_status()
                next_status += self.period_s * (1 + int(-wait / self.period_s))
                continue
            if not poller.poll(wait * 1e3):
                continue
            try:
                msg = link.recv(_MAX_MESSAGE)
            except BlockingIOError:
                continue
            except OSError:
                msg = b''
            if not msg or msg[:1] == b'Q':
                return bool(msg)
            if msg[:1] == b'A':
                self.remote.auto_command = msg[1:2] == b'1'


def child_main(link_fd: int, commands_fd: int) -> int:
    """The FRI process (``python -m vm_fri_mock.fri_process LINK_FD COMMANDS_FD``); its exit code."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the node stops this process, in order
    link = socket.socket(fileno=link_fd)
    commands = socket.socket(fileno=commands_fd)
    commands.setblocking(False)
    name_this_thread('fri-process')
    try:
        fri = _FriProcess(link, commands)
    except BridgeConfigError as err:
        link.send(b'K' + pickle.dumps(('config', err.name, err.value, err.reason)))
        return 2
    except OSError as err:
        link.send(b'K' + pickle.dumps(('os', err.errno, err.strerror or str(err))))
        return 2
    sys.setswitchinterval(2e-4)      # the FRI thread gets the GIL back within a fraction of a cycle
    fri.remote.start()
    time.sleep(0.01)                 # the thread sets its scheduling first thing
    realtime_rest_of_process(fri.remote.config.realtime_priority)   # main and library threads, 5 below
    gc.collect()
    gc.freeze()                      # no full collection over start-up's objects in a 2 ms cycle
    fri.sender.uncork(b'K' + pickle.dumps(('ready', fri.remote.port, fri.remote.realtime_error)))
    asked = False
    try:
        asked = fri.serve()
    finally:
        fri.remote.stop()
        if asked:                    # the node reads to the end: the last records and status
            fri._send_status()
            fri.sender.flush(timeout_s=5.0)
        link.close()
    return 0
