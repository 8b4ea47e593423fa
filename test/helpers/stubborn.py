"""A process that does not stop when asked: ignores the signals named on its command line.

    python stubborn.py [--ignore SIGINT,SIGTERM] [--busy] [...]   (extra arguments, e.g. --ros-args, ignored)

Prints 'STUBBORN pid=<pid> ignoring <names>' once and 'tick' every 0.2 s, and 'GOT <signal>' when an
ignored signal arrives; with --busy it spins between ticks (one core's worth of CPU). No ROS: the launcher's stop sequence is what is under test.
"""

from __future__ import annotations

import os
import signal
import sys
import time


def main(argv: list[str]) -> int:
    names = argv[argv.index('--ignore') + 1].split(',') if '--ignore' in argv else []
    for name in names:
        signal.signal(signal.Signals[name], lambda signum, frame: print(f'GOT {signal.Signals(signum).name}'))
    print(f'STUBBORN pid={os.getpid()} ignoring {",".join(names) or "nothing"}', flush=True)
    busy = '--busy' in argv
    while True:
        print('tick', flush=True)
        if busy:
            until = time.monotonic() + 0.2
            while time.monotonic() < until:
                pass
        else:
            time.sleep(0.2)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
