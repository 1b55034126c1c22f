"""Full ``ros2msg`` message definitions and type hashes from the installed .msg sources.

rosbag2 stores, for every channel's schema, the *complete* definition of its type: the
type's own .msg text first, then every type it depends on (recursively, each once), each
preceded by a line of 80 ``=`` and a ``MSG: pkg/Type`` line. This module rebuilds that text
from the ``share/<pkg>/msg/<Type>.msg`` files that the ROS wheels install, without rclpy, so
that readers with no ROS installation (rosbags, mcap_ros2, Foxglove) can decode the bag.
"""

from __future__ import annotations

import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path

__all__ = ['BUNDLED_DEFINITIONS', 'BUNDLED_TYPE_HASHES', 'DEFINITION_SEPARATOR',
           'MessageDefinitionError', 'full_definition', 'normalize_type_name', 'share_dirs',
           'type_hash']

#: The delimiter line rosbag2 puts between the concatenated definitions.
DEFINITION_SEPARATOR = '=' * 80

#: .msg texts of types the bags carry whose package has no wheel here: tf2_msgs (/tf,
#: /tf_static: bag/tf.py). The text is the interface file's one field; its dependencies
#: (geometry_msgs/TransformStamped, ...) come from the installed packages as usual.
BUNDLED_DEFINITIONS: dict[str, str] = {
    'tf2_msgs/msg/TFMessage': 'geometry_msgs/TransformStamped[] transforms\n',
}
#: Their REP-2011 type hashes (what the missing .json would say; test/bag/test_bag_tf.py
#: checks each against rosbags' own computation from the definition).
BUNDLED_TYPE_HASHES: dict[str, str] = {
    'tf2_msgs/msg/TFMessage':
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
}

#: Field types that are not messages (rosidl primitive types).
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})

# A field's type token: optional package, name, optional string bound, optional array suffix.
_TYPE_RE = re.compile(r'^(?:(?P<pkg>[A-Za-z]\w*)/)?(?P<name>[A-Za-z]\w*)(?:<=\d+)?'
                      r'(?:\[(?:<=)?\d*\])?$')


class MessageDefinitionError(LookupError):
    """A message type's .msg source could not be found or parsed."""


def normalize_type_name(type_name: str) -> str:
    """Return the canonical ``pkg/msg/Type`` form of ``pkg/Type`` or ``pkg/msg/Type``.

    Raises:
        MessageDefinitionError: when the name is not a message type name.

    """
    parts = type_name.strip().split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise MessageDefinitionError(f'not a message type name: {type_name!r}')
    return '/'.join(parts)


def share_dirs() -> list[Path]:
    """The ``share`` directories searched for .msg files: AMENT_PREFIX_PATH, then sys.prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share.is_dir() and share not in seen:
            seen.append(share)
    return seen


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, _, name = normalize_type_name(type_name).split('/')
    for share in share_dirs():
        path = share / pkg / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    raise MessageDefinitionError(
        f'no {name}{suffix} for {type_name} under {[str(s) for s in share_dirs()]}')


@lru_cache(maxsize=256)
def _msg_text(type_name: str) -> str:
    """The .msg text: the installed file, else the bundled one (a package with no wheel)."""
    try:
        return _interface_file(type_name, '.msg').read_text(encoding='utf-8')
    except MessageDefinitionError:
        bundled = BUNDLED_DEFINITIONS.get(normalize_type_name(type_name))
        if bundled is None:
            raise
        return bundled


def _dependencies(type_name: str, text: str) -> list[str]:
    """Message types used by the fields of one .msg text, in field order (no duplicates)."""
    own_pkg = normalize_type_name(type_name).split('/')[0]
    deps: list[str] = []
    for raw_line in text.splitlines():
        line = raw_line.split('#', 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) < 2:
            continue
        rest = line[len(tokens[0]):].strip()
        field_name = re.match(r'\w+', rest)
        if field_name and rest[field_name.end():].lstrip().startswith('='):
            continue  # a constant (``uint8 OK=0``): always a primitive, never a message
        match = _TYPE_RE.match(tokens[0])
        if match is None:
            raise MessageDefinitionError(f'{type_name}: cannot parse field line {raw_line!r}')
        pkg, name = match.group('pkg'), match.group('name')
        if pkg is None and name in _PRIMITIVES:
            continue
        if pkg is None and name == 'Header':
            pkg = 'std_msgs'  # ROS 1 legacy spelling, still accepted by rosidl
        dep = f'{pkg or own_pkg}/msg/{name}'
        if dep not in deps:
            deps.append(dep)
    return deps


@lru_cache(maxsize=256)
def full_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of a type, as rosbag2 writes it in MCAP schemas.

    Args:
        type_name: ``pkg/msg/Type`` (or ``pkg/Type``).

    Returns:
        The type's .msg text, then each dependency (depth first, each once) preceded by
        ``DEFINITION_SEPARATOR`` and ``MSG: pkg/Type`` lines.

    Raises:
        MessageDefinitionError: when a .msg source is missing or a field is unparsable.

    """
    root = normalize_type_name(type_name)
    ordered: list[str] = []
    stack = list(reversed(_dependencies(root, _msg_text(root))))
    while stack:
        dep = stack.pop()
        if dep in ordered or dep == root:
            continue
        ordered.append(dep)
        stack.extend(reversed(_dependencies(dep, _msg_text(dep))))
    parts = [_msg_text(root).rstrip('\n')]
    for dep in ordered:
        pkg, _, name = dep.split('/')
        parts.append(f'{DEFINITION_SEPARATOR}\nMSG: {pkg}/{name}\n'
                     + _msg_text(dep).rstrip('\n'))
    return '\n'.join(parts) + '\n'


@lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """The REP-2011 type hash (``RIHS01_<hex>``) of a type, from its installed .json file.

    Returns an empty string when the .json description is not installed (older ROS).
    """
    root = normalize_type_name(type_name)
    try:
        data = json.loads(_interface_file(root, '.json').read_text(encoding='utf-8'))
    except (MessageDefinitionError, ValueError):
        return BUNDLED_TYPE_HASHES.get(root, '')
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == root:
            return str(entry.get('hash_string', ''))
    return ''
