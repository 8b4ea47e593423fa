"""The one table of vm's topics: name pattern, message type, QoS kind, who publishes, who listens.

Every node and the recorder read names, types and QoS from here, so a topic is defined once.
Per-arm topics carry an ``{arm}`` placeholder (``/{arm}/joint_states`` -> ``/arm1/joint_states``);
arm names follow the method's notation (arm 1 starts the virtual chain, arm 2 ends it). Names
are the defaults: ROS remapping (``-r from:=to``) still applies to them.

QoS is chosen per topic (see :data:`QOS_KINDS`). Every publisher offers *reliable* except the
best-effort estimate streams and /clock: a reliable offer is compatible with reliable and
best-effort subscribers alike, and on loopback the repair traffic costs nothing measurable.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Iterable, Optional, Sequence

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

from .errors import TopicNameError, UnknownQosError, UnknownTopicError, UnknownTypeError

DEFAULT_ARMS = ('arm1', 'arm2')
_NAME_TOKEN = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


@dataclass(frozen=True)
class QosKind:
    """A named QoS choice: history depth, reliability, durability, and why it exists."""

    depth: int
    reliability: ReliabilityPolicy
    durability: DurabilityPolicy
    why: str


QOS_KINDS: dict[str, QosKind] = {
    'default': QosKind(10, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE,
                       'ROS default: keep-last 10, reliable, volatile. Low-rate state and '
                       'monitoring streams where every sample matters (plots, diagnostics).'),
    'sensor': QosKind(5, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE,
                      'ROS sensor data: keep-last 5, best effort, volatile. High-rate estimates '
                      'where a lost sample is replaced by the next one and a retransmitted '
                      'old one is worthless.'),
    'latest': QosKind(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE,
                      'Keep-last 1, reliable, volatile: feedback and command streams at the '
                      'control rate. Reliable, so a lost datagram is repaired and every '
                      'subscriber kind connects (a ros2_control command subscriber requests '
                      'reliable); depth 1, so a subscriber that falls behind gets the newest '
                      'sample once instead of replaying a backlog of stale ones (the executor '
                      'cost per tick stays bounded). A recorder asks for a deeper depth, and '
                      'publishers keep 100 samples so that a reader that falls behind still '
                      'gets every one repaired.'),
    'latched': QosKind(1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL,
                       'Keep-last 1, reliable, transient local: a late subscriber still gets '
                       'the last value (/tf_static, descriptions).'),
    'tf': QosKind(100, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE,
                  "tf2_ros's dynamic broadcaster/listener QoS: keep-last 100, reliable, "
                  'volatile.'),
    'clock': QosKind(1, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE,
                     "rclcpp::ClockQoS (what rclpy's time source subscribes with): keep-last 1, "
                     'best effort, volatile.'),
}


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the suite. ``pattern`` may hold ``{arm}``; ``msg_type`` is 'pkg/msg/Type'.

    ``namespaced`` is False for ROS-global topics (/tf, /tf_static, /clock) that a namespace
    prefix must not move.
    """

    key: str
    pattern: str
    msg_type: str
    qos_kind: str
    publisher: str
    subscribers: tuple[str, ...]
    description: str
    namespaced: bool = True

    @property
    def per_arm(self) -> bool:
        """True when the name has an ``{arm}`` placeholder."""
        return '{arm}' in self.pattern

    def name(self, arm: Optional[str] = None, ns: str = '') -> str:
        """The resolved absolute topic name (see :func:`topic_name`)."""
        if self.per_arm:
            if arm is None:
                raise TopicNameError('topic', self.key, 'is per arm: pass arm=...')
            _check_token('arm', arm)
            name = self.pattern.format(arm=arm)
        else:
            name = self.pattern
        if ns and self.namespaced:
            prefix = '/' + ns.strip('/')
            for token in prefix[1:].split('/'):
                _check_token('ns', token)
            name = prefix + name
        return name


# Layout of /vm_controller/errors (std_msgs/Float64MultiArray, 1-D, dim[0].label 'errors'):
# index -> (name, unit). Append new entries at the end; readers index by position.
CONTROLLER_ERROR_FIELDS: tuple[tuple[str, str], ...] = (
    ('task_error_norm', 'task units (m or rad)'),
    ('closure_position_error', 'm'),
    ('closure_orientation_error', 'rad'),
    ('min_singular_value', '1'),
    ('damping', '1'),
    ('step_time', 's'),
    ('safety_stops', '1'),
    ('rejected_inputs', '1'),
    ('trajectory_time', 's'),
    ('bridged_ticks', '1'),
    ('stale_states', '1'),
    ('arm1_state_stamp', 's'),     # header stamp of the measured state the row is computed from (0: none yet)
    ('arm2_state_stamp', 's'),
    ('commands_published', '1'),   # commands published to each arm so far (ticks and holds)
)

_ARM = 'FRI bridge (vm_fri_mock, one per arm)'
_CTRL = 'vm_controller (vm_control)'
_BASE = 'base mock (vm_fri_mock)'
_PLOTS = 'recorder, plots'

TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec('joint_states', '/{arm}/joint_states', 'sensor_msgs/msg/JointState', 'latest',
              _ARM, (_CTRL, _PLOTS),
              'Measured joint positions [rad], velocities [rad/s] and commanded/measured '
              'torques [Nm], stamped at the FRI datagram. QoS latest: the controller uses the '
              'newest state each tick and must not process a backlog.'),
    TopicSpec('velocity_commands', '/{arm}/velocity_controller/commands',
              'std_msgs/msg/Float64MultiArray', 'latest', _CTRL, (_ARM, _PLOTS),
              'Joint velocity command [rad/s], one value per joint in URDF order (the '
              'ros2_control forward-command convention, so a ros2_control driver can stand in). '
              'QoS latest: only the newest command may reach the arm.'),
    TopicSpec('external_joint_torques', '/{arm}/external_joint_torques',
              'sensor_msgs/msg/JointState', 'sensor', _ARM, (_CTRL, _PLOTS),
              'Estimated external joint torques [Nm] in effort (position/velocity empty). '
              'JointState, not Float64MultiArray: it is stamped and names its joints, so a bag '
              'aligns it with joint_states. QoS sensor: an estimate, newest sample wins.'),
    TopicSpec('external_wrench', '/{arm}/external_wrench', 'geometry_msgs/msg/WrenchStamped',
              'sensor', _ARM, (_CTRL, _PLOTS),
              'Estimated external force [N] and torque [Nm] at the tool, in the tool frame '
              '(header.frame_id). QoS sensor: an estimate, newest sample wins.'),
    TopicSpec('fri_status', '/{arm}/fri_status', 'diagnostic_msgs/msg/DiagnosticArray',
              'default', _ARM, (_CTRL, _PLOTS),
              'FRI state, quality, control mode and link statistics as key/values; published '
              'on change and at a low rate.'),
    TopicSpec('base_odom', '/base/odom', 'nav_msgs/msg/Odometry', 'latest', _BASE,
              (_CTRL, _PLOTS),
              'Pose of the mobile base [m, quaternion] in odom and its twist [m/s, rad/s] in the '
              'base frame. The reference of the closure rows when arm 2 rides on the base. '
              'QoS latest, as joint_states.'),
    TopicSpec('base_cmd_vel', '/base/cmd_vel', 'geometry_msgs/msg/Twist', 'latest',
              'a user or planner (optional; the base mock drives its own circle by default)', (_BASE, _PLOTS),
              'Base velocity command [m/s, rad/s] in the base frame. QoS latest: only the '
              'newest command may drive the base.'),
    TopicSpec('base_motion_enable', '/base/motion_enable', 'std_msgs/msg/Bool', 'latest', _CTRL,
              (_BASE, _PLOTS),
              "The cell's heartbeat to the base, every 10 ms (100 Hz): data true = the "
              "cell's controller runs the task: the base may move; false = hold (the controller holds the "
              'arms). The base moves only while the newest value is true and younger than its '
              'heartbeat.timeout_s (0.05 s, the bridges\' command watchdog), else it decelerates to rest and holds (as diff_drive_controller '
              'does after cmd_vel_timeout). QoS latest: only the newest verdict counts.'),
    TopicSpec('mechanism_reference', '/vm_controller/mechanism_reference',
              'sensor_msgs/msg/JointState', 'default', _CTRL, (_PLOTS,),
              'Reference of the virtual-mechanism task coordinates x0 (for the joints task: q0) [m or rad].'),
    TopicSpec('mechanism_actual', '/vm_controller/mechanism_actual',
              'sensor_msgs/msg/JointState', 'default', _CTRL, (_PLOTS,),
              'Response: the task coordinates x0 implied by the measured arms and the closure '
              'reference (what the object really does) [m or rad].'),
    TopicSpec('closure_reference', '/vm_controller/closure_reference',
              'geometry_msgs/msg/PoseStamped', 'default', _CTRL, (_PLOTS,),
              'Reference pose of base 2 in base 1 (frame_id: base of arm 1) [m, quaternion].'),
    TopicSpec('closure_actual', '/vm_controller/closure_actual', 'geometry_msgs/msg/PoseStamped',
              'default', _CTRL, (_PLOTS,),
              'Pose of base 2 in base 1 from the virtual robot kinematics T(q_r).'),
    TopicSpec('controller_errors', '/vm_controller/errors', 'std_msgs/msg/Float64MultiArray',
              'default', _CTRL, (_PLOTS,),
              'One row per tick, layout CONTROLLER_ERROR_FIELDS: '
              + ', '.join(f'{i} {n} [{u}]' for i, (n, u) in enumerate(CONTROLLER_ERROR_FIELDS))
              + '.'),
    TopicSpec('perturbation', '/vm_controller/perturbation', 'sensor_msgs/msg/JointState', 'default',
              _CTRL, (_PLOTS,),
              'The velocity perturbations the controller added to the commands [rad/s] (velocity, '
              'names <arm>/<joint>, both arms), at its state rate; only with a scenario\'s '
              '`perturbations` (experiment 2: arm 2, joints 1-4, during the hold).'),
    TopicSpec('tf', '/tf', 'tf2_msgs/msg/TFMessage', 'tf', 'any (needs tf2_msgs)', (_PLOTS,),
              'Dynamic transforms. tf2_msgs has no wheel: live only with a full ROS 2 install; '
              'bags may carry records.', namespaced=False),
    TopicSpec('tf_static', '/tf_static', 'tf2_msgs/msg/TFMessage', 'latched',
              'any (needs tf2_msgs)', (_PLOTS,),
              'Static transforms, latched.', namespaced=False),
    TopicSpec('clock', '/clock', 'rosgraph_msgs/msg/Clock', 'clock', 'player (vm_control)',
              ('every node with use_sim_time',),
              'Simulated time while a bag is played.', namespaced=False),
)

_BY_KEY = {spec.key: spec for spec in TOPICS}


def topic_spec(key: str) -> TopicSpec:
    """The spec of ``key``. Raises: UnknownTopicError."""
    try:
        return _BY_KEY[key]
    except KeyError:
        raise UnknownTopicError(key, list(_BY_KEY)) from None


def topic_name(key: str, arm: Optional[str] = None, ns: str = '') -> str:
    """Absolute name of topic ``key``, for ``arm`` if per-arm, under namespace ``ns`` if given.

    ``ns`` ('/sim' or 'sim') prefixes every topic except the ROS-global ones (/tf, /clock).
    Raises: UnknownTopicError; TopicNameError (per-arm key without arm, bad arm or ns token).
    """
    return topic_spec(key).name(arm, ns)


def resolve_topics(arms: Iterable[str] = DEFAULT_ARMS, ns: str = '',
                   keys: Optional[Iterable[str]] = None) -> list[tuple[str, TopicSpec]]:
    """Every (name, spec), per-arm topics once per arm, in table order: the recorder's list."""
    arms = tuple(arms)
    specs = TOPICS if keys is None else tuple(topic_spec(k) for k in keys)
    out: list[tuple[str, TopicSpec]] = []
    for spec in specs:
        for arm in (arms if spec.per_arm else (None,)):
            out.append((spec.name(arm, ns), spec))
    return out


def qos_profile(kind: str, depth: Optional[int] = None) -> QoSProfile:
    """A fresh QoSProfile of ``kind`` (see QOS_KINDS); ``depth`` overrides the history depth.

    Raises: UnknownQosError.
    """
    try:
        k = QOS_KINDS[kind]
    except KeyError:
        raise UnknownQosError('QoS kind', kind, list(QOS_KINDS)) from None
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=k.depth if depth is None else depth,
                      reliability=k.reliability, durability=k.durability)


# keep-last depth of a 'latest' publisher: a recorder whose receive thread falls behind for up to
# 0.2 s at 500 Hz still gets every sample (reliable repair needs the sample in the writer's history)
LATEST_PUBLISHER_DEPTH = 100


def publisher_qos_profile(kind: str) -> QoSProfile:
    """The QoSProfile a publisher of ``kind`` uses: the kind's, 'latest' with a deeper history."""
    return qos_profile(kind, LATEST_PUBLISHER_DEPTH if kind == 'latest' else None)


@lru_cache(maxsize=None)
def msg_class(type_name: str) -> type:
    """The Python message class of 'pkg/msg/Type' (or 'pkg/Type'), imported on first use.

    Raises: UnknownTypeError naming the type and why (no such package module, no such class).
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(_NAME_TOKEN.match(p) for p in parts):
        raise UnknownTypeError(type_name, "expected 'pkg/msg/Type'")
    pkg, _, name = parts
    try:
        module = importlib.import_module(f'{pkg}.msg')
    except ImportError as exc:
        raise UnknownTypeError(type_name, f'no Python module {pkg}.msg ({exc}); tf2_msgs '
                               'and others without a wheel need a full ROS 2 install') from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        raise UnknownTypeError(type_name, f'{pkg}.msg has no message class {name!r}')
    return cls


# ---- QoS <-> rosbag2 metadata (offered_qos_profiles, rosbag2 Jazzy metadata version 9) ----

_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE: {sec: 9223372036, nsec: 854775807}
# Pre-Jazzy "infinite" values rosbag2 maps back to RMW_DURATION_INFINITE on read.
_FOXY_INFINITE = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)}
_POLICIES: dict[str, Any] = {'history': HistoryPolicy, 'reliability': ReliabilityPolicy,
                             'durability': DurabilityPolicy, 'liveliness': LivelinessPolicy}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


def qos_to_rosbag2_dict(qos: QoSProfile) -> dict[str, Any]:
    """``qos`` as one entry of rosbag2's offered_qos_profiles, metadata version 9 (Jazzy).

    Version 9 writes policies as lower-case names ('keep_last', 'reliable', 'volatile',
    'automatic', 'system_default', ...; rmw_qos_*_policy_to_str), versions <= 8 wrote the rmw
    enum integers. Durations are {sec, nsec}; rclpy's 0 ("unspecified") stays {0, 0}.
    """
    out: dict[str, Any] = {
        'history': qos.history.short_key,
        'depth': int(qos.depth),
        'reliability': qos.reliability.short_key,
        'durability': qos.durability.short_key,
        'deadline': _duration_dict(qos.deadline),
        'lifespan': _duration_dict(qos.lifespan),
        'liveliness': qos.liveliness.short_key,
        'liveliness_lease_duration': _duration_dict(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }
    return out


def qos_from_rosbag2_dict(entry: dict[str, Any]) -> QoSProfile:
    """The QoSProfile of one offered_qos_profiles entry; reads v9 names and v<=8 integers.

    Raises: UnknownQosError on a policy value neither form knows.
    """
    kwargs: dict[str, Any] = {}
    for field, enum in _POLICIES.items():
        kwargs[field] = _policy(field, enum, entry.get(field, 'system_default'))
    kwargs['depth'] = int(entry.get('depth', 0))
    for field in _DURATIONS:
        kwargs[field] = _duration_from_dict(entry.get(field, {'sec': 0, 'nsec': 0}))
    kwargs['avoid_ros_namespace_conventions'] = bool(
        entry.get('avoid_ros_namespace_conventions', False))
    return QoSProfile(**kwargs)


def offered_qos_profiles_yaml(profiles: Sequence[QoSProfile]) -> str:
    """The YAML text rosbag2 stores in an MCAP channel's ``offered_qos_profiles`` metadata.

    A block sequence in yaml-cpp's layout; metadata.yaml v9 holds the same entries as a nested
    list instead of a string.
    """
    lines: list[str] = []
    for qos in profiles:
        entry = qos_to_rosbag2_dict(qos)
        first = True
        for key, value in entry.items():
            lead = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.extend(f'    {k}: {v}' for k, v in value.items())
            else:
                text = ('true' if value else 'false') if isinstance(value, bool) else value
                lines.append(f'{lead}{key}: {text}')
    return '\n'.join(lines)


def _duration_dict(duration: Duration) -> dict[str, int]:
    sec, nsec = divmod(int(duration.nanoseconds), 10**9)
    return {'sec': sec, 'nsec': nsec}


def _duration_from_dict(value: dict[str, int]) -> Duration:
    sec, nsec = int(value['sec']), int(value['nsec'])
    if (sec, nsec) in _FOXY_INFINITE:
        return Duration(nanoseconds=_INFINITE_NS)
    return Duration(nanoseconds=min(sec * 10**9 + nsec, _INFINITE_NS))


def _policy(field: str, enum: Any, value: Any) -> Any:
    try:
        if isinstance(value, int) and not isinstance(value, bool):
            return enum(value)
        return enum(enum.get_from_short_key(str(value)))
    except (ValueError, KeyError):
        raise UnknownQosError(field, value, list(enum.short_keys())) from None


def _check_token(what: str, token: str) -> None:
    if not _NAME_TOKEN.match(token):
        raise TopicNameError(what, token, 'not a ROS name token ([A-Za-z][A-Za-z0-9_]*)')


def markdown_table(arms: Sequence[str] = DEFAULT_ARMS) -> str:
    """The table as Markdown (README): topic, type, QoS, publisher, subscribers, description."""
    rows = ['| topic | type | QoS | publisher | subscribers | description |',
            '|---|---|---|---|---|---|']
    for spec in TOPICS:
        name = spec.pattern.replace('{arm}', '<arm>')
        rows.append(f'| `{name}` | `{spec.msg_type}` | {spec.qos_kind} | {spec.publisher} | '
                    f'{", ".join(spec.subscribers)} | {spec.description} |')
    rows += ['', f'`<arm>`: one of {", ".join(arms)} by default. QoS kinds:', '',
             '| kind | depth | reliability | durability | why |', '|---|---|---|---|---|']
    for kind, k in QOS_KINDS.items():
        rows.append(f'| {kind} | {k.depth} | {k.reliability.short_key} | '
                    f'{k.durability.short_key} | {k.why} |')
    return '\n'.join(rows)
