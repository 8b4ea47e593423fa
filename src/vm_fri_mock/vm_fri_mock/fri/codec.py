"""Bytes <-> datagram objects, byte-exact to shared/fri/FRI_LAYOUT.md (friComm.h rev 1.17).

The whole datagram is read as float32 words (word = byte offset / 4) into one float64 array whose
slices become the objects' arrays; integer fields go through struct at their byte offsets. One
vectorised test checks every float at once; only when it fails does a slow path find the field to name.

Speed (the bridge decodes and encodes at 500 Hz per arm, the KRC mock too): numpy calls on arrays this
small cost their call overhead, not their arithmetic, so each direction uses as few as it can. Encoding
first tries one ``np.concatenate`` of every array field (shapes checked up front, as a tuple); anything
it cannot take (a list, a wrong shape or type, a value beyond float32) goes to the general field-by-field
path, which produces the same bytes or names the offending field. Reductions (``.all()``, ``.max()``)
cost about three element-wise calls, so the checks compare a boolean array's bytes with all-true bytes.
"""

from __future__ import annotations

import math
import struct
from dataclasses import fields
from enum import IntEnum
from functools import reduce
from itertools import combinations
from operator import attrgetter, index, or_

import numpy as np

from vm_fri_mock.errors import (FriCodecError, FriDatagramIdError, FriLengthError, FriNonFiniteError,
                                FriPacketSizeError, FriRangeError, FriShapeError)
from vm_fri_mock.fri.datagrams import CmdData, CmdDatagram, Head, Intf, Krl, MsrData, MsrDatagram, Robot, Stat
from vm_fri_mock.fri.protocol import (CMD_DATAGRAM_ID, CMD_SIZE, FRI_USER_SIZE, MSR_DATAGRAM_ID, MSR_SIZE,
                                      CmdFlags, FriControl, FriQuality, FriState)

# Float fields: (path in the dataclasses, first word, shape). Words = byte offsets of the layout / 4.
_MSR_FLOATS = (
    ('krl.real_data', 2, (16,)), ('intf.timestamp', 35, ()),
    ('intf.desired_msr_sample_time', 37, ()), ('intf.desired_cmd_sample_time', 38, ()),
    ('intf.safety_limits', 39, ()), ('intf.stat.answer_rate', 40, ()), ('intf.stat.latency', 41, ()),
    ('intf.stat.jitter', 42, ()), ('intf.stat.miss_rate', 43, ()), ('robot.temperature', 47, (7,)),
    ('data.msr_jnt_pos', 54, (7,)), ('data.msr_cart_pos', 61, (12,)), ('data.cmd_jnt_pos', 73, (7,)),
    ('data.cmd_jnt_pos_fri_offset', 80, (7,)), ('data.cmd_cart_pos', 87, (12,)),
    ('data.cmd_cart_pos_fri_offset', 99, (12,)), ('data.msr_jnt_trq', 111, (7,)),
    ('data.est_ext_jnt_trq', 118, (7,)), ('data.est_ext_tcp_ft', 125, (6,)),
    ('data.jacobian', 131, (6, 7)), ('data.mass_matrix', 173, (7, 7)), ('data.gravity', 222, (7,)),
)
_CMD_FLOATS = (
    ('krl.real_data', 2, (16,)), ('cmd.jnt_pos', 36, (7,)), ('cmd.cart_pos', 43, (12,)),
    ('cmd.add_jnt_trq', 55, (7,)), ('cmd.add_tcp_ft', 62, (6,)), ('cmd.jnt_stiffness', 68, (7,)),
    ('cmd.jnt_damping', 75, (7,)), ('cmd.cart_stiffness', 82, (6,)), ('cmd.cart_damping', 88, (6,)),
)
_MSR_INT_WORDS = np.array([0, 1, *range(18, 35), 36, 44, 45, 46])   # head, krl ints+bools, u16/u32 fields
_CMD_INT_WORDS = np.array([0, 1, *range(18, 36)])                   # head, krl ints+bools, cmd_flags
# Fast encode: scalar float words, then the array fields that fill the words from _*_ARRAYS_FROM to the end.
_MSR_SCALAR_WORDS = (35, 37, 38, 39, 40, 41, 42, 43)
_MSR_SCALARS = attrgetter('intf.timestamp', 'intf.desired_msr_sample_time', 'intf.desired_cmd_sample_time',
                          'intf.safety_limits', 'intf.stat.answer_rate', 'intf.stat.latency', 'intf.stat.jitter',
                          'intf.stat.miss_rate')
_MSR_ARRAYS_FROM, _CMD_ARRAYS_FROM = 47, 36
_HEAD = struct.Struct('<4H')             # byte 0
_KRL_INTS = struct.Struct('<16i2H')      # byte 72: int_data, bool_data, fill
_MSR_136 = struct.Struct('<2Hf2H7fI4H')  # byte 136: bool_data, fill, all of intf, robot's u16s
_U16X2 = struct.Struct('<2H')            # byte 144: state, quality
_MSR_176 = struct.Struct('<I4H')         # byte 176: miss_counter, power, control, error, warning
_CMD_136 = struct.Struct('<2HI')         # byte 136: bool_data, fill, cmd_flags
_CMD_140 = struct.Struct('<I')          # byte 140: cmd_flags
_FLT_MAX = float(np.finfo(np.float32).max)
_FLOAT32 = f'a finite float32 (|x| <= {_FLT_MAX:.8g})'
_U16, _U32, _I32 = (0, 0xFFFF), (0, 0xFFFFFFFF), (-2**31, 2**31 - 1)
_STATES, _QUALITIES, _CONTROLS = tuple(FriState), tuple(FriQuality), tuple(FriControl)  # index = value
_KNOWN_FLAGS = {int(f): f for f in (reduce(or_, c, CmdFlags(0))
                                     for n in range(len(CmdFlags) + 1) for c in combinations(CmdFlags, n))}


def _slots(table: tuple) -> tuple:
    return tuple((name, attrgetter(name), w, w + math.prod(shape), shape) for name, w, shape in table)


def _keep_mask(int_words: np.ndarray, size: int) -> np.ndarray:
    """uint32 words: all ones on float words, 0 on integer words (``bits & mask`` zeroes the integers)."""
    mask = np.full(size // 4, 0xFFFFFFFF, np.uint32)
    mask[int_words] = 0
    return mask


def _arrays_after(table: tuple, first_word: int) -> tuple[attrgetter, tuple]:
    """(getter of every array field from ``first_word`` on, in word order; their shapes)."""
    rows = [(name, shape) for name, w, shape in table if w >= first_word]
    return attrgetter(*(name for name, _ in rows)), tuple(shape for _, shape in rows)


_MSR_SLOTS, _CMD_SLOTS = _slots(_MSR_FLOATS), _slots(_CMD_FLOATS)
_MSR_KEEP, _CMD_KEEP = _keep_mask(_MSR_INT_WORDS, MSR_SIZE), _keep_mask(_CMD_INT_WORDS, CMD_SIZE)
_MSR_ARRAYS, _MSR_ARRAY_SHAPES = _arrays_after(_MSR_FLOATS, _MSR_ARRAYS_FROM)
_CMD_ARRAYS, _CMD_ARRAY_SHAPES = _arrays_after(_CMD_FLOATS, _CMD_ARRAYS_FROM)
_FLT_MAX_WORDS = {n: np.full(n, _FLT_MAX) for n in (MSR_SIZE // 4, CMD_SIZE // 4)}
_ALL_TRUE = {n: b'\x01' * n for n in (MSR_SIZE // 4, CMD_SIZE // 4)}
_SHAPE = attrgetter('shape')


def _tiles(slots: tuple, int_words: np.ndarray, size: int) -> bool:
    words = sorted([*int_words.tolist(), *(w for _, _, a, b, _ in slots for w in range(a, b))])
    return words == list(range(size // 4))


assert _tiles(_MSR_SLOTS, _MSR_INT_WORDS, MSR_SIZE) and _tiles(_CMD_SLOTS, _CMD_INT_WORDS, CMD_SIZE)
# The fast encode covers every float word: krl.real_data at word 2, the scalars, the arrays to the end.
assert _MSR_SCALAR_WORDS == tuple(w for _, w, shape in _MSR_FLOATS if not shape)
assert [(n, w) for n, w, shape in _MSR_FLOATS if shape and w < _MSR_ARRAYS_FROM] == [('krl.real_data', 2)]
assert [(n, w) for n, w, _ in _CMD_FLOATS if w < _CMD_ARRAYS_FROM] == [('krl.real_data', 2)]
assert max(_MSR_INT_WORDS) < _MSR_ARRAYS_FROM and max(_CMD_INT_WORDS) < _CMD_ARRAYS_FROM
# decode_* build MsrData and CmdData positionally, in the tables' word order.
assert [f.name for f in fields(MsrData)] == [n[5:] for n, _, _ in _MSR_FLOATS if n.startswith('data.')]
assert [f.name for f in fields(CmdData)][1:] == [n[4:] for n, _, _ in _CMD_FLOATS if n.startswith('cmd.')]


def _check_head(kind: str, size: int, ident: int, want_size: int, want_ident: int) -> None:
    if ident != want_ident:
        other = {MSR_DATAGRAM_ID: 'a measurement', CMD_DATAGRAM_ID: 'a command'}.get(ident)
        raise FriDatagramIdError(kind, 'head.datagram_id', ident, want_ident,
                                 f'this is {other} datagram' if other else 'unknown FRI version or stray packet')
    if size != want_size:
        raise FriPacketSizeError(kind, 'head.packet_size', size, want_size, f'the datagram is {want_size} bytes')


def _non_finite(kind: str, f: np.ndarray, slots: tuple) -> FriNonFiniteError:
    """The first float field of ``f`` that is not a finite float32, as an error naming it (slow path)."""
    with np.errstate(all='ignore'):   # signalling NaNs would warn on every cast and compare
        f = f.astype(np.float64)
        for name, _, a, b, shape in slots:
            seg = f[a:b]
            bad = np.flatnonzero(~(np.abs(seg) <= _FLT_MAX))
            if bad.size:
                where = f'[{", ".join(str(int(i)) for i in np.unravel_index(bad[0], shape))}]' if shape else ''
                return FriNonFiniteError(kind, name + where, float(seg[bad[0]]), _FLOAT32)
    raise AssertionError('_non_finite called on finite words')


def _enum(kind: str, name: str, value: int, members: tuple) -> IntEnum:
    """The member of ``value`` (int, numpy int or member); a float or an unknown value raises."""
    try:
        i = index(value)
    except TypeError:
        i = -1
    if 0 <= i < len(members):
        return members[i]
    raise FriRangeError(kind, name, value, f'a {type(members[0]).__name__} value {[int(m) for m in members]}')


def _range_error(kind: str, fields: tuple, cause: Exception) -> FriRangeError:
    """The first integer field out of its C range, as an error naming it (slow path after a struct.error)."""
    for name, value, (lo, hi) in fields:
        try:
            ok = lo <= index(value) <= hi
        except TypeError:
            ok = False
        if not ok:
            return FriRangeError(kind, name, value, f'an integer in [{lo}, {hi}]')
    return FriRangeError(kind, 'integer fields', cause, 'values that fit their C types')


def _shared_ints(head: Head, krl: Krl, int_data: list[int]) -> tuple:
    """(name, value, range) of the integer fields both datagrams have, for _range_error."""
    return (('head.send_seq_count', head.send_seq_count, _U16), ('head.refl_seq_count', head.refl_seq_count, _U16),
            *((f'krl.int_data[{i}]', v, _I32) for i, v in enumerate(int_data)),
            ('krl.bool_data', krl.bool_data, _U16), ('krl.fill', krl.fill, _U16))


def _int_data(kind: str, values: object) -> list[int]:
    ints = np.asarray(values)
    if ints.shape != (FRI_USER_SIZE,) or ints.dtype.kind not in 'iu':
        raise FriShapeError(kind, 'krl.int_data', f'{ints.dtype} {ints.shape}', f'integers of shape ({FRI_USER_SIZE},)')
    return ints.tolist()


def _floats(kind: str, obj: object, slots: tuple, n_words: int) -> np.ndarray:
    """All float fields of ``obj`` in word order (integer words 0), checked for shape and float32 range."""
    f = np.zeros(n_words)
    name, value, shape = '', None, ()
    try:
        for name, get, a, b, shape in slots:
            value = get(obj)
            if not shape:
                f[a] = value
                continue
            x = value if type(value) is np.ndarray else np.asarray(value, dtype=np.float64)
            if x.shape != shape:
                raise FriShapeError(kind, name, x.shape, shape)
            f[a:b] = x if len(shape) == 1 else x.reshape(-1)
    except FriCodecError:
        raise
    except (TypeError, ValueError):
        raise FriShapeError(kind, name, type(value).__name__, f'numbers of shape {shape}') from None
    if not np.abs(f).max() <= _FLT_MAX:   # NaN (max propagates it), inf, or beyond float32: name it
        raise _non_finite(kind, f, slots)
    return f


def _in_float32_range(f: np.ndarray) -> bool:
    """Every word of ``f`` (float64) a finite float32: |x| <= FLT_MAX (False on NaN and inf), no warning."""
    return (np.abs(f) <= _FLT_MAX_WORDS[f.size]).tobytes() == _ALL_TRUE[f.size]


def _fast_floats(real_data: object, scalars: tuple, scalar_words: tuple, arrays: tuple, shapes: tuple,
                 first_word: int, n_words: int) -> np.ndarray | None:
    """The float words of the usual datagram in one concatenate, or None for the general path.

    None when an array field is not an ndarray of its shape, a value does not convert the way the
    general path would take it, or a value is not a finite float32 (the general path names the field).
    """
    try:
        if real_data.shape != (FRI_USER_SIZE,) or tuple(map(_SHAPE, arrays)) != shapes:
            return None
        f = np.zeros(n_words)
        f[2:18] = real_data
        for w, value in zip(scalar_words, scalars):
            f[w] = value
        np.concatenate(arrays, axis=None, out=f[first_word:])   # casting same_kind: numbers only
    except (AttributeError, TypeError, ValueError):
        return None
    return f if _in_float32_range(f) else None


def _words(kind: str, buf: bytes, keep: np.ndarray, slots: tuple) -> np.ndarray:
    """The datagram as float64 words, integer words 0; raises if a float field is NaN/inf.

    ``keep`` zeroes the integer words (they may look like signalling NaNs) in the same call that copies
    the bits out of ``buf``; isfinite, unlike a cast or a dot, does not warn on signalling NaNs.
    """
    f = (np.frombuffer(buf, '<u4') & keep).view(np.float32)   # native order after the &: same values
    if np.isfinite(f).tobytes() != _ALL_TRUE[f.size]:
        raise _non_finite(kind, f, slots)
    return f.astype(np.float64)


def decode_msr(buf: bytes) -> MsrDatagram:
    """Decode a measurement datagram (the remote side); arrays are float64 views into one private buffer.

    Raises:
        FriLengthError, FriDatagramIdError, FriPacketSizeError, FriNonFiniteError, FriRangeError (enums).
    """
    kind = 'measurement'
    if len(buf) != MSR_SIZE:
        raise FriLengthError(kind, 'length [bytes]', len(buf), MSR_SIZE)
    send, refl, size, ident = _HEAD.unpack_from(buf, 0)
    _check_head(kind, size, ident, MSR_SIZE, MSR_DATAGRAM_ID)
    (bool_data, fill, timestamp, state, quality, msr_dt, cmd_dt, safety, answer_rate, latency, jitter, miss_rate,
     miss_counter, power, control, error, warning) = _MSR_136.unpack_from(buf, 136)
    f = _words(kind, buf, _MSR_KEEP, _MSR_SLOTS)
    intf = Intf(timestamp, _enum(kind, 'intf.state', state, _STATES),
                _enum(kind, 'intf.quality', quality, _QUALITIES), msr_dt, cmd_dt, safety,
                Stat(answer_rate, latency, jitter, miss_rate, miss_counter))
    robot = Robot(power, _enum(kind, 'robot.control', control, _CONTROLS), error, warning, f[47:54])
    data = MsrData(   # positional, in field order: msr_jnt_pos, msr_cart_pos, cmd_jnt_pos, cmd_jnt_pos_fri_offset,
        # cmd_cart_pos, cmd_cart_pos_fri_offset, msr_jnt_trq, est_ext_jnt_trq, est_ext_tcp_ft, jacobian, mass, gravity
        f[54:61], f[61:73], f[73:80], f[80:87], f[87:99], f[99:111], f[111:118], f[118:125], f[125:131],
        f[131:173].reshape(6, 7), f[173:222].reshape(7, 7), f[222:229])
    krl = Krl(f[2:18], np.frombuffer(buf, '<i4', FRI_USER_SIZE, 72).copy(), bool_data, fill)
    return MsrDatagram(Head(send, refl, size, ident), krl, intf, robot, data)


def encode_msr(msr: MsrDatagram) -> bytes:
    """Encode a measurement datagram (the KRC side).

    Raises:
        FriDatagramIdError, FriPacketSizeError, FriNonFiniteError, FriShapeError, FriRangeError.
    """
    kind = 'measurement'
    head, krl, intf, robot = msr.head, msr.krl, msr.intf, msr.robot
    _check_head(kind, head.packet_size, head.datagram_id, MSR_SIZE, MSR_DATAGRAM_ID)
    state = _enum(kind, 'intf.state', intf.state, _STATES)
    quality = _enum(kind, 'intf.quality', intf.quality, _QUALITIES)
    control = _enum(kind, 'robot.control', robot.control, _CONTROLS)
    f = _fast_floats(krl.real_data, _MSR_SCALARS(msr), _MSR_SCALAR_WORDS, _MSR_ARRAYS(msr), _MSR_ARRAY_SHAPES,
                     _MSR_ARRAYS_FROM, MSR_SIZE // 4)
    out = (_floats(kind, msr, _MSR_SLOTS, MSR_SIZE // 4) if f is None else f).astype('<f4')
    int_data = _int_data(kind, krl.int_data)
    try:
        _HEAD.pack_into(out, 0, head.send_seq_count, head.refl_seq_count, head.packet_size, head.datagram_id)
        _KRL_INTS.pack_into(out, 72, *int_data, krl.bool_data, krl.fill)
        _U16X2.pack_into(out, 144, state, quality)
        _MSR_176.pack_into(out, 176, intf.stat.miss_counter, robot.power, control, robot.error, robot.warning)
    except struct.error as exc:
        raise _range_error(kind, (
            *_shared_ints(head, krl, int_data),
            ('intf.stat.miss_counter', intf.stat.miss_counter, _U32), ('robot.power', robot.power, _U16),
            ('robot.error', robot.error, _U16), ('robot.warning', robot.warning, _U16)), exc) from None
    return out.tobytes()


def decode_cmd(buf: bytes) -> CmdDatagram:
    """Decode a command datagram (the KRC side); arrays are float64 views into one private buffer.

    Raises:
        FriLengthError, FriDatagramIdError, FriPacketSizeError, FriNonFiniteError.
    """
    kind = 'command'
    if len(buf) != CMD_SIZE:
        raise FriLengthError(kind, 'length [bytes]', len(buf), CMD_SIZE)
    send, refl, size, ident = _HEAD.unpack_from(buf, 0)
    _check_head(kind, size, ident, CMD_SIZE, CMD_DATAGRAM_ID)
    bool_data, fill, flags = _CMD_136.unpack_from(buf, 136)
    f = _words(kind, buf, _CMD_KEEP, _CMD_SLOTS)
    flags = _KNOWN_FLAGS.get(flags) or CmdFlags(flags)   # unknown bits are kept (IntFlag boundary KEEP)
    cmd = CmdData(flags, f[36:43], f[43:55], f[55:62], f[62:68], f[68:75], f[75:82], f[82:88], f[88:94])   # field order
    krl = Krl(f[2:18], np.frombuffer(buf, '<i4', FRI_USER_SIZE, 72).copy(), bool_data, fill)
    return CmdDatagram(Head(send, refl, size, ident), krl, cmd)


def encode_cmd(cmd: CmdDatagram) -> bytes:
    """Encode a command datagram (the remote side); NaN/inf anywhere raises, so it never reaches an arm.

    Raises:
        FriDatagramIdError, FriPacketSizeError, FriNonFiniteError, FriShapeError, FriRangeError.
    """
    kind = 'command'
    head, krl = cmd.head, cmd.krl
    _check_head(kind, head.packet_size, head.datagram_id, CMD_SIZE, CMD_DATAGRAM_ID)
    f = _fast_floats(krl.real_data, (), (), _CMD_ARRAYS(cmd), _CMD_ARRAY_SHAPES, _CMD_ARRAYS_FROM, CMD_SIZE // 4)
    out = (_floats(kind, cmd, _CMD_SLOTS, CMD_SIZE // 4) if f is None else f).astype('<f4')
    int_data = _int_data(kind, krl.int_data)
    try:
        _HEAD.pack_into(out, 0, head.send_seq_count, head.refl_seq_count, head.packet_size, head.datagram_id)
        _KRL_INTS.pack_into(out, 72, *int_data, krl.bool_data, krl.fill)
        _CMD_140.pack_into(out, 140, cmd.cmd.cmd_flags)
    except struct.error as exc:
        raise _range_error(kind, (
            *_shared_ints(head, krl, int_data),
            ('cmd.cmd_flags', cmd.cmd.cmd_flags, _U32)), exc) from None
    return out.tobytes()
