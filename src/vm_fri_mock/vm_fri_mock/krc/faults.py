"""Fault injection: pushes and perturbations on the simulated arms, and a bad network between KRC and remote.

The schema is a list (``faults: [...]``, or a mapping ``{faults: [...]}``) of entries; every entry has
``type``, an optional ``arm`` (an arm name; omitted = every arm), ``start_s`` (= 0) [s, mock time since
start] and ``duration_s`` (= null: until the end) [s]. Per type:

    torque_pulse:          joint: 2 (or joints: [..]), torque_nm: 20.0 (or one per joint)    [Nm]
                           an external joint torque: a person pushing on a link
    force_pulse:           force_n: [fx, fy, fz] [N], moment_nm: [0, 0, 0] [Nm], world axes,
                           at the flange origin: a push on the tool (felt through J^T)
    velocity_perturbation: joints: [0, 1, 2, 3], amplitude_rad_s: 0.05 (or one per joint) [rad/s],
                           frequency_hz: 1.0 (0 = constant) [Hz], phase_rad: 0.0
                           v = A sin(2 pi f (t - start_s) + phase), added to the joint velocity
    packet_loss:           probability: 0.01, direction: msr (msr | cmd | both): datagrams dropped
    delay:                 seconds: 0.003, jitter_s: 0.0: measurements leave seconds + U(0, jitter_s)
                           late (they may overtake each other, as UDP allows)
    duplicate:             probability: 0.01: a measurement is sent twice
    corrupt:               probability: 0.01, mode: detectable (detectable | bitflip)

``corrupt`` in mode ``detectable`` damages a measurement so that an FRI receiver must refuse it (FRI has
no checksum, so only these are detectable): truncated to a random shorter length, a wrong datagram_id,
a wrong packet_size, or a NaN in a random float field — one of the four at random. ``bitflip`` flips one
random bit anywhere: the receiver may or may not notice (e.g. a flipped mantissa bit of a position).

Randomness is seeded: each (fault entry, arm) pair draws from its own numpy Generator seeded with
(seed, entry index, arm index), so adding an entry does not change the draws of the others.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from vm_description.config_reader import Bound, Section
from vm_fri_mock.fri import LBR_MNJ, MSR_SIZE
from vm_fri_mock.krc.errors import KrcConfigError

__all__ = ['FAULT_TYPES', 'FaultInjector', 'FaultSpec', 'read_faults']

FAULT_TYPES = ('torque_pulse', 'force_pulse', 'velocity_perturbation', 'packet_loss', 'delay', 'duplicate',
               'corrupt')
_FLOAT_WORDS = np.array([w for w in range(2, MSR_SIZE // 4) if not (18 <= w <= 34 or w in (36, 44, 45, 46))])


@dataclass(frozen=True)
class FaultSpec:
    """One checked entry. ``values`` holds the type's own numbers (already arrays / floats / strings)."""

    type: str
    arm: str | None
    start_s: float
    duration_s: float | None
    values: dict

    def active(self, t_s: float) -> bool:
        return t_s >= self.start_s and (self.duration_s is None or t_s < self.start_s + self.duration_s)


_TIME = Bound(0.0, 1e6, 's')
_PROBABILITY = Bound(0.0, 1.0, '1')
_DELAY = Bound(0.0, 10.0, 's')


def read_faults(data: Any, path: str, arm_names: tuple[str, ...]) -> tuple[FaultSpec, ...]:
    """The checked fault list. Raises: KrcConfigError naming the entry and key."""
    if isinstance(data, dict):
        r = Section(data, path, error=KrcConfigError)
        data = r.get('faults', list) if r.given('faults') else []
        r.done()
        path = f'{path}.faults'
    if not isinstance(data, (list, tuple)):
        raise KrcConfigError(path, data, f'expected a list of fault entries, got {type(data).__name__} {data!r:.80}')
    return tuple(_read_fault(Section(entry, f'{path}[{i}]', error=KrcConfigError), arm_names)
                 for i, entry in enumerate(data))


def _read_fault(r: Section, arm_names: tuple[str, ...]) -> FaultSpec:
    kind = r.choice('type', FAULT_TYPES)
    arm = r.get('arm', str) if r.given('arm') else None
    if arm is not None and arm not in arm_names:
        raise r.error('arm', f'expected one of {list(arm_names)} (or no arm: every arm), got {arm!r}', arm)
    start = r.number('start_s', _TIME, 0.0)
    duration = r.number('duration_s', _TIME) if r.given('duration_s') else None
    v: dict[str, Any] = {}
    if kind in ('torque_pulse', 'velocity_perturbation'):
        joints = _joints(r)
        v['joints'] = np.array(joints)
        if kind == 'torque_pulse':
            v['torque_nm'] = r.vector('torque_nm', len(joints), bound=Bound(-1e4, 1e4, 'Nm'), scalar=True)
        else:
            v['amplitude_rad_s'] = r.vector('amplitude_rad_s', len(joints), bound=Bound(-10.0, 10.0, 'rad/s'),
                                            scalar=True)
            v['frequency_hz'] = r.number('frequency_hz', Bound(0.0, 1e3, 'Hz'), 0.0)
            v['phase_rad'] = r.number('phase_rad', Bound(-1e3, 1e3, 'rad'), 0.0)
    elif kind == 'force_pulse':
        v['wrench_world'] = np.concatenate((r.vector('force_n', 3, bound=Bound(-1e5, 1e5, 'N')),
                                            r.vector('moment_nm', 3, np.zeros(3), Bound(-1e4, 1e4, 'Nm'))))
    elif kind == 'delay':
        v['seconds'] = r.number('seconds', _DELAY)
        v['jitter_s'] = r.number('jitter_s', _DELAY, 0.0)
    else:
        v['probability'] = r.number('probability', _PROBABILITY)
        if kind == 'packet_loss':
            v['direction'] = r.choice('direction', ('msr', 'cmd', 'both'), 'msr')
        if kind == 'corrupt':
            v['mode'] = r.choice('mode', ('detectable', 'bitflip'), 'detectable')
    r.done()
    return FaultSpec(kind, arm, start, duration, v)


def _joints(r: Section) -> list[int]:
    one, many = r.given('joint'), r.given('joints')
    if one == many:
        raise r.error('joints', 'give exactly one of joint (an index) or joints (a list of indices), got '
                                f'{"both" if one else "neither"}')
    if one:
        return [r.integer('joint', Bound(0, LBR_MNJ - 1, '-'))]
    joints = r.get('joints', list)
    if (not joints or len(set(map(repr, joints))) != len(joints)
            or not all(isinstance(j, int) and not isinstance(j, bool) and 0 <= j < LBR_MNJ for j in joints)):
        raise r.error('joints', f'expected distinct joint indices 0..{LBR_MNJ - 1}, got {joints!r}', joints)
    return list(joints)


class FaultInjector:
    """Evaluates the faults of each arm at mock time t [s]; draws from the seeded generators.

    Counters go to the ``stats`` object passed in (attributes tx_dropped_fault, tx_duplicated,
    tx_corrupted, tx_delayed, rx_dropped_fault).
    """

    def __init__(self, faults: tuple[FaultSpec, ...], arm_names: tuple[str, ...], seed: int = 0) -> None:
        self._arm_names, self._seed, self._n = arm_names, seed, 0
        self._by_arm: dict[str, list[tuple[FaultSpec, np.random.Generator]]] = {a: [] for a in arm_names}
        self._zero = np.zeros(LBR_MNJ)
        self.add(faults)

    def add(self, faults: tuple[FaultSpec, ...]) -> None:
        """Append entries (their index continues the list's); safe while another thread evaluates."""
        by_arm = {a: list(v) for a, v in self._by_arm.items()}
        for i, f in enumerate(faults, start=self._n):
            for j, arm in enumerate(self._arm_names):
                if f.arm is None or f.arm == arm:
                    by_arm[arm].append((f, np.random.default_rng([self._seed, i, j])))
        self._n += len(faults)
        self._by_arm = by_arm                       # one reference swap: readers see old or new

    def has_any(self, arm: str) -> bool:
        return bool(self._by_arm[arm])

    def _active(self, arm: str, t_s: float, kinds: tuple[str, ...]):
        return [(f, g) for f, g in self._by_arm[arm] if f.type in kinds and f.active(t_s)]

    def joint_torque(self, arm: str, t_s: float) -> np.ndarray | None:
        """[Nm] (7,) external joint torque of the active torque pulses, or None."""
        active = self._active(arm, t_s, ('torque_pulse',))
        if not active:
            return None
        tau = self._zero.copy()
        for f, _ in active:
            tau[f.values['joints']] += f.values['torque_nm']
        return tau

    def wrench_world(self, arm: str, t_s: float) -> np.ndarray | None:
        """(6,) force [N] and moment [Nm] in world axes at the flange, of the active force pulses, or None."""
        active = self._active(arm, t_s, ('force_pulse',))
        return sum(f.values['wrench_world'] for f, _ in active) if active else None

    def velocity(self, arm: str, t_s: float) -> np.ndarray | None:
        """[rad/s] (7,) velocity perturbation of the active entries, or None."""
        active = self._active(arm, t_s, ('velocity_perturbation',))
        if not active:
            return None
        v = self._zero.copy()
        for f, _ in active:
            fv = f.values
            s = math.sin(2 * math.pi * fv['frequency_hz'] * (t_s - f.start_s) + fv['phase_rad']) \
                if fv['frequency_hz'] > 0 else 1.0
            v[fv['joints']] += fv['amplitude_rad_s'] * s
        return v

    def drop_incoming(self, arm: str, t_s: float, stats: Any) -> bool:
        """True when a received command is to be lost (packet_loss, direction cmd/both)."""
        for f, g in self._active(arm, t_s, ('packet_loss',)):
            if f.values['direction'] != 'msr' and g.random() < f.values['probability']:
                stats.rx_dropped_fault += 1
                return True
        return False

    def outgoing(self, arm: str, t_s: float, payload: bytes, stats: Any) -> list[tuple[float, bytes]]:
        """What leaves for one measurement: [(delay [s], bytes), ...] — empty when lost, two when duplicated."""
        active = self._active(arm, t_s, ('packet_loss', 'delay', 'duplicate', 'corrupt'))
        if not active:
            return [(0.0, payload)]
        for f, g in active:
            if f.type == 'packet_loss' and f.values['direction'] != 'cmd' and g.random() < f.values['probability']:
                stats.tx_dropped_fault += 1
                return []
        for f, g in active:
            if f.type == 'corrupt' and g.random() < f.values['probability']:
                payload = _corrupt(payload, f.values['mode'], g)
                stats.tx_corrupted += 1
        copies = 1
        for f, g in active:
            if f.type == 'duplicate' and g.random() < f.values['probability']:
                copies += 1
                stats.tx_duplicated += 1
        out = []
        for _ in range(copies):
            delay = 0.0
            for f, g in active:
                if f.type == 'delay':
                    jitter = f.values['jitter_s']
                    delay += f.values['seconds'] + (g.uniform(0.0, jitter) if jitter else 0.0)
            if delay > 0.0:
                stats.tx_delayed += 1
            out.append((delay, payload))
        return out


def _corrupt(payload: bytes, mode: str, g: np.random.Generator) -> bytes:
    buf = bytearray(payload)
    if mode == 'bitflip':
        bit = int(g.integers(len(buf) * 8))
        buf[bit // 8] ^= 1 << (bit % 8)
        return bytes(buf)
    how = int(g.integers(4))
    if how == 0:                                          # truncated
        return bytes(buf[:int(g.integers(len(buf)))])
    if how == 1:                                          # wrong datagram_id
        struct.pack_into('<H', buf, 6, struct.unpack_from('<H', buf, 6)[0] ^ (1 << int(g.integers(16))))
    elif how == 2:                                        # wrong packet_size
        struct.pack_into('<H', buf, 4, struct.unpack_from('<H', buf, 4)[0] ^ (1 << int(g.integers(16))))
    else:                                                 # NaN in a float field
        struct.pack_into('<f', buf, 4 * int(g.choice(_FLOAT_WORDS)), math.nan)
    return bytes(buf)
