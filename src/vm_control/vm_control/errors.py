"""The one exception family of vm_control: library code raises these, nodes catch, log and hold.

The family is vm_description's (vm_description.errors), re-exported here: the robot models and the
base circle live there, and ``except ConfigError`` / ``except VmError`` in vm_control catch what
they raise only if these are the same classes.
"""

from __future__ import annotations

from vm_description.errors import ConfigError, ConfigurationError, VmError

__all__ = ['VmError', 'ConfigError', 'ConfigurationError']
