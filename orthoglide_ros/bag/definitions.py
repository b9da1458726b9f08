"""Full message definitions, concatenated the way rosbag2's MCAP storage plugin writes them.

A schema of encoding ``ros2msg`` holds the root type's .msg text followed, for every type it
depends on (depth first, each once, dependencies of one file in sorted order), by a line of 80
``=`` characters, a line ``MSG: <package>/<Type>`` and that type's .msg text. Readers such as
Foxglove and ``rosbags`` parse exactly this. The .msg files are the installed ones,
``<prefix>/share/<package>/msg/<Type>.msg`` (found through the ament index, see
:func:`orthoglide_ros.core.paths.package_share_directory`).
"""
from __future__ import annotations

import re
from functools import lru_cache

from orthoglide_ros.core.paths import package_share_directory
from orthoglide_ros.core.errors import DefinitionNotFoundError

SEPARATOR = '=' * 80 + '\n'

# "pkg/Type" or "pkg/msg/Type"
_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:msg/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# The first token of a line (the field type), with an optional array suffix.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
PRIMITIVE_TYPES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
                             'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'})


def split_type_name(type_name: str) -> tuple[str, str]:
    """('sensor_msgs', 'JointState') from 'sensor_msgs/msg/JointState' or 'sensor_msgs/JointState'."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise DefinitionNotFoundError(f'{type_name!r} is not a message type name (package/msg/Type)')
    return match.group(1), match.group(2)


@lru_cache(maxsize=None)
def message_text(type_name: str) -> str:
    """The installed .msg file of one type, verbatim."""
    package, name = split_type_name(type_name)
    try:
        path = package_share_directory(package) / 'msg' / f'{name}.msg'
        return path.read_text()
    except (FileNotFoundError, OSError):
        raise DefinitionNotFoundError(f'no message definition for {type_name} '
                                      f'(looked for {package}/msg/{name}.msg)') from None


def dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a .msg text, as 'pkg/Type', sorted (rosbag2 uses a set)."""
    found = set()
    for field_type in _FIELD_TYPE.findall(text):
        if field_type in PRIMITIVE_TYPES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


@lru_cache(maxsize=None)
def full_definition(type_name: str) -> str:
    """The schema text of ``type_name`` with all its dependencies (see the module docstring)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth > 50:
            raise DefinitionNotFoundError(f'message definition of {type_name} nests too deeply')
        text = message_text(name)
        package, _ = split_type_name(name)
        for dependency in dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                text += '\n' + SEPARATOR + f'MSG: {dependency}\n' + append(dependency, depth + 1)
        return text

    return append(type_name, 0)
