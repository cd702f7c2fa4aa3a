"""The plan of a graph run, pure (no rclpy): nodes, parameters, process layout, checks.

    plan = GraphPlan(RunOptions(controller='pid', laps=1, lockstep=True))
    plan.nodes            # NodeSpec of every node, its topics and parameters
    plan.tree             # the params-file of the run (model `/**`, node sections, overrides)
    plan.groups           # the node processes: lists of NodeSpec
    plan.in_launcher      # the nodes that run in the launcher's own process (with its monitor)

Every check of the user's options runs when the plan is built (`RunOptions` in options.py, the
graph's files in files.py), so bad input ends as one UserError line (exit 2) before anything
starts: controller and candidate names, rate and lock-step, targets, laps, the
lap player's lookahead, the bag directory, the process layout (`--processes per-node | single |
FILE`), the switch schedule (`--switch TIME:STRATEGY`).
"""
import copy
from dataclasses import dataclass, field
from pathlib import Path

from thermal_mgmt import paths, realtime, topics
from thermal_mgmt.control import lockstep
from thermal_mgmt.control import strategies as cands
from thermal_mgmt.control.schedule import schedule_parameter
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph import ladder
from thermal_mgmt.graph.files import (
    check_graph_config,
    default_graph_config,
    layouts_dir,
    nested,
    read_layout,
    read_yaml,
)
from thermal_mgmt.graph.names import (
    FEEDFORWARD_NODE,
    RECORDER_NODE,
    STAMP_TOPICS,
)
from thermal_mgmt.graph.options import (
    check_external,
    default_bag_dir,
    external_node,
    parse_switches,
)
from thermal_mgmt.graph.split import GraphSplit
from thermal_mgmt.model import lap as lapmod
from thermal_mgmt.model import params as mparams
from thermal_mgmt.model.plant_kinds import LUMPED

# the named layouts; a FILE is a YAML list of groups of node names (config/layouts/*.yaml)
PER_NODE, SINGLE = 'per-node', 'single'
# the layout of a run without --processes: real time one process per node (a node that stalls
# delays only itself, a node that dies is replaced by the fallback); lock-step all in one
# process (no step crosses a process, no discovery at start-up: the shortest lap and the least
# CPU, docs/graph_layer.md)
REALTIME_LAYOUT, LOCKSTEP_LAYOUT = PER_NODE, SINGLE
@dataclass
class NodeSpec:
    """One node of the graph: name, `thermal_mgmt.nodes.<module>.<cls>`, parameters, topics.

    The module's own node (and console script) is named after the module; `name` may differ
    (`ff_pid_controller` is a `pid_controller`).
    """

    name: str
    module: str
    cls: str
    params: dict = field(default_factory=dict)
    pubs: tuple = ()
    subs: tuple = ()


def _set(tree, dotted, value):
    node = tree
    *parents, leaf = dotted.split('.')
    for p in parents:
        node = node.setdefault(p, {})
    node[leaf] = value


class GraphPlan:
    """The validated plan of a run: config, lap, nodes, params-file tree, layout, run info."""

    def __init__(self, opts):
        self.opts = opts
        if opts.controller not in cands.CANDIDATES:
            raise UserError(f'unknown controller "{opts.controller}" '
                            f'(allowed: {", ".join(cands.CONTROLLERS)})')
        if opts.lockstep and opts.rate not in (None, 1.0):
            raise UserError('--rate and --lockstep exclude each other')
        if not opts.lockstep and not (opts.rate and opts.rate > 0):
            raise UserError(f'--rate {opts.rate}: must be > 0')
        if opts.switches and not opts.lockstep:
            raise UserError('--switch needs --lockstep (a live run switches with '
                            '`thermal-mgmt switch`)')
        self.config_path = str(opts.config_path or paths.default_config_path())
        self.config = mparams.load_config(self.config_path)
        dt = self.config.control.period_s
        if opts.replay_bag:
            from thermal_mgmt import analysis
            self.lap, recorded = analysis.lap_from_bag(opts.replay_bag, dt)
            laps = opts.laps if opts.laps is not None else (recorded.get('laps')
                                                            or self.config.laps)
        else:
            self.lap = lapmod.load_lap(opts.lap_file or paths.default_lap_path())
            laps = opts.laps if opts.laps is not None else self.config.laps
        if laps < 1:
            raise UserError(f'--laps {laps}: at least 1')
        self.laps = int(laps)
        self.steps_per_lap = lapmod.steps_per_lap(self.lap, dt)
        self.steps = self.steps_per_lap * self.laps
        if opts.max_steps:
            self.steps = min(self.steps, int(opts.max_steps))
        c = self.config.control
        self.target_k = mparams.check_temperature_k(
            opts.target_k if opts.target_k is not None else c.target_k, '--target')
        self.target_coasting_k = mparams.check_temperature_k(
            opts.target_coasting_k if opts.target_coasting_k is not None else self.target_k,
            '--target-coasting')
        graph_path = opts.graph_config or default_graph_config()
        self.graph_cfg = check_graph_config(read_yaml(graph_path, 'graph config'), graph_path) \
            if Path(graph_path).exists() else {}
        self.sim_time = bool(opts.lockstep or (opts.rate or 1.0) > 1.0)
        # One home, as for `simulate`: --anti-windup, else the model config's (validated there)
        for node in self.graph_cfg:
            if nested(self._section(node), ('control', 'pid', 'anti_windup'), None) is not None:
                raise UserError(f'{graph_path}: {node} control.pid.anti_windup: set it in the '
                                f'model config (control.pid.anti_windup) or with --anti-windup, '
                                f'for simulate and run alike')
        self.anti_windup = opts.anti_windup or c.pid.anti_windup
        if self.anti_windup not in mparams.ANTI_WINDUP_MODES:
            raise UserError(f'--anti-windup {self.anti_windup}: '
                            f'allowed {", ".join(mparams.ANTI_WINDUP_MODES)}')
        if opts.lockstep:
            lockstep.check_lookahead(
                self._section(topics.LAP_PLAYER_NODE).get('lookahead_steps',
                                                       lockstep.LOOKAHEAD_STEPS),
                f'{graph_path}: lap_player')
        # Only the wall clock has deadlines. In the sim-time modes (lock-step, --rate R > 1)
        # the ring runs as fast as it can: at FIFO priority it would take both cores and starve
        # the recorder, which must lose nothing.
        if self.sim_time and opts.realtime == 'on':
            raise UserError('--realtime on: only at --rate 1 (wall clock); lock-step and '
                            '--rate R > 1 run on sim time without deadlines (use auto or off)')
        self.rt_policy, self.rt_warning = ladder.resolve(
            'off' if self.sim_time else opts.realtime, opts.rt_priority)
        realtime.parse_cpus(opts.cpu_affinity)
        # the candidate active at step 0 (a switch at TIME 0 replaces --controller) and after
        self.initial_active, self.schedule = parse_switches(opts.switches, opts.controller, dt,
                                                            self.steps)
        self.candidates = self._candidates()
        self.external = check_external(opts.external, opts.lockstep, opts.rate)
        if self.external:
            self.initial_active = self.external
        from thermal_mgmt.model.mechanical_ratio import calibrated_ratio
        # calibrated over the laps that run (a bench's --max-steps cut of a long run: a few)
        self.ratio = float(calibrated_ratio(
            self.config, self.lap, min(self.laps, -(-self.steps // self.steps_per_lap))))
        self.plant = self._plant_facts()
        self.bag_dir = str(opts.bag_dir or default_bag_dir()) if opts.record else None
        self.nodes = self._nodes()
        without = list(opts.without or ()) + (
            [external_node(self.external)] if self.external else [])
        self.split = GraphSplit([spec.name for spec in self.nodes], without, opts.only,
                                opts.lockstep, opts.rate)
        for spec in self.nodes:
            # hardware in a node's place is expected on the node's interface, not on the stamps
            # our own node writes for the timing metrics
            if spec.name in self.split.hardware:
                spec.pubs = tuple(t for t in spec.pubs if t not in STAMP_TOPICS)
        if self.records and Path(self.bag_dir).exists() and any(Path(self.bag_dir).iterdir()):
            raise UserError(f'--bag {self.bag_dir}: exists and is not empty; '
                            f'choose a new directory')
        self.layout, self.in_launcher, self.groups = self._layout()
        self._delivered = None
        self.tree = self._tree()
        self.info = dict(self._info(), parameters=self.tree)  # every node's parameters at start

    def _section(self, node):
        return self.graph_cfg.get(node, {}).get('ros__parameters', {})

    # -- what runs ----------------------------------------------------------------------------
    def _plant_facts(self):
        """Kind, positions and regions of the plant (built once here: bad input fails early)."""
        from thermal_mgmt.model.factory import make_plant
        plant = make_plant(self.config, self.opts.plant)
        resolved = plant.kind != LUMPED   # the node publishes positions and regions then
        return {'kind': self.opts.plant, 'command_position': plant.command_position,
                'positions': list(plant.position_names) if resolved else [],
                'regions': list(plant.region_names) if resolved else []}

    def _candidates(self):
        opts = self.opts
        if opts.candidates:
            names = list(dict.fromkeys(opts.candidates))
        elif opts.lockstep:
            names = [opts.controller]
        else:
            names = list(cands.CANDIDATES)
        for name in names:
            if name not in cands.CANDIDATES:
                raise UserError(f'unknown candidate "{name}" '
                                f'(allowed: {", ".join(cands.CANDIDATES)})')
        self.fallback = fallback = self._section(topics.MANAGER_NODE).get('fallback',
                                                                          cands.FALLBACK)
        if fallback not in cands.CANDIDATES:
            raise UserError(f'{self.opts.graph_config or default_graph_config()}: '
                            f'controller_manager fallback {fallback!r}: not a candidate '
                            f'(allowed: {", ".join(cands.CANDIDATES)})')
        # the scheduled candidates run from the start: each tracks the applied command until
        # its switch, as in a live swap
        for needed in [self.initial_active, fallback] + [name for _, name in self.schedule]:
            if needed not in names:
                names.append(needed)
        return names

    def _nodes(self):
        mode = {'lockstep': self.opts.lockstep}
        manager_cands = list(self.candidates) + ([self.external] if self.external else [])
        cand_topics = [topics.candidate_command_topic(c) for c in manager_cands]
        manager = dict(mode, candidates=manager_cands, active=self.initial_active,
                       fallback=self.fallback)
        # lock-step: every PID candidate knows who is active at each step (deterministic handover)
        schedule = {'active': self.initial_active,
                    'switch_schedule': schedule_parameter(self.schedule)} \
            if self.opts.lockstep else {}
        if self.schedule:
            manager['switch_schedule'] = schedule['switch_schedule']
        lap = ({'replay_bag': str(self.opts.replay_bag)} if self.opts.replay_bag
               else {'lap_file': str(self.lap.source)})
        nodes = [
            NodeSpec(topics.LAP_PLAYER_NODE, topics.LAP_PLAYER_NODE, 'LapPlayer',
                     dict(mode, steps=self.steps, wait_for_start=True, **lap),
                     pubs=(topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD),
                     subs=(topics.CLOCK if self.opts.lockstep else topics.HEAD_TEMPERATURE,)),
            NodeSpec(topics.ENGINE_PLANT_NODE, topics.ENGINE_PLANT_NODE, 'EnginePlant',
                     dict(mode, steps=self.steps, wait_for_start=True,
                          rate=float(self.opts.rate or 1.0), publish_clock=self.sim_time,
                          answer_timeout_s=0.1 if self.sim_time and not self.opts.lockstep
                          else 0.0,
                          clock_every_steps=(lockstep.CLOCK_EVERY_STEPS if self.opts.lockstep
                                             else 1),
                          plant=self.plant['kind'], **lap),
                     pubs=(topics.HEAD_TEMPERATURE, topics.WATER_TEMPERATURE, topics.HEAT_FLOW)
                     + ((topics.CLOCK,) if self.sim_time else ())
                     + tuple(map(topics.head_position_topic, self.plant['positions']))
                     + tuple(map(topics.region_heat_flow_topic, self.plant['regions'])),
                     subs=(topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD, topics.PUMP_FLOW)),
            NodeSpec(topics.MANAGER_NODE, topics.MANAGER_NODE, 'ControllerManager', manager,
                     pubs=(topics.PUMP_COMMAND,), subs=tuple(cand_topics)),
            NodeSpec(topics.PUMP_NODE, topics.PUMP_NODE, 'PumpActuator',
                     dict(mode, steps=self.steps, wait_for_start=True),
                     pubs=(topics.PUMP_FLOW,) + (() if self.opts.lockstep
                                                 else (topics.PUMP_FLOW_STAMP,)),
                     subs=(topics.PUMP_COMMAND,)),
        ]
        targets = {'control.target_k': self.target_k,
                   'control.target_coasting_k': self.target_coasting_k}
        if any(c in cands.USES_FEEDFORWARD for c in self.candidates):
            ff_candidate = 'feedforward' in self.candidates
            nodes.append(NodeSpec(FEEDFORWARD_NODE, FEEDFORWARD_NODE,
                                  'FeedforwardController',
                                  dict(mode, publish_candidate=ff_candidate, **targets),
                                  pubs=(topics.NOMINAL_FLOW,) + (
                                      (topics.candidate_command_topic('feedforward'),)
                                      if ff_candidate else ()),
                                  subs=(topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD)))
        for cand in self.candidates:
            if cand == 'feedforward':
                continue
            row = cands.BY_NAME[cand]
            p = dict(mode, **row.node_parameters)
            if cand == cands.MECHANICAL:
                p['ratio_kg_s_rpm'] = self.ratio
                pubs, subs = (topics.candidate_command_topic(cand),), (topics.ENGINE_SPEED,)
            else:
                p['control.pid.anti_windup'] = self.anti_windup
                p.update(schedule)
                if cand in cands.PID_STRATEGIES:
                    p.update(targets)
                elif self.opts.target_k is not None:
                    p['control.target_k'] = self.target_k
                    if self.opts.target_coasting_k is not None:
                        p['control.target_coasting_k'] = self.target_coasting_k
                pubs = (topics.candidate_command_topic(cand),)
                subs = (topics.HEAD_TEMPERATURE, topics.ENGINE_FULL_LOAD) + (
                    (topics.NOMINAL_FLOW,) if row.uses_feedforward else ())
            nodes.append(NodeSpec(row.node, row.module, row.node_class, p, pubs=pubs, subs=subs))
        if self.external:
            # not ours (no module): as hardware in a node's place, the start waits for its
            # publisher, the recorder's match of it included
            nodes.append(NodeSpec(external_node(self.external), '', '',
                                  pubs=(topics.candidate_command_topic(self.external),)))
        if self.bag_dir:
            nodes.append(NodeSpec(RECORDER_NODE, RECORDER_NODE, 'RecorderNode',
                                  {'bag_dir': self.bag_dir, 'compression': self.opts.compression,
                                   'max_bag_size': int(self.opts.max_bag_size),
                                   'max_bag_duration_s': float(self.opts.max_bag_duration_s)}))
        return nodes

    @property
    def records(self):
        """True if this launcher runs the recorder (a bag is written here)."""
        return bool(self.bag_dir) and RECORDER_NODE in self.split.local

    @property
    def local_nodes(self):
        """The planned nodes this launcher starts (all, unless --without / --only)."""
        return [spec for spec in self.nodes if spec.name in self.split.local]

    def _layout(self):
        """(label, nodes in the launcher's process, child process groups)."""
        opts = self.opts
        choice = opts.processes
        if opts.single_process:
            if choice not in (None, SINGLE):
                raise UserError(f'--single-process and --processes {choice} exclude each other')
            choice = SINGLE
        if choice is None:
            choice = LOCKSTEP_LAYOUT if opts.lockstep else REALTIME_LAYOUT
        local = self.local_nodes
        if choice == PER_NODE:
            return PER_NODE, [], [[spec] for spec in local]
        if choice == SINGLE:
            return SINGLE, list(local), []
        path = Path(choice)
        shipped = layouts_dir() / f'{choice}.yaml'
        if not path.exists() and '/' not in choice and shipped.exists():
            path = shipped
        if not path.exists():
            names = sorted(p.stem for p in layouts_dir().glob('*.yaml'))
            raise UserError(f'--processes {choice}: no such layout file (allowed: {PER_NODE}, '
                            f'{SINGLE}, a YAML file or a shipped layout: {", ".join(names)})')
        return (str(choice),) + read_layout(path, local)

    @property
    def single_process(self):
        """Every node in the launcher's process."""
        return not self.groups

    # -- the params-file and the run info ---------------------------------------------------
    def _info(self):
        o = self.opts
        hyd = self.config.hydraulics
        return {'controller': self.external or o.controller, 'target_k': self.target_k,
                'external_controller': self.external,
                'anti_windup': self.anti_windup,
                'target_coasting_k': self.target_coasting_k, 'laps': self.laps,
                'steps_per_lap': self.steps_per_lap, 'steps': self.steps,
                'lap_duration_s': self.lap.duration_s, 'dt_s': self.config.control.period_s,
                'simulated_s': self.steps * self.config.control.period_s,
                'lockstep': bool(o.lockstep), 'rate': None if o.lockstep else float(o.rate or 1.0),
                'single_process': self.single_process, 'processes': self.layout,
                'process_groups': [[s.name for s in g] for g in self.groups],
                'in_launcher': [s.name for s in self.in_launcher],
                'switch_schedule': [{'step': k, 'time_s': k * self.config.control.period_s,
                                     'to': name} for k, name in self.schedule],
                'ratio_kg_s_rpm': self.ratio,
                'lap': str(self.lap.source), 'config': self.config_path,
                'candidates': list(self.candidates), 'bag': self.bag_dir,
                'nodes': [spec.name for spec in self.nodes], 'plant': self.plant,
                'realtime': {'policy': self.rt_policy, 'requested': o.realtime,
                             'rt_priority': o.rt_priority, 'cpu_affinity': o.cpu_affinity},
                'hydraulics': {'reference_pressure_drop_pa': hyd.reference_pressure_drop_pa,
                               'reference_flow_kg_s': hyd.reference_flow_kg_s,
                               'water_density_kg_m3': hyd.water_density_kg_m3}}

    def _tree(self):
        model = read_yaml(self.config_path, 'config')[mparams.WILDCARD]['ros__parameters']
        everyone = copy.deepcopy(model)
        # Lock-step nodes need no ROS time (stamps come from the plant, watchdogs use wall
        # time), so only the recorder follows /clock: 1 instead of N clock callbacks per step.
        everyone['use_sim_time'] = self.sim_time and not self.opts.lockstep
        tree = {mparams.WILDCARD: {'ros__parameters': everyone}}
        for spec in self.nodes:
            if not spec.module:     # an external controller: its parameters are its own
                continue
            section = copy.deepcopy(self._section(spec.name))
            for key, value in spec.params.items():
                _set(section, key, value)
            section.update(ladder.node_parameters(spec.name, self.rt_policy,
                                                  self.opts.rt_priority, self.opts.cpu_affinity))
            if spec.name == RECORDER_NODE:
                # Log times on the graph's clock: /clock in the sim-time modes (in lock-step
                # the plant sends it every `clock_every_steps`, so log times are that coarse;
                # analysis aligns samples by step, not by log time).
                section['use_sim_time'] = self.sim_time
            tree[spec.name] = {'ros__parameters': section}
        return tree

    def expected_endpoints(self, tapped=None):
        """{topic: (publishers, subscribers)} the launcher waits for (recorder included).

        `tapped`: the topics the recorder reports it takes without a subscription; before its
        report, those this launcher would hand over (none when the recorder runs elsewhere).
        """
        out = {}
        if self.bag_dir:
            handed_over = self.handed_to_recorder() if tapped is None else set(tapped)
            for t in self.recorded_topics():
                out[t] = (0, 0 if t in handed_over else 1)
        for spec in self.nodes:
            for t in spec.pubs:
                p, s = out.get(t, (0, 0))
                out[t] = (p + 1, s)
            for t in spec.subs:
                p, s = out.get(t, (0, 0))
                out[t] = (p, s + (not self.bus_subscribes(spec, t)))
        return out

    def delivered_in_launcher(self):
        """Lock-step topics the launcher's process delivers itself (`nodes.bus`).

        Those whose every publisher runs there (not the recorder's, which are not tapped):
        its subscriptions of them need no middleware and no discovery.
        """
        if self._delivered is None:
            here = {spec.name for spec in self.in_launcher if spec.name != RECORDER_NODE}
            topics_here, elsewhere = set(), set()
            for spec in self.nodes:
                (topics_here if spec.name in here else elsewhere).update(spec.pubs)
            self._delivered = frozenset(topics_here - elsewhere) if self.opts.lockstep \
                else frozenset()
        return self._delivered

    def bus_subscribes(self, spec, topic):
        """Whether `spec`'s subscription of `topic` is the launcher process's bus."""
        return topic in self.delivered_in_launcher() and spec in self.in_launcher

    def handed_to_recorder(self):
        """Recorded topics published only in the recorder's own process.

        The recorder takes them from their publishers there (`nodes.tap`), without a
        subscription of its own, so the start waits for no recorder subscription on them.
        """
        groups = [self.in_launcher] + self.groups
        home = next((g for g in groups if any(s.name == RECORDER_NODE for s in g)), [])
        local = {t for spec in home for t in spec.pubs}
        elsewhere = {t for spec in self.nodes if spec not in home for t in spec.pubs}
        return local - elsewhere

    def recorded_topics(self):
        """Topics the recorder must have subscribed before the start."""
        names = set()
        for spec in self.nodes:
            names.update(spec.pubs)
        return sorted(names)
