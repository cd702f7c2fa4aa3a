"""The options of a graph run (`RunOptions`) and the checks that need no plan.

The switch schedule, an external controller's name, the bag directory's default, `--discovery`.
"""
import time
from dataclasses import dataclass
from pathlib import Path

from thermal_mgmt.control import strategies as cands
from thermal_mgmt.control.schedule import SwitchSchedule, parse_switch
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.plant_kinds import LUMPED

# `--discovery` -> ROS_AUTOMATIC_DISCOVERY_RANGE
DISCOVERY_RANGES = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET', 'system': 'SYSTEM_DEFAULT',
                    'off': 'OFF'}


@dataclass
class RunOptions:
    """What `thermal-mgmt run` / `replay` asks for."""

    controller: str = cands.FALLBACK
    target_k: float = None
    target_coasting_k: float = None
    lap_file: str = None
    replay_bag: str = None
    laps: int = None
    rate: float = 1.0
    lockstep: bool = False
    single_process: bool = False  # the short form of processes='single'
    processes: str = None        # 'per-node', 'single', a layout name or FILE (default: by mode)
    switches: list = None        # lock-step switch schedule: ['TIME:STRATEGY', ...] (s, name)
    bag_dir: str = None
    record: bool = True
    config_path: str = None
    graph_config: str = None
    domain_id: int = None
    discovery: str = 'localhost'
    candidates: list = None
    discovery_timeout_s: float = 40.0
    stall_timeout_s: float = 15.0
    keep_logs: bool = False
    progress: object = None      # callable(str) for status lines, or None
    on_started: object = None    # callable(GraphRun) once the graph runs (tests, bench)
    on_finished: object = None   # callable(GraphRun) after the last step, before the stop
    max_steps: int = None        # stop after this many steps (bench; metrics need a full lap)
    nice: int = -5               # priority of the node processes (recorder: 0 in real time);
    #                              ignored if not permitted
    compression: str = 'none'    # MCAP chunk compression of the bag
    anti_windup: str = None      # PID anti-windup of the nodes (default: the model config's)
    realtime: str = 'auto'       # SCHED_FIFO of the ring's processes: auto|on|off
    rt_priority: int = 50        # base of the priority ladder (thermal_mgmt.realtime)
    cpu_affinity: str = ''       # CPU list of the node processes ('' = unchanged)
    quiet: bool = False          # no progress line (shown for runs that are not real time)
    max_bag_size: int = 0        # split the bag into files of at most this many bytes (0: no)
    max_bag_duration_s: float = 0.0  # ... of at most this much log time (0: no)
    foxglove_port: int = None    # serve the graph live to Foxglove on this port (None: no)
    foxglove_host: str = '127.0.0.1'
    foxglove_read_only: bool = False   # the live view looks, does not act
    without: list = None         # nodes that hardware replaces (graph/split.py)
    only: list = None            # start only these; another launcher starts the rest
    plant: str = LUMPED          # engine_plant's plant: lumped, detailed, package.module:factory
    external: str = None         # an external controller active from the start (real time):
    #                              the name it publishes under, /controller/<name>/flow_command


def default_bag_dir():
    """bags/run_<local date and time>: where a run records without --bag."""
    return str(Path('bags') / time.strftime('run_%Y-%m-%d_%H-%M-%S'))


def parse_switches(items, initial, dt_s, steps):
    """`TIME:STRATEGY` strings -> (active at step 0, [(step, name), ...] after it), validated.

    The step of a switch is the control layer's (`control.schedule.switch_step`, as
    `simulate --switch`): the first step k with k dt >= TIME; a switch at step 0 replaces
    `initial`.
    """
    schedule = SwitchSchedule(initial, [parse_switch(t, cands.CANDIDATES) for t in items or ()],
                              dt_s, steps=steps)
    return schedule.active(0), [(k, name) for k, name in schedule.changes if k > 0]


def external_node(name):
    """The plan's name for the external controller `name` (a node the launcher does not start)."""
    return f'external:{name}'


def check_external(name, lockstep, rate=1.0):
    """An external controller's name, validated (None for none)."""
    if not name:
        return None
    if lockstep or rate not in (None, 1.0):
        raise UserError(f'external controller {name}: runs in real time only (--rate 1): '
                        'lock-step cannot drive a node outside the launcher step by step, and '
                        'sim time runs faster than a foreign node answers')
    if name in cands.CANDIDATES or '/' in name or not name.replace('_', '').isalnum():
        raise UserError(f'external controller "{name}": must be a name of letters, digits and _ '
                        f'(its topic /controller/<name>/flow_command), not a built-in '
                        f'({", ".join(cands.CANDIDATES)})')
    return name
