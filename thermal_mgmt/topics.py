"""Topic and node names of the node graph: one place, used by nodes, recorder, analyze and tests.

Units are fixed by the topic (std_msgs/Float64 carries no unit) or by the message definition
(sensor_msgs/Temperature is degrees Celsius: convert with kelvin_to_celsius / celsius_to_kelvin).
"""
import re

ENGINE_SPEED = '/engine/speed'                # std_msgs/Float64, rpm
ENGINE_FULL_LOAD = '/engine/full_load'        # std_msgs/Bool, True = full load, False = coasting
HEAD_TEMPERATURE = '/engine/cylinder_head_temperature'  # sensor_msgs/Temperature, degC
WATER_TEMPERATURE = '/engine/water_temperature'         # sensor_msgs/Temperature, degC
HEAT_FLOW = '/engine/heat_flow'               # std_msgs/Float64, W (solid to water)
PUMP_FLOW = '/pump/flow'                      # std_msgs/Float64, kg/s (actual, after lag)
PUMP_COMMAND = '/pump/flow_command'           # std_msgs/Float64, kg/s (what the pump obeys)
PUMP_FLOW_STAMP = '/pump/flow_stamp'          # std_msgs/Header, when each /pump/flow went out
TARGET_TEMPERATURE = '/controller/target_temperature'  # sensor_msgs/Temperature, degC
NOMINAL_FLOW = '/controller/nominal_flow'     # std_msgs/Float64, kg/s (feed-forward output)
CLOCK = '/clock'                              # rosgraph_msgs/Clock
DIAGNOSTICS = '/diagnostics'                  # diagnostic_msgs/DiagnosticArray
ACTIVE_CONTROLLER = '/controller_manager/active_controller'  # std_msgs/String, latched
SWITCH_EVENTS = '/controller_manager/switch_events'  # std_msgs/String JSON: requests, switches
# The controller manager's services, under its node (/controller_manager/NAME). Not
# ros2_control's names (switch_controller, list_controllers): those have controller_manager_msgs
# types, and `ros2 control` would fail on ours with a type error (docs/ros_tools.md).
SWITCH_SERVICE = 'switch_candidate'           # rcl_interfaces/srv/SetParameters
LIST_SERVICE = 'list_candidates'              # std_srvs/srv/Trigger, JSON in message
GRAPH_START = '/graph/start'                  # std_msgs/String JSON run info, latched (launcher)
GRAPH_READY = '/graph/ready'                  # std_msgs/String JSON matched endpoints, per node
# where the sensor is not ideal the head temperature is its reading, and beside it:
HEAD_TEMPERATURE_TRUE = '/engine/true/cylinder_head_temperature'  # sensor_msgs/Temperature, solid
HIL_FAULT_EVENTS = '/hil/fault_events'        # std_msgs/String JSON: fault windows' start/end
HEAD_POSITIONS = '/engine/head'               # namespace of head_position_topic(position)
# Node names (`thermal-mgmt status`, layouts, params-file sections, `--without/--only`). Each
# node's module under thermal_mgmt.nodes has its node's name, except the PID candidates, which
# share `pid_controller` (control/strategies.py maps the candidates to their nodes).
LAP_PLAYER_NODE = 'lap_player'
ENGINE_PLANT_NODE = 'engine_plant'
MANAGER_NODE = 'controller_manager'
PUMP_NODE = 'pump_actuator'
RECORDER_NODE = 'recorder'
LAUNCHER_NODE = 'graph_launcher'            # the launcher's own node (graph/monitor.py)
FOXGLOVE_NODE = 'foxglove_server'
BAG_PLAYER_NODE = 'bag_player'              # `thermal-mgmt play`'s node
MECHANICAL_NODE = 'mechanical_pump'
FEEDFORWARD_NODE = 'feedforward_controller'
PID_NODE = 'pid_controller'
FF_PID_NODE = 'ff_pid_controller'
ANTICYCLICAL_NODE = 'anticyclical_controller'
NODE_NAMES = (LAP_PLAYER_NODE, ENGINE_PLANT_NODE, MANAGER_NODE, PUMP_NODE, RECORDER_NODE,
              LAUNCHER_NODE, FOXGLOVE_NODE, BAG_PLAYER_NODE, MECHANICAL_NODE, FEEDFORWARD_NODE,
              PID_NODE, FF_PID_NODE, ANTICYCLICAL_NODE)
# The live view's WebSocket port (foxglove_server's `port` default), here so that the CLI's
# parser does not import the server node (rclpy, foxglove).
FOXGLOVE_PORT = 8765
_NAME_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def head_position_topic(position):
    """Temperature of one position of a resolved plant (sensor_msgs/Temperature, degC).

    header.frame_id = the position; the command position is also on HEAD_TEMPERATURE.
    """
    return f'{HEAD_POSITIONS}/{_token(position, "position")}'


def region_heat_flow_topic(region):
    """Gas-side heat flow into one region of a resolved plant (std_msgs/Float64, W)."""
    return f'{HEAT_FLOW}/{_token(region, "region")}'


def _token(name, what):
    if not _NAME_TOKEN.fullmatch(str(name)):
        raise ValueError(f'{what} name {name!r} cannot be part of a topic name (allowed: letters, '
                         'digits and _, not starting with a digit)')
    return name


def candidate_command_topic(controller_name):
    """The flow-command topic (std_msgs/Float64, kg/s) of one candidate controller."""
    return f'/controller/{controller_name}/flow_command'


_ZERO_CELSIUS_K = 273.15


def kelvin_to_celsius(temperature_k):
    """Kelvin (model, config, reports) to degrees Celsius (sensor_msgs/Temperature)."""
    return temperature_k - _ZERO_CELSIUS_K


def celsius_to_kelvin(temperature_c):
    """Degrees Celsius (sensor_msgs/Temperature) to Kelvin."""
    return temperature_c + _ZERO_CELSIUS_K
