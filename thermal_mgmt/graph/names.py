"""The graph's node names: the core ring, the recorder, the launcher's own node."""
from thermal_mgmt import topics
from thermal_mgmt.control import strategies as cands

# topics our nodes publish only for the timing metrics (`analysis.timing_metrics`)
STAMP_TOPICS = (topics.PUMP_FLOW_STAMP,)
# the nodes that are not candidates, in ring order (lap player first, recorder last)
CORE_NODES = (topics.LAP_PLAYER_NODE, topics.ENGINE_PLANT_NODE, topics.MANAGER_NODE,
              topics.PUMP_NODE)
FEEDFORWARD_NODE = cands.BY_NAME['feedforward'].node
RECORDER_NODE = topics.RECORDER_NODE
# the launcher's own node: a layout group that names it runs in the launcher's process
LAUNCHER_NODE = topics.LAUNCHER_NODE
# without these the run cannot go on (a candidate that dies is the manager's watchdog's case)
ESSENTIAL_NODES = CORE_NODES + (RECORDER_NODE,)


def known_nodes():
    """Every node name a graph run can have."""
    return CORE_NODES + (FEEDFORWARD_NODE,) + tuple(
        n for n in cands.CANDIDATE_NODE_NAMES if n != FEEDFORWARD_NODE) + (
        RECORDER_NODE, LAUNCHER_NODE)
