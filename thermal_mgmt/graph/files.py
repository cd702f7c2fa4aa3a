"""The graph's files: config/graph.yaml (the nodes' params-file) and the process layouts."""
import yaml

from thermal_mgmt import paths
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.names import LAUNCHER_NODE, known_nodes


def default_graph_config():
    """config/graph.yaml: node sections (rates, watchdogs)."""
    return paths.config_dir() / 'graph.yaml'


def layouts_dir():
    """config/layouts: the shipped process layouts (`--processes NAME`)."""
    return paths.config_dir() / 'layouts'


def read_yaml(path, what, kind=dict):
    """A YAML file's content, checked to be a `kind` (one UserError line otherwise)."""
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise UserError(f'{path}: cannot read {what} ({exc.strerror})') from None
    except yaml.YAMLError:
        raise UserError(f'{path}: not valid YAML ({what})') from None
    if data is None:
        data = kind()
    if not isinstance(data, kind):
        raise UserError(f'{path}: {what} must be a {"mapping" if kind is dict else "list"}')
    return data


def check_graph_config(data, path):
    """Each section of a node params-file is `NODE: {ros__parameters: {...}}` (else one line)."""
    for node, section in data.items():
        extra = sorted(map(str, section)) if isinstance(section, dict) else []
        extra = [key for key in extra if key != 'ros__parameters']
        if extra:
            raise UserError(f'{path}: {node}: unexpected key "{extra[0]}" (a node\'s section '
                            f'holds only "ros__parameters:", the ROS 2 params-file format)')
        if not (isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict)):
            raise UserError(f'{path}: {node}: must hold "ros__parameters:", a mapping of the '
                            f'node\'s parameters (the ROS 2 params-file format)')
    return data


def nested(mapping, keys, default):
    """mapping[k1][k2]... or `default` where a level is missing or not a mapping."""
    for key in keys:
        if not isinstance(mapping, dict) or key not in mapping:
            return default
        mapping = mapping[key]
    return mapping


def read_layout(path, nodes):
    """(launcher's nodes, child groups) of a layout file for these nodes.

    The file is a YAML list of groups, each a list of node names (ROS 2 composition's
    containers); the group that names `graph_launcher` runs in the launcher's process. Names of
    nodes not in this run are skipped; unknown names, a node in two groups and a node of the run
    in none are errors.
    """
    data = read_yaml(path, 'process layout', kind=list)
    known = set(known_nodes())
    seen = {}
    for i, group in enumerate(data):
        if not (isinstance(group, list) and group and all(isinstance(n, str) for n in group)):
            raise UserError(f'{path}: group {i + 1} must be a non-empty list of node names '
                            f'(a layout is a YAML list of groups)')
        for name in group:
            if name not in known:
                raise UserError(f'{path}: unknown node "{name}" (nodes: '
                                f'{", ".join(known_nodes())})')
            if name in seen:
                raise UserError(f'{path}: node "{name}" is in two groups '
                                f'({seen[name] + 1} and {i + 1})')
            seen[name] = i
    by_name = {spec.name: spec for spec in nodes}
    missing = [name for name in by_name if name not in seen]
    if missing:
        raise UserError(f'{path}: node "{missing[0]}" of this run is in no group')
    home = [by_name[n] for n in data[seen[LAUNCHER_NODE]] if n in by_name] \
        if LAUNCHER_NODE in seen else []
    groups = [[by_name[n] for n in group if n in by_name] for group in data
              if LAUNCHER_NODE not in group]
    return home, [g for g in groups if g]
