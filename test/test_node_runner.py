"""vm_msgs_py.node_runner: how a node process ends -- here, when a thread of its own fails."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from vm_msgs_py.env import localhost_env

FAILING_NODE = textwrap.dedent('''
    import sys, threading, time
    from rclpy.node import Node
    from vm_msgs_py.node_runner import run_node

    class Worker(Node):
        """A node whose worker thread fails after a while, as the controller's tick thread might."""
        def __init__(self):
            super().__init__('failing_worker')
            self.failure = None
            threading.Thread(target=self._work, daemon=True).start()

        def _work(self):
            time.sleep(0.5)
            self.failure = RuntimeError('worker failed')

    sys.exit(run_node(Worker, 'failing_worker'))
''')


def test_a_failed_thread_of_the_node_ends_the_process_with_1():
    done = subprocess.run([sys.executable, '-c', FAILING_NODE], env=localhost_env(), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 1, done.stdout + done.stderr
    assert 'Traceback' not in done.stderr, done.stderr
