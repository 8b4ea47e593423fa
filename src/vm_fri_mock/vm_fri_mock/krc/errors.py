"""Errors of the KRC mock: all are vm_fri_mock.errors.FriError, each carries the offending value."""

from __future__ import annotations

from vm_fri_mock.errors import FriError


class KrcError(FriError):
    """Base of every error the krc subpackage raises on purpose."""


class KrcConfigError(KrcError, ValueError):
    """A configuration value of the mock is unusable. Carries ``name``, ``value`` and ``reason``.

    ``name`` is the dotted key path in the configuration mapping (``cycle_s``, ``arms.arm1.remote_port``,
    ``faults[2].probability``); the node's parameter names are the same paths without the ``arms.``
    prefix, so the node re-raises without translating more than that.
    """

    def __init__(self, name: str, value: object, reason: str) -> None:
        super().__init__(f'{name} = {value!r}: {reason}')
        self.name = name
        self.value = value
        self.reason = reason
