"""ros2msg schemas and RIHS01 type hashes for MCAP channels, built from the installed .msg files.

The schema text is what rosbag2 (Jazzy, rosbag2_cpp LocalMessageDefinitionSource) writes: the
root ``.msg`` file verbatim, then for every dependency not yet written a newline, a line of 80
``=``, ``MSG: pkg/Type`` and that type's text, recursively (depth first). rosbag2 collects each
type's dependencies in a ``std::set``, so siblings come in sorted order, not field order; this
module does the same, so its output is byte-identical to ``ros2 bag record``'s.

Definitions are read from ``<prefix>/share/<pkg>/msg/<Type>.msg`` for every prefix on
AMENT_PREFIX_PATH, then ``sys.prefix`` (where the PyPI wheels install them), then the few this
package embeds (:mod:`vm_msgs_py.msg_defs`, e.g. tf2_msgs/msg/TFMessage).

Type hashes follow REP-2011: ``RIHS01_`` + sha256 of the type description (fields without
default values, referenced types sorted by name) as compact JSON. The installed ``.json``
descriptions carry the hash; for embedded types it is computed the same way.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Optional

from .errors import SchemaError, UnknownTypeError
from .msg_defs import MSG_DEFS

SEPARATOR = '=' * 80
# type_description_interfaces/msg/FieldType ids; .msg 'char' is IDL uint8, 'byte' is octet.
PRIMITIVE_TYPE_IDS = {
    'int8': 2, 'uint8': 3, 'int16': 4, 'uint16': 5, 'int32': 6, 'uint32': 7, 'int64': 8,
    'uint64': 9, 'float32': 10, 'float64': 11, 'char': 3, 'bool': 15, 'byte': 16,
    'string': 17, 'wstring': 18,
}
_NESTED_TYPE_ID = 1
_BOUNDED_STRING_IDS = {'string': 21, 'wstring': 22}
_ARRAY_OFFSETS = {'': 0, 'fixed': 48, 'bounded': 96, 'unbounded': 144}
_TOKEN = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_RE = re.compile(
    rf'^(?P<base>{_TOKEN}(?:/(?:msg/)?{_TOKEN})?)(?:<=(?P<strcap>\d+))?'
    r'(?:\[(?P<bounded><=)?(?P<size>\d*)\])?$')
_NAME_RE = re.compile(rf'^{_TOKEN}$')


@dataclass(frozen=True)
class Field:
    """One field: ``base`` is a primitive name or 'pkg/msg/Type'; ``array`` '', 'fixed',
    'bounded' or 'unbounded' with ``capacity`` elements; ``string_capacity`` for string<=N."""

    name: str
    base: str
    array: str = ''
    capacity: int = 0
    string_capacity: int = 0
    default: Optional[str] = None

    @property
    def is_primitive(self) -> bool:
        return self.base in PRIMITIVE_TYPE_IDS


@dataclass(frozen=True)
class Constant:
    """A constant line ``type NAME = value`` (value kept as text)."""

    base: str
    name: str
    value: str


@dataclass(frozen=True)
class MsgSpec:
    """A parsed .msg: its canonical ``type_name`` 'pkg/msg/Type', fields, constants, raw text."""

    type_name: str
    fields: tuple[Field, ...]
    constants: tuple[Constant, ...]
    text: str

    @property
    def dependencies(self) -> list[str]:
        """Nested types as 'pkg/Type' (rosbag2's spelling after 'MSG: '), sorted, unique."""
        return sorted({short_name(f.base) for f in self.fields if not f.is_primitive})


def canonical_name(type_name: str) -> str:
    """'pkg/Type' or 'pkg/msg/Type' -> 'pkg/msg/Type'. Raises: UnknownTypeError."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(_NAME_RE.match(p) for p in parts):
        raise UnknownTypeError(type_name, "expected 'pkg/msg/Type' or 'pkg/Type'")
    return '/'.join(parts)


def short_name(type_name: str) -> str:
    """'pkg/msg/Type' -> 'pkg/Type'."""
    pkg, _, name = canonical_name(type_name).split('/')
    return f'{pkg}/{name}'


def _strip_comment(line: str) -> str:
    """``line`` without its '#' comment; a '#' inside quotes (string default/constant) stays."""
    quote = ''
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ''
        elif ch in '"\'':
            quote = ch
        elif ch == '#':
            return line[:i]
    return line


def parse_msg(text: str, type_name: str) -> MsgSpec:
    """Parse .msg ``text`` of ``type_name``; bare nested type names refer to its own package.

    Same line grammar as rosidl_adapter: ``type name [default]``, or a constant when the rest
    of the line holds '=' (``type NAME = value``). Raises: SchemaError.
    """
    type_name = canonical_name(type_name)
    pkg = type_name.split('/')[0]
    fields: list[Field] = []
    constants: list[Constant] = []
    for raw in text.splitlines():
        line = _strip_comment(raw).strip()
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) < 2:
            raise SchemaError(type_name, raw, 'expected "type name"')
        type_text, rest = parts
        match = _TYPE_RE.match(type_text)
        if match is None:
            raise SchemaError(type_name, raw, f'bad type {type_text!r}')
        base = match['base']
        if base not in PRIMITIVE_TYPE_IDS:
            base = canonical_name(base if '/' in base else f'{pkg}/{base}')
        if match['strcap'] is not None and base not in _BOUNDED_STRING_IDS:
            raise SchemaError(type_name, raw, 'only string and wstring take <=N')
        if '=' in rest:
            if '[' in type_text:
                raise SchemaError(type_name, raw, 'constants cannot be arrays')
            name, _, value = rest.partition('=')
            name = name.strip()
            if not _NAME_RE.match(name):
                raise SchemaError(type_name, raw, f'bad constant name {name!r}')
            constants.append(Constant(base, name, value.strip()))
            continue
        name, *default = rest.split(None, 1)
        if not _NAME_RE.match(name):
            raise SchemaError(type_name, raw, f'bad field name {name!r}')
        if '[' not in type_text:
            array, capacity = '', 0
        elif match['bounded']:
            if not match['size']:
                raise SchemaError(type_name, raw, 'bounded array needs a size')
            array, capacity = 'bounded', int(match['size'])
        elif match['size']:
            array, capacity = 'fixed', int(match['size'])
        else:
            array, capacity = 'unbounded', 0
        fields.append(Field(name, base, array, capacity, int(match['strcap'] or 0),
                            default[0].strip() if default else None))
    return MsgSpec(type_name, tuple(fields), tuple(constants), text)


# ---- finding definitions ----

def share_dirs() -> tuple[Path, ...]:
    """Where ``<pkg>/msg/<Type>.msg`` is looked for: AMENT_PREFIX_PATH, then sys.prefix."""
    return _share_dirs(os.environ.get('AMENT_PREFIX_PATH', ''), sys.prefix)


@lru_cache(maxsize=16)
def _share_dirs(ament_prefix_path: str, prefix: str) -> tuple[Path, ...]:
    prefixes = [p for p in ament_prefix_path.split(os.pathsep) if p] + [prefix]
    out: list[Path] = []
    for p in prefixes:
        share = Path(p) / 'share'
        if share not in out:
            out.append(share)
    return tuple(out)


def _find_file(type_name: str, suffix: str) -> Optional[Path]:
    pkg, sub, name = canonical_name(type_name).split('/')
    for share in share_dirs():
        path = share / pkg / sub / f'{name}{suffix}'
        if path.is_file():
            return path
    return None


def msg_text(type_name: str) -> str:
    """The .msg text of ``type_name``: installed file first, embedded definition second.

    Raises: UnknownTypeError naming the places searched.
    """
    canonical = canonical_name(type_name)
    path = _find_file(canonical, '.msg')
    if path is not None:
        return path.read_text(encoding='utf-8')
    if canonical in MSG_DEFS:
        return MSG_DEFS[canonical]
    searched = ', '.join(str(d) for d in share_dirs())
    raise UnknownTypeError(canonical, f'no .msg under {searched} and none embedded in vm_msgs_py')


@lru_cache(maxsize=512)
def _spec_cached(type_name: str, dirs: tuple[Path, ...]) -> MsgSpec:
    return parse_msg(msg_text(type_name), type_name)


def msg_spec(type_name: str) -> MsgSpec:
    """The parsed definition of ``type_name`` (cached per search path)."""
    return _spec_cached(canonical_name(type_name), share_dirs())


# ---- ros2msg schema ----

def ros2msg_schema(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` as rosbag2 writes it into MCAP Schema records.

    Raises: UnknownTypeError (a type or dependency has no definition), SchemaError.
    """
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise SchemaError(type_name, name, 'dependency recursion too deep (a cycle?)')
        spec = msg_spec(name)
        out = spec.text
        for dep in spec.dependencies:
            if dep not in seen:
                seen.add(dep)
                out += f'\n{SEPARATOR}\nMSG: {dep}\n' + append(dep, depth - 1)
        return out

    return append(canonical_name(type_name), 50)


# ---- REP-2011 type description and hash ----

def _field_description(field: Field) -> dict[str, Any]:
    if field.is_primitive:
        base_id = (_BOUNDED_STRING_IDS[field.base] if field.string_capacity
                   else PRIMITIVE_TYPE_IDS[field.base])
        nested = ''
    else:
        base_id, nested = _NESTED_TYPE_ID, field.base
    return {'name': field.name,
            'type': {'type_id': base_id + _ARRAY_OFFSETS[field.array],
                     'capacity': field.capacity,
                     'string_capacity': field.string_capacity,
                     'nested_type_name': nested}}


def _individual_description(spec: MsgSpec) -> dict[str, Any]:
    fields = [_field_description(f) for f in spec.fields]
    if not fields:  # rosidl gives an empty message one dummy member
        fields = [_field_description(Field('structure_needs_at_least_one_member', 'uint8'))]
    return {'type_name': spec.type_name, 'fields': fields}


def type_description(type_name: str) -> dict[str, Any]:
    """The REP-2011 TypeDescription of ``type_name`` (without default values), from its .msg.

    ``{'type_description': {...}, 'referenced_type_descriptions': [... sorted by type_name]}``.
    """
    root = msg_spec(type_name)
    referenced: dict[str, dict[str, Any]] = {}
    stack = [f.base for f in root.fields if not f.is_primitive]
    while stack:
        name = stack.pop()
        if name in referenced:
            continue
        spec = msg_spec(name)
        referenced[name] = _individual_description(spec)
        stack.extend(f.base for f in spec.fields if not f.is_primitive)
    return {'type_description': _individual_description(root),
            'referenced_type_descriptions': [referenced[k] for k in sorted(referenced)]}


def hash_type_description(description: dict[str, Any]) -> str:
    """RIHS01 hash of a type description (rosidl_generator_type_description's serialisation)."""
    stripped = json.loads(json.dumps(description))
    for td in [stripped['type_description'], *stripped['referenced_type_descriptions']]:
        for field in td['fields']:
            field.pop('default_value', None)
    text = json.dumps(stripped, ensure_ascii=True, allow_nan=False, separators=(', ', ': '),
                      sort_keys=False)
    return 'RIHS01_' + hashlib.sha256(text.encode('utf-8')).hexdigest()


def installed_type_hash(type_name: str) -> Optional[str]:
    """The hash recorded in the installed ``<Type>.json``, or None if there is no such file."""
    canonical = canonical_name(type_name)
    path = _find_file(canonical, '.json')
    if path is None:
        return None
    data = json.loads(path.read_text(encoding='utf-8'))
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == canonical:
            return str(entry['hash_string'])
    return None


def type_hash(type_name: str) -> str:
    """'RIHS01_<hex>' for channel metadata ``topic_type_hash``: installed .json, else computed.

    Raises: UnknownTypeError, SchemaError.
    """
    return installed_type_hash(type_name) or hash_type_description(type_description(type_name))


# ---- exact CDR length (rclpy's serialize_message over-allocates) ----

_CDR_SIZES = {'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
              'int32': 4, 'uint32': 4, 'float32': 4, 'int64': 8, 'uint64': 8, 'float64': 8}


def cdr_length(type_name: str, data: bytes) -> int:
    """Bytes of ``data`` (4-byte encapsulation header included) that the message really uses.

    ``rclpy.serialization.serialize_message`` returns Fast DDS's *estimated* size, so the buffer
    ends in up to ~8 uninitialised bytes per sequence; rosbags rejects more than 3 trailing
    bytes. Bytes taken from the wire (``create_subscription(..., raw=True)``) are already exact.
    Raises: SchemaError (wstring fields, or data too short for the layout).
    """
    if len(data) < 4:
        raise SchemaError(type_name, repr(bytes(data[:4])), 'shorter than the CDR header')
    body = memoryview(data)[4:]
    byteorder = 'little' if data[1] & 1 else 'big'
    size = len(body)

    def count(pos: int) -> tuple[int, int]:
        pos += -pos % 4
        if pos + 4 > size:
            raise SchemaError(type_name, f'offset {pos}', 'data ends inside a length field')
        return int.from_bytes(body[pos:pos + 4], byteorder), pos + 4

    def skip(layout: tuple, pos: int) -> int:
        for fixed, sequence, item in layout:
            if sequence:
                n, pos = count(pos)
            else:
                n = fixed
            if isinstance(item, int):  # primitive of this many bytes
                if n:
                    pos += -pos % item + n * item
            elif item is None:  # string
                for _ in range(n):
                    length, pos = count(pos)
                    pos += length
            else:
                for _ in range(n):
                    pos = skip(item, pos)
        return pos

    end = skip(_cdr_layout(canonical_name(type_name), share_dirs()), 0)
    if end > size:
        raise SchemaError(type_name, f'{end} > {size} bytes', 'data too short for its layout')
    return 4 + end


@lru_cache(maxsize=256)
def _cdr_layout(type_name: str, dirs: tuple[Path, ...]) -> tuple:
    """Per field: (fixed count, is a sequence, item) with item = primitive size, None for
    string, or the nested type's layout."""
    spec = msg_spec(type_name)
    fields = spec.fields or (Field('structure_needs_at_least_one_member', 'uint8'),)
    out = []
    for f in fields:
        if f.base == 'wstring':
            raise SchemaError(type_name, f.name, 'wstring is not supported')
        if f.base in _CDR_SIZES:
            item: Any = _CDR_SIZES[f.base]
        elif f.base == 'string':
            item = None
        else:
            item = _cdr_layout(f.base, dirs)
        out.append((f.capacity if f.array == 'fixed' else 1,
                    f.array in ('bounded', 'unbounded'), item))
    return tuple(out)


def trim_cdr(type_name: str, data: bytes) -> bytes:
    """``data`` cut to :func:`cdr_length`: what a bag should store of rclpy-serialized bytes."""
    return bytes(data[:cdr_length(type_name, data)])
