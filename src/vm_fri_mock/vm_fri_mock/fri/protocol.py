"""FRI 1.x constants and enums, with the values of friComm.h rev 1.17 (see shared/fri/FRI_LAYOUT.md)."""

from __future__ import annotations

from enum import IntEnum, IntFlag

LBR_MNJ = 7             # joints
FRI_USER_SIZE = 16      # KRL user reals / ints
FRI_CART_FRM_DIM = 12   # 3x4 frame, row-major, translation at 3, 7, 11
FRI_CART_VEC = 6        # Fx Fy Fz Tz Ty Tx
MSR_SIZE = 916          # [bytes]
CMD_SIZE = 376          # [bytes]
MSR_DATAGRAM_ID = 0x2006
CMD_DATAGRAM_ID = 0x1005
DEFAULT_PORT = 49938    # remote's UDP port


class FriState(IntEnum):
    """intf.state; changed by KRL friOpen/friStart/friStop/friClose, never by a datagram."""

    OFF = 0
    MON = 1
    CMD = 2


class FriQuality(IntEnum):
    """intf.quality; commanding is allowed from BAD up."""

    UNACCEPTABLE = 0
    BAD = 1
    OK = 2
    PERFECT = 3


class FriControl(IntEnum):
    """robot.control: the KRC's active controller."""

    OTHER = 0
    POSITION = 1
    CART_IMP = 2
    JNT_IMP = 3


class CmdFlags(IntFlag):
    """cmd.cmd_flags: which commanded values the KRC uses (velocity flags are not supported by FRI)."""

    JNTPOS = 0x0001
    JNTTRQ = 0x0004
    JNTSTIFF = 0x0010
    JNTDAMP = 0x0020
    CARTPOS = 0x0100
    TCPFT = 0x0400
    CARTSTIFF = 0x1000
    CARTDAMP = 0x2000


JNT_POS_FLAGS = CmdFlags.JNTPOS
JNT_IMP_FLAGS = CmdFlags.JNTPOS | CmdFlags.JNTSTIFF | CmdFlags.JNTDAMP | CmdFlags.JNTTRQ   # 0x35
CART_IMP_FLAGS = CmdFlags.CARTPOS | CmdFlags.CARTSTIFF | CmdFlags.CARTDAMP | CmdFlags.TCPFT  # 0x3500


def next_seq(n: int) -> int:
    """The u16 sequence counter after ``n``: 65535 is followed by 0."""
    return (n + 1) & 0xFFFF
