"""A flood of velocity commands must not delay the FRI answer (issue 10, item 3).

The bench plays the KRC of one arm (2 ms cycle, command mode, quality OK, SCHED_FIFO 60 as the
mock's cycle) against a ``vm-fri-bridge``
process (SCHED_FIFO 50 as in the scenarios, ``krc_port`` = the bench's socket) and measures, for
every measurement it sends, the time until the answer that reflects it arrives (its own clock, both
ends on this machine). Three phases of ``--seconds`` each:

* **quiet**: a publisher process sends commands at 500 Hz, as the controller does;
* **flood**: the same process sends ``--flood`` commands (20 000 by default) as fast as it can over
  2 s -- ten a cycle, the case the issue measured: p99 1.0 -> 5.9 ms;
* **after**: 500 Hz again.

Printed per phase: answers / measurements, latency median / p99 / max [ms], and the commands the
publisher sent. The target: the flood's p99 within the quiet phase's p99 + 0.5 ms, every answer
inside its 2 ms cycle. Loopback only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a private ROS_DOMAIN_ID.

Usage: .venv/bin/python bench/command_flood.py [--seconds 4] [--flood 20000]
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np

from _common import loopback  # noqa: E402
loopback()

from vm_fri_mock.fri import FriControl, FriQuality, FriState, MsrDatagram, decode_cmd, encode_msr, next_seq  # noqa: E402

BIN = os.path.dirname(sys.executable)
CYCLE_S = 0.002
PUBLISHER = textwrap.dedent('''
    import sys, time, rclpy
    from std_msgs.msg import Float64MultiArray
    from vm_msgs_py.topics import publisher_qos_profile
    rclpy.init()
    node = rclpy.create_node('flood')
    pub = node.create_publisher(Float64MultiArray, '/flood/velocity_controller/commands', publisher_qos_profile('latest'))
    msg = Float64MultiArray(data=[0.001] * 7)
    phases = [(float(s), int(n)) for s, n in (p.split(':') for p in sys.argv[1:])]   # seconds:count
    time.sleep(2.0)                                   # discovery
    print('ready', flush=True)
    sys.stdin.readline()                              # go
    for seconds, count in phases:
        t0, sent = time.monotonic(), 0
        while sent < count:
            pub.publish(msg)
            sent += 1
            wait = t0 + sent * seconds / count - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        print(f'sent {sent} in {time.monotonic() - t0:.2f} s', flush=True)
    rclpy.shutdown()
''')


def measurement(seq: int) -> bytes:
    m = MsrDatagram()
    m.intf.state, m.intf.quality, m.robot.control, m.robot.power = FriState.CMD, FriQuality.OK, FriControl.JNT_IMP, 0x7F
    m.intf.desired_msr_sample_time = m.intf.desired_cmd_sample_time = CYCLE_S
    m.data.cmd_jnt_pos = m.data.msr_jnt_pos = np.linspace(-0.5, 0.5, 7)
    m.head.send_seq_count = seq
    return encode_msr(m)


def run_krc(sock: socket.socket, bridge: tuple[str, int], seconds: float, seq: int) -> tuple[np.ndarray, int, int]:
    """Measurements every 2 ms for ``seconds``: (latencies [s] of the answered, sent, next seq)."""
    sent_at: dict[int, float] = {}
    latencies = []
    t_next = time.monotonic()
    end = t_next + seconds
    sent = 0
    while time.monotonic() < end:
        seq = next_seq(seq)
        sent_at[seq] = time.monotonic()
        sock.sendto(measurement(seq), bridge)
        sent += 1
        t_next += CYCLE_S
        while True:                                   # answers until the next measurement is due
            timeout = t_next - time.monotonic()
            if timeout <= 0:
                break
            sock.settimeout(timeout)
            try:
                data = sock.recv(2048)
            except TimeoutError:
                break
            t = time.monotonic()
            refl = decode_cmd(data).head.refl_seq_count
            if refl in sent_at:
                latencies.append(t - sent_at.pop(refl))
    return np.array(latencies), sent, seq


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--krc-priority', type=int, default=60,
                    help="SCHED_FIFO priority of this process's KRC loop, as the mock's (0: normal scheduling)")
    ap.add_argument('--seconds', type=float, default=4.0, help='[s] per phase (the flood takes 2 s of it)')
    ap.add_argument('--flood', type=int, default=20000, help='commands in the 2 s flood')
    args = ap.parse_args()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(('127.0.0.1', 0))
    bridge_port = probe.getsockname()[1]
    probe.close()
    bridge = subprocess.Popen([os.path.join(BIN, 'vm-fri-bridge'), '--ros-args', '-r', '__ns:=/flood',
                               '-p', f'port:={bridge_port}', '-p', f'krc_port:={sock.getsockname()[1]}',
                               '-p', 'realtime_priority:=50'], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    quiet = int(500 * args.seconds)
    pub = subprocess.Popen([sys.executable, '-c', PUBLISHER, f'{args.seconds}:{quiet}', f'2.0:{args.flood}',
                            f'{args.seconds - 2.0}:{int(500 * (args.seconds - 2.0))}', f'{args.seconds}:{quiet}'],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    if args.krc_priority:
        try:   # after the children started (they would inherit it): the KRC's own latency is not measured
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.krc_priority))
        except PermissionError:
            print('[command_flood] SCHED_FIFO refused: the KRC side runs at normal priority', file=sys.stderr)
    try:
        run_krc(sock, ('127.0.0.1', bridge_port), 3.0, 0)            # the bridge up, command mode asked
        assert pub.stdout.readline().strip() == 'ready'
        pub.stdin.write('go\n')
        pub.stdin.flush()
        seq = 1000
        rows = []
        for name, seconds in (('quiet', args.seconds), ('flood', args.seconds), ('after', args.seconds)):
            lat, sent, seq = run_krc(sock, ('127.0.0.1', bridge_port), seconds, seq)
            rows.append((name, lat, sent))
        print(f'[command_flood] one bridge (SCHED_FIFO 50), KRC every {CYCLE_S * 1e3:g} ms from this process; '
              f'publisher: {"; ".join(pub.stdout.readline().strip() for _ in range(4))}')
        for name, lat, sent in rows:
            ms = lat * 1e3
            in_cycle = int((lat <= CYCLE_S).sum())
            print(f'  {name:<6} answered {len(lat)}/{sent}, within the cycle {in_cycle}; latency median '
                  f'{np.median(ms):.3f} ms, p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms')
        p99 = {name: np.percentile(lat, 99) * 1e3 for name, lat, _ in rows}
        print(f'  flood p99 - quiet p99: {p99["flood"] - p99["quiet"]:+.3f} ms (target <= +0.5 ms)')
    finally:
        pub.kill()
        bridge.send_signal(2)
        bridge.wait(20)
    return 0


if __name__ == '__main__':
    sys.exit(main())
