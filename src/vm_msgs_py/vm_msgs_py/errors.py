"""The one exception family of vm_msgs_py: every error it raises on purpose is a VmMsgsError.

Subclasses carry the offending data as attributes, so a node callback can log, count and hold
without parsing the message text.
"""

from __future__ import annotations

from typing import Sequence


class VmMsgsError(Exception):
    """Base of every error vm_msgs_py raises on purpose."""


class UnknownTopicError(VmMsgsError, LookupError):
    """A topic key is not in the table. Carries ``key`` and the ``known`` keys."""

    def __init__(self, key: str, known: Sequence[str]) -> None:
        super().__init__(f'unknown topic key {key!r}; known: {", ".join(known)}')
        self.key = key
        self.known = tuple(known)


class TopicNameError(VmMsgsError, ValueError):
    """A topic name cannot be built: missing arm, or a bad name token. Carries ``value``."""

    def __init__(self, what: str, value: object, reason: str) -> None:
        super().__init__(f'{what} {value!r}: {reason}')
        self.what = what
        self.value = value
        self.reason = reason


class UnknownQosError(VmMsgsError, LookupError):
    """A QoS kind or policy value is not known. Carries the ``value`` and the ``known`` ones."""

    def __init__(self, what: str, value: object, known: Sequence[str]) -> None:
        super().__init__(f'unknown {what} {value!r}; known: {", ".join(known)}')
        self.what = what
        self.value = value
        self.known = tuple(known)


class UnknownTypeError(VmMsgsError, LookupError):
    """A message type cannot be found (no Python module, no .msg file). Carries ``type_name``."""

    def __init__(self, type_name: str, reason: str) -> None:
        super().__init__(f'message type {type_name!r}: {reason}')
        self.type_name = type_name
        self.reason = reason


class SchemaError(VmMsgsError, ValueError):
    """A .msg definition cannot be parsed. Carries ``type_name``, the ``line`` and ``reason``."""

    def __init__(self, type_name: str, line: str, reason: str) -> None:
        super().__init__(f'{type_name}: {reason}: {line!r}')
        self.type_name = type_name
        self.line = line
        self.reason = reason


class ConversionError(VmMsgsError, ValueError):
    """A message or array cannot be converted. Carries ``what`` (which field or argument)."""

    def __init__(self, what: str, message: str) -> None:
        super().__init__(f'{what}: {message}')
        self.what = what


class NonFiniteError(ConversionError):
    """NaN or inf where a controller needs numbers. Carries ``what`` and the ``values``."""

    def __init__(self, what: str, values: object) -> None:
        super().__init__(what, f'non-finite values (NaN/inf) in {values!r}')
        self.values = values


class ShapeError(ConversionError):
    """An array or field has the wrong size or shape. Carries ``expected`` and ``got``."""

    def __init__(self, what: str, expected: object, got: object) -> None:
        super().__init__(what, f'expected {expected}, got {got}')
        self.expected = expected
        self.got = got


class MissingJointsError(ConversionError):
    """A JointState lacks joints the caller needs. Carries ``missing`` and ``available`` names."""

    def __init__(self, missing: Sequence[str], available: Sequence[str]) -> None:
        super().__init__('JointState.name',
                         f'missing joints {list(missing)}; message has {list(available)}')
        self.missing = tuple(missing)
        self.available = tuple(available)


class InvalidQuaternionError(ConversionError):
    """A quaternion is zero-length or non-finite. Carries ``quaternion`` as (x, y, z, w)."""

    def __init__(self, what: str, quaternion: Sequence[float]) -> None:
        super().__init__(what, f'invalid quaternion (x, y, z, w) = {tuple(quaternion)}')
        self.quaternion = tuple(quaternion)


class InvalidTransformError(ConversionError):
    """A 4x4 matrix is not a rigid transform (rotation not orthonormal, det != 1, bad last row)."""

    def __init__(self, what: str, reason: str) -> None:
        super().__init__(what, f'not a rigid transform: {reason}')
        self.reason = reason


class StampRangeError(ConversionError):
    """A time [ns] does not fit builtin_interfaces/Time (int32 sec). Carries ``stamp_ns``."""

    def __init__(self, stamp_ns: int) -> None:
        super().__init__('stamp_ns',
                         f'{stamp_ns} does not fit builtin_interfaces/Time (int32 sec)')
        self.stamp_ns = stamp_ns
