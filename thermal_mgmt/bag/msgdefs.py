"""Message definitions as rosbag2 stores them: schema text and RIHS01 type hash.

The schema text mirrors rosbag2_cpp's LocalMessageDefinitionSource: the root `.msg` text, then
each dependency once (first seen, depth first, sorted per message) as a line of 80 `=`, a line
`MSG: pkg/Type` and that type's text. Definitions are read from `<prefix>/share/<pkg>/msg/`.
"""
import functools
import importlib
import json
import os
import re
from pathlib import Path

from thermal_mgmt.bag.errors import UnknownTypeError

_TYPE_NAME = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/)?([a-zA-Z0-9_]+)$')
# Same field-type pattern rosbag2 uses, so the dependency set (and thus the text) is identical.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'))
DELIMITER = '=' * 80 + '\n'
_MAX_DEPTH = 50


def split_type_name(type_name):
    """`pkg/msg/Type` or `pkg/Type` -> (pkg, Type); UnknownTypeError for anything else."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise UnknownTypeError(f'message type {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def normalize_type_name(type_name):
    """The `pkg/msg/Type` spelling of a message type name."""
    package, name = split_type_name(type_name)
    return f'{package}/msg/{name}'


def _share_dirs():
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    return [Path(p) / 'share' for p in prefixes if p]


def _msg_file(type_name, suffix):
    package, name = split_type_name(type_name)
    for share in _share_dirs():
        path = share / package / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    raise UnknownTypeError(f'no {suffix} definition of {type_name} under AMENT_PREFIX_PATH')


@functools.lru_cache(maxsize=None)
def _msg_text(type_name):
    return _msg_file(type_name, '.msg').read_text()


def _dependencies(text, package):
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


def _expanded(type_name, root_text, package):
    """`root_text` followed by each dependency's definition once (depth first)."""
    seen = set()

    def expand(text, package, depth):
        if depth <= 0:
            raise UnknownTypeError(f'message definition of {type_name} nests too deep')
        for dep in _dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                text += '\n' + DELIMITER + f'MSG: {dep}\n' + expand(
                    _msg_text(dep), split_type_name(dep)[0], depth - 1)
        return text

    return expand(root_text, package, _MAX_DEPTH)


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """The `ros2msg` schema text of a message type, as `ros2 bag record` writes it."""
    return _expanded(type_name, _msg_text(type_name), split_type_name(type_name)[0])


@functools.lru_cache(maxsize=None)
def service_definitions(type_name):
    """(request, response) `ros2msg` schema texts of a service type `pkg/srv/Name`.

    The two halves of the installed `.srv` file around its `---` line, each with its
    dependencies as message_definition writes them.
    """
    match = re.match(r'^([a-zA-Z0-9_]+)/srv/([a-zA-Z0-9_]+)$', type_name)
    if not match:
        raise UnknownTypeError(f'service type {type_name!r} is not of the form pkg/srv/Type')
    package, name = match.groups()
    for share in _share_dirs():
        path = share / package / 'srv' / f'{name}.srv'
        if path.is_file():
            # a leading newline: an empty request (std_srvs/Trigger) starts with the `---` line
            request, _, response = ('\n' + path.read_text()).partition('\n---\n')
            request = request[1:]
            return (_expanded(type_name, request, package),
                    _expanded(type_name, response, package))
    raise UnknownTypeError(f'no .srv definition of {type_name} under AMENT_PREFIX_PATH')


@functools.lru_cache(maxsize=None)
def type_hash(type_name):
    """The RIHS01 type hash of a message type, from its installed `.json` type description."""
    full_name = normalize_type_name(type_name)
    description = json.loads(_msg_file(type_name, '.json').read_text())
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full_name:
            return entry['hash_string']
    raise UnknownTypeError(f'no type hash for {full_name} in its .json description')


@functools.lru_cache(maxsize=None)
def message_class(type_name):
    """The generated Python class of a message type (rosidl_runtime_py is not installed)."""
    package, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise UnknownTypeError(f'message type {type_name} has no installed Python class') from None
