"""CPU time of running processes from /proc, for the launcher's progress lines and summary.

The targets speak of the suite's CPU share on this machine (percent of one core), so the launcher
reads each child's user + system time while it still runs (a reaped child's times are gone).
"""

from __future__ import annotations

import os

_TICKS_PER_S = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time [s] of a running process; None if it is gone (or /proc is not there)."""
    try:
        with open(f'/proc/{pid}/stat', 'rb') as f:
            stat = f.read()
    except OSError:
        return None
    # the fields after the command name (which may hold spaces and parentheses): utime is field 14
    fields = stat[stat.rindex(b')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS_PER_S
