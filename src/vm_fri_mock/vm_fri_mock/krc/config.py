"""The KRC mock's configuration: one mapping, read strictly (every key known, every value checked).

The mapping comes from a scenario YAML section, or is built by the node from its parameters. Errors
are KrcConfigError naming the dotted key path. Schema, units in brackets, defaults after ``=``::

    cycle_s: 0.002             # [s] measurement period, 0.001 .. 0.02 (KRL friOpen(ms))
    open_delay_s: 0.05         # [s] OFF -> MON (the KRL program's friOpen) this long after start
    seed: 0                    # seeds every random fault (integer >= 0)
    realtime_priority: 0       # SCHED_FIFO priority of the mock's thread (1..99; 0 = normal scheduling); vm-fri-mock puts its other threads 5 below
    arms:                      # name -> arm, one or more, in order (arm index = position)
      arm1:
        robot: lwr4            # vm_description.robots.load_arm key or URDF path
        namespace: arm1        # = the arm's name; the node's topic namespace for this arm
        base: {xyz: [0, 0, 0], rpy: [0, 0, 0]}   # [m, rad] T_world_base (URDF rpy); used by the coupling
        q_init: [0, 0, 0, 0, 0, 0, 0]            # [rad] start configuration, inside the limits
        local_host: 127.0.0.1  # this KRC endpoint's bind address
        local_port: 0          # its UDP port; 0 = a free one (KrcServer.local_address(arm) tells which)
        remote_host: 127.0.0.1 # where measurements go (the FRI bridge)
        remote_port: 49938     # = 49938 + arm index
        control: jnt_imp       # jnt_imp (cmd_flags 0x35) | position (cmd_flags 0x01); the start mode under krl_program stanford
        krl_program: vm        # the KRL program the KRC runs: vm (state_machine.py) | stanford (krl_stanford.py)
        mon_stiffness: 1000.0  # [Nm/rad] scalar or 7: the KRL hold in OFF/MON, and position control
        mon_damping: 0.7       # [1] scalar or 7
        armature: 0.05         # [kg m^2] scalar or 7, added to diag M(q_init) (assumed rotor inertia)
        inertia: null          # [kg m^2] 7 values that replace diag M(q_init) + armature
    coupling: {...}            # optional, see coupling.py
    quality: {window: 100, ok_miss_rate: 0.02, bad_miss_rate: 0.10, min_for_cmd: OK}   # quality.py
    limits: {stiffness_max: 5000.0, damping_max: 1.0, mirror_tol_rad: 1.0e-4, jump_tol_rad: 1.0e-5}
    faults: [...]              # optional, see faults.py (a list, or {faults: [...]})

``namespace`` is accepted so that a scenario's ``arms`` section can be handed over as is; its keys
unknown here (none today besides these) would be refused.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np

from vm_fri_mock.fri import DEFAULT_PORT, LBR_MNJ, FriControl, FriQuality
from vm_fri_mock.krc.errors import KrcConfigError

__all__ = ['ARM_DEFAULTS', 'DEFAULT_CYCLE_S', 'TOP_DEFAULTS', 'ArmConfig', 'KrcConfig', 'LimitsConfig',
           'QualityConfig', 'Reader', 'default_remote_port']

DEFAULT_CYCLE_S = 0.002
# The defaults, in one place: the reader below and the node's parameter declarations use these.
TOP_DEFAULTS = {'cycle_s': DEFAULT_CYCLE_S, 'open_delay_s': 0.05, 'seed': 0, 'realtime_priority': 0}
ARM_DEFAULTS = {'robot': 'lwr4', 'base.xyz': [0.0] * 3, 'base.rpy': [0.0] * 3, 'q_init': [0.0] * LBR_MNJ,
                'local_host': '127.0.0.1', 'local_port': 0, 'remote_host': '127.0.0.1', 'control': 'jnt_imp',
                'mon_stiffness': 1000.0, 'mon_damping': 0.7, 'armature': 0.05, 'krl_program': 'vm'}
CYCLE_RANGE_S = (0.001, 0.02)
CONTROLS = {'jnt_imp': FriControl.JNT_IMP, 'position': FriControl.POSITION}
KRL_PROGRAMS = ('vm', 'stanford')       # state_machine.py (vm) and krl_stanford.py
_TOKEN = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
_MISSING = object()


class Reader:
    """A mapping read key by key under a dotted ``path``; ``done()`` refuses keys nobody asked for."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise KrcConfigError(path or 'config', _short(data), 'expected a mapping')
        self.data, self.path, self._seen = data, path, set()

    def name(self, key: str) -> str:
        return f'{self.path}.{key}' if self.path else key

    def error(self, key: str, value: object, reason: str) -> KrcConfigError:
        return KrcConfigError(self.name(key), _short(value), reason)

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self._seen.add(key)
        if key in self.data and self.data[key] is not None:
            return self.data[key]
        if default is _MISSING:
            raise self.error(key, None, 'missing')
        return default

    def number(self, key: str, default: Any = _MISSING, lo: float = -math.inf, hi: float = math.inf) -> float:
        value = self.raw(key, default)
        if not _is_number(value) or not lo <= float(value) <= hi:
            raise self.error(key, value, f'expected a number in [{lo:g}, {hi:g}]')
        return float(value)

    def integer(self, key: str, default: Any = _MISSING, lo: int = -2**63, hi: int = 2**63 - 1) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
            raise self.error(key, value, f'expected an integer in [{lo}, {hi}]')
        return int(value)

    def string(self, key: str, default: Any = _MISSING, choices: Iterable[str] | None = None) -> str:
        value = self.raw(key, default)
        choices = tuple(choices) if choices is not None else None
        if not isinstance(value, str) or (choices is not None and value not in choices):
            raise self.error(key, value, f'expected one of {list(choices)}' if choices else 'expected a string')
        return value

    def vector(self, key: str, n: int, default: Any = _MISSING, lo: float = -math.inf, hi: float = math.inf,
               scalar: bool = False) -> np.ndarray:
        """``n`` finite numbers in [lo, hi] as float64; a single number is broadcast when ``scalar``."""
        value = self.raw(key, default)
        if scalar and _is_number(value):
            value = [value] * n
        if (not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n
                or not all(_is_number(v) for v in value)):
            raise self.error(key, value, f'expected {n} numbers' + (' or one number' if scalar else ''))
        out = np.array(value, dtype=np.float64)
        if not np.all((out >= lo) & (out <= hi)):
            raise self.error(key, value, f'expected numbers in [{lo:g}, {hi:g}]')
        return out

    def section(self, key: str, default: Any = _MISSING) -> 'Reader':
        return Reader(self.raw(key, default), self.name(key))

    def done(self) -> None:
        unknown = sorted(set(map(str, self.data)) - self._seen)
        if unknown:
            raise self.error(unknown[0], self.data[unknown[0]], f'unknown key (known here: {sorted(self._seen)})')


def default_remote_port(index: int) -> int:
    """The remote port of arm ``index`` (0-based) by default: 49938, 49939, ..."""
    return DEFAULT_PORT + index


def _is_number(value: object) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
            and math.isfinite(float(value)))


def _short(value: object) -> object:
    text = repr(value)
    return value if len(text) <= 80 else text[:77] + '...'


@dataclass(frozen=True)
class ArmConfig:
    """One simulated arm behind its own UDP endpoint. Units: m, rad, Nm/rad, kg m^2."""

    name: str
    index: int
    robot: str = 'lwr4'
    namespace: str = ''
    T_world_base: np.ndarray = field(default_factory=lambda: np.eye(4))
    q_init: np.ndarray = field(default_factory=lambda: np.zeros(LBR_MNJ))
    local_host: str = '127.0.0.1'
    local_port: int = 0
    remote_host: str = '127.0.0.1'
    remote_port: int = DEFAULT_PORT
    control: FriControl = FriControl.JNT_IMP
    mon_stiffness: np.ndarray = field(default_factory=lambda: np.full(LBR_MNJ, 1000.0))
    mon_damping: np.ndarray = field(default_factory=lambda: np.full(LBR_MNJ, 0.7))
    armature: np.ndarray = field(default_factory=lambda: np.full(LBR_MNJ, 0.05))
    inertia: np.ndarray | None = None
    krl_program: str = 'vm'


@dataclass(frozen=True)
class QualityConfig:
    """The quality model's numbers (quality.py): window [cycles], miss-rate thresholds, KRL's wait."""

    window: int = 100
    ok_miss_rate: float = 0.02
    bad_miss_rate: float = 0.10
    min_for_cmd: FriQuality = FriQuality.OK


@dataclass(frozen=True)
class LimitsConfig:
    """What the KRC accepts in a command (state_machine.py). Position and velocity limits come from the URDF."""

    stiffness_max: float = 5000.0   # [Nm/rad]
    damping_max: float = 1.0        # [1] normalised
    mirror_tol_rad: float = 1.0e-4  # [rad] |cmd.jnt_pos - (msr.cmd_jnt_pos + offset)| accepted as a mirror
    jump_tol_rad: float = 1.0e-5    # [rad] slack on dq_max * cycle (float32 rounding of the datagrams)


@dataclass(frozen=True)
class KrcConfig:
    """The whole mock: cycle, arms, object coupling, quality model, command limits, faults."""

    arms: tuple[ArmConfig, ...]
    cycle_s: float = DEFAULT_CYCLE_S
    open_delay_s: float = 0.05
    seed: int = 0
    coupling: Any = None            # coupling.CouplingConfig or None
    quality: QualityConfig = QualityConfig()
    limits: LimitsConfig = LimitsConfig()
    faults: tuple = ()              # faults.FaultSpec, ...
    realtime_priority: int = 0      # SCHED_FIFO priority of the mock's thread, 1..99; 0: normal scheduling

    @property
    def arm_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.arms)

    @classmethod
    def from_dict(cls, data: Any) -> 'KrcConfig':
        """Read and check a configuration mapping (schema in the module docstring).

        Raises:
            KrcConfigError naming the first offending key.
        """
        from vm_fri_mock.krc.coupling import read_coupling   # these modules import this one
        from vm_fri_mock.krc.faults import read_faults
        top = Reader(data, '')
        cycle_s = top.number('cycle_s', TOP_DEFAULTS['cycle_s'], *CYCLE_RANGE_S)
        open_delay_s = top.number('open_delay_s', TOP_DEFAULTS['open_delay_s'], 0.0, 3600.0)
        seed = top.integer('seed', TOP_DEFAULTS['seed'], 0, 2**32 - 1)
        realtime_priority = top.integer('realtime_priority', TOP_DEFAULTS['realtime_priority'], 0, 99)
        arms_in = top.raw('arms')
        if not isinstance(arms_in, dict) or not arms_in:
            raise top.error('arms', arms_in, 'expected a mapping of arm name -> arm settings (at least one)')
        arms = tuple(_read_arm(Reader(arms_in[name], f'arms.{name}'), name, i) for i, name in enumerate(arms_in))
        _check_distinct(arms)
        quality = _read_quality(top.section('quality', {}))
        limits = _read_limits(top.section('limits', {}))
        coupling = read_coupling(top.raw('coupling', None), 'coupling', arms)
        faults = read_faults(top.raw('faults', []), 'faults', tuple(a.name for a in arms))
        top.done()
        return cls(arms, cycle_s, open_delay_s, seed, coupling, quality, limits, faults, realtime_priority)


def _read_arm(r: Reader, name: str, index: int) -> ArmConfig:
    from vm_description.frames import pose
    if not isinstance(name, str) or not _TOKEN.match(name):
        raise KrcConfigError(f'arms.{name}', name, 'arm names are ROS name tokens ([A-Za-z][A-Za-z0-9_]*)')
    d = ARM_DEFAULTS
    base = r.section('base', {})
    T_world_base = pose(base.vector('xyz', 3, d['base.xyz']), base.vector('rpy', 3, d['base.rpy']))
    base.done()
    inertia = r.raw('inertia', None)
    cfg = ArmConfig(
        name=name, index=index, robot=r.string('robot', d['robot']), namespace=r.string('namespace', name),
        T_world_base=T_world_base, q_init=r.vector('q_init', LBR_MNJ, d['q_init']),
        local_host=r.string('local_host', d['local_host']),
        local_port=r.integer('local_port', d['local_port'], 0, 65535),
        remote_host=r.string('remote_host', d['remote_host']),
        remote_port=r.integer('remote_port', default_remote_port(index), 1, 65535),
        control=CONTROLS[r.string('control', d['control'], CONTROLS)],
        mon_stiffness=r.vector('mon_stiffness', LBR_MNJ, d['mon_stiffness'], 0.0, 5000.0, scalar=True),
        mon_damping=r.vector('mon_damping', LBR_MNJ, d['mon_damping'], 0.0, 1.0, scalar=True),
        armature=r.vector('armature', LBR_MNJ, d['armature'], 0.0, 100.0, scalar=True),
        inertia=None if inertia is None else r.vector('inertia', LBR_MNJ, None, 1e-6, 100.0),
        krl_program=r.string('krl_program', d['krl_program'], KRL_PROGRAMS))
    r.done()
    return cfg


def _check_distinct(arms: tuple[ArmConfig, ...]) -> None:
    seen: dict[tuple, str] = {}
    for arm in arms:
        key = (arm.local_host, arm.local_port)
        if arm.local_port and key in seen:
            raise KrcConfigError(f'arms.{arm.name}.local_port', arm.local_port, f'already used by {seen[key]}')
        seen[key] = arm.name


def _read_quality(r: Reader) -> QualityConfig:
    names = [q.name for q in FriQuality]
    window = r.integer('window', 100, 10, 10000)
    ok = r.number('ok_miss_rate', 0.02, 0.0, 1.0)
    bad = r.number('bad_miss_rate', 0.10, 0.0, 1.0)
    if bad < ok:
        raise r.error('bad_miss_rate', bad, f'expected >= ok_miss_rate ({ok})')
    min_for_cmd = FriQuality[r.string('min_for_cmd', 'OK', names[1:])]
    r.done()
    return QualityConfig(window, ok, bad, min_for_cmd)


def _read_limits(r: Reader) -> LimitsConfig:
    out = LimitsConfig(stiffness_max=r.number('stiffness_max', 5000.0, 0.0, 1e6),
                       damping_max=r.number('damping_max', 1.0, 0.0, 1.0),
                       mirror_tol_rad=r.number('mirror_tol_rad', 1e-4, 0.0, 1.0),
                       jump_tol_rad=r.number('jump_tol_rad', 1e-5, 0.0, 1.0))
    r.done()
    return out
