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
from vm_control.metrics.run_data import RunData, Series
from vm_msgs_py.conversions import quaternion_yaw, status_numbers
from vm_msgs_py.topics import msg_class, topic_name

_ARM_TOPIC = re.compile(r'^/([^/]+)/joint_states$')


def _pose7(p) -> list[float]:
    return [p.position.x, p.position.y, p.position.z,
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]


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
        undecodable: dict[str, int] = defaultdict(int)
        for m in reader.iter_messages(topics=list(classes)):
            try:
                samples[m.topic].append((m.log_time_ns, deserialize_message(m.data, classes[m.topic])))
            except Exception:          # noqa: BLE001 -- rclpy raises RMWError and others for bad CDR
                undecodable[m.topic] += 1
        custom = getattr(reader, 'custom_data', {}) or {}
    run = RunData(name=path.name, scenario_path=custom.get('vm.scenario'), start_ns=start_ns)
    for topic, n in undecodable.items():
        run.skipped.setdefault(topic, {})['CDR does not decode'] = n
    for topic in list(samples):
        _keep_consistent(run, topic, samples)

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
                                                       quaternion_yaw(m.pose.pose.orientation)] for _, m in samples[odom]]),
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
        wrench = topic_name('external_wrench', arm)
        if samples.get(wrench):
            w = [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                  m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for _, m in samples[wrench]]
            run.wrenches[arm] = Series(times(wrench), np.array(w), ['fx', 'fy', 'fz', 'tx', 'ty', 'tz'])
        status = topic_name('fri_status', arm)
        if samples.get(status) and samples[status][-1][1].status:
            run.fri_status[arm] = {kv.key: kv.value for kv in samples[status][-1][1].status[0].values}
            _add_stiffness(run, arm, samples[status], times(status))
        torques = topic_name('external_joint_torques', arm)
        if samples.get(torques):
            run.external_torques[arm] = Series(times(torques), np.array([list(m.effort) for _, m in samples[torques]]))
    if samples.get(topic_name('perturbation')):
        _add_perturbations(run, samples[topic_name('perturbation')], times(topic_name('perturbation')))
    _count_what_was_published(run, samples)
    return run


def _count_what_was_published(run: RunData, samples: dict) -> None:
    """Per arm, the bag's joint states and commands against what their publishers counted.

    Joint states: the bridge's ``answers`` in its last fri_status (one state per answer) against the
    states in the bag stamped no later than that status. Commands: the controller's
    ``commands_published`` in its last error row against the commands logged before that row.
    """
    from vm_msgs_py.topics import CONTROLLER_ERROR_FIELDS
    names = [n for n, _ in CONTROLLER_ERROR_FIELDS]
    errors = samples.get(topic_name('controller_errors'), [])
    last_row = errors[-1] if errors else None
    for arm in sorted(run.fri_status.keys() | run.commands.keys()):
        out = {}
        status_items = samples.get(topic_name('fri_status', arm), [])
        answers = run.fri_status.get(arm, {}).get('answers')
        if status_items and answers is not None and answers.isdigit():
            status_ns = _stamp_ns(status_items[-1][1])
            states = samples.get(topic_name('joint_states', arm), [])
            skipped = sum(run.skipped.get(topic_name('joint_states', arm), {}).values())
            out['joint_states_published'] = int(answers)
            out['joint_states_in_bag'] = sum(_stamp_ns(m) <= status_ns for _, m in states) + skipped
        if last_row is not None and len(last_row[1].data) > names.index('commands_published'):
            t_row = last_row[0]
            commands = samples.get(topic_name('velocity_commands', arm), [])
            out['commands_published'] = int(last_row[1].data[names.index('commands_published')])
            out['commands_in_bag'] = sum(t <= t_row for t, _ in commands) + \
                sum(run.skipped.get(topic_name('velocity_commands', arm), {}).values())
        if out:
            run.published[arm] = out


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _shape(msg) -> tuple | None:
    """What must stay the same along a stream for its samples to stack: names and array lengths."""
    if hasattr(msg, 'position') and hasattr(msg, 'name'):          # JointState
        return ('joints', tuple(msg.name), len(msg.position), len(msg.effort))   # velocity: none in a first sample
    if hasattr(msg, 'data') and hasattr(msg, 'layout'):            # Float64MultiArray
        return ('array', len(msg.data))
    return None


def _keep_consistent(run: RunData, topic: str, samples: dict) -> None:
    """Keep the samples of ``topic`` whose shape is the stream's own (the most common one); count the rest."""
    items = samples[topic]
    shapes = [_shape(m) for _, m in items]
    if not items or shapes[0] is None:
        return
    counts: dict = defaultdict(int)
    for shape in shapes:
        counts[shape] += 1
    usual = max(counts, key=counts.get)
    odd = len(items) - counts[usual]
    if odd:
        samples[topic] = [item for item, shape in zip(items, shapes) if shape == usual]
        run.skipped.setdefault(topic, {})['shape differs from the stream\'s'] = odd


def _add_stiffness(run: RunData, arm: str, items: list, t: np.ndarray) -> None:
    """The joint stiffness the bridge commanded, from each fri_status (10 Hz and at every change)."""
    rows, kept = [], []
    for i, (_, msg) in enumerate(items):
        values = {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}
        k = status_numbers(values.get('stiffness'), len(rows[0]) if rows else None)
        if k is not None:
            rows.append(k)
            kept.append(i)
    if len(rows) >= 2:
        run.stiffness[arm] = Series(t[kept], np.array(rows))


def _add_perturbations(run: RunData, items: list, t: np.ndarray) -> None:
    """What the controller applied (/vm_controller/perturbation, names <arm>/<joint>), per arm."""
    names = list(items[0][1].name)
    v = np.array([list(m.velocity) for _, m in items])
    for arm in dict.fromkeys(n.split('/')[0] for n in names):
        cols = [i for i, n in enumerate(names) if n.split('/')[0] == arm]
        run.perturbations[arm] = Series(t, v[:, cols], [names[i].split('/', 1)[1] for i in cols])