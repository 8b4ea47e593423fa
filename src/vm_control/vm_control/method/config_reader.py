"""Strict reading of YAML config sections: every key known, every value of the expected type.

A bad file gets one clear error naming the file, the key path, what was expected and what was
found, instead of a KeyError or a silently ignored typo deep inside the controller.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vm_control.errors import ConfigError

_REQUIRED = object()


@dataclass(frozen=True)
class Bound:
    """The physical range of a number read from a file: ``lower`` to ``upper`` in ``unit``, both included.

    Why: a finite number is not yet a sensible one (a 1e300 m radius is finite); every number a
    scenario holds gets the range its meaning allows, and the error names it.
    """

    lower: float
    upper: float
    unit: str

    def __contains__(self, value: float) -> bool:
        return self.lower <= value <= self.upper

    def __str__(self) -> str:
        return f'{self.lower:g} to {self.upper:g} [{self.unit}]'


_TYPE_NAMES = {float: 'a number', int: 'an integer', str: 'a string', bool: 'true/false',
               list: 'a list', dict: 'a mapping'}


class Section:
    """A mapping read key by key; ``done()`` rejects keys that nobody asked for."""

    def __init__(self, data: Any, where: str, file: str) -> None:
        if not isinstance(data, dict):
            raise ConfigError(f'{file}: {where or "top level"}: expected a mapping, got {_describe(data)}')
        self._data = data
        self._where = where
        self._file = file
        self._seen: set[str] = set()

    def _key_path(self, key: str) -> str:
        return f'{self._where}.{key}' if self._where else key

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(f'{self._file}: {self._key_path(key)}: {message}')

    def has(self, key: str) -> bool:
        return key in self._data

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = _REQUIRED) -> Any:
        """The value at key, checked to be of ``kind`` (int is accepted where float is expected)."""
        self._seen.add(key)
        kinds = kind if isinstance(kind, tuple) else (kind,)
        expected = ' or '.join(_TYPE_NAMES.get(k, k.__name__) for k in kinds)
        if key not in self._data:
            if default is _REQUIRED:
                raise self.error(key, f'missing (expected {expected})')
            return default
        value = self._data[key]
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            if abs(value) >= 2 ** 63:      # the YAML loader refuses these; a dict built in code may not
                raise self.error(key, f'expected {expected}, got an integer of {value.bit_length()} bits')
            value = float(value)
        if not isinstance(value, kinds) or (bool not in kinds and isinstance(value, bool)):
            raise self.error(key, f'expected {expected}, got {_describe(value)}')
        if isinstance(value, float) and not np.isfinite(value):
            raise self.error(key, f'expected a finite number, got {value}')
        return value

    def number(self, key: str, bound: Bound, default: Any = _REQUIRED) -> float:
        """The number at key, inside ``bound`` (a default is taken as it is).

        Raises:
            ConfigError: not a finite number, or outside the bound; names file, key, bound and value.
        """
        value = self.get(key, float, default)
        if key in self._data and value not in bound:
            raise self.error(key, f'expected {bound}, got {value:g}')
        return value

    def vector(self, key: str, length: int | None = None, default: Any = _REQUIRED,
               bound: Bound | Sequence[Bound] | None = None) -> np.ndarray:
        """A list of numbers as a float array, optionally of a given length, each inside ``bound``.

        ``bound``: one for every element, or one per element (x, y [m] and theta [rad] of a pose).
        """
        value = self.get(key, list, default)
        if value is default and default is not _REQUIRED:
            return default
        if not all(_is_number(v) for v in value):
            raise self.error(key, f'expected a list of numbers, got {_excerpt(value)}')
        array = np.asarray(value, dtype=float)
        if length is not None and array.shape != (length,):
            raise self.error(key, f'expected {length} numbers, got {array.shape[0]}')
        if not np.all(np.isfinite(array)):
            raise self.error(key, f'expected finite numbers, got {_excerpt(value)}')
        if bound is not None:
            self.check_bounds(key, array, bound)
        return array

    def check_bounds(self, key: str, array: np.ndarray, bound: Bound | Sequence[Bound]) -> None:
        """Each element of ``array`` (the value at key) inside ``bound`` (one, or one per element)."""
        bounds = [bound] * len(array) if isinstance(bound, Bound) else list(bound)
        if len(bounds) != len(array):
            raise ValueError(f'{len(bounds)} bounds for {len(array)} values of {key}')   # a caller's mistake
        for i, (x, b) in enumerate(zip(array, bounds)):
            if float(x) not in b:
                raise self.error(f'{key}[{i}]', f'expected {b}, got {x:g}')

    def here(self, message: str) -> ConfigError:
        """An error about this section as a whole (its file and key path in front)."""
        return ConfigError(f'{self._file}: {self._where or "top level"}: {message}')

    def section(self, key: str, required: bool = True) -> 'Section | None':
        self._seen.add(key)
        if key not in self._data:
            if required:
                raise self.error(key, 'missing (expected a mapping)')
            return None
        return Section(self._data[key], self._key_path(key), self._file)

    def sections(self, key: str) -> list['Section']:
        """A list of mappings."""
        items = self.get(key, list)
        return [Section(item, f'{self._key_path(key)}[{i}]', self._file) for i, item in enumerate(items)]

    def done(self) -> None:
        unknown = sorted(set(self._data) - self._seen, key=str)    # key=str: a file may mix 1: and a:
        if unknown:
            known = ', '.join(sorted(self._seen)) or 'none'
            raise self.here(f'unknown key(s) {unknown} (known here: {known})')


def _is_number(value: Any) -> bool:
    """A float, or an int a float holds (not a bool: YAML's true is no number)."""
    return isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool) and abs(value) < 2 ** 63)


def _describe(value: Any) -> str:
    return f'{type(value).__name__} {_excerpt(value)}' if not isinstance(value, (dict, list)) else \
        type(value).__name__


def _excerpt(value: Any, keep: int = 200) -> str:
    """repr(value), cut short: a message stays one readable line whatever the file holds."""
    try:
        text = repr(value)
    except (RecursionError, ValueError):    # a structure that nests itself / an int too long for str()
        return f'a {type(value).__name__} too large to show'
    return text if len(text) <= keep else f'{text[:keep]}... ({len(text)} characters)'
