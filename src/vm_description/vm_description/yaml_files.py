"""YAML files as a user writes them: every number a number, no key twice, one clear line when not.

Why: PyYAML reads YAML 1.1, where ``5e-2`` and ``1e300`` (no dot) are strings; it lets a
repeated key (``rate_hz`` twice) silently take the last value; and a file that is not UTF-8
raises a UnicodeDecodeError traceback. :func:`load_yaml` reads floats as YAML 1.2 does, refuses a
duplicate key naming it and both lines, and turns every problem into a :class:`ConfigError`
that names the file.
"""

from __future__ import annotations

import pathlib
import re
from typing import Any

import yaml

from vm_description.errors import ConfigError

__all__ = ['load_yaml', 'parse_yaml']

# YAML 1.2 core schema floats (decimal, with or without a dot or an exponent), plus PyYAML's own
_FLOAT_1_2 = re.compile(r'''^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
                            |[-+]?\.(?:inf|Inf|INF)
                            |\.(?:nan|NaN|NAN))$''', re.X)


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats and no duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:           # an unhashable key: PyYAML says so below
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r} (lines {first} and {line}): give it once',
                    key_node.start_mark)
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


_StrictLoader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_StrictLoader.add_implicit_resolver('tag:yaml.org,2002:float', _FLOAT_1_2, list('-+0123456789.'))


def parse_yaml(text: str, source: str) -> Any:
    """The document in ``text``; ``source`` names it in errors. Raises: ConfigError."""
    try:
        return yaml.load(text, Loader=_StrictLoader)   # noqa: S506 -- a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ConfigError(f'{source}: not valid YAML: {_problem(exc)}') from None


def load_yaml(path: str | pathlib.Path, what: str = 'file') -> Any:
    """The YAML document in ``path`` (``what`` it is, for errors). Raises: ConfigError."""
    path = pathlib.Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read {what}: {exc.strerror}') from None
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b'\n') + 1
        raise ConfigError(f'{path}: not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line} '
                          f'(offset {exc.start}); save the {what} as UTF-8') from None
    return parse_yaml(text, str(path))


def _problem(exc: yaml.YAMLError) -> str:
    """PyYAML's multi-line message as one line with line/column numbers (1-based)."""
    parts = []
    for text, mark in ((getattr(exc, 'context', None), getattr(exc, 'context_mark', None)),
                       (getattr(exc, 'problem', None), getattr(exc, 'problem_mark', None))):
        if text:
            parts.append(text + (f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''))
    return ': '.join(parts) or str(exc).splitlines()[0]
