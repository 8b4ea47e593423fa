"""Messages serialized once by rclpy, then refilled in place and published as CDR bytes.

Why: at 500 Hz, rclpy's conversion of a Python message to C and its serialization are a third of
what a publish costs (measured here: publishing a JointState 96 µs of CPU with two subscribers,
the same bytes pre-serialized 66 µs). A stream whose layout never changes -- the same joint names,
arrays of the same length -- can keep one serialized copy and overwrite only the numbers.

:class:`SerializedTemplate` lets rclpy serialize the message once with marker values in the fields
that change, finds where the markers landed in the CDR bytes and afterwards writes new values
there: the layout is rclpy's own, never written by hand. Only fixed-size fields can be patched
(float64 arrays of the template's length, float64 scalars, the header stamp); anything else needs
a new template.
"""

from __future__ import annotations

import struct
from typing import Any, Sequence

import numpy as np
from rclpy.serialization import serialize_message

from vm_msgs_py.errors import ShapeError

__all__ = ['SerializedTemplate', 'serialize_exact']


def serialize_exact(msg: Any) -> bytes:
    """The CDR bytes of ``msg`` and nothing after them.

    Why: ``rclpy.serialization.serialize_message`` returns a buffer of the *estimated* size, which for
    some layouts (a JointState with an empty ``velocity`` before a filled ``effort``) ends in undefined
    bytes; the DDS path publishes the exact length, and bag readers (rosbags) refuse more than 3
    trailing bytes. Cut to the layout's length (vm_msgs_py.schemas.cdr_length).
    """
    from vm_msgs_py.schemas import trim_cdr
    cls = type(msg)
    return trim_cdr(f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}", serialize_message(msg))


_STAMP_SEC, _STAMP_NANOSEC = 0x5EC0_A1B2, 0x3C4D_5E6F      # markers: no real stamp is both of these


def _markers(n: int, seed: int) -> np.ndarray:
    """n float64 values that do not occur in a message by chance."""
    return np.float64(1.0e300) * (1.0 + np.arange(n) / 1024.0 + seed / 7.0)


class SerializedTemplate:
    """CDR bytes of ``msg`` with the float64 sequences named in ``arrays`` and the float64 fields
    named in ``scalars`` (dotted attribute paths, e.g. 'position', 'pose.pose.position.x') and, with
    ``stamp``, ``header.stamp`` patchable in place.

    Raises: ValueError when a marker cannot be found exactly once (a field that is not a plain
    float64 sequence or float64 of the message).
    """

    def __init__(self, msg: Any, arrays: Sequence[str] = (), stamp: bool = False, scalars: Sequence[str] = ()) -> None:
        lengths, values = {}, {}
        for i, name in enumerate(arrays):
            values[name] = np.asarray(_get(msg, name), dtype=np.float64).copy()
            lengths[name] = values[name].size
            _set(msg, name, _markers(lengths[name], i).tolist())
        scalar_values = [float(_get(msg, name)) for name in scalars]
        scalar_markers = _markers(len(scalars), len(arrays) + 1).tolist()
        for name, marker in zip(scalars, scalar_markers):
            _set(msg, name, marker)
        stamp_ns = None
        if stamp:
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            msg.header.stamp.sec, msg.header.stamp.nanosec = _STAMP_SEC, _STAMP_NANOSEC
        data = bytearray(serialize_exact(msg))
        little = data[1] == 1          # encapsulation: 0x0001 CDR little endian, 0x0000 big endian
        self._endian = '<' if little else '>'
        self._offsets: dict[str, tuple[int, int]] = {}
        for i, name in enumerate(arrays):
            n = lengths[name]
            if n:
                self._offsets[name] = (_find_once(data, _markers(n, i).astype(self._endian + 'f8').tobytes(), name), n)
            else:
                self._offsets[name] = (0, 0)
        self._scalars = [_find_once(data, struct.pack(self._endian + 'd', marker), name)
                         for name, marker in zip(scalars, scalar_markers)]
        self._scalar_format = self._endian + 'd'
        self._stamp_offset = None
        if stamp:
            self._stamp_offset = _find_once(data, struct.pack(self._endian + 'iI', _STAMP_SEC, _STAMP_NANOSEC),
                                            'header.stamp')
        self._data = data
        for name, value in values.items():     # the template starts as the message it was made from
            _set(msg, name, value.tolist())
            self.fill(name, value)
        for name, value in zip(scalars, scalar_values):
            _set(msg, name, value)
        self.set_scalars(scalar_values)
        if stamp:
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            self.stamp(stamp_ns)

    def fill(self, name: str, values: np.ndarray) -> None:
        """Overwrite the float64 sequence ``name`` with ``values`` (its template length).

        Raises: ShapeError.
        """
        offset, n = self._offsets[name]
        a = np.asarray(values, dtype=self._endian + 'f8')
        if a.shape != (n,):
            raise ShapeError(name, f'shape ({n},)', a.shape)
        self._data[offset:offset + 8 * n] = a.tobytes()

    def set_scalars(self, values: Sequence[float]) -> None:
        """Overwrite the ``scalars`` fields, in the order they were named."""
        pack, data, fmt = struct.pack_into, self._data, self._scalar_format
        for offset, value in zip(self._scalars, values, strict=True):
            pack(fmt, data, offset, value)

    def stamp(self, stamp_ns: int) -> None:
        """Set header.stamp to ``stamp_ns`` [ns since epoch]."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        struct.pack_into(self._endian + 'iI', self._data, self._stamp_offset, sec, nanosec)

    def bytes(self) -> bytes:
        """The message as it stands, CDR-serialized (for ``Publisher.publish``)."""
        return bytes(self._data)


def _get(msg: Any, path: str) -> Any:
    for part in path.split('.'):
        msg = getattr(msg, part)
    return msg


def _set(msg: Any, path: str, value: Any) -> None:
    *head, last = path.split('.')
    setattr(_get(msg, '.'.join(head)) if head else msg, last, value)


def _find_once(data: bytearray, needle: bytes, what: str) -> int:
    first = data.find(needle)
    if first < 0 or data.find(needle, first + 1) >= 0:
        raise ValueError(f'{what}: not a float64 field that can be patched in the serialized message')
    return first
