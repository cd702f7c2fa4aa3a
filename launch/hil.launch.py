"""The default real-time graph of `thermal-mgmt run` on a full ROS 2 Jazzy install.

    ros2 launch thermal_mgmt hil.launch.py

The nodes, their parameters and the start gate come from hil_graph.yaml beside this file,
generated from the plan of `run` (thermal_mgmt.graph.launch_file). Each node gets the model's
params-file (config/thermal_mgmt.yaml) and its section of the run's params-file;
`thermal-mgmt run --only recorder --without <these nodes>` then records, gives the start once
every node's topics are up, stops after the last step, and the launch ends with it.
"""
import os

import yaml
from launch.actions import ExecuteProcess, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.launch_description import LaunchDescription
from launch.substitutions import PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackagePrefix, FindPackageShare

PACKAGE = 'thermal_mgmt'
GRAPH = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'hil_graph.yaml')


def _value(share, value):
    """A parameter value; {config: FILE} is the installed config/FILE."""
    if isinstance(value, dict) and set(value) == {'config'}:
        return PathJoinSubstitution([share, 'config', value['config']])
    return value


def generate_launch_description():
    """Every node of the graph, then the run that records it and gives the start."""
    with open(GRAPH, encoding='utf-8') as f:
        graph = yaml.safe_load(f)
    share = FindPackageShare(PACKAGE)
    model = PathJoinSubstitution([share, 'config', 'thermal_mgmt.yaml'])
    actions = [Node(package=PACKAGE, executable=node['executable'], name=node['name'],
                    output='screen', parameters=[model, {
                        k: _value(share, v) for k, v in node['parameters'].items()}])
               for node in graph['nodes']]
    gate = ExecuteProcess(cmd=[PathJoinSubstitution([FindPackagePrefix(PACKAGE), 'lib',
                                                     PACKAGE, 'thermal-mgmt']), *graph['gate']],
                          output='screen')
    ended = RegisterEventHandler(OnProcessExit(target_action=gate, on_exit=[
        Shutdown(reason='the run is over')]))
    return LaunchDescription(actions + [gate, ended])
