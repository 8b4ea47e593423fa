"""Shared pieces of the integration tests (test/test_integration_*.py): free FRI ports, the scenario's
node suite built in this process, a probe node that records what the suite publishes, stall windows.

The suite's nodes are built from the scenario's ``launch:`` section exactly as vm-launch starts them:
``launch_spec.node_command`` gives each node's ``--ros-args`` (name, namespace, params files, the
parameters file of ``parameters`` and ``--set`` overrides), passed to the node class as ``cli_args``.
"""

from __future__ import annotations

import importlib
import signal
import socket
import subprocess
import threading
import time
from typing import Any, Iterable, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from conftest import CONFIG
from vm_control.tools import launch_spec
from vm_msgs_py.topics import qos_profile, topic_name

SCENARIOS = {name: CONFIG / 'scenarios' / f'{name}.yaml'
             for name in ('sim_lwr_pa10_mobile', 'exp1_dual_lwr_wool', 'exp2_dual_lwr_hold')}
ARMS = ('arm1', 'arm2')
# executable of the launch: section -> node class, for building the suite in this process
NODE_CLASSES = {'vm-fri-mock': 'vm_fri_mock.krc_mock_node:KrcMockNode',
                'vm-fri-bridge': 'vm_fri_mock.fri_bridge_node:FriBridgeNode',
                'vm-base-mock': 'vm_fri_mock.base_mock_node:BaseMockNode',
                'vm-controller': 'vm_control.nodes.controller_node:ControllerNode'}
# /vm_controller/errors: CONTROLLER_ERROR_FIELDS
(TASK, CLOSURE_M, CLOSURE_RAD, SIGMA, DAMPING, STEP_S, STOPS, REJECTED, TRAJECTORY_S, BRIDGED, STALE, STAMP1,
 STAMP2, COMMANDS) = range(14)


def free_udp_ports(n: int = 2) -> list[int]:
    """``n`` distinct UDP ports on 127.0.0.1 that were free a moment ago (the kernel's choice)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(('127.0.0.1', 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def port_sets(p1: int, p2: int) -> list[str]:
    """``--set`` texts moving the scenario's fixed FRI ports (49938/49939) to p1/p2 on both sides."""
    return [f'fri_mock.arm1.remote_port:={p1}', f'fri_mock.arm2.remote_port:={p2}',
            f'arm1/fri_bridge.port:={p1}', f'arm2/fri_bridge.port:={p2}']


def cli_sets(sets: Iterable[str]) -> list[str]:
    """``['--set', s1, '--set', s2, ...]`` for vm-launch."""
    return [arg for s in sets for arg in ('--set', s)]


def load_spec(scenario: str, sets: Sequence[str]) -> launch_spec.LaunchSpec:
    """The scenario's launch with ``sets``, as vm-launch runs it: its KRC ports pinned (a mock arm sends from its
    remote port + 100, not from a port of the kernel's choice, which could be a bridge's just-freed one) and
    every consumer told its producer."""
    spec = launch_spec.apply_sets(launch_spec.load_launch(SCENARIOS[scenario]), list(sets))
    return launch_spec.wire_producers(launch_spec.pin_krc_ports(spec))


def node_class(executable: str) -> type:
    module, _, name = NODE_CLASSES[executable].partition(':')
    return getattr(importlib.import_module(module), name)


def build_node(node: launch_spec.NodeSpec, context: Any, params_dir) -> Node:
    """The node of ``node`` in this process, with the ROS arguments vm-launch would give its process."""
    argv = launch_spec.node_command(node, params_dir)
    return node_class(node.executable)(context=context, cli_args=argv[argv.index('--ros-args'):])


class Probe(Node):
    """Records what the suite publishes, each sample with its monotonic receive time [s].

    ``errors`` (t, row of /vm_controller/errors), ``reference`` (t, x0_ref), ``perturbation`` (t, the
    velocity perturbation the controller applied, arm 1's joints then arm 2's), ``joints[arm]``
    (t, q), ``commands[arm]`` (t, dq), ``truth[arm]`` (t, q: the KRC mock's ground truth),
    ``status[arm]`` (the newest fri_status values), for the arms asked for (each subscription costs
    this process CPU at 500 Hz: ask only for what a test reads). ``on_error``
    (optional) is called with the receive time of every errors row, for extra bookkeeping.
    """

    def __init__(self, context: Any, name: str = 'integration_probe', on_error=None, joints: Sequence[str] = ARMS,
                 commands: Sequence[str] = ARMS, truth: Sequence[str] = (), status: Sequence[str] = ARMS) -> None:
        super().__init__(name, context=context)
        self.lock = threading.Lock()
        self.on_error = on_error
        self.errors: list[tuple[float, np.ndarray]] = []
        self.reference: list[tuple[float, np.ndarray]] = []
        self.perturbation: list[tuple[float, np.ndarray]] = []   # the controller's applied, both arms
        self.joints: dict[str, list[tuple[float, np.ndarray]]] = {arm: [] for arm in joints}
        self.commands: dict[str, list[tuple[float, np.ndarray]]] = {arm: [] for arm in commands}
        self.truth: dict[str, list[tuple[float, np.ndarray]]] = {arm: [] for arm in truth}   # the KRC mock's
        self.status: dict[str, dict[str, str]] = {arm: {} for arm in status}
        deep = 1000     # the suite offers keep-last 1 (latest): a deep reader misses nothing it gets
        self.create_subscription(Float64MultiArray, topic_name('controller_errors'), self._on_errors,
                                 qos_profile('default', deep))
        self.create_subscription(JointState, topic_name('mechanism_reference'),
                                 lambda m: self._add(self.reference, np.array(m.position)), qos_profile('default', deep))
        self.create_subscription(JointState, topic_name('perturbation'),
                                 lambda m: self._add(self.perturbation, np.array(m.velocity)),
                                 qos_profile('default', deep))
        for arm in joints:
            self.create_subscription(JointState, topic_name('joint_states', arm),
                                     lambda m, arm=arm: self._add(self.joints[arm], np.array(m.position)),
                                     qos_profile('latest', deep))
        for arm in commands:
            self.create_subscription(Float64MultiArray, topic_name('velocity_commands', arm),
                                     lambda m, arm=arm: self._add(self.commands[arm], np.array(m.data)),
                                     qos_profile('latest', deep))
        for arm in truth:
            self.create_subscription(JointState, f'/{arm}/fri_mock/true_joint_states',
                                     lambda m, arm=arm: self._add(self.truth[arm], np.array(m.position)),
                                     qos_profile('sensor', deep))
        for arm in status:
            self.create_subscription(DiagnosticArray, topic_name('fri_status', arm),
                                     lambda m, arm=arm: self._on_status(arm, m), qos_profile('default', deep))

    def hears_everything(self, within_s: float = 0.5) -> bool:
        """Every subscribed stream has delivered a sample within the last ``within_s`` [s] (discovery done)."""
        now = time.monotonic()
        with self.lock:
            streams = [self.errors, *self.joints.values(), *self.commands.values(), *self.truth.values()]
            return all(s and s[-1][0] > now - within_s for s in streams) and all(self.status.values())

    def _add(self, series: list, value: np.ndarray) -> None:
        with self.lock:
            series.append((time.monotonic(), value))

    def _on_errors(self, msg: Float64MultiArray) -> None:
        now = time.monotonic()
        with self.lock:
            self.errors.append((now, np.array(msg.data)))
        if self.on_error is not None:
            self.on_error(now)

    def _on_status(self, arm: str, msg: DiagnosticArray) -> None:
        if msg.status:
            with self.lock:
                self.status[arm] = {kv.key: kv.value for kv in msg.status[0].values}

    def series(self, name: str, arm: str | None = None, since: float = -np.inf) -> tuple[np.ndarray, np.ndarray]:
        """(times (N,), values (N, k)) of a recorded series from ``since`` on."""
        with self.lock:
            items = list(getattr(self, name) if arm is None else getattr(self, name)[arm])
        items = [(t, v) for t, v in items if t >= since]
        if not items:
            return np.empty(0), np.empty((0, 0))
        return np.array([t for t, _ in items]), np.array([v for _, v in items])

    def moving(self, arm: str, threshold: float = 1e-6) -> bool:
        with self.lock:
            return bool(self.commands[arm]) and float(np.abs(self.commands[arm][-1][1]).max()) > threshold


def stall_windows(times: np.ndarray, gap_s: float, recovery_s: float) -> list[tuple[float, float]]:
    """[start, end + recovery_s] of every gap longer than ``gap_s`` [s] in a stream received at ``times``."""
    gaps = np.flatnonzero(np.diff(times) > gap_s)
    return [(float(times[i]), float(times[i + 1] + recovery_s)) for i in gaps]


def outside(t: np.ndarray, windows: Sequence[tuple[float, float]]) -> np.ndarray:
    """Mask of the times in ``t`` that lie in none of ``windows``."""
    keep = np.ones(t.shape, dtype=bool)
    for start, end in windows:
        keep &= ~((t >= start) & (t <= end))
    return keep


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else float('nan')


class SuiteProcesses:
    """The scenario's nodes as processes (the command lines vm-launch runs), each one stoppable alone.

    Output of each goes to ``<log_dir>/<label>.log``. ``close()`` ends what is still running: SIGINT,
    then SIGKILL after ``timeout_s``; only these processes, by their pid.
    """

    def __init__(self, spec: launch_spec.LaunchSpec, log_dir) -> None:
        self.spec, self.log_dir = spec, log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, *labels: str) -> None:
        for label in labels:
            node = self.spec.node(label)
            log = open(self.log_dir / f'{label.replace("/", "_")}.log', 'w')
            self.procs[label] = subprocess.Popen(launch_spec.node_command(node, self.log_dir), stdout=log,
                                                 stderr=subprocess.STDOUT, start_new_session=True)
            log.close()

    def stop(self, label: str, signum: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        proc = self.procs[label]
        if proc.poll() is None:
            proc.send_signal(signum)
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout_s)
        return proc.returncode

    def running(self, label: str) -> bool:
        return self.procs[label].poll() is None

    def log(self, label: str) -> str:
        return (self.log_dir / f'{label.replace("/", "_")}.log').read_text(errors='replace')

    def close(self) -> None:
        for label in reversed(list(self.procs)):
            self.stop(label)
