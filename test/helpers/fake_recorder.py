"""Stand-in for vm-record in tests: ``fake_recorder.py [--type T] -o DIR [--topics NAME ...]``.

Creates DIR (refuses an existing one, as rosbag2 does) and subscribes (raw CDR) to each topic: at
once with its type from vm_msgs_py's table, or ``--type`` (before -o: part of the recorder command
of a scenario), else as soon as the graph shows one. Counts messages; on SIGINT writes
DIR/fake_bag.yaml ``{topics: {name: count}, finalized: true}`` -- vm-record's "finalise the bag
on SIGINT" contract. Prints 'recording ...' once subscribed.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import rclpy
from rclpy.utilities import remove_ros_args
import yaml
from rclpy.executors import ExternalShutdownException

from vm_msgs_py.env import ensure_localhost_discovery
from vm_msgs_py.topics import msg_class, resolve_topics


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='fake_recorder')
    parser.add_argument('-o', '--output', required=True)
    parser.add_argument('--topics', nargs='*', default=[])
    parser.add_argument('--type', default=None, help='type of the topics not in the table')
    args = parser.parse_args(remove_ros_args(argv if argv is not None else sys.argv)[1:])
    out = pathlib.Path(args.output)
    out.mkdir(parents=True, exist_ok=False)
    ensure_localhost_discovery()
    rclpy.init()
    node = rclpy.create_node('fake_recorder')
    counts = {name: 0 for name in args.topics}
    subs = {}

    def counter(name):
        def cb(data: bytes) -> None:
            counts[name] += 1
            if counts[name] == 1:
                print(f'first message on {name}', flush=True)
        return cb

    def subscribe(name: str, type_name: str) -> None:
        subs[name] = node.create_subscription(msg_class(type_name), name, counter(name), 100, raw=True)
        print(f'subscribed {name} {type_name}', flush=True)

    def discover() -> None:
        for name, types in node.get_topic_names_and_types():
            if name in counts and name not in subs:
                subscribe(name, types[0])

    table = {name: spec.msg_type for name, spec in resolve_topics()}
    for name in counts:
        if name in table or args.type:
            subscribe(name, table.get(name, args.type))
    node.create_timer(0.1, discover)
    print(f'recording {args.topics} to {out}', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        (out / 'fake_bag.yaml').write_text(yaml.safe_dump({'topics': counts, 'finalized': True}))
        print(f'finalized {out}: {counts}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
