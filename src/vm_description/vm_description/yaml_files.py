"""YAML files as a user writes them, read by YAML 1.2's rules: one clear line naming file and key when not.

Why: PyYAML reads YAML 1.1, where ``0764`` is octal 500, ``5_00`` is 500, ``1:30`` is 90, ``on`` and
``yes`` are booleans, and ``5e-2`` (no dot) is a string; it lets a repeated key silently take the
last value; a 400-digit integer reaches ``float()`` as an OverflowError and a 5 000-deep list the
composer as a RecursionError, both tracebacks. :func:`load_yaml` and :func:`parse_yaml` read the
YAML 1.2 core schema and refuse what the two versions would read differently, so a file means one
thing to every tool; every refusal is a :class:`ConfigError` naming the source and the key path
(``controller.gains.task_kp``, ``mechanism.joints[1].axis``) the way ``config_reader`` does.

The rules (plain, unquoted scalars; a quoted scalar is always a string):

* null: ``null Null NULL ~`` and the empty value; bool: ``true True TRUE false False FALSE``;
  int: ``[-+]?[0-9]+``, ``0o[0-7]+``, ``0x[0-9a-fA-F]+``, within 64 bits (|n| < 2^63);
  float: ``[-+]?(.[0-9]+|[0-9]+(.[0-9]*)?)([eE][-+]?[0-9]+)?``, ``[-+]?.inf``, ``.nan``, not
  overflowing a 64-bit float (``1e400`` is refused; write ``.inf`` if infinity is meant);
  everything else a string (``2024-01-31`` too: YAML 1.2 has no timestamps).
* Refused as ambiguous: a decimal integer with a leading zero (``0764``: octal 500 in YAML 1.1 and
  in C's strtol, decimal 764 in YAML 1.2 -- write ``764`` or ``0o764``), and every plain scalar that
  YAML 1.1 reads as a bool, int, float or merge key and YAML 1.2 does not: ``yes no on off``,
  ``5_00``, ``1:30``, ``0b101``, ``+0x1F``, ``<<``. Quote it for a string.
* Explicit tags: only the core schema's (``!!str !!int !!float !!bool !!null !!seq !!map``), and an
  explicit ``!!int``/``!!float``/``!!bool``/``!!null`` must be spelled as above.
* Structure: no key twice (both lines named), nesting at most ``MAX_DEPTH`` levels, no alias inside
  its own anchor, at most ``MAX_NODES`` nodes with aliases expanded (no "billion laughs"), files of
  at most ``MAX_BYTES`` (a scenario is a few kB; ``/dev/zero`` is not one), UTF-8 text.

``parse_yaml(..., ros_booleans=True)`` reads ``yes no on off y n`` (any case) as booleans, as ROS's
own parameter parser (rcl_yaml_param_parser) does for ``--ros-args -p``: for values that mirror -p only.
"""

from __future__ import annotations

import math
import pathlib
import re
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from vm_description.errors import ConfigError

__all__ = ['load_yaml', 'parse_yaml', 'MAX_BYTES', 'MAX_DEPTH', 'MAX_NODES']

MAX_BYTES = 1 << 20          # [B] largest file read
MAX_DEPTH = 64               # deepest nesting of sequences / mappings
MAX_NODES = 1_000_000        # most nodes of a document with its aliases expanded
_INT64 = 2 ** 63

_TAG = 'tag:yaml.org,2002:'
_NULL, _BOOL, _INT, _FLOAT, _STR = (_TAG + t for t in ('null', 'bool', 'int', 'float', 'str'))
_UNAMBIGUOUS = {_BOOL: 'write true or false', _INT: "write the integer without '_' or ':' (500, 0o764, 0x1F)",
                _FLOAT: "write the number without '_' or ':' (1000.5, 1.5e3)",
                _TAG + 'merge': 'YAML 1.2 has no merge keys: write the keys out'}
_CORE_TAGS = frozenset({_NULL, _BOOL, _INT, _FLOAT, _STR, _TAG + 'seq', _TAG + 'map'})
_NODE_OF_TAG = {_TAG + 'seq': SequenceNode, _TAG + 'map': MappingNode}     # every other tag: a scalar
_KIND = {_NULL: 'null', _BOOL: 'a boolean', _INT: 'an integer', _FLOAT: 'a number', _STR: 'a string',
         _TAG + 'merge': 'a merge key'}

# the YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1023-core-schema), in resolution order
_CORE = (
    (_BOOL, re.compile(r'^(?:true|True|TRUE|false|False|FALSE)$')),
    (_INT, re.compile(r'^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$')),
    (_FLOAT, re.compile(r'''^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
                            |[-+]?\.(?:inf|Inf|INF)
                            |\.(?:nan|NaN|NAN))$''', re.X)),
    (_NULL, re.compile(r'^(?:~|null|Null|NULL|)$')),
)
_LEADING_ZERO = re.compile(r'^[-+]?0[0-9]+$')
_ROS_BOOLEANS = {'yes': True, 'y': True, 'on': True, 'no': False, 'n': False, 'off': False}


def _core_tag(value: str) -> str:
    """The YAML 1.2 core-schema tag of a plain scalar."""
    for tag, pattern in _CORE:
        if pattern.match(value):
            return tag
    return _STR


def _yaml_1_1_tag(value: str) -> str:
    """The tag PyYAML's YAML 1.1 resolver gives a plain scalar (to find what the versions read differently)."""
    table = yaml.resolver.Resolver.yaml_implicit_resolvers
    for tag, pattern in table.get(value[:1], []) + table.get(None, []):
        if pattern.match(value):
            return tag
    return _STR


class _Refused(yaml.YAMLError):
    """A document PyYAML could read but this loader refuses, with the key path and the place."""

    def __init__(self, path: str, message: str, mark: yaml.Mark | None) -> None:
        super().__init__(message)
        self.path, self.message, self.mark = path, message, mark


def _short(text: str, keep: int = 24) -> str:
    """``text`` for a message: a 400-digit literal shown by its start and length, not in full."""
    return repr(text) if len(text) <= keep else f"'{text[:keep]}...' ({len(text)} characters)"


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader reading YAML 1.2's core schema, refusing what YAML 1.1 reads otherwise (module docstring)."""

    ros_booleans = False

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._parts: list[str] = []              # key path of the node being composed
        self._open_anchors: list[str | None] = []
        self._paths: dict[int, str] = {}          # id(node) -> key path, for the constructor's messages

    # --- composing: key paths, depth, aliases, scalars ---------------------------------------

    def _path(self, parts: list[str] | None = None) -> str:
        parts = self._parts if parts is None else parts
        return ''.join(p if p.startswith('[') else f'.{p}' for p in parts).lstrip('.')

    def refuse(self, message: str, mark: yaml.Mark | None, path: str | None = None) -> _Refused:
        return _Refused(self._path() if path is None else path, message, mark)

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        event = self.peek_event()
        self._parts.append(_part(parent, index))
        if isinstance(event, yaml.AliasEvent) and event.anchor in self._open_anchors:
            raise self.refuse(f'alias *{event.anchor} inside its own anchor &{event.anchor} (a structure that '
                              f'contains itself)', event.start_mark)
        if len(self._parts) > MAX_DEPTH:
            raise self.refuse(f'nested deeper than {MAX_DEPTH} levels', event.start_mark,
                              self._path(self._parts[:6]) + '...')
        plain = isinstance(event, yaml.ScalarEvent) and event.tag is None and event.implicit[0]
        self._open_anchors.append(getattr(event, 'anchor', None))
        try:
            node = super().compose_node(parent, index)
        finally:
            self._open_anchors.pop()
        if parent is not None and index is None and isinstance(node, ScalarNode):
            self._parts[-1] = node.value          # a mapping key: its own text names it
        self._paths.setdefault(id(node), self._path())
        self._check_node(node, plain)
        self._parts.pop()
        return node

    def _check_node(self, node: Node, plain: bool) -> None:
        if node.tag not in _CORE_TAGS:
            raise self.refuse(f'tag {node.tag!r} is not one of YAML 1.2\'s core schema (str, int, float, bool, '
                              f'null, seq, map)', node.start_mark)
        if not isinstance(node, _NODE_OF_TAG.get(node.tag, ScalarNode)):
            raise self.refuse(f'tag {node.tag!r} on a {node.id}', node.start_mark)
        if isinstance(node, ScalarNode):
            if plain:
                self._check_plain(node)
            _check_spelling(self, node)

    def _check_plain(self, node: ScalarNode) -> None:
        old = _yaml_1_1_tag(node.value)
        if old in _KIND and old != _STR and old != node.tag:
            raise self.refuse(f'{_short(node.value)} is {_KIND[old]} in YAML 1.1 but {_KIND[node.tag]} in '
                              f'YAML 1.2: ambiguous; {_UNAMBIGUOUS[old]}, or quote it for a string', node.start_mark)

    def resolve(self, kind: type, value: str | None, implicit: tuple[bool, bool]) -> str:
        if kind is ScalarNode and implicit[0]:
            if self.ros_booleans and value.lower() in _ROS_BOOLEANS:
                return _BOOL
            return _core_tag(value)
        return super().resolve(kind, value, implicit)

    def compose_document(self) -> Node:
        node = super().compose_document()
        _check_size(self, node)
        return node

    # --- constructing: the core schema's values, no key twice --------------------------------

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:           # an unhashable key: PyYAML says so below
                continue
            if first is not None:
                raise self.refuse(f'duplicate key {key!r} (lines {first} and {line}): give it once',
                                  key_node.start_mark, self._paths.get(id(key_node), ''))
            seen[key] = line
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_bool(self, node: ScalarNode) -> bool:
        value = node.value.lower()
        return _ROS_BOOLEANS[value] if value in _ROS_BOOLEANS else value == 'true'

    def construct_yaml_int(self, node: ScalarNode) -> int:
        text = node.value
        return int(text[2:], 8) if text.startswith('0o') else int(text[2:], 16) if text.startswith('0x') \
            else int(text, 10)

    def construct_yaml_float(self, node: ScalarNode) -> float:
        text = node.value.lower()
        if text.endswith('.inf'):
            return -math.inf if text.startswith('-') else math.inf
        return math.nan if text == '.nan' else float(text)


def _part(parent: Node | None, index: Any) -> str:
    """The key-path part of a node composed under ``parent`` at ``index`` (PyYAML's compose_node arguments)."""
    if parent is None:
        return ''
    if isinstance(index, int):
        return f'[{index}]'
    if isinstance(index, ScalarNode):
        return index.value
    return '(key)' if index is None else '(complex key)'


def _check_spelling(loader: _StrictLoader, node: ScalarNode) -> None:
    """A scalar tagged int, float, bool or null (resolved or explicit) spelled as YAML 1.2 spells it, in range."""
    text, tag = node.value, node.tag
    if tag in (_BOOL, _NULL) and _core_tag(text) != tag and not (tag == _BOOL and loader.ros_booleans
                                                                   and text.lower() in _ROS_BOOLEANS):
        raise loader.refuse(f'{_short(text)} is not {_KIND[tag]} in YAML 1.2', node.start_mark)
    if tag == _INT:
        if _core_tag(text) != _INT:
            raise loader.refuse(f'{_short(text)} is not an integer in YAML 1.2 ([-+]?[0-9]+, 0o17, 0x1F)',
                                node.start_mark)
        if _LEADING_ZERO.match(text):
            raise loader.refuse(f'{text!r} has a leading zero: ambiguous (YAML 1.1 reads octal, YAML 1.2 '
                                f'decimal); write it without the zero, or as 0o{text.lstrip("+-0") or "0"} for '
                                f'octal', node.start_mark)
        if len(text) > 24 or not -_INT64 <= loader.construct_yaml_int(node) < _INT64:
            raise loader.refuse(f'integer {_short(text)} is out of the 64-bit range (|n| < 2^63 = 9.2e18)',
                                node.start_mark)
    if tag == _FLOAT:
        if _core_tag(text) not in (_FLOAT, _INT):
            raise loader.refuse(f'{_short(text)} is not a number in YAML 1.2', node.start_mark)
        if not text.lower().endswith('.inf') and math.isinf(loader.construct_yaml_float(node)):
            raise loader.refuse(f'{_short(text)} overflows a 64-bit float (|x| <= 1.8e308; write .inf for '
                                f'infinity)', node.start_mark)


def _check_size(loader: _StrictLoader, root: Node | None) -> None:
    """Refuse a document whose aliases expand it beyond MAX_NODES nodes (each node counted once per use)."""
    if root is None:
        return
    size: dict[int, int] = {}
    order, stack = [], [root]
    while stack:                              # post-order without recursion: children before parents
        node = stack.pop()
        if id(node) in size:
            continue
        size[id(node)] = 0
        order.append(node)
        stack.extend(_children(node))
    for node in reversed(order):
        size[id(node)] = 1 + sum(size[id(child)] for child in _children(node))
        if size[id(node)] > MAX_NODES:
            raise loader.refuse(f'more than {MAX_NODES} values with its aliases expanded', node.start_mark,
                                loader._paths.get(id(node), ''))


def _children(node: Node) -> list[Node]:
    if isinstance(node, SequenceNode):
        return list(node.value)
    if isinstance(node, MappingNode):
        return [n for pair in node.value for n in pair]
    return []


for _tag, _method in ((_BOOL, _StrictLoader.construct_yaml_bool), (_INT, _StrictLoader.construct_yaml_int),
                      (_FLOAT, _StrictLoader.construct_yaml_float)):
    _StrictLoader.add_constructor(_tag, _method)


class _RosLoader(_StrictLoader):
    """The strict loader with ROS's -p booleans (yes/no/on/off/y/n)."""

    ros_booleans = True


def parse_yaml(text: str, source: str, *, ros_booleans: bool = False) -> Any:
    """The document in ``text``; ``source`` names it in errors.

    ``ros_booleans``: read yes/no/on/off/y/n as booleans, as ROS reads ``-p`` values (module docstring).

    Raises:
        ConfigError: not YAML, or refused by the rules of the module docstring; names source, key path and line.
    """
    try:
        return yaml.load(text, Loader=_RosLoader if ros_booleans else _StrictLoader)   # noqa: S506 -- SafeLoader
    except _Refused as exc:
        where = f' (line {exc.mark.line + 1}, column {exc.mark.column + 1})' if exc.mark else ''
        raise ConfigError(f'{source}: {exc.path or "top level"}: {exc.message}{where}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{source}: not valid YAML: {_problem(exc)}') from None


def load_yaml(path: str | pathlib.Path, what: str = 'file') -> Any:
    """The YAML document in ``path`` (``what`` it is, for errors).

    Raises:
        ConfigError: unreadable, larger than MAX_BYTES, not UTF-8, not YAML or refused; names the file.
    """
    path = pathlib.Path(path)
    try:
        with path.open('rb') as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read {what}: {exc.strerror}') from None
    if len(data) > MAX_BYTES:
        raise ConfigError(f'{path}: larger than {MAX_BYTES} bytes: not a {what} (expected a few kB of YAML)')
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
