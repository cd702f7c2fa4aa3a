"""The graph of launch/hil.launch.py, generated from the plan of `run` so the two cannot drift.

    python -m thermal_mgmt.graph.launch_file > launch/hil_graph.yaml

The launch file is for a full ROS 2 Jazzy install (`ros2 launch thermal_mgmt hil.launch.py`);
it reads launch/hil_graph.yaml, which this module writes from GraphPlan. It starts every node
of the default real-time graph of `thermal-mgmt run` as `ros2 run` would, each with the model's
params-file (config/thermal_mgmt.yaml, the `/**` section `run` uses) and the node's section of
the run's params-file; then `thermal-mgmt run` itself, with `--only recorder --without <those
nodes>`: it records, waits for every node's topics, gives the start on /graph/start, and stops
after the last step, and the launch ends with it. The launch file's nodes are to that run what
a rig's hardware is (docs/live.md).

Two things differ from the plan by design: the lap file is the installed package's (not this
checkout's path), and `realtime` is `auto` (each node takes SCHED_FIFO where permitted on the
machine it runs on, as `run --realtime auto`). test/test_ros_tools_launch.py renders the file
again and compares it with the shipped one.
"""
import sys

import yaml

from thermal_mgmt import paths
from thermal_mgmt.graph.names import RECORDER_NODE
from thermal_mgmt.graph.options import RunOptions
from thermal_mgmt.graph.plan import GraphPlan

LAUNCH_FILE = 'launch/hil.launch.py'
GRAPH_FILE = 'launch/hil_graph.yaml'


def _flat(tree, prefix=''):
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(_flat(value, f'{name}.'))
        else:
            out[name] = value
    return out


def _portable(name, params):
    """The node's parameters with the machine-specific ones made portable (see the module)."""
    out = dict(params)
    if 'realtime' in out:
        out['realtime'] = 'auto'
    lap = out.get('lap_file')
    if lap is not None:
        config = paths.config_dir().resolve()
        try:
            out['lap_file'] = {'config': str(type(config)(lap).resolve().relative_to(config))}
        except ValueError:
            raise ValueError(f'{name}: lap file {lap} is not in the shipped config') from None
    return out


def launch_nodes(plan):
    """[(name, executable, {parameter: value})] of the launch file's nodes.

    The plan's nodes but the recorder (`thermal-mgmt run` keeps that one), their parameters
    flat as ROS names them.
    """
    return [(spec.name, spec.module, _portable(spec.name, _flat(
        plan.tree[spec.name]['ros__parameters']))) for spec in plan.nodes
        if spec.name != RECORDER_NODE]


def render(opts=None):
    """The text of launch/hil_graph.yaml for the run options `opts` (default: `run`'s)."""
    plan = GraphPlan(opts or RunOptions())
    nodes = launch_nodes(plan)
    gate = ['run', '--controller', plan.opts.controller, '--only', RECORDER_NODE,
            '--without', ','.join(name for name, _, _ in nodes)]
    data = {'nodes': [{'name': name, 'executable': executable, 'parameters': params}
                      for name, executable, params in nodes],
            'gate': gate}
    return _HEADER + yaml.safe_dump(data, sort_keys=False, width=96)


_HEADER = """\
# The nodes of launch/hil.launch.py and the start gate it runs, generated from the plan of
# `thermal-mgmt run` by `python -m thermal_mgmt.graph.launch_file > launch/hil_graph.yaml`
# (do not edit: test/test_ros_tools_launch.py fails when this file and the plan differ).
# A parameter value {config: FILE} is the installed package's config/FILE.
"""


if __name__ == '__main__':
    sys.stdout.write(render())
