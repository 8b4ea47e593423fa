"""CPU time of running processes from /proc, for the launcher's progress lines and summary.

The targets speak of the suite's CPU share on this machine (percent of one core), so the launcher
reads each child's user + system time while it still runs (a reaped child's times are gone). A
node's own helper processes (the FRI bridge's FRI process) count with the node: a process's time
includes its live descendants' and its reaped children's (cutime, cstime).
"""

from __future__ import annotations

import os

_TICKS_PER_S = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time [s] of a running process and every process below it; None if it is
    gone (or /proc is not there)."""
    try:
        with open(f'/proc/{pid}/stat', 'rb') as f:
            stat = f.read()
    except OSError:
        return None
    # the fields after the command name (which may hold spaces and parentheses): utime is field 14
    fields = stat[stat.rindex(b')') + 2:].split()
    total = sum(int(f) for f in fields[11:15]) / _TICKS_PER_S     # utime stime cutime cstime
    return total + sum(cpu_seconds(child) or 0.0 for child in _children(pid))


def _children(pid: int) -> list[int]:
    try:
        tids = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return []
    kids: list[int] = []
    for tid in tids:
        try:
            with open(f'/proc/{pid}/task/{tid}/children') as f:
                kids += [int(c) for c in f.read().split()]
        except OSError:
            continue
    return kids
