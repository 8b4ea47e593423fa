"""The one exception family of vm_fri_mock: library code raises these; the mock and bridge catch, log and count."""

from __future__ import annotations


class FriError(Exception):
    """Base of every error vm_fri_mock raises on purpose."""


class FriCodecError(FriError, ValueError):
    """A datagram (bytes or object) is not a valid FRI 1.x datagram; nothing was decoded or encoded.

    Carries ``kind`` ('measurement' or 'command'), the offending ``field`` (dotted snake_case path as in
    the dataclasses, or 'length [bytes]'), the value it ``got`` and what was ``expected``.
    """

    def __init__(self, kind: str, field: str, got: object, expected: object, note: str = '') -> None:
        self.kind = kind
        self.field = field
        self.got = got
        self.expected = expected
        message = f'FRI {kind} datagram, {field}: expected {self._show(expected)}, got {self._show(got)}'
        super().__init__(f'{message} ({note})' if note else message)

    @staticmethod
    def _show(value: object) -> str:
        return str(value)


class FriLengthError(FriCodecError):
    """The buffer is not exactly 916 (measurement) or 376 (command) bytes long."""


class FriDatagramIdError(FriCodecError):
    """head.datagram_id is not 0x2006 (measurement) or 0x1005 (command): another FRI version or a stray packet."""

    @staticmethod
    def _show(value: object) -> str:
        return f'0x{value:04x}' if isinstance(value, int) else str(value)


class FriPacketSizeError(FriCodecError):
    """head.packet_size disagrees with the datagram's real size."""


class FriNonFiniteError(FriCodecError):
    """A float field is NaN, inf, or (encoding) too large for float32: such a value must never reach an arm."""


class FriShapeError(FriCodecError):
    """An array field of a datagram object has the wrong shape, or is not numeric."""


class FriRangeError(FriCodecError):
    """An integer field is outside its C type (u16, u32, i32) or is not a known FRI_STATE/QUALITY/CTRL value."""
