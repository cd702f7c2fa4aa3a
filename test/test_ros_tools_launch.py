"""launch/hil.launch.py and its graph against the plan of `run`: generated from it, equal to it.

The `launch` package has no PyPI wheel, so the launch file is not run here: the graph it reads
(launch/hil_graph.yaml) must be what the plan renders (thermal_mgmt.graph.launch_file), every
node and parameter is checked against the plan's params-file, the launch file is parsed with
`ast` (no import of launch), and the start gate it runs is a valid split plan.
"""
import ast

import yaml

from conftest import REPO
from thermal_mgmt import paths
from thermal_mgmt.graph import launch_file
from thermal_mgmt.graph.names import RECORDER_NODE
from thermal_mgmt.graph.options import RunOptions
from thermal_mgmt.graph.plan import GraphPlan

LAUNCH = REPO / launch_file.LAUNCH_FILE
GRAPH = REPO / launch_file.GRAPH_FILE


def _graph():
    return yaml.safe_load(GRAPH.read_text())


def test_shipped_graph_is_the_plans():
    assert GRAPH.read_text() == launch_file.render(), (
        'launch/hil_graph.yaml differs from the plan: python -m thermal_mgmt.graph.launch_file '
        '> launch/hil_graph.yaml')


def test_launch_file_reads_the_graph_beside_it():
    tree = ast.parse(LAUNCH.read_text())
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert GRAPH.name in strings and 'thermal_mgmt.yaml' in strings


def test_launch_nodes_and_parameters_are_runs():
    plan = GraphPlan(RunOptions())
    nodes = _graph()['nodes']
    specs = [s for s in plan.nodes if s.name != RECORDER_NODE]
    assert [n['name'] for n in nodes] == [s.name for s in specs]
    for node, spec in zip(nodes, specs):
        assert node['executable'] == spec.module     # the console script `ros2 run` starts
        section = launch_file._flat(plan.tree[spec.name]['ros__parameters'])
        assert set(node['parameters']) == set(section)
        for key, value in node['parameters'].items():
            if key == 'realtime':
                assert value == 'auto'
            elif key == 'lap_file':
                installed = paths.config_dir() / value['config']
                assert installed.resolve() == type(installed)(section[key]).resolve()
            else:
                assert value == section[key], (spec.name, key)


def test_the_gate_is_a_split_run_that_gives_the_start():
    gate = _graph()['gate']
    assert gate[:1] == ['run']
    args = dict(zip(gate[1::2], gate[2::2]))
    plan = GraphPlan(RunOptions(controller=args['--controller'], only=[args['--only']],
                                without=args['--without'].split(',')))
    assert plan.split.local == [RECORDER_NODE]
    assert plan.split.gives_start and plan.records
    assert sorted(plan.split.hardware) == sorted(n['name'] for n in _graph()['nodes'])


def test_setup_installs_the_launch_files():
    assert "('share/' + PACKAGE + '/launch', glob('launch/*'))" in \
        (REPO / 'setup.py').read_text()
