"""The one exception family of vm_description, shared with vm_control (vm_control.errors re-exports it).

One family, not two: ``except ConfigError`` / ``except VmError`` in vm_control must catch what the
robot models and the base circle raise here, and an ``except`` matches by the class's real bases.
"""

from __future__ import annotations

__all__ = ['VmError', 'ConfigError', 'ConfigKeyError', 'ConfigurationError']


class VmError(Exception):
    """Base of every error vm_description and vm_control raise on purpose."""


class ConfigError(VmError, ValueError):
    """A scenario, URDF or parameter is wrong. The message names the file, the key, expected vs got."""


class ConfigKeyError(ConfigError):
    """A value of a configuration mapping is unusable (raised by :mod:`vm_description.config_reader`).

    Carries the dotted key path ``name`` (``controller.gains.task_kp``, ``faults[2].probability``),
    the ``value`` found there (None when missing), the ``reason`` (what was expected, and what was
    found) and the ``source`` (the file; '' for a mapping built in code). The message is
    ``source: where: reason``, ``where`` being ``name`` or the path the reason speaks of: the section,
    for its unknown keys; the element, for a list's number outside its bound. A package that keeps
    an error class of its own subclasses this one (vm_fri_mock's KrcConfigError).
    """

    def __init__(self, name: str, value: object, reason: str, source: str = '', where: str | None = None) -> None:
        where = name if where is None else where
        super().__init__(f'{source}: {where}: {reason}' if source else f'{where}: {reason}')
        self.name, self.value, self.reason, self.source, self.where = name, value, reason, source, where


class ConfigurationError(VmError, ValueError):
    """A joint configuration or velocity is unusable: wrong length, NaN/inf.

    Carries the offending ``name`` (what the vector is), ``expected`` length and the ``got`` value.
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f'{name}: {message}')
        self.name = name
