"""Publish -> callback latency between two processes, and what the recorder sustains (issue 3 §6).

1. Latency: a sender process publishes a 7-joint sensor_msgs/JointState on /arm1/joint_states at
   1 kHz for 10 s (the table's QoS 'latest': reliable, keep-last 1), stamping header.stamp with
   the send time (same clock on one machine); this process subscribes the way a controller does
   (deserialized messages, QoS 'latest') and takes receive time - stamp in the callback. Once
   with SingleThreadedExecutor, once with rclpy's EventsExecutor. Prints median, p99, max and
   lost (sent - received; a keep-last-1 subscriber that falls behind loses the older sample).

2. Recorder throughput: the sender ramps through rates (default 1, 2, 5, 10 kHz, 1 s each) on
   the same topic and QoS. Receivers, one after the other: the bare rclpy baseline (a raw
   subscription with the recorder's QoS, reliable keep-last 1000, whose callback only counts)
   in this process, then ``vm-record`` as a process; both with SingleThreadedExecutor and with
   EventsExecutor. Per step: messages that landed (in the callback / in the bag) vs sent, and
   the receiver's CPU. "Sustains" = the highest step with nothing lost.

Usage: .venv/bin/python bench/pubsub_latency.py [--duration 10] [--rates 1000 2000 5000 10000]
Runs in about 55 s with the defaults. Loopback only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and
a private ROS_DOMAIN_ID (random unless set).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _common import cpu_s, loopback  # noqa: E402
loopback()

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental.events_executor import EventsExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from vm_msgs_py.topics import qos_profile  # noqa: E402

TOPIC = '/arm1/joint_states'
VM_RECORD = Path(sys.executable).parent / 'vm-record'
EXECUTORS = {'SingleThreadedExecutor': SingleThreadedExecutor, 'EventsExecutor': EventsExecutor}


# ---- the sender process ----

def joint_state() -> JointState:
    return JointState(name=[f'a1_joint_{k}' for k in range(1, 8)], position=[0.1] * 7,
                      velocity=[0.0] * 7, effort=[0.5] * 7)


def sender() -> None:
    """Reads commands on stdin, answers 'done <json>' on stdout."""
    rclpy.init()
    node = rclpy.create_node('bench_sender')
    pub = node.create_publisher(JointState, TOPIC, qos_profile('latest'))
    msg = joint_state()
    print('ready', flush=True)
    for line in sys.stdin:
        cmd, *args = line.split()
        if cmd == 'quit':
            break
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)  # the subscriber side matches a moment after ours
        print('go', flush=True)
        msg.header.frame_id = 'w'  # warm-up, not counted: a keep-last-1 writer cannot repair
        for _ in range(50):        # a sample the subscriber side was not matched for yet
            pub.publish(msg)
            time.sleep(0.001)
        time.sleep(0.1)
        if cmd == 'latency':
            duration, rate = float(args[0]), float(args[1])
            n = int(duration * rate)
            t0 = time.monotonic()
            for seq in range(n):
                delay = t0 + seq / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                msg.header.frame_id = str(seq)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
                pub.publish(msg)
            print('done ' + json.dumps({'sent': n, 'seconds': time.monotonic() - t0}),
                  flush=True)
        elif cmd == 'ramp':
            step_s, rates = float(args[0]), [float(r) for r in args[1:]]
            sent, seconds = [], []
            for step, rate in enumerate(rates):
                count, target = 0, int(rate * step_s)
                t0 = time.monotonic()
                while count < target:
                    due = min(target, int(rate * (time.monotonic() - t0)) + 1)
                    while count < due:
                        msg.header.frame_id = f'{step}{count}'
                        pub.publish(msg)
                        count += 1
                    time.sleep(0.0005)
                sent.append(count)
                seconds.append(time.monotonic() - t0)
                time.sleep(0.3)
            print('done ' + json.dumps({'sent': sent, 'seconds': seconds}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


class Sender:
    def __init__(self) -> None:
        self.proc = subprocess.Popen([sys.executable, __file__, '--role', 'sender'],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == 'ready'

    def start(self, command: str) -> threading.Thread:
        """Send ``command``; the thread's ``result`` holds the answer when it ends."""
        self.proc.stdin.write(command + '\n')
        self.proc.stdin.flush()
        thread = threading.Thread(target=self._answer, daemon=True)
        thread.result = None  # type: ignore[attr-defined]
        thread.go = threading.Event()  # type: ignore[attr-defined]
        thread.start()
        return thread

    def _answer(self) -> None:
        me = threading.current_thread()
        assert self.proc.stdout.readline().strip() == 'go'  # matched: publishing starts
        me.go.set()  # type: ignore[attr-defined]
        line = self.proc.stdout.readline()
        me.result = json.loads(line.split(' ', 1)[1])  # type: ignore[attr-defined]

    def close(self) -> None:
        self.proc.stdin.write('quit\n')
        self.proc.stdin.flush()
        self.proc.wait(10)


# ---- receivers ----

def spin_until(executor, thread: threading.Thread, drain_s: float = 0.5) -> None:
    while thread.is_alive():
        executor.spin_once(timeout_sec=0.05)
    end = time.monotonic() + drain_s
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def measure_latency(sender: Sender, executor_name: str, duration_s: float,
                    rate_hz: float) -> dict:
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_controller', context=ctx)
    latencies_ns: list[int] = []
    seqs: set[str] = set()

    def on_state(msg: JointState) -> None:
        if msg.header.frame_id == 'w':
            return
        latencies_ns.append(time.time_ns() - msg.header.stamp.sec * 10**9
                            - msg.header.stamp.nanosec)
        seqs.add(msg.header.frame_id)

    node.create_subscription(JointState, TOPIC, on_state, qos_profile('latest'))
    executor = EXECUTORS[executor_name](context=ctx)
    executor.add_node(node)
    try:
        thread = sender.start(f'latency {duration_s} {rate_hz}')
        spin_until(executor, thread)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    lat_us = np.array(latencies_ns) / 1e3
    sent = thread.result['sent']  # type: ignore[attr-defined]
    return {'median_us': float(np.median(lat_us)), 'p99_us': float(np.percentile(lat_us, 99)),
            'max_us': float(lat_us.max()), 'received': len(seqs), 'sent': sent,
            'lost': sent - len(seqs)}


def bare_throughput(sender: Sender, executor_name: str, step_s: float,
                    rates: list[float]) -> dict:
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_bare', context=ctx)
    counts = [0] * len(rates)

    def on_raw(data: bytes) -> None:
        step = data[16] - 48  # first character of header.frame_id: the step ('w': warm-up)
        if 0 <= step < len(counts):
            counts[step] += 1

    node.create_subscription(JointState, TOPIC, on_raw, qos_profile('latest', depth=1000),
                             raw=True)
    executor = EXECUTORS[executor_name](context=ctx)
    executor.add_node(node)
    try:
        thread = sender.start('ramp ' + ' '.join(str(x) for x in [step_s, *rates]))
        while not thread.go.is_set():  # type: ignore[attr-defined]
            executor.spin_once(timeout_sec=0.05)
        cpu0, wall0 = time.process_time(), time.monotonic()
        spin_until(executor, thread)
    finally:
        cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return {'landed': counts, **thread.result, 'cpu': cpu}  # type: ignore[attr-defined]


def recorder_throughput(sender: Sender, executor: str, step_s: float, rates: list[float],
                        workdir: Path) -> dict:
    from vm_control.bag import BagReader
    out = workdir / f'rec_{executor}'
    proc = subprocess.Popen([str(VM_RECORD), '-o', str(out), '--topics', TOPIC,
                             '--executor', executor, '--status-period', '0'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    thread = sender.start('ramp ' + ' '.join(str(x) for x in [step_s, *rates]))
    thread.go.wait(60)  # type: ignore[attr-defined]
    cpu0, wall0 = cpu_s(proc.pid), time.monotonic()
    thread.join()
    time.sleep(0.5)
    cpu = (cpu_s(proc.pid) - cpu0) / (time.monotonic() - wall0)
    proc.send_signal(signal.SIGINT)
    proc.wait(30)
    counts = [0] * len(rates)
    size = 0
    for m in BagReader(out).iter_messages():
        step = m.data[16] - 48
        if 0 <= step < len(counts):
            counts[step] += 1
            size = len(m.data)
    bag_bytes = sum(p.stat().st_size for p in out.iterdir())
    return {'landed': counts, **thread.result, 'cpu': cpu,  # type: ignore[attr-defined]
            'message_bytes': size, 'bag_bytes': bag_bytes}


# ---- report ----

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--role', default='main', choices=('main', 'sender'))
    parser.add_argument('--duration', type=float, default=10.0, help='[s] latency run, each')
    parser.add_argument('--rate', type=float, default=1000.0, help='[Hz] latency run')
    parser.add_argument('--rates', type=float, nargs='+', default=[1000, 2000, 5000, 10000],
                        help='[msg/s] throughput steps (at most 10)')
    parser.add_argument('--step', type=float, default=1.0, help='[s] per throughput step')
    args = parser.parse_args()
    if args.role == 'sender':
        sender()
        return
    t_start = time.monotonic()
    workdir = Path(tempfile.mkdtemp(prefix='vm_bench_'))
    snd = Sender()
    try:
        print(f'publish -> callback latency: JointState (7 joints), {args.rate:.0f} Hz for '
              f'{args.duration:.0f} s, sender and receiver in two processes, QoS latest '
              '(reliable, keep-last 1), deserialized callback')
        print(f'  {"receiver executor":<24} {"median":>9} {"p99":>9} {"max":>9} '
              f'{"received":>9} {"lost":>6}')
        for name in EXECUTORS:
            r = measure_latency(snd, name, args.duration, args.rate)
            print(f'  {name:<24} {r["median_us"]:>6.0f} us {r["p99_us"]:>6.0f} us '
                  f'{r["max_us"] / 1e3:>6.1f} ms {r["received"]:>9} {r["lost"]:>6}', flush=True)
        print('  (sender: a plain publisher, no executor; lost: samples a keep-last-1 subscriber '
              'saw replaced by a newer one before its callback ran)')
        runs = []
        for name in EXECUTORS:
            runs.append((f'bare rclpy raw sub, {name}', bare_throughput(snd, name, args.step,
                                                                         args.rates)))
        for executor, name in (('single', 'SingleThreadedExecutor'),
                               ('events', 'EventsExecutor')):
            runs.append((f'vm-record, {name}', recorder_throughput(snd, executor, args.step,
                                                                   args.rates, workdir)))
    finally:
        snd.close()
        shutil.rmtree(workdir, ignore_errors=True)
    size = next(r['message_bytes'] for _, r in runs if r.get('message_bytes'))
    print(f'\nrecorder throughput: JointState (7 joints, {size} B of CDR), sender QoS latest; '
          f'receiver keep-last 1000 reliable; {args.step:.0f} s per step; landed/sent '
          '(in the callback, or in the bag)')
    head = ''.join(f'{r:>14.0f}/s' for r in args.rates)
    print(f'  {"receiver":<44}{head}   CPU  sustains')
    for label, r in runs:
        cells = ''.join(f'{landed:>8}/{sent:<7}' for landed, sent in zip(r['landed'], r['sent']))
        ok = [rate for rate, landed, sent, secs in zip(args.rates, r['landed'], r['sent'],
                                                        r['seconds']) if landed == sent]
        best = max(ok) if ok else 0.0
        print(f'  {label:<44}{cells} {r["cpu"] * 100:4.0f} %  {best:.0f} msg/s '
              f'({best * size / 1e6:.2f} MB/s)')
    achieved = [s / t for s, t in zip(runs[0][1]['sent'], runs[0][1]['seconds'])]
    print('  sender achieved: ' + ', '.join(f'{a:.0f}/s' for a in achieved)
          + f'; load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs')
    print(f'\ntotal {time.monotonic() - t_start:.0f} s')


if __name__ == '__main__':
    main()
