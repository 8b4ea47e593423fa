"""A measurement datagram kept filled between cycles: the KRC side's fast path to the bytes of encode_msr.

The KRC mock sends one 916-byte measurement per arm every cycle, most of it float fields it has just
computed as float64 arrays. Setting them on an MsrDatagram and calling encode_msr gathers and checks
every field again (getters, shapes, a concatenate) each time; MsrWriter instead keeps the float words
as one float64 array whose views carry the fields' names and shapes (from the codec's own layout table),
so a sender writes each value straight into its place, once, and leaves constant fields alone.
``finish()`` then does what encode_msr does after gathering, with the same functions: one float32 range
check over every float word (a failure names the field), the float32 cast, the integer fields packed
with struct at their offsets. Same rounding, same checks, same bytes::

    w = MsrWriter()
    w.temperature[:] = 30.0                 # constant: once
    ...                                     # every cycle:
    w.msr_jnt_pos[:] = q
    w.send_seq_count, w.timestamp, w.state = seq, t_s, FriState.MON
    payload = w.finish()                    # == encode_msr(the MsrDatagram with the same values)
"""

from __future__ import annotations

import struct

import numpy as np

from vm_fri_mock.errors import FriRangeError
from vm_fri_mock.fri.codec import (_CONTROLS, _HEAD, _I32, _KRL_INTS, _MSR_176, _MSR_SCALAR_WORDS, _MSR_SLOTS,
                                   _QUALITIES, _STATES, _U16, _U16X2, _U32, _enum, _in_float32_range, _non_finite,
                                   _range_error)
from vm_fri_mock.fri.protocol import FRI_USER_SIZE, MSR_DATAGRAM_ID, MSR_SIZE, FriControl, FriQuality, FriState

__all__ = ['MsrWriter']

assert _MSR_SCALAR_WORDS == (35, *range(37, 44))   # finish() writes them as word 35 and a slice
_KIND = 'measurement'


class MsrWriter:
    """The fields of one measurement datagram, float arrays as float64 views into one word array.

    Array fields (write into them, never rebind): real_data (16,), temperature (7,), msr_jnt_pos,
    msr_cart_pos (12,), cmd_jnt_pos, cmd_jnt_pos_fri_offset, cmd_cart_pos, cmd_cart_pos_fri_offset,
    msr_jnt_trq, est_ext_jnt_trq, est_ext_tcp_ft (6,), jacobian (6, 7), mass_matrix (7, 7), gravity;
    names, units and shapes as in datagrams.py. Scalars and integers are plain attributes, all zero
    (or the enums' first member) at the start; head.packet_size and datagram_id are always right.
    One writer per sender thread: finish() reads the fields as they are.
    """

    real_data: np.ndarray               # views into ``words``, made from the codec's table in __init__
    temperature: np.ndarray
    msr_jnt_pos: np.ndarray
    msr_cart_pos: np.ndarray
    cmd_jnt_pos: np.ndarray
    cmd_jnt_pos_fri_offset: np.ndarray
    cmd_cart_pos: np.ndarray
    cmd_cart_pos_fri_offset: np.ndarray
    msr_jnt_trq: np.ndarray
    est_ext_jnt_trq: np.ndarray
    est_ext_tcp_ft: np.ndarray
    jacobian: np.ndarray
    mass_matrix: np.ndarray
    gravity: np.ndarray

    def __init__(self) -> None:
        self.words = np.zeros(MSR_SIZE // 4)       # integer words stay 0 here; finish() packs them
        for name, _, a, b, shape in _MSR_SLOTS:
            if shape:
                setattr(self, name.rpartition('.')[2], self.words[a:b].reshape(shape))
        assert all(hasattr(self, n) for n in type(self).__annotations__)
        self.send_seq_count = self.refl_seq_count = 0
        self.int_data: list[int] = [0] * FRI_USER_SIZE     # 16 ints (assign items, keep the length)
        self.bool_data = self.fill = 0
        self.timestamp = 0.0                       # [s]
        self.state, self.quality = FriState.OFF, FriQuality.UNACCEPTABLE
        self.desired_msr_sample_time = self.desired_cmd_sample_time = 0.0   # [s]
        self.safety_limits = 0.0
        self.answer_rate = self.latency = self.jitter = self.miss_rate = 0.0   # latency, jitter [s]
        self.miss_counter = 0
        self.power, self.control, self.error, self.warning = 0, FriControl.OTHER, 0, 0

    def finish(self) -> bytes:
        """The datagram's bytes, exactly those encode_msr gives for the same values.

        Raises:
            FriNonFiniteError (a float beyond float32 or NaN/inf, named), FriRangeError (an integer
            field out of its C range or an enum field not a member's value).
        """
        f = self.words
        f[35] = self.timestamp                     # words 36 (state, quality) and 44.. (integers) between
        f[37:44] = (self.desired_msr_sample_time, self.desired_cmd_sample_time, self.safety_limits,
                    self.answer_rate, self.latency, self.jitter, self.miss_rate)
        if not _in_float32_range(f):
            raise _non_finite(_KIND, f, _MSR_SLOTS)
        state = _enum(_KIND, 'intf.state', self.state, _STATES)
        quality = _enum(_KIND, 'intf.quality', self.quality, _QUALITIES)
        control = _enum(_KIND, 'robot.control', self.control, _CONTROLS)
        out = f.astype('<f4')
        try:
            _HEAD.pack_into(out, 0, self.send_seq_count, self.refl_seq_count, MSR_SIZE, MSR_DATAGRAM_ID)
            _KRL_INTS.pack_into(out, 72, *self.int_data, self.bool_data, self.fill)
            _U16X2.pack_into(out, 144, state, quality)
            _MSR_176.pack_into(out, 176, self.miss_counter, self.power, control, self.error, self.warning)
        except struct.error as exc:
            raise self._range_error(exc) from None
        return out.tobytes()

    def _range_error(self, exc: struct.error) -> FriRangeError:
        """The integer field that did not fit, named as encode_msr names it (slow path)."""
        return _range_error(_KIND, (
            ('head.send_seq_count', self.send_seq_count, _U16), ('head.refl_seq_count', self.refl_seq_count, _U16),
            *((f'krl.int_data[{i}]', v, _I32) for i, v in enumerate(self.int_data)),
            ('krl.bool_data', self.bool_data, _U16), ('krl.fill', self.fill, _U16),
            ('intf.stat.miss_counter', self.miss_counter, _U32), ('robot.power', self.power, _U16),
            ('robot.error', self.error, _U16), ('robot.warning', self.warning, _U16)), exc)

