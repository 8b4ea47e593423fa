"""FRI 1.x (KUKA LWR 4 "Fast Research Interface") datagrams: constants, dataclasses and codec.

Layout: KUKA's friComm.h rev 1.17 (2010), byte by byte as in shared/fri/FRI_LAYOUT.md: the 916-byte
measurement (KRC -> remote) and the 376-byte command (remote -> KRC), little-endian, float32 and
u16/u32/i32 fields, no padding. The dataclasses mirror the C structs (tFriMsrData, tFriCmdData) with
snake_case names; arrays are float64 numpy in the objects, float32 on the wire.

decode_* and encode_* check everything a KRC or a remote would trip over (length, datagramId,
packetSize, NaN/inf, array shapes, integer ranges) and raise a vm_fri_mock.errors.FriCodecError
subclass; they never return a partial object, and nothing encode_* returns is refused by decode_*.
MsrWriter (writer.py) is a sender's fast path to encode_msr's bytes: the fields stay in place between
datagrams and are written, not gathered. timestamped_socket.py: the kernel-stamped receive and the
source check both ends of the link use (SO_TIMESTAMPNS).
"""

from vm_fri_mock.fri.codec import decode_cmd, decode_msr, encode_cmd, encode_msr
from vm_fri_mock.fri.datagrams import CmdData, CmdDatagram, Head, Intf, Krl, MsrData, MsrDatagram, Robot, Stat
from vm_fri_mock.fri.protocol import (CART_IMP_FLAGS, CMD_DATAGRAM_ID, CMD_SIZE, DEFAULT_PORT, FRI_CART_FRM_DIM,
                                      FRI_CART_VEC, FRI_USER_SIZE, JNT_IMP_FLAGS, JNT_POS_FLAGS, LBR_MNJ,
                                      MSR_DATAGRAM_ID, MSR_SIZE, CmdFlags, FriControl, FriQuality, FriState,
                                      next_seq)
from vm_fri_mock.fri.writer import MsrWriter

__all__ = [
    'CART_IMP_FLAGS', 'CMD_DATAGRAM_ID', 'CMD_SIZE', 'DEFAULT_PORT', 'FRI_CART_FRM_DIM', 'FRI_CART_VEC',
    'FRI_USER_SIZE', 'JNT_IMP_FLAGS', 'JNT_POS_FLAGS', 'LBR_MNJ', 'MSR_DATAGRAM_ID', 'MSR_SIZE',
    'CmdData', 'CmdDatagram', 'CmdFlags', 'FriControl', 'FriQuality', 'FriState', 'Head', 'Intf', 'Krl',
    'MsrData', 'MsrDatagram', 'MsrWriter', 'Robot', 'Stat',
    'decode_cmd', 'decode_msr', 'encode_cmd', 'encode_msr', 'next_seq',
]
