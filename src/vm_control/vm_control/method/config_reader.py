"""Strict reading of YAML config sections: every key known, every value of the expected type.

A bad file gets one clear error naming the file, the key path, what was expected and what was
found, instead of a KeyError or a silently ignored typo deep inside the controller.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vm_control.errors import ConfigError

_REQUIRED = object()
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
            value = float(value)
        if not isinstance(value, kinds) or (bool not in kinds and isinstance(value, bool)):
            raise self.error(key, f'expected {expected}, got {_describe(value)}')
        if isinstance(value, float) and not np.isfinite(value):
            raise self.error(key, f'expected a finite number, got {value}')
        return value

    def vector(self, key: str, length: int | None = None, default: Any = _REQUIRED) -> np.ndarray:
        """A list of numbers as a float array, optionally of a given length."""
        value = self.get(key, list, default)
        if value is default and default is not _REQUIRED:
            return default
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise self.error(key, f'expected a list of numbers, got {value!r}')
        array = np.asarray(value, dtype=float)
        if length is not None and array.shape != (length,):
            raise self.error(key, f'expected {length} numbers, got {array.shape[0]}')
        if not np.all(np.isfinite(array)):
            raise self.error(key, f'expected finite numbers, got {value!r}')
        return array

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
        unknown = sorted(set(self._data) - self._seen)
        if unknown:
            known = ', '.join(sorted(self._seen)) or 'none'
            raise ConfigError(f'{self._file}: {self._where or "top level"}: unknown key(s) {unknown} '
                              f'(known here: {known})')


def _describe(value: Any) -> str:
    return f'{type(value).__name__} {value!r}' if not isinstance(value, (dict, list)) else type(value).__name__
