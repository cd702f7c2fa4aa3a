"""Messages and parameters as people read them: `topic echo`'s YAML and CSV, `param` values.

rosidl_runtime_py (where `ros2 topic echo` gets message_to_yaml / message_to_csv) has no PyPI
wheel, so the same output is built from the generated classes' own introspection
(`get_fields_and_field_types`): a message becomes an ordered dict of its fields, nested
messages dicts, arrays lists; CSV is every leaf value in field order, as message_to_csv writes.
"""
import math

import yaml

# what `ros2 topic echo` prints between two messages
SEPARATOR = '---'


def message_to_ordereddict(msg):
    """{field: value} in definition order; nested messages as dicts, sequences as lists."""
    return {name: _value(getattr(msg, name)) for name in msg.get_fields_and_field_types()}


def _value(value):
    if hasattr(value, 'get_fields_and_field_types'):
        return message_to_ordereddict(value)
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        items = value.tolist() if hasattr(value, 'tolist') else list(value)
        return [_value(v) for v in items]
    if hasattr(value, 'typecode'):        # array.array of a primitive sequence
        return list(value)
    return value


class _Dumper(yaml.SafeDumper):
    """Keeps field order (YAML's default sorts keys) and writes floats as ros2 does."""


def _represent_float(dumper, value):
    if math.isnan(value):
        text = '.nan'
    elif math.isinf(value):
        text = '.inf' if value > 0 else '-.inf'
    else:
        text = repr(float(value))
    return dumper.represent_scalar('tag:yaml.org,2002:float', text)


_Dumper.add_representer(dict, lambda d, data: d.represent_mapping(
    'tag:yaml.org,2002:map', data.items(), flow_style=False))
_Dumper.add_representer(float, _represent_float)


def to_yaml(data):
    """Block YAML of a dict, keys in their order."""
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True)


def message_to_yaml(msg):
    """The YAML `ros2 topic echo` prints for one message (without the separator)."""
    return to_yaml(message_to_ordereddict(msg))


def _leaves(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _leaves(v)
    elif isinstance(value, list):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


def message_to_csv(msg):
    """Every leaf value in field order, comma-separated (rosidl_runtime_py's message_to_csv)."""
    return ','.join(str(v) for v in _leaves(message_to_ordereddict(msg)))


def csv_header(msg):
    """The dotted field paths of message_to_csv's columns (arrays by index)."""
    names = []

    def walk(prefix, value):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f'{prefix}.{k}' if prefix else k, v)
        elif isinstance(value, list):
            for i, v in enumerate(value):
                walk(f'{prefix}[{i}]', v)
        else:
            names.append(prefix)
    walk('', message_to_ordereddict(msg))
    return ','.join(names)


def nested_parameters(values):
    """{'a.b': 1, 'a.c': 2} -> {'a': {'b': 1, 'c': 2}}, as `ros2 param dump` writes them."""
    tree = {}
    for name in sorted(values):
        node = tree
        *path, leaf = name.split('.')
        for part in path:
            node = node.setdefault(part, {})
        node[leaf] = values[name]
    return tree
