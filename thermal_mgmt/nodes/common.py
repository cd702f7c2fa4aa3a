"""The nodes' shared toolkit in one import (`from thermal_mgmt.nodes import common`).

Nothing is defined here; each name lives in its own module:
- qos: DATA_QOS, LOCKSTEP_DATA_QOS, LATCHED_QOS, DIAG_QOS;
- parameters: the parameter bridge (ModelParameters, model_config_path, INT64_MAX);
- step_inputs: StepInputs (lock-step queues or latest values);
- graph_node: GraphNode, TargetPublisher, wall_clock, key_values, OK/WARN/ERROR/STALE;
- runtime: run_node (the process life cycle: signals, real-time setup, main loop, hang guard),
  spin, HANG_EXIT_S.
"""
# ruff: noqa: F401
from thermal_mgmt.nodes.graph_node import (
    ERROR,
    OK,
    READY_TOPIC,
    STALE,
    START_TOPIC,
    WARN,
    GraphNode,
    TargetPublisher,
    key_values,
    wall_clock,
)
from thermal_mgmt.nodes.parameters import CONFIG_ENV, INT64_MAX, model_config_path
from thermal_mgmt.nodes.qos import DATA_QOS, DIAG_QOS, LATCHED_QOS, LOCKSTEP_DATA_QOS
from thermal_mgmt.nodes.runtime import HANG_EXIT_S, run_node, spin
from thermal_mgmt.nodes.step_inputs import StepInputs
