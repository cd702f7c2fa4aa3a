"""A process that runs several nodes of the graph on one executor (a composition container).

    python -m thermal_mgmt.graph.container MODULE:CLASS:NAME ... --ros-args --params-file FILE

`run --processes FILE` starts one per group of the layout with more than one node; the launcher
itself hosts every node this way with `--processes single`. Nodes are created by name (no
`__node` remap, which would rename every node of the process). The process's life cycle is
`runtime.run`'s: SIGINT/SIGTERM stop the loop, then the nodes close (the recorder last, so its
bag is complete) while the context is valid.
"""
import importlib
import sys

from thermal_mgmt.nodes import runtime


def node_argument(spec):
    """The command-line form of a NodeSpec: MODULE:CLASS:NAME."""
    return f'{spec.module}:{spec.cls}:{spec.name}'


def create_nodes(entries):
    """Nodes from (module, class, name) entries, in order."""
    nodes = []
    for module, cls, name in entries:
        mod = importlib.import_module(f'thermal_mgmt.nodes.{module}')
        nodes.append(getattr(mod, cls)(node_name=name))
    return nodes


def main(argv=None):
    """Run the named nodes until SIGINT/SIGTERM (exit 2 with one line on bad parameters)."""
    argv = list(sys.argv if argv is None else argv)
    ros_at = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    entries = [tuple(a.split(':', 2)) for a in argv[1:ros_at]]
    if not entries or any(len(e) != 3 for e in entries):
        print(f'{argv[0]}: error: give MODULE:CLASS:NAME for each node', file=sys.stderr)
        return 2
    return runtime.run(lambda: create_nodes(entries), argv)


if __name__ == '__main__':
    sys.exit(main())
