"""How late this machine wakes a periodic thread: the stalls the suite's timing sees (issue 5).

A thread sleeps to an absolute deadline every period (2 ms: the FRI cycle and the controller's
500 Hz) and records how late it woke, once as a normal thread and once under SCHED_FIFO (as the
KRC mock and the bridges run; skipped with a note without the privilege), with nothing else
running from this script. Prints the lateness distribution, the count of wake-ups later than
one, two and 25 periods (50 ms: the bridges' command watchdog) and, as the figure that matters
for the controller's safety stops, how many gaps of at least ``stale_cycles`` periods a stream
published on this schedule would show per minute -- each would be a safety stop at the default
``stale_cycles = 3``. The nominal period is the baseline the lateness is a ratio against.

Last, an rclpy timer at the same period on the suite's EventsExecutor (the controller's tick source),
alone in this process: the rate it reaches and the share of periods that got no tick (rcl skips a
period it could not call in time, it does not call twice). That bounds the command rate the
controller can publish on this machine.

Usage: .venv/bin/python bench/machine_stalls.py [--seconds S] [--period-ms P] [--stale-cycles N]
Loopback only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private ROS_DOMAIN_ID (random unless set).
"""

from __future__ import annotations

import argparse
import os
import threading
import time

import numpy as np

from _common import loopback  # noqa: E402
loopback()


def lateness(seconds: float, period_s: float, fifo_priority: int | None) -> tuple[np.ndarray, str]:
    """Wake-up lateness [s] of a periodic thread (absolute deadlines, as the KRC mock's cycle)."""
    result: dict = {}

    def loop() -> None:
        note = 'SCHED_OTHER'
        if fifo_priority is not None:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
                note = f'SCHED_FIFO {fifo_priority}'
            except OSError as exc:
                note = f'SCHED_FIFO refused ({exc.strerror}): SCHED_OTHER'
        n = int(seconds / period_s)
        late = np.empty(n)
        deadline = time.monotonic() + period_s
        for k in range(n):
            pause = deadline - time.monotonic()
            if pause > 0.0:
                time.sleep(pause)
            now = time.monotonic()
            late[k] = now - deadline
            deadline += period_s
            if now > deadline:                 # a stall longer than a period: next deadline from now
                deadline = now + period_s
        result['late'], result['note'] = late, note

    thread = threading.Thread(target=loop, name='machine-stalls')
    thread.start()
    thread.join()
    return result['late'], result['note']


def report(label: str, late: np.ndarray, note: str, seconds: float, period_s: float, stale_cycles: int) -> None:
    us = late * 1e6
    per_min = 60.0 / seconds
    gaps = int(np.sum(late + period_s >= stale_cycles * period_s))
    print(f'{label} ({note}): {late.size} wake-ups in {seconds:g} s')
    print(f'  lateness [us]: median {np.median(us):.0f}, p99 {np.percentile(us, 99):.0f}, '
          f'p99.9 {np.percentile(us, 99.9):.0f}, max {us.max():.0f} '
          f'({late.max() / period_s:.1f} periods)')
    print(f'  later than 1 period: {int(np.sum(late > period_s))}, 2 periods: {int(np.sum(late > 2 * period_s))}, '
          f'50 ms: {int(np.sum(late > 0.05))}')
    print(f'  gaps >= {stale_cycles} periods (a safety stop each at stale_cycles = {stale_cycles}): '
          f'{gaps} = {gaps * per_min:.1f} per minute')


def rclpy_timer_ticks(seconds: float, period_s: float) -> np.ndarray:
    """Monotonic times [s] of the callbacks of an rclpy timer spun on the EventsExecutor."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('machine_stalls_timer', context=context)
        ticks: list[float] = []
        node.create_timer(period_s, lambda: ticks.append(time.monotonic()))
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return np.array(ticks)


def report_timer(ticks: np.ndarray, seconds: float, period_s: float, stale_cycles: int) -> None:
    interval = np.diff(ticks)
    missed = int(np.clip(np.round(interval / period_s) - 1, 0, None).sum())
    print(f'rclpy timer on the EventsExecutor: {ticks.size} ticks in {seconds:g} s = '
          f'{ticks.size / seconds:.0f} Hz of {1.0 / period_s:.0f} Hz ({100.0 * ticks.size * period_s / seconds:.1f} %)')
    print(f'  intervals [ms]: median {np.median(interval) * 1e3:.3f}, max {interval.max() * 1e3:.1f}; '
          f'periods without a tick: {missed}; gaps >= {stale_cycles} periods: '
          f'{int(np.sum(interval >= stale_cycles * period_s))}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='per measurement (default 20)')
    parser.add_argument('--period-ms', type=float, default=2.0, help='the period (default 2: 500 Hz)')
    parser.add_argument('--stale-cycles', type=int, default=3, help="the controller's stale_cycles (default 3)")
    args = parser.parse_args()
    period_s = args.period_ms / 1e3
    print(f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; period {args.period_ms:g} ms')
    for label, priority in (('normal thread', None), ('real-time thread', 60)):
        late, note = lateness(args.seconds, period_s, priority)
        report(label, late, note, args.seconds, period_s, args.stale_cycles)
    report_timer(rclpy_timer_ticks(args.seconds, period_s), args.seconds, period_s, args.stale_cycles)


if __name__ == '__main__':
    main()
