"""The strict reader of scenario and launch sections, as vm_control's method names it.

The reader itself is vm_description's (:mod:`vm_description.config_reader`), shared with the KRC
mock; it raises ConfigKeyError, a :class:`vm_control.errors.ConfigError` (the same family).
"""

from __future__ import annotations

from vm_description.config_reader import Bound, Section

__all__ = ['Bound', 'Section']
