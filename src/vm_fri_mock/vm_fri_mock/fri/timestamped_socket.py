"""Kernel-stamped UDP receive and the source check, as both ends of the FRI link use them.

The KRC mock (krc/endpoint.py) and the bridge (bridge/remote.py) each stamp a datagram with the
time the kernel received it (SO_TIMESTAMPNS, Linux: CLOCK_REALTIME in the ancillary data of
``recvmsg``), so a latency includes any wait for the CPU or the GIL; each serves one peer and
counts a datagram from anywhere else. The receive loops stay in their modules (one blocks, one
drains); they call these, which allocate nothing beyond what ``recvmsg`` returns::

    stamped = enable_kernel_stamps(sock)
    data, ancillary, _, addr = sock.recvmsg(size, ANCILLARY_SIZE)
    arrival_ns = kernel_stamp_ns(ancillary) if stamped and ancillary else time.time_ns()
    if not from_peer(addr, peer_ip, peer_port): ...
"""

from __future__ import annotations

import socket
import struct
import sys

__all__ = ['ANCILLARY_SIZE', 'SO_TIMESTAMPNS', 'enable_kernel_stamps', 'from_peer', 'kernel_stamp_ns']

SO_TIMESTAMPNS = getattr(socket, 'SO_TIMESTAMPNS', 35)    # Linux; the socket module does not name it
_TIMESPEC = struct.Struct('@qq')                           # struct timespec on 64-bit Linux
ANCILLARY_SIZE = socket.CMSG_SPACE(_TIMESPEC.size)         # [bytes] recvmsg's ancbufsize for one stamp
_unpack_timespec = _TIMESPEC.unpack_from                   # reads the cmsg data in place: no slice


def enable_kernel_stamps(sock: socket.socket) -> bool:
    """Ask the kernel to stamp every datagram ``sock`` receives; True when ``recvmsg`` will carry the stamp."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return sys.platform.startswith('linux') and hasattr(sock, 'recvmsg_into')


def kernel_stamp_ns(ancillary: list) -> int:
    """[ns, CLOCK_REALTIME] the kernel's arrival stamp in a non-empty ``recvmsg`` ancillary list."""
    sec, nsec = _unpack_timespec(ancillary[0][2])
    return sec * 1_000_000_000 + nsec


def from_peer(addr: tuple, ip: str, port: int | None) -> bool:
    """Whether ``addr`` (recvmsg's source) is the peer served: ``ip`` and, unless None (not latched yet), ``port``."""
    return addr[0] == ip and (port is None or addr[1] == port)
