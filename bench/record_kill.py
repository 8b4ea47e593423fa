"""What a SIGKILL of vm-record loses on a busy machine (issue 10, item 9): target <= 1 s of every topic.

A publisher process sends both arms' joint states and commands at 500 Hz each (the suite's four
500 Hz streams, recorded directly: no taps, the recorder's heaviest case), each message carrying its
publish time (JointState header stamp, the command's second value). ``--hogs`` processes keep the
cores busy (default 2: all of this machine's). After ``--seconds`` the recorder is SIGKILLed; the
bag, read back with the summary-less reader (its end is cut), gives per topic the publish time of the
last message that reached the file. Printed: kill time minus that, per topic, against the target, and
the recorder's ``--flush-interval`` beside it. Loopback only (LOCALHOST, a private ROS_DOMAIN_ID).

Usage: .venv/bin/python bench/record_kill.py [--seconds 10] [--hogs 2]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from _common import loopback  # noqa: E402
loopback()

BIN = Path(sys.executable).parent
TOPICS = ('/arm1/joint_states', '/arm2/joint_states', '/arm1/velocity_controller/commands',
          '/arm2/velocity_controller/commands')
PUBLISHER = textwrap.dedent('''
    import time, rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from vm_msgs_py.topics import publisher_qos_profile
    rclpy.init()
    node = rclpy.create_node('record_kill_publisher')
    qos = publisher_qos_profile('latest')
    js = [node.create_publisher(JointState, f'/{a}/joint_states', qos) for a in ('arm1', 'arm2')]
    cmd = [node.create_publisher(Float64MultiArray, f'/{a}/velocity_controller/commands', qos) for a in ('arm1', 'arm2')]
    names = ['a1', 'a2', 'e1', 'a3', 'a4', 'a5', 'a6']
    t_next = time.monotonic()
    while True:
        now = time.time_ns()
        for p in js:
            m = JointState(name=names, position=[0.1] * 7, velocity=[0.0] * 7, effort=[0.0] * 7)
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(now, 1_000_000_000)
            p.publish(m)
        for p in cmd:
            p.publish(Float64MultiArray(data=[0.0, now * 1e-9, 0.0, 0.0, 0.0, 0.0, 0.0]))
        t_next += 0.002
        time.sleep(max(0.0, t_next - time.monotonic()))
''')
HOG = 'while True: pass'


def last_publish_times(bag: Path) -> dict[str, float]:
    """Per topic, the publish time [s since epoch] of the last message in the (cut) file."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    channels, last = {}, {}
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    if topic and topic.endswith('joint_states'):
                        s = deserialize_message(record.data, JointState).header.stamp
                        last[topic] = s.sec + s.nanosec * 1e-9
                    elif topic:
                        last[topic] = deserialize_message(record.data, Float64MultiArray).data[1]
        except Exception:  # noqa: BLE001 -- the cut end of the file
            pass
    return last


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=10.0, help='[s] recording before the SIGKILL')
    ap.add_argument('--hogs', type=int, default=os.cpu_count() or 2, help='busy-loop processes beside it')
    ap.add_argument('--flush-interval', type=float, default=0.5, help="vm-record's --flush-interval [s]")
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix='vm-record-kill-')) / 'bag'
    procs = []
    try:
        rec = subprocess.Popen([str(BIN / 'vm-record'), '-o', str(out), '--topics', *TOPICS, '--executor', 'events',
                                '--flush-interval', str(args.flush_interval), '--status-period', '0'],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(rec)
        procs.append(subprocess.Popen([sys.executable, '-c', PUBLISHER]))
        time.sleep(3.0)                                  # discovery
        procs += [subprocess.Popen([sys.executable, '-c', HOG]) for _ in range(args.hogs)]
        time.sleep(args.seconds)
        t_kill = time.time()
        rec.send_signal(signal.SIGKILL)
        rec.wait()
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    last = last_publish_times(out)
    print(f'[record_kill] {len(TOPICS)} streams at 500 Hz recorded directly, {args.hogs} busy processes beside, '
          f'SIGKILL after {args.seconds:g} s (flush interval {args.flush_interval:g} s):')
    worst = 0.0
    for topic in TOPICS:
        lost = t_kill - last[topic] if topic in last else float('inf')
        worst = max(worst, lost)
        print(f'  {topic:<38} last message in the file published {lost:.3f} s before the kill')
    print(f'  worst {worst:.3f} s (target <= 1 s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
