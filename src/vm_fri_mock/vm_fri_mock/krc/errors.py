"""Errors of the KRC mock: all are vm_fri_mock.errors.FriError, each carries the offending value."""

from __future__ import annotations

from vm_description.errors import ConfigKeyError
from vm_fri_mock.errors import FriError


class KrcError(FriError):
    """Base of every error the krc subpackage raises on purpose."""


class KrcConfigError(KrcError, ConfigKeyError):
    """A configuration value of the mock is unusable. Carries ``name``, ``value`` and ``reason``.

    ``name`` is the dotted key path in the configuration mapping (``cycle_s``, ``arms.arm1.remote_port``,
    ``faults[2].probability``); the node's parameter names are the same paths without the ``arms.``
    prefix, so the node re-raises without translating more than that. Raised by the suite's one strict
    reader (vm_description.config_reader, hence a ConfigKeyError too); the message names the deepest
    path the reason speaks of (the unknown key, not its section; the element of a list) and what was
    found: ``arms.arm1.colour: unknown key(s) ['colour'] (known here: ...)``.
    """

    def __init__(self, name: str, value: object, reason: str, source: str = '', where: str | None = None) -> None:
        deepest = where if where is not None and where.startswith(name) else name
        super().__init__(name, value, reason, source, deepest)
