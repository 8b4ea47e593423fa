"""The FRI 1.x datagrams as dataclasses mirroring the C structs of friComm.h rev 1.17, in snake_case.

Arrays are float64 numpy (float32 on the wire); a fresh MsrDatagram / CmdDatagram is a valid all-zero
datagram with the right packet_size and datagram_id. eq=False: numpy fields make the generated __eq__
ambiguous, so compare encoded bytes instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from vm_fri_mock.fri.protocol import (CMD_DATAGRAM_ID, CMD_SIZE, FRI_CART_FRM_DIM, FRI_CART_VEC, FRI_USER_SIZE,
                                      LBR_MNJ, MSR_DATAGRAM_ID, MSR_SIZE, CmdFlags, FriControl, FriQuality,
                                      FriState)


def _zeros(*shape: int) -> Callable[[], np.ndarray]:
    return lambda: np.zeros(shape)


@dataclass(slots=True, eq=False)
class Head:
    """tFriHeader. Counters are u16 and wrap (next_seq); the remote reflects the KRC's send_seq_count."""

    send_seq_count: int = 0
    refl_seq_count: int = 0
    packet_size: int = 0    # [bytes]
    datagram_id: int = 0


@dataclass(slots=True, eq=False)
class Krl:
    """tFriKrlData: user values shared with the KRL program ($FRI_TO_* / $FRI_FRM_*)."""

    real_data: np.ndarray = field(default_factory=_zeros(FRI_USER_SIZE))
    int_data: np.ndarray = field(default_factory=lambda: np.zeros(FRI_USER_SIZE, np.int32))
    bool_data: int = 0      # u16, bit i = KRL bool i+1
    fill: int = 0           # C padding, kept so that a round trip is byte-exact


@dataclass(slots=True, eq=False)
class Stat:
    """tFriIntfStatistics: the KRC's averages over the last 100 packets."""

    answer_rate: float = 0.0
    latency: float = 0.0    # [s]
    jitter: float = 0.0     # [s]
    miss_rate: float = 0.0
    miss_counter: int = 0   # u32


@dataclass(slots=True, eq=False)
class Intf:
    """tFriIntfState: the interface's own state."""

    timestamp: float = 0.0                 # [s]
    state: FriState = FriState.OFF
    quality: FriQuality = FriQuality.UNACCEPTABLE
    desired_msr_sample_time: float = 0.0   # [s]
    desired_cmd_sample_time: float = 0.0   # [s], the control time step
    safety_limits: float = 0.0
    stat: Stat = field(default_factory=Stat)


@dataclass(slots=True, eq=False)
class Robot:
    """tFriRobotState."""

    power: int = 0          # u16, bit per drive
    control: FriControl = FriControl.OTHER
    error: int = 0          # u16
    warning: int = 0        # u16
    temperature: np.ndarray = field(default_factory=_zeros(LBR_MNJ))


@dataclass(slots=True, eq=False)
class MsrData:
    """tFriRobotData [rad, m, Nm, N]. Frames are 3x4 row-major flattened to 12; FT vectors Fx Fy Fz Tz Ty Tx."""

    msr_jnt_pos: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    msr_cart_pos: np.ndarray = field(default_factory=_zeros(FRI_CART_FRM_DIM))
    cmd_jnt_pos: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    cmd_jnt_pos_fri_offset: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    cmd_cart_pos: np.ndarray = field(default_factory=_zeros(FRI_CART_FRM_DIM))
    cmd_cart_pos_fri_offset: np.ndarray = field(default_factory=_zeros(FRI_CART_FRM_DIM))
    msr_jnt_trq: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    est_ext_jnt_trq: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    est_ext_tcp_ft: np.ndarray = field(default_factory=_zeros(FRI_CART_VEC))
    jacobian: np.ndarray = field(default_factory=_zeros(FRI_CART_VEC, LBR_MNJ))  # rows X Y Z RZ RY RX
    mass_matrix: np.ndarray = field(default_factory=_zeros(LBR_MNJ, LBR_MNJ))
    gravity: np.ndarray = field(default_factory=_zeros(LBR_MNJ))


@dataclass(slots=True, eq=False)
class CmdData:
    """tFriRobotCommand [rad, m, Nm, N, Nm/rad]; damping is normalised (KRL default 0.7)."""

    cmd_flags: CmdFlags = CmdFlags(0)
    jnt_pos: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    cart_pos: np.ndarray = field(default_factory=_zeros(FRI_CART_FRM_DIM))
    add_jnt_trq: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    add_tcp_ft: np.ndarray = field(default_factory=_zeros(FRI_CART_VEC))
    jnt_stiffness: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    jnt_damping: np.ndarray = field(default_factory=_zeros(LBR_MNJ))
    cart_stiffness: np.ndarray = field(default_factory=_zeros(FRI_CART_VEC))
    cart_damping: np.ndarray = field(default_factory=_zeros(FRI_CART_VEC))


@dataclass(slots=True, eq=False)
class MsrDatagram:
    """tFriMsrData, KRC -> remote. A fresh one is a valid all-zero measurement."""

    head: Head = field(default_factory=lambda: Head(packet_size=MSR_SIZE, datagram_id=MSR_DATAGRAM_ID))
    krl: Krl = field(default_factory=Krl)
    intf: Intf = field(default_factory=Intf)
    robot: Robot = field(default_factory=Robot)
    data: MsrData = field(default_factory=MsrData)

    @classmethod
    def zeros(cls) -> MsrDatagram:
        """Same as ``MsrDatagram()``, spelled out for call sites."""
        return cls()


@dataclass(slots=True, eq=False)
class CmdDatagram:
    """tFriCmdData, remote -> KRC. A fresh one is a valid all-zero command (no flags)."""

    head: Head = field(default_factory=lambda: Head(packet_size=CMD_SIZE, datagram_id=CMD_DATAGRAM_ID))
    krl: Krl = field(default_factory=Krl)
    cmd: CmdData = field(default_factory=CmdData)

    @classmethod
    def zeros(cls) -> CmdDatagram:
        """Same as ``CmdDatagram()``, spelled out for call sites."""
        return cls()
