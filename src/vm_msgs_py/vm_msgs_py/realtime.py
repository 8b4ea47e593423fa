"""Real-time scheduling for the cyclic threads: a 2 ms cycle must not wait behind Python work.

On a loaded machine the kernel's fair scheduler can keep a runnable thread waiting for several
milliseconds; SCHED_FIFO lets the KRC mock's cycle, the bridge's answer path and the controller's
executor preempt the other processes (the kernel's RT throttling still leaves 5 % to everything
else). Needs root or CAP_SYS_NICE; without it the thread runs as before and the caller says so.
"""

from __future__ import annotations

import ctypes
import os

_PR_SET_NAME = 15


def name_this_thread(name: str) -> None:
    """Give the calling OS thread a name (``/proc/<pid>/task/<tid>/comm``, top -H, py-spy): per-thread
    CPU accounting finds the cyclic threads by it. Linux keeps 15 bytes; elsewhere nothing happens."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass


def make_thread_realtime(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` (1..99) for the calling thread; None on success, else why not."""
    if not 1 <= priority <= 99:
        return f'priority {priority} outside 1..99'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))   # 0: this thread (Linux)
    except (AttributeError, PermissionError, OSError) as exc:
        return f'SCHED_FIFO {priority} refused: {exc}'
    return None


def make_other_threads_realtime(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` for every thread of this process not already SCHED_FIFO.

    A real-time thread in Python needs the GIL; if another thread of its process holds it and an
    ordinary process preempts that thread, the real-time thread waits a whole scheduler slice (a
    priority inversion: measured, it tripled the controller's stale-state stops). Threads started
    later by these (the executor's timer thread) inherit the policy. None on success, else why not.
    """
    if not 1 <= priority <= 99:
        return f'priority {priority} outside 1..99'
    try:
        tids = [int(tid) for tid in os.listdir('/proc/self/task')]
    except OSError as exc:
        return f'cannot list the threads: {exc}'
    for tid in tids:
        try:
            if os.sched_getscheduler(tid) != os.SCHED_FIFO:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            continue                      # ended meanwhile
        except (PermissionError, OSError) as exc:
            return f'SCHED_FIFO {priority} refused for thread {tid}: {exc}'
    return None


REST_BELOW = 5      # the process's other threads run this far below its real-time thread


def realtime_rest_of_process(priority: int) -> str | None:
    """For a process entry point whose real-time thread runs at ``priority`` (0: none): every other
    thread at ``priority - REST_BELOW``. Not for nodes built inside another program (a test run):
    the whole process would turn real-time. None if done or nothing to do, else why not."""
    if priority <= 0:
        return None
    return make_other_threads_realtime(max(1, priority - REST_BELOW))
