"""Strict reading of YAML config sections: every key known, every value of the expected type.

A bad file gets one clear error naming the file, the key path, what was expected and what was
found, instead of a KeyError or a silently ignored typo deep inside the controller. The one reader
of the suite: vm_control's scenario and launch files and vm_fri_mock's KRC mock configuration read
through :class:`Section`; the mappings come from :func:`vm_description.yaml_files.load_yaml` or are
built in code (a node's parameters).

Raises :class:`~vm_description.errors.ConfigKeyError` (a ConfigError), or the subclass a caller
names with ``Section(..., error=...)`` (vm_fri_mock's KrcConfigError); the sections below inherit it.
A null is a value like any other (refused where a number is expected); a key that may be null says
so by :meth:`Section.given`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vm_description.errors import ConfigKeyError

__all__ = ['Bound', 'Section']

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
        return f'{_number(self.lower)} to {_number(self.upper)} [{self.unit}]'


_TYPE_NAMES = {float: 'a number', int: 'an integer', str: 'a string', bool: 'true/false',
               list: 'a list', dict: 'a mapping'}


class Section:
    """A mapping read key by key; ``done()`` rejects keys that nobody asked for.

    ``where``: the mapping's dotted key path ('' at the top); ``file``: the source named in front of
    every message ('' for a mapping built in code); ``error``: the ConfigKeyError subclass raised.
    """

    def __init__(self, data: Any, where: str, file: str = '', *,
                 error: type[ConfigKeyError] = ConfigKeyError) -> None:
        self._where = where
        self._file = file
        self._error = error
        if not isinstance(data, dict):
            raise self.here(f'expected a mapping, got {_describe(data)}', data)
        self._data = data
        self._seen: set[str] = set()

    def _key_path(self, key: str) -> str:
        return f'{self._where}.{key}' if self._where else key

    def error(self, key: str, message: str, value: object = None) -> ConfigKeyError:
        """An error about the value at ``key`` (``value``: what was found there)."""
        return self._error(self._key_path(key), value, message, self._file)

    def here(self, message: str, value: object = None) -> ConfigKeyError:
        """An error about this section as a whole (its file and key path in front)."""
        return self._error(self._where or 'top level', value, message, self._file)

    def has(self, key: str) -> bool:
        return key in self._data

    def given(self, key: str) -> bool:
        """Whether ``key`` holds a value: absent and null are both "not given" (the key counts as read)."""
        self._seen.add(key)
        return self._data.get(key) is not None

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
                raise self.error(key, f'expected {expected}, got an integer of {value.bit_length()} bits', value)
            value = float(value)
        if not isinstance(value, kinds) or (bool not in kinds and isinstance(value, bool)):
            raise self.error(key, f'expected {expected}, got {_describe(value)}', value)
        if isinstance(value, float) and not np.isfinite(value):
            raise self.error(key, f'expected a finite number, got {value}', value)
        return value

    def number(self, key: str, bound: Bound, default: Any = _REQUIRED) -> float:
        """The number at key, inside ``bound`` (a default is taken as it is).

        Raises:
            ConfigKeyError: not a finite number, or outside the bound; names file, key, bound and value.
        """
        value = self.get(key, float, default)
        if key in self._data and value not in bound:
            raise self.error(key, f'expected {bound}, got {value:g}', value)
        return value

    def integer(self, key: str, bound: Bound, default: Any = _REQUIRED) -> int:
        """The integer at key, inside ``bound`` (a default is taken as it is)."""
        value = self.get(key, int, default)
        if key in self._data and value not in bound:
            raise self.error(key, f'expected an integer {bound}, got {value}', value)
        return value

    def choice(self, key: str, choices: Iterable[str], default: Any = _REQUIRED) -> str:
        """The string at key, one of ``choices`` (a default is taken as it is)."""
        choices = tuple(choices)
        self._seen.add(key)
        if key not in self._data:
            if default is _REQUIRED:
                raise self.error(key, f'missing (expected one of {choices})')
            return default
        value = self._data[key]
        if not isinstance(value, str) or value not in choices:
            raise self.error(key, f'expected one of {choices}, got {_excerpt(value)}', value)
        return value

    def vector(self, key: str, length: int | None = None, default: Any = _REQUIRED,
               bound: Bound | Sequence[Bound] | None = None, scalar: bool = False) -> np.ndarray:
        """A list of numbers as a float array, optionally of a given length, each inside ``bound``.

        ``bound``: one for every element, or one per element (x, y [m] and theta [rad] of a pose).
        ``scalar``: one number stands for ``length`` equal ones (a gain for every joint).
        """
        if scalar and length is not None and _is_number(self._data.get(key)):
            one = self.get(key, float)
            if isinstance(bound, Bound) and one not in bound:
                raise self.error(key, f'expected {bound}, got {one:g}', one)
            value = [one] * length
        else:
            value = self.get(key, list, default)
            if value is default and default is not _REQUIRED:
                return default
        if not all(_is_number(v) for v in value):
            raise self.error(key, f'expected a list of numbers, got {_excerpt(value)}', value)
        array = np.asarray(value, dtype=float)
        if length is not None and array.shape != (length,):
            raise self.error(key, f'expected {length} numbers{" or one number" if scalar else ""}, '
                                  f'got {array.shape[0]}', value)
        if not np.all(np.isfinite(array)):
            raise self.error(key, f'expected finite numbers, got {_excerpt(value)}', value)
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
                raise self._error(self._key_path(key), array.tolist(), f'expected {b}, got {x:g}', self._file,
                                  where=self._key_path(f'{key}[{i}]'))

    def section(self, key: str, required: bool = True) -> 'Section | None':
        """The mapping at key; absent: an error when ``required``, else None (use ``section_or_empty``)."""
        self._seen.add(key)
        if key not in self._data:
            if required:
                raise self.error(key, 'missing (expected a mapping)')
            return None
        return Section(self._data[key], self._key_path(key), self._file, error=self._error)

    def section_or_empty(self, key: str) -> 'Section':
        """The mapping at key, an empty one when absent (every key of it then takes its default)."""
        return self.section(key, required=False) or Section({}, self._key_path(key), self._file, error=self._error)

    def sections(self, key: str) -> list['Section']:
        """A list of mappings."""
        items = self.get(key, list)
        return [Section(item, f'{self._key_path(key)}[{i}]', self._file, error=self._error)
                for i, item in enumerate(items)]

    def done(self) -> None:
        unknown = sorted(set(self._data) - self._seen, key=str)    # key=str: a file may mix 1: and a:
        if unknown:
            known = ', '.join(sorted(self._seen)) or 'none'
            raise self._error(self._key_path(str(unknown[0])), self._data[unknown[0]],
                              f'unknown key(s) {unknown} (known here: {known})', self._file,
                              where=self._where or 'top level')


def _is_number(value: Any) -> bool:
    """A float, or an int a float holds (not a bool: YAML's true is no number)."""
    return isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool) and abs(value) < 2 ** 63)


def _number(x: float) -> str:
    """A bound's end as a message shows it: an integer in full (a 32-bit seed), a float by %g."""
    return str(x) if isinstance(x, int) else f'{x:g}'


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
