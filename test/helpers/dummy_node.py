"""A tiny rclpy node for launcher and fixture tests; takes --ros-args like any suite node.

It prints what a launch must have given it, one fact per line (stdout, line-buffered):

    NODE /ns/name            fully qualified node name (after -r __node / __ns)
    PARAM name=<repr>        every parameter it got (params files, -p), sorted
    PUB /resolved/topic      when publishing (after -r remaps)
    HEARD n=<k> data=<text>  the first messages it hears, then HEARD_TOTAL <k> at exit

Parameters (all optional; undeclared overrides are accepted and printed):
    publish_topic (str)   std_msgs/String 'tick <n>' on this topic at rate_hz [Hz]
    subscribe_topic (str) listen on this topic
    crash_after_s (float) exit with exit_code after this time [s] (0: never)
    exit_code (int)       exit status of the crash (default 3)
    exit_after_heard (int) exit cleanly (status 0) after hearing this many messages (0: never)
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from vm_msgs_py.env import ensure_localhost_discovery


class DummyNode(Node):

    def __init__(self) -> None:
        super().__init__('dummy', automatically_declare_parameters_from_overrides=True)
        self.publish_topic = self._param('publish_topic', '')
        self.subscribe_topic = self._param('subscribe_topic', '')
        self.rate_hz = float(self._param('rate_hz', 20.0))
        self.crash_after_s = float(self._param('crash_after_s', 0.0))
        self.exit_code = int(self._param('exit_code', 3))
        self.exit_after_heard = int(self._param('exit_after_heard', 0))
        self.done = ''                  # why the node ends by itself: 'crash' or 'heard enough'
        self.heard = 0
        self.sent = 0
        print(f'NODE {self.get_fully_qualified_name()}')
        for name, param in sorted(self.get_parameters_by_prefix('').items()):
            print(f'PARAM {name}={param.value!r}')
        if self.publish_topic:
            self.pub = self.create_publisher(String, self.publish_topic, 10)
            print(f'PUB {self.pub.topic_name}')
            self.create_timer(1.0 / self.rate_hz, self._tick)
        if self.subscribe_topic:
            self.sub = self.create_subscription(String, self.subscribe_topic, self._heard, 10)
            print(f'SUB {self.sub.topic_name}')
        if self.crash_after_s > 0.0:
            self.create_timer(self.crash_after_s, self._crash)

    def _param(self, name: str, default):
        return self.get_parameter_or(name, Parameter(name, value=default)).value

    def _tick(self) -> None:
        self.sent += 1
        self.pub.publish(String(data=f'tick {self.sent}'))

    def _heard(self, msg: String) -> None:
        self.heard += 1
        if self.heard <= 3:
            print(f'HEARD n={self.heard} data={msg.data}')
        if self.heard == self.exit_after_heard:
            self.done = 'heard enough'

    def _crash(self) -> None:
        for i in range(3):
            print(f'about to fail, line {i}')
        print(f'CRASH exit_code={self.exit_code}', file=sys.stderr)
        self.done = 'crash'


def main(args=None) -> int:
    ensure_localhost_discovery()
    rclpy.init(args=args)
    node = DummyNode()
    try:
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node.subscribe_topic:
            print(f'HEARD_TOTAL {node.heard}')
        print('EXIT', node.done or 'clean')
        code = node.exit_code if node.done == 'crash' else 0
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
