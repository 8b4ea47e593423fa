"""vm_fri_mock.fri.writer: MsrWriter gives exactly the bytes of encode_msr, and refuses what it refuses."""

from __future__ import annotations

import warnings
from operator import attrgetter

import numpy as np
import pytest

from test_fri_codec import MSR_LAYOUT, build, check, msr_bytes, random_datagram
from vm_fri_mock import fri
from vm_fri_mock.errors import FriNonFiniteError, FriRangeError


def write(msr: fri.MsrDatagram, w: fri.MsrWriter | None = None) -> fri.MsrWriter:
    """``w`` (a new writer if None) holding every value of ``msr``: arrays into the views, the rest set."""
    w = w or fri.MsrWriter()
    for _, code, name, _ in MSR_LAYOUT:
        if name in ('head.packet_size', 'head.datagram_id'):
            continue
        value, last = attrgetter(name)(msr), name.rpartition('.')[2]
        if name == 'krl.int_data':
            w.int_data[:] = [int(v) for v in value]
        elif code.endswith('f') and code[0].isdigit():
            getattr(w, last)[...] = value
        else:
            setattr(w, last, value)
    return w


def finish_error(w: fri.MsrWriter, error: type) -> Exception:
    with warnings.catch_warnings():
        warnings.simplefilter('error')   # no float32 overflow warning on the way either
        with pytest.raises(error) as info:
            w.finish()
    return info.value


def test_hand_built_values_give_the_layout_bytes():
    assert write(build(MSR_LAYOUT, fri.MsrDatagram())).finish() == msr_bytes()


def test_fresh_writer_is_a_fresh_datagram():
    assert fri.MsrWriter().finish() == fri.encode_msr(fri.MsrDatagram())


def test_random_values_give_the_bytes_of_encode_msr_also_when_the_writer_is_reused():
    rng = np.random.default_rng(20261217)
    w = fri.MsrWriter()
    for _ in range(200):
        msr = random_datagram(MSR_LAYOUT, fri.MsrDatagram(), rng)
        assert write(msr, w).finish() == fri.encode_msr(msr)


def test_views_have_the_fields_shapes():
    w = fri.MsrWriter()
    assert w.jacobian.shape == (6, 7) and w.mass_matrix.shape == (7, 7) and w.real_data.shape == (16,)
    assert w.msr_cart_pos.shape == (12,) and w.est_ext_tcp_ft.shape == (6,) and w.gravity.shape == (7,)
    w.mass_matrix[2, 5] = 1.5
    assert fri.decode_msr(w.finish()).data.mass_matrix[2, 5] == 1.5


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -1e39, 1e300])
def test_refuses_non_finite_naming_the_field(bad):
    w = fri.MsrWriter()
    w.jacobian[4, 1] = bad
    check(finish_error(w, FriNonFiniteError), 'data.jacobian[4, 1]', 'a finite float32', str(bad))
    w = fri.MsrWriter()
    w.latency = bad
    check(finish_error(w, FriNonFiniteError), 'intf.stat.latency', 'a finite float32', str(bad))


@pytest.mark.parametrize('name, value, expected', [
    ('send_seq_count', 65536, 'an integer in [0, 65535]'),
    ('miss_counter', -5, 'an integer in [0, 4294967295]'),
    ('state', 3, 'a FriState value [0, 1, 2]'),
    ('control', 1.0, 'a FriControl value [0, 1, 2, 3]'),
])
def test_refuses_integers_out_of_range(name, value, expected):
    w = fri.MsrWriter()
    setattr(w, name, value)
    field = {'send_seq_count': 'head.send_seq_count', 'miss_counter': 'intf.stat.miss_counter',
             'state': 'intf.state', 'control': 'robot.control'}[name]
    check(finish_error(w, FriRangeError), field, expected, str(value))


def test_refuses_a_krl_int_beyond_int32():
    w = fri.MsrWriter()
    w.int_data[3] = 2**31
    check(finish_error(w, FriRangeError), 'krl.int_data[3]', 'an integer in [-2147483648, 2147483647]', str(2**31))
