"""The strategy registry: every built-in controller, its properties and its candidate node.

    from thermal_mgmt.control import strategies
    strategies.get('ff_pid').uses_pid        # True
    strategies.CONTROLLERS                   # run --controller / simulate --strategy
    strategies.PID_STRATEGIES                # ('pid', 'ff_pid')

`CONTROLLERS` are the laws the offline model computes (each has a compiled kernel id) and
`run --controller` accepts; `CANDIDATES` adds the graph's own `anticyclical` PID (a PID
candidate with its own coasting target, no kernel of its own). The offline model, the graph's
plan, the nodes and the command line read names and properties from here only.
"""
from dataclasses import dataclass, field

from thermal_mgmt import topics
from thermal_mgmt.errors import UserError


@dataclass(frozen=True)
class Strategy:
    """One built-in controller."""

    name: str
    uses_pid: bool
    uses_feedforward: bool
    kernel_id: int | None     # the compiled kernel's strategy code; None: graph-only candidate
    node: str                 # the candidate's node name
    module: str               # its module under thermal_mgmt.nodes
    node_class: str
    node_parameters: dict = field(default_factory=dict)   # the candidate's own node parameters


MECHANICAL = 'mechanical'
# the reference law: the manager's fallback and the calibration of every comparison
FALLBACK = MECHANICAL

REGISTRY = (
    Strategy(MECHANICAL, False, False, 0, topics.MECHANICAL_NODE, topics.MECHANICAL_NODE,
             'MechanicalPump'),
    Strategy('feedforward', False, True, 1, topics.FEEDFORWARD_NODE, topics.FEEDFORWARD_NODE,
             'FeedforwardController'),
    Strategy('pid', True, False, 2, topics.PID_NODE, topics.PID_NODE, 'PidController',
             {'candidate': 'pid'}),
    Strategy('ff_pid', True, True, 3, topics.FF_PID_NODE, topics.PID_NODE, 'PidController',
             {'candidate': 'ff_pid', 'use_feedforward': True}),
    Strategy('anticyclical', True, False, None, topics.ANTICYCLICAL_NODE, topics.PID_NODE,
             'PidController', {'candidate': 'anticyclical'}),
)
BY_NAME = {s.name: s for s in REGISTRY}

# every built-in candidate the graph can start
CANDIDATES = tuple(s.name for s in REGISTRY)
# what `run --controller` accepts and `simulate --strategy` computes offline
CONTROLLERS = tuple(s.name for s in REGISTRY if s.kernel_id is not None)
# the offline strategies with a PID (gains, Monte Carlo, anti-windup)
PID_STRATEGIES = tuple(s for s in CONTROLLERS if BY_NAME[s].uses_pid)
# the offline strategies that add the feed-forward law
FEEDFORWARD_STRATEGIES = tuple(s for s in CONTROLLERS if BY_NAME[s].uses_feedforward)
# candidates that need the feed-forward node's nominal flow or candidate command
USES_FEEDFORWARD = tuple(s.name for s in REGISTRY if s.uses_feedforward)
# strategy -> the compiled kernel's code
KERNEL_IDS = {s.name: s.kernel_id for s in REGISTRY if s.kernel_id is not None}
# the node name of every candidate
CANDIDATE_NODE_NAMES = tuple(s.node for s in REGISTRY)


def get(name, allowed=CANDIDATES, what='strategy'):
    """The registry row of `name`; one UserError line naming the allowed ones otherwise."""
    if name not in allowed:
        raise UserError(f'unknown {what} "{name}" (allowed: {", ".join(allowed)})')
    return BY_NAME[name]
