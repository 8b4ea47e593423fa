"""vm_fri_mock.fri against byte vectors packed by hand at the offsets of shared/fri/FRI_LAYOUT.md.

The tables below restate the layout independently of the codec: (byte offset, struct code, field, value).
"""

from __future__ import annotations

import struct
import warnings
from enum import Enum, IntFlag
from operator import attrgetter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vm_fri_mock import fri
from vm_fri_mock.errors import (FriCodecError, FriDatagramIdError, FriError, FriLengthError, FriNonFiniteError,
                                FriPacketSizeError, FriRangeError, FriShapeError)
from vm_fri_mock.fri import CmdFlags, FriControl, FriQuality, FriState


def f32(x: float) -> float:
    """``x`` rounded to float32, without numpy."""
    return struct.unpack('<f', struct.pack('<f', x))[0]


def seq(base: float, n: int) -> list[float]:
    return [base + 0.125 * i for i in range(n)]   # exact in float32


JAC = np.array([[10.0 * r + c for c in range(7)] for r in range(6)])     # row r = X Y Z RZ RY RX
MASS = np.array([[100.0 + 7 * r + c for c in range(7)] for r in range(7)])
KRL_INTS = [7, -1007, 2007, -3007, 4007, -5007, 6007, -7007, 8007, -9007, 10007, -11007, 12007, -13007,
            2**31 - 1, -2**31]
KRL_BOOLS = 0b1000_0000_0000_0101   # KRL bools 1, 3 and 16

MSR_LAYOUT = [
    (0, 'H', 'head.send_seq_count', 65535),
    (2, 'H', 'head.refl_seq_count', 41),
    (4, 'H', 'head.packet_size', 916),
    (6, 'H', 'head.datagram_id', 0x2006),
    (8, '16f', 'krl.real_data', seq(-3.0, 16)),
    (72, '16i', 'krl.int_data', KRL_INTS),
    (136, 'H', 'krl.bool_data', KRL_BOOLS),
    (138, 'H', 'krl.fill', 0),
    (140, 'f', 'intf.timestamp', 1234.5),
    (144, 'H', 'intf.state', FriState.CMD),
    (146, 'H', 'intf.quality', FriQuality.PERFECT),
    (148, 'f', 'intf.desired_msr_sample_time', f32(0.002)),
    (152, 'f', 'intf.desired_cmd_sample_time', f32(0.001)),
    (156, 'f', 'intf.safety_limits', 0.75),
    (160, 'f', 'intf.stat.answer_rate', 0.9375),
    (164, 'f', 'intf.stat.latency', f32(0.0004)),
    (168, 'f', 'intf.stat.jitter', f32(0.00005)),
    (172, 'f', 'intf.stat.miss_rate', 0.0625),
    (176, 'I', 'intf.stat.miss_counter', 4_000_000_000),
    (180, 'H', 'robot.power', 0x7F),
    (182, 'H', 'robot.control', FriControl.JNT_IMP),
    (184, 'H', 'robot.error', 0x0102),
    (186, 'H', 'robot.warning', 0x0304),
    (188, '7f', 'robot.temperature', seq(30.0, 7)),
    (216, '7f', 'data.msr_jnt_pos', seq(-0.75, 7)),
    (244, '12f', 'data.msr_cart_pos', seq(2.0, 12)),
    (292, '7f', 'data.cmd_jnt_pos', seq(-1.5, 7)),
    (320, '7f', 'data.cmd_jnt_pos_fri_offset', seq(0.25, 7)),
    (348, '12f', 'data.cmd_cart_pos', seq(5.0, 12)),
    (396, '12f', 'data.cmd_cart_pos_fri_offset', seq(-5.0, 12)),
    (444, '7f', 'data.msr_jnt_trq', seq(-40.0, 7)),
    (472, '7f', 'data.est_ext_jnt_trq', seq(-2.0, 7)),
    (500, '6f', 'data.est_ext_tcp_ft', seq(11.0, 6)),
    (524, '42f', 'data.jacobian', JAC),
    (692, '49f', 'data.mass_matrix', MASS),
    (888, '7f', 'data.gravity', seq(-9.0, 7)),
]
CMD_LAYOUT = [
    (0, 'H', 'head.send_seq_count', 7),
    (2, 'H', 'head.refl_seq_count', 65535),
    (4, 'H', 'head.packet_size', 376),
    (6, 'H', 'head.datagram_id', 0x1005),
    (8, '16f', 'krl.real_data', seq(40.0, 16)),
    (72, '16i', 'krl.int_data', KRL_INTS[::-1]),
    (136, 'H', 'krl.bool_data', 0b0100_0000_0000_0010),
    (138, 'H', 'krl.fill', 0),
    (140, 'I', 'cmd.cmd_flags', fri.JNT_IMP_FLAGS),
    (144, '7f', 'cmd.jnt_pos', seq(-0.5, 7)),
    (172, '12f', 'cmd.cart_pos', seq(1.0, 12)),
    (220, '7f', 'cmd.add_jnt_trq', seq(-3.0, 7)),
    (248, '6f', 'cmd.add_tcp_ft', seq(6.0, 6)),
    (272, '7f', 'cmd.jnt_stiffness', seq(1000.0, 7)),
    (300, '7f', 'cmd.jnt_damping', seq(0.5, 7)),
    (328, '6f', 'cmd.cart_stiffness', seq(2000.0, 6)),
    (352, '6f', 'cmd.cart_damping', seq(0.25, 6)),
]
FLOAT_ROWS = [(kind, row) for kind, layout in (('msr', MSR_LAYOUT), ('cmd', CMD_LAYOUT))
              for row in layout if row[1].endswith('f')]


def pack(layout: list, size: int, **changes: object) -> bytes:
    """The datagram of ``layout`` packed at its offsets; ``changes`` replace values by field ('.' as '__')."""
    buf = bytearray(size)
    for offset, code, name, value in layout:
        value = changes.get(name.replace('.', '__'), value)
        values = np.asarray(value).ravel().tolist() if code[0].isdigit() else [value]
        struct.pack_into('<' + code, buf, offset, *values)
    return bytes(buf)


def build(layout: list, obj: object) -> object:
    """``obj`` with every field of ``layout`` set by hand (not through the decoder)."""
    for _, code, name, value in layout:
        parent, _, last = name.rpartition('.')
        if code[0].isdigit():
            value = np.array(value, dtype=np.int32 if code.endswith('i') else np.float64)
        setattr(attrgetter(parent)(obj), last, value)
    return obj


def is_enum(value: object) -> bool:
    return isinstance(value, Enum) and not isinstance(value, IntFlag)   # cmd_flags may hold any u32


def msr_bytes(**changes: object) -> bytes:
    return pack(MSR_LAYOUT, 916, **changes)


def cmd_bytes(**changes: object) -> bytes:
    return pack(CMD_LAYOUT, 376, **changes)


def assert_fields(obj: object, layout: list) -> None:
    for _, code, name, expected in layout:
        got = attrgetter(name)(obj)
        if code[0].isdigit():
            assert isinstance(got, np.ndarray) and got.shape == np.shape(expected), name
            np.testing.assert_array_equal(got, expected, err_msg=name)
        else:
            assert got == expected, name
            assert type(got) is (type(expected) if isinstance(expected, Enum) else float if code == 'f' else int), name


# --- decode: every field group, at the layout's offsets --------------------------------------------
def test_decode_msr_reads_every_field_at_its_offset():
    assert_fields(fri.decode_msr(msr_bytes()), MSR_LAYOUT)


def test_decode_cmd_reads_every_field_at_its_offset():
    assert_fields(fri.decode_cmd(cmd_bytes()), CMD_LAYOUT)


def test_jacobian_is_row_major_with_rows_x_y_z_rz_ry_rx():
    buf = bytearray(msr_bytes())
    for r, row_name in enumerate(('X', 'Y', 'Z', 'RZ', 'RY', 'RX')):
        for c in range(7):
            struct.pack_into('<f', buf, 524 + 4 * (7 * r + c), 100.0 * r + c)
    jac = fri.decode_msr(bytes(buf)).data.jacobian
    assert jac.shape == (6, 7)
    np.testing.assert_array_equal(jac[3], [300.0 + c for c in range(7)])    # RZ row
    np.testing.assert_array_equal(jac[:, 6], [100.0 * r + 6 for r in range(6)])  # column of joint A6
    mass = fri.decode_msr(msr_bytes()).data.mass_matrix
    assert mass.shape == (7, 7) and mass[2, 5] == 100.0 + 7 * 2 + 5


def test_bool_data_bit_i_is_krl_bool_i_plus_1():
    krl = fri.decode_msr(msr_bytes()).krl
    assert [i + 1 for i in range(16) if krl.bool_data >> i & 1] == [1, 3, 16]


def test_integer_words_that_look_like_nan_are_not_floats():
    nan_bits = struct.unpack('<i', struct.pack('<f', float('nan')))[0]
    buf = msr_bytes(krl__int_data=[nan_bits] * 16, head__send_seq_count=0xFFC0, head__refl_seq_count=0x7FC0,
                    krl__bool_data=0xFFFF, krl__fill=0x7F80, intf__stat__miss_counter=0x7F800000)
    msr = fri.decode_msr(buf)
    assert msr.krl.int_data[0] == nan_bits and msr.intf.stat.miss_counter == 0x7F800000
    assert fri.encode_msr(msr) == buf


def test_decode_accepts_bytearray_and_memoryview():
    buf = cmd_bytes()
    assert fri.encode_cmd(fri.decode_cmd(bytearray(buf))) == buf
    assert fri.encode_cmd(fri.decode_cmd(memoryview(buf))) == buf


def test_unknown_cmd_flag_bits_are_kept():
    cmd = fri.decode_cmd(cmd_bytes(cmd__cmd_flags=0x0002 | 0x0001))   # 0x0002: JNTVEL, not supported
    assert isinstance(cmd.cmd.cmd_flags, CmdFlags) and int(cmd.cmd.cmd_flags) == 0x0003


# --- encode: exactly the hand-packed bytes -------------------------------------------------------
def test_encode_msr_of_hand_built_object_gives_the_layout_bytes():
    assert fri.encode_msr(build(MSR_LAYOUT, fri.MsrDatagram())) == msr_bytes()


def test_encode_cmd_of_hand_built_object_gives_the_layout_bytes():
    assert fri.encode_cmd(build(CMD_LAYOUT, fri.CmdDatagram())) == cmd_bytes()


def test_encode_of_decoded_gives_the_same_bytes():
    assert fri.encode_msr(fri.decode_msr(msr_bytes(krl__fill=0xBEEF))) == msr_bytes(krl__fill=0xBEEF)
    assert fri.encode_cmd(fri.decode_cmd(cmd_bytes(krl__fill=0xBEEF))) == cmd_bytes(krl__fill=0xBEEF)


def test_encode_accepts_lists_and_plain_ints():
    cmd = fri.CmdDatagram()
    cmd.cmd.jnt_pos, cmd.cmd.cmd_flags, cmd.krl.int_data = [0.5] * 7, 0x35, [3] * 16
    back = fri.decode_cmd(fri.encode_cmd(cmd))
    assert back.cmd.cmd_flags == fri.JNT_IMP_FLAGS and back.cmd.jnt_pos.tolist() == [0.5] * 7
    assert back.krl.int_data.tolist() == [3] * 16
    msr = fri.MsrDatagram()
    msr.intf.state, msr.robot.power = np.int64(2), np.uint16(5)
    back = fri.decode_msr(fri.encode_msr(msr))
    assert back.intf.state is FriState.CMD and back.robot.power == 5


# --- round trips ---------------------------------------------------------------------------------
def random_datagram(layout: list, obj: object, rng: np.random.Generator) -> object:
    """Every float field random over many magnitudes; integer fields random in their C ranges."""
    for _, code, name, value in layout:
        parent, _, last = name.rpartition('.')
        if code.endswith('f'):
            shape = np.shape(value)
            new = rng.normal(size=shape) * 10.0 ** rng.uniform(-6, 6, size=shape)
            new = float(new) if shape == () else new
        elif name in ('head.packet_size', 'head.datagram_id'):
            new = value
        elif is_enum(value):
            new = type(value)(rng.integers(len(type(value))))
        elif code == '16i':
            new = rng.integers(-2**31, 2**31, size=16, dtype=np.int32)
        else:
            new = int(rng.integers(0, 2**32 if code == 'I' else 2**16))
        setattr(attrgetter(parent)(obj), last, new)
    return obj


@pytest.mark.parametrize('kind', ['msr', 'cmd'])
def test_random_round_trip_is_exact_up_to_float32(kind):
    layout, new, encode, decode = {'msr': (MSR_LAYOUT, fri.MsrDatagram, fri.encode_msr, fri.decode_msr),
                                   'cmd': (CMD_LAYOUT, fri.CmdDatagram, fri.encode_cmd, fri.decode_cmd)}[kind]
    rng = np.random.default_rng(20240613)
    for _ in range(200):
        sent = random_datagram(layout, new(), rng)
        buf = encode(sent)
        got = decode(buf)
        for _, code, name, _ in layout:
            want = attrgetter(name)(sent)
            if code.endswith('f'):
                np.testing.assert_array_equal(attrgetter(name)(got), np.float32(want), err_msg=name)
            else:
                np.testing.assert_array_equal(attrgetter(name)(got), want, err_msg=name)
        assert encode(got) == buf


def finite32(n: int) -> st.SearchStrategy:
    return st.lists(st.floats(width=32, allow_nan=False, allow_infinity=False), min_size=n, max_size=n)


def layout_values(layout: list) -> st.SearchStrategy:
    fields = {}
    for _, code, name, value in layout:
        if code.endswith('f'):
            fields[name] = finite32(int(code[:-1] or 1)).map(lambda v, c=code: v if c[0].isdigit() else v[0])
        elif name in ('head.packet_size', 'head.datagram_id'):
            fields[name] = st.just(value)
        elif is_enum(value):
            fields[name] = st.sampled_from(list(type(value)))
        elif code == '16i':
            fields[name] = st.lists(st.integers(-2**31, 2**31 - 1), min_size=16, max_size=16)
        else:
            fields[name] = st.integers(0, 2**32 - 1 if code == 'I' else 2**16 - 1)
    return st.fixed_dictionaries(fields)


@settings(max_examples=150, derandomize=True, deadline=None)
@given(layout_values(MSR_LAYOUT), layout_values(CMD_LAYOUT))
def test_any_valid_bytes_decode_and_encode_back_byte_exact(msr_values, cmd_values):
    msr_buf = msr_bytes(**{k.replace('.', '__'): v for k, v in msr_values.items()})
    cmd_buf = cmd_bytes(**{k.replace('.', '__'): v for k, v in cmd_values.items()})
    msr, cmd = fri.decode_msr(msr_buf), fri.decode_cmd(cmd_buf)
    assert msr.data.msr_jnt_pos.tolist() == msr_values['data.msr_jnt_pos']
    assert cmd.cmd.jnt_pos.tolist() == cmd_values['cmd.jnt_pos']
    assert fri.encode_msr(msr) == msr_buf and fri.encode_cmd(cmd) == cmd_buf   # also keeps -0.0, subnormals


# --- errors: each case its own exception, with expected vs got -----------------------------------
def check(error: FriCodecError, field: str, expected: str, got: str) -> None:
    assert isinstance(error, FriError) and isinstance(error, ValueError)
    assert error.field == field
    message = str(error)
    assert field in message and f'expected {expected}' in message and f'got {got}' in message, message


@pytest.mark.parametrize('n', [0, 8, 376, 915, 917, 1500])
def test_decode_msr_wrong_length(n):
    with pytest.raises(FriLengthError) as info:
        fri.decode_msr(msr_bytes()[:n].ljust(n, b'\0'))
    check(info.value, 'length [bytes]', '916', str(n))
    assert (info.value.got, info.value.expected) == (n, 916)


@pytest.mark.parametrize('n', [0, 375, 377, 916])
def test_decode_cmd_wrong_length(n):
    with pytest.raises(FriLengthError) as info:
        fri.decode_cmd(cmd_bytes()[:n].ljust(n, b'\0'))
    check(info.value, 'length [bytes]', '376', str(n))


def test_decode_wrong_datagram_id():
    with pytest.raises(FriDatagramIdError) as info:
        fri.decode_msr(msr_bytes(head__datagram_id=0x1005))
    check(info.value, 'head.datagram_id', '0x2006', '0x1005')
    assert 'command' in str(info.value)
    with pytest.raises(FriDatagramIdError) as info:
        fri.decode_cmd(cmd_bytes(head__datagram_id=0x1004))
    check(info.value, 'head.datagram_id', '0x1005', '0x1004')


def test_decode_packet_size_disagreeing_with_length():
    with pytest.raises(FriPacketSizeError) as info:
        fri.decode_msr(msr_bytes(head__packet_size=376))
    check(info.value, 'head.packet_size', '916', '376')
    with pytest.raises(FriPacketSizeError) as info:
        fri.decode_cmd(cmd_bytes(head__packet_size=0))
    check(info.value, 'head.packet_size', '376', '0')


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), float('-inf')])
@pytest.mark.parametrize('kind, row', FLOAT_ROWS, ids=[f'{k}-{r[2]}' for k, r in FLOAT_ROWS])
def test_decode_non_finite_in_any_float_field(kind, row, bad):
    offset, code, name, value = row
    last = np.array(value).size - 1
    buf = bytearray(msr_bytes() if kind == 'msr' else cmd_bytes())
    struct.pack_into('<f', buf, offset + 4 * last, bad)
    with pytest.raises(FriNonFiniteError) as info:
        (fri.decode_msr if kind == 'msr' else fri.decode_cmd)(bytes(buf))
    shape = np.shape(value)
    where = f'[{", ".join(map(str, np.unravel_index(last, shape)))}]' if shape else ''
    check(info.value, name + where, 'a finite float32', str(bad))


@pytest.mark.parametrize('field, value', [('intf__state', 3), ('intf__quality', 4), ('robot__control', 9)])
def test_decode_unknown_enum_value(field, value):
    with pytest.raises(FriRangeError) as info:
        fri.decode_msr(msr_bytes(**{field: value}))
    check(info.value, field.replace('__', '.'), 'a Fri', str(value))


def encode_error(obj: object, error: type[FriCodecError]) -> FriCodecError:
    encode = fri.encode_msr if isinstance(obj, fri.MsrDatagram) else fri.encode_cmd
    with warnings.catch_warnings():
        warnings.simplefilter('error')   # e.g. no float32 overflow warning on the way
        with pytest.raises(error) as info:
            encode(obj)
    return info.value


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -1e39, 1e300])
def test_encode_refuses_non_finite(bad):
    cmd = build(CMD_LAYOUT, fri.CmdDatagram())
    cmd.cmd.jnt_pos[2] = bad
    check(encode_error(cmd, FriNonFiniteError), 'cmd.jnt_pos[2]', 'a finite float32', str(bad))
    msr = fri.MsrDatagram()
    msr.data.jacobian[4, 1] = bad
    check(encode_error(msr, FriNonFiniteError), 'data.jacobian[4, 1]', 'a finite float32', str(bad))
    msr = fri.MsrDatagram()
    msr.intf.stat.latency = bad
    check(encode_error(msr, FriNonFiniteError), 'intf.stat.latency', 'a finite float32', str(bad))


def test_encode_accepts_the_largest_float32():
    cmd = fri.CmdDatagram()
    cmd.cmd.add_jnt_trq[:] = float(np.finfo(np.float32).max)
    assert fri.decode_cmd(fri.encode_cmd(cmd)).cmd.add_jnt_trq[0] == np.finfo(np.float32).max


@pytest.mark.parametrize('path, value, expected, got', [
    ('cmd.jnt_pos', np.zeros(6), '(7,)', '(6,)'),
    ('cmd.cart_pos', np.zeros((3, 4)), '(12,)', '(3, 4)'),
    ('cmd.add_tcp_ft', 0.0, '(6,)', '()'),
    ('cmd.cart_damping', ['a'] * 6, 'numbers of shape (6,)', 'list'),
    ('krl.int_data', np.zeros(16), 'integers of shape (16,)', 'float64 (16,)'),
    ('krl.int_data', np.zeros(15, np.int32), 'integers of shape (16,)', 'int32 (15,)'),
])
def test_encode_cmd_wrong_shape(path, value, expected, got):
    cmd = fri.CmdDatagram()
    parent, _, last = path.rpartition('.')
    setattr(attrgetter(parent)(cmd), last, value)
    check(encode_error(cmd, FriShapeError), path, expected, got)


@pytest.mark.parametrize('path, value, expected, got', [
    ('data.jacobian', np.zeros((7, 6)), '(6, 7)', '(7, 6)'),
    ('data.mass_matrix', np.zeros(49), '(7, 7)', '(49,)'),
    ('intf.timestamp', np.zeros(2), 'numbers of shape ()', 'ndarray'),
    ('intf.timestamp', 'now', 'numbers of shape ()', 'str'),
])
def test_encode_msr_wrong_shape(path, value, expected, got):
    msr = fri.MsrDatagram()
    parent, _, last = path.rpartition('.')
    setattr(attrgetter(parent)(msr), last, value)
    check(encode_error(msr, FriShapeError), path, expected, got)


@pytest.mark.parametrize('path, value, expected', [
    ('head.send_seq_count', 65536, 'an integer in [0, 65535]'),
    ('head.refl_seq_count', -1, 'an integer in [0, 65535]'),
    ('krl.bool_data', 1 << 16, 'an integer in [0, 65535]'),
    ('cmd.cmd_flags', 1 << 32, 'an integer in [0, 4294967295]'),
    ('robot.power', 2.0, 'an integer in [0, 65535]'),
    ('intf.stat.miss_counter', -5, 'an integer in [0, 4294967295]'),
    ('intf.state', 3, 'a FriState value [0, 1, 2]'),
    ('intf.quality', -1, 'a FriQuality value [0, 1, 2, 3]'),
    ('robot.control', 1.0, 'a FriControl value [0, 1, 2, 3]'),
])
def test_encode_integer_out_of_range(path, value, expected):
    obj = fri.CmdDatagram() if path.startswith('cmd.') else fri.MsrDatagram()
    parent, _, last = path.rpartition('.')
    setattr(attrgetter(parent)(obj), last, value)
    check(encode_error(obj, FriRangeError), path, expected, str(value))


def test_encode_krl_int_beyond_int32():
    cmd = fri.CmdDatagram()
    cmd.krl.int_data = np.arange(16, dtype=np.int64)
    cmd.krl.int_data[3] = 2**31
    check(encode_error(cmd, FriRangeError), 'krl.int_data[3]', 'an integer in [-2147483648, 2147483647]', str(2**31))


def test_encode_refuses_a_header_of_the_other_datagram():
    cmd = fri.CmdDatagram()
    cmd.head.datagram_id = fri.MSR_DATAGRAM_ID
    check(encode_error(cmd, FriDatagramIdError), 'head.datagram_id', '0x1005', '0x2006')
    msr = fri.MsrDatagram()
    msr.head.packet_size = fri.CMD_SIZE
    check(encode_error(msr, FriPacketSizeError), 'head.packet_size', '916', '376')


def test_error_family():
    for error in (FriLengthError, FriDatagramIdError, FriPacketSizeError, FriNonFiniteError, FriShapeError,
                  FriRangeError):
        assert issubclass(error, FriCodecError) and issubclass(error, FriError) and issubclass(error, ValueError)


# --- constants, enums, fresh objects -------------------------------------------------------------
def test_constants():
    assert (fri.MSR_SIZE, fri.CMD_SIZE, fri.MSR_DATAGRAM_ID, fri.CMD_DATAGRAM_ID) == (916, 376, 0x2006, 0x1005)
    assert (fri.LBR_MNJ, fri.FRI_USER_SIZE, fri.FRI_CART_FRM_DIM, fri.FRI_CART_VEC) == (7, 16, 12, 6)
    assert fri.DEFAULT_PORT == 49938


def test_enum_values():
    assert [(m.name, m.value) for m in FriState] == [('OFF', 0), ('MON', 1), ('CMD', 2)]
    assert [(m.name, m.value) for m in FriQuality] == [('UNACCEPTABLE', 0), ('BAD', 1), ('OK', 2), ('PERFECT', 3)]
    assert [(m.name, m.value) for m in FriControl] == [('OTHER', 0), ('POSITION', 1), ('CART_IMP', 2),
                                                       ('JNT_IMP', 3)]
    assert {m.name: m.value for m in CmdFlags} == {
        'JNTPOS': 0x0001, 'JNTTRQ': 0x0004, 'JNTSTIFF': 0x0010, 'JNTDAMP': 0x0020,
        'CARTPOS': 0x0100, 'TCPFT': 0x0400, 'CARTSTIFF': 0x1000, 'CARTDAMP': 0x2000}
    assert fri.JNT_IMP_FLAGS == 0x35 and fri.JNT_POS_FLAGS == 0x01 and fri.CART_IMP_FLAGS == 0x3500


def test_next_seq_wraps_at_u16():
    assert [fri.next_seq(n) for n in (0, 41, 65534, 65535)] == [1, 42, 65535, 0]


def test_fresh_datagrams_are_valid_with_the_right_sizes():
    for new, encode, decode, size, ident in ((fri.MsrDatagram, fri.encode_msr, fri.decode_msr, 916, 0x2006),
                                             (fri.CmdDatagram, fri.encode_cmd, fri.decode_cmd, 376, 0x1005)):
        fresh = new.zeros()
        assert (fresh.head.packet_size, fresh.head.datagram_id) == (size, ident)
        buf = encode(new())
        assert len(buf) == size and struct.unpack_from('<4H', buf) == (0, 0, size, ident)
        assert buf[8:] == bytes(size - 8) and encode(decode(buf)) == buf
    msr = fri.MsrDatagram()
    assert msr.data.jacobian.shape == (6, 7) and msr.data.mass_matrix.shape == (7, 7)
    assert msr.intf.state is FriState.OFF and msr.robot.control is FriControl.OTHER
