"""The one exception family of vm_description, shared with vm_control (vm_control.errors re-exports it).

One family, not two: ``except ConfigError`` / ``except VmError`` in vm_control must catch what the
robot models and the base circle raise here, and an ``except`` matches by the class's real bases.
"""

from __future__ import annotations

__all__ = ['VmError', 'ConfigError', 'ConfigurationError']


class VmError(Exception):
    """Base of every error vm_description and vm_control raise on purpose."""


class ConfigError(VmError, ValueError):
    """A scenario, URDF or parameter is wrong. The message names the file, the key, expected vs got."""


class ConfigurationError(VmError, ValueError):
    """A joint configuration or velocity is unusable: wrong length, NaN/inf.

    Carries the offending ``name`` (what the vector is), ``expected`` length and the ``got`` value.
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f'{name}: {message}')
        self.name = name
