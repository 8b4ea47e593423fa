"""The one exception family of vm_control: library code raises these, nodes catch, log and hold."""

from __future__ import annotations


class VmError(Exception):
    """Base of every error vm_control raises on purpose."""


class ConfigError(VmError, ValueError):
    """A scenario, URDF or parameter is wrong. The message names the file, the key, expected vs got."""


class ConfigurationError(VmError, ValueError):
    """A joint configuration or velocity is unusable: wrong length, NaN/inf.

    Carries the offending ``name`` (what the vector is), ``expected`` length and the ``got`` value.
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f'{name}: {message}')
        self.name = name
