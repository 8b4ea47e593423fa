"""Errors of the FRI bridge: all are vm_fri_mock.errors.FriError, each carries the offending value."""

from __future__ import annotations

from vm_fri_mock.errors import FriError


class BridgeError(FriError):
    """Base of every error the bridge subpackage raises on purpose."""


class BridgeConfigError(BridgeError, ValueError):
    """A configuration value of the bridge is unusable. Carries ``name``, ``value`` and ``reason``.

    ``name`` is the ROS parameter name the value comes from, so a node can re-raise it as rclpy's
    InvalidParameterValueException without translating.
    """

    def __init__(self, name: str, value: object, reason: str) -> None:
        super().__init__(f'{name} = {value!r}: {reason}')
        self.name = name
        self.value = value
        self.reason = reason


class CommandRejectedError(BridgeError, ValueError):
    """A joint velocity command was refused (wrong length, not numbers, NaN/inf). The arm holds.

    Carries ``reason`` and the offending ``value``.
    """

    def __init__(self, reason: str, value: object) -> None:
        super().__init__(f'velocity command rejected, arm holds position: {reason}')
        self.reason = reason
        self.value = value


class RemoteProcessError(BridgeError, RuntimeError):
    """The bridge's FRI process could not start, or ended while the node ran."""
