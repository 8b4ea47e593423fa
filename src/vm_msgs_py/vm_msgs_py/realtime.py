"""Real-time scheduling for the cyclic threads: a 2 ms cycle must not wait behind Python work.

On a loaded machine the kernel's fair scheduler can keep a runnable thread waiting for several
milliseconds; SCHED_FIFO lets the KRC mock's cycle, the bridge's answer path and the controller's
executor preempt the other processes (the kernel's RT throttling still leaves 5 % to everything
else). Needs root or CAP_SYS_NICE; without it the thread runs as before and the caller says so.
"""

from __future__ import annotations

import os


def make_thread_realtime(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` (1..99) for the calling thread; None on success, else why not."""
    if not 1 <= priority <= 99:
        return f'priority {priority} outside 1..99'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))   # 0: this thread (Linux)
    except (AttributeError, PermissionError, OSError) as exc:
        return f'SCHED_FIFO {priority} refused: {exc}'
    return None
