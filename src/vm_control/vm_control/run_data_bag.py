"""RunData from a bag: the suite's topics decoded into time series (times from the log times; the
header stamps beside, for the stamped topics).

Arms are found by their ``/<arm>/joint_states`` topics and named by their namespace, in sorted
order ``arm1``/``arm2`` being the defaults; a run recorded by ``vm-launch`` names its scenario
in the bag's metadata (custom_data ``vm.scenario``).
"""

from __future__ import annotations

import pathlib
import re
from collections import defaultdict

import numpy as np
from rclpy.serialization import deserialize_message

from vm_control.bag.reader import BagReader
from vm_control.run_data import RunData, Series
from vm_msgs_py.topics import msg_class, topic_name

_ARM_TOPIC = re.compile(r'^/([^/]+)/joint_states$')


def _pose7(p) -> list[float]:
    return [p.position.x, p.position.y, p.position.z,
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]


def _yaw(q) -> float:
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def run_from_bag(path: str | pathlib.Path) -> RunData:
    path = pathlib.Path(path)
    samples: dict[str, list] = defaultdict(list)     # topic -> [(t_ns, decoded)]
    with BagReader(path) as reader:
        topics = reader.topics
        classes = {}
        for name, info in topics.items():
            try:
                classes[name] = msg_class(info.type)
            except Exception:          # a type this machine cannot decode (tf2_msgs): not needed here
                continue
        start_ns = reader.start_ns or 0
        for m in reader.iter_messages(topics=list(classes)):
            samples[m.topic].append((m.log_time_ns, deserialize_message(m.data, classes[m.topic])))
        custom = getattr(reader, 'custom_data', {}) or {}
    run = RunData(name=path.name, scenario_path=custom.get('vm.scenario'))

    def times(topic: str) -> np.ndarray:
        return (np.array([t for t, _ in samples[topic]], dtype=np.int64) - start_ns) / 1e9

    def stamps(topic: str) -> np.ndarray:
        """Header stamps [s since the bag's start] (same clock as the log times on one machine)."""
        return (np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in samples[topic]],
                         dtype=np.int64) - start_ns) / 1e9

    for topic, items in samples.items():
        run.topic_counts[topic] = len(items)
        t = times(topic)
        run.topic_rates_hz[topic] = float((len(t) - 1) / (t[-1] - t[0])) if len(t) > 1 and t[-1] > t[0] else 0.0

    def joint_series(topic: str) -> Series | None:
        if not samples.get(topic):
            return None
        msgs = [m for _, m in samples[topic]]
        return Series(times(topic), np.array([list(m.position) for m in msgs]), list(msgs[0].name), stamps(topic))

    run.mechanism_reference = joint_series(topic_name('mechanism_reference'))
    run.mechanism_actual = joint_series(topic_name('mechanism_actual'))
    for key in ('closure_reference', 'closure_actual'):
        topic = topic_name(key)
        if samples.get(topic):
            setattr(run, key, Series(times(topic), np.array([_pose7(m.pose) for _, m in samples[topic]]),
                                     ['x', 'y', 'z', 'qx', 'qy', 'qz', 'qw'], stamps(topic)))
    errors = topic_name('controller_errors')
    if samples.get(errors):
        width = min(len(m.data) for _, m in samples[errors])
        run.errors = Series(times(errors), np.array([list(m.data)[:width] for _, m in samples[errors]]))
    odom = topic_name('base_odom')
    if samples.get(odom):
        run.base_odom = Series(times(odom), np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                                                       _yaw(m.pose.pose.orientation)] for _, m in samples[odom]]),
                               ['x', 'y', 'theta'], stamps(odom))
    for topic in sorted(samples):
        match = _ARM_TOPIC.match(topic)
        if not match:
            continue
        arm = match.group(1)
        run.joints[arm] = joint_series(topic)
        commands = topic_name('velocity_commands', arm)
        if samples.get(commands):
            run.commands[arm] = Series(times(commands), np.array([list(m.data) for _, m in samples[commands]]))
            _add_perturbation(run, arm, samples[topic], times(topic))
        wrench = topic_name('external_wrench', arm)
        if samples.get(wrench):
            w = [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                  m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for _, m in samples[wrench]]
            run.wrenches[arm] = Series(times(wrench), np.array(w), ['fx', 'fy', 'fz', 'tx', 'ty', 'tz'])
        status = topic_name('fri_status', arm)
        if samples.get(status) and samples[status][-1][1].status:
            run.fri_status[arm] = {kv.key: kv.value for kv in samples[status][-1][1].status[0].values}
        torques = topic_name('external_joint_torques', arm)
        if samples.get(torques):
            run.external_torques[arm] = Series(times(torques), np.array([list(m.effort) for _, m in samples[torques]]))
    return run


def _add_perturbation(run: RunData, arm: str, states: list, t: np.ndarray) -> None:
    """The joint velocity the arm had beyond what it was commanded: a push or an injected perturbation."""
    with_velocity = [i for i, (_, m) in enumerate(states) if len(m.velocity) == len(m.name)]
    if len(with_velocity) < 2:
        return
    dq = np.array([list(states[i][1].velocity) for i in with_velocity])
    t_dq = t[with_velocity]
    commanded = run.commands[arm].at(t_dq)
    if commanded.shape[1] == dq.shape[1]:
        run.perturbations[arm] = Series(t_dq, dq - commanded, list(states[0][1].name))
