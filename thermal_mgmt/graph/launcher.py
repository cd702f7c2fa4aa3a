"""Start, supervise and stop the node graph: one OS process per node, or all in one process.

    result = run_graph(RunOptions(controller='pid', laps=1, lockstep=True))

The launcher (no `ros2 launch` here) writes one params-file for the run (the model's `/**`
section of the config, the node sections of config/graph.yaml, the run's overrides), starts the
nodes (children in their own process group, each with PR_SET_PDEATHSIG = SIGTERM so none
survives the launcher, even a SIGKILLed one), waits until every node and endpoint is discovered
and the recorder subscribes every topic, says go on `/graph/start` (std_msgs/String JSON run
info, transient local, recorded with the run), waits until the plant reports the last step,
stops the nodes (the recorder last, so the bag is complete) and computes the metrics from the
bag. A node that exits early is reported; the run goes on if it can and the result is not ok.
"""
import copy
import gc
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from thermal_mgmt import paths, topics
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import lap as lapmod
from thermal_mgmt.model import params as mparams
from thermal_mgmt.graph import supervisor

CONTROLLERS = ('mechanical', 'feedforward', 'pid', 'ff_pid')
CANDIDATES = ('mechanical', 'feedforward', 'pid', 'ff_pid', 'anticyclical')
START_TOPIC = topics.GRAPH_START
RECORDER_READY = '/recorder/ready'
# the discovery profile (config/fastdds.xml) unless the user has one
FASTDDS_PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
# lock-step: the plant sends /clock every this many steps (the lap player follows it)
LOCKSTEP_CLOCK_EVERY = 10
# candidate -> (node name, module, class, extra params)
CANDIDATE_NODES = {
    'mechanical': ('mechanical_pump', 'mechanical_pump', 'MechanicalPump', {}),
    'feedforward': ('feedforward_controller', 'feedforward_controller', 'FeedforwardController', {}),
    'pid': ('pid_controller', 'pid_controller', 'PidController', {'candidate': 'pid'}),
    'ff_pid': ('ff_pid_controller', 'pid_controller', 'PidController',
               {'candidate': 'ff_pid', 'use_feedforward': True}),
    'anticyclical': ('anticyclical_controller', 'pid_controller', 'PidController',
                     {'candidate': 'anticyclical'}),
}


def default_graph_config():
    """config/graph.yaml: node sections (rates, watchdog, fallback)."""
    return paths.config_dir() / 'graph.yaml'


@dataclass
class RunOptions:
    """What `thermal-mgmt run` / `replay` asks for."""

    controller: str = 'mechanical'
    target_k: float = None
    target_coasting_k: float = None
    lap_file: str = None
    replay_bag: str = None
    laps: int = None
    rate: float = 1.0
    lockstep: bool = False
    single_process: bool = False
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
    nice: int = -5               # priority of the node processes (recorder: 0 in real time); ignored if not permitted
    compression: str = 'none'    # MCAP chunk compression of the bag
    anti_windup: str = None      # PID anti-windup of the running nodes (default: config/graph.yaml)
    plant: str = 'lumped'        # engine_plant's plant: lumped, detailed, package.module:factory


@dataclass
class NodeSpec:
    """One node of the graph."""

    name: str
    module: str
    cls: str
    params: dict = field(default_factory=dict)
    pubs: tuple = ()
    subs: tuple = ()


@dataclass
class RunResult:
    """What a run produced."""

    ok: bool
    metrics: dict
    bag: str
    info: dict
    crashed: list
    wall_s: float
    run_s: float
    startup_s: float
    interrupted: bool = False
    logs: str = None
    stats: dict = field(default_factory=dict)

    def to_dict(self):
        """JSON-ready dict."""
        return {'ok': self.ok, 'metrics': self.metrics, 'bag': self.bag, 'crashed': self.crashed,
                'wall_s': self.wall_s, 'run_s': self.run_s, 'startup_s': self.startup_s,
                'real_time_factor': self.info.get('simulated_s', 0) / self.run_s if self.run_s else None,
                'interrupted': self.interrupted, 'logs': self.logs, 'run': self.info,
                'stats': self.stats}


def _set(tree, dotted, value):
    node = tree
    *parents, leaf = dotted.split('.')
    for p in parents:
        node = node.setdefault(p, {})
    node[leaf] = value


def _read_yaml(path, what):
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f) or {}
    except OSError as exc:
        raise UserError(f'{path}: cannot read {what} ({exc.strerror})') from None
    except yaml.YAMLError:
        raise UserError(f'{path}: not valid YAML ({what})') from None
    if not isinstance(data, dict):
        raise UserError(f'{path}: {what} must be a mapping of node sections')
    return data


def _default_bag_dir():
    return str(Path('bags') / time.strftime('run_%Y-%m-%d_%H-%M-%S'))


class GraphPlan:
    """The validated plan of a run: config, lap, nodes, params-file tree, run info."""

    def __init__(self, opts):
        self.opts = opts
        if opts.controller not in CONTROLLERS + ('anticyclical',):
            raise UserError(f'unknown controller "{opts.controller}" (allowed: {", ".join(CONTROLLERS)})')
        if opts.lockstep and opts.rate not in (None, 1.0):
            raise UserError('--rate and --lockstep exclude each other')
        if not opts.lockstep and not (opts.rate and opts.rate > 0):
            raise UserError(f'--rate {opts.rate}: must be > 0')
        self.config_path = str(opts.config_path or paths.default_config_path())
        self.config = mparams.load_config(self.config_path)
        dt = self.config.control.period_s
        if opts.replay_bag:
            from thermal_mgmt import analysis
            self.lap, recorded = analysis.lap_from_bag(opts.replay_bag, dt)
            laps = opts.laps if opts.laps is not None else (recorded.get('laps') or self.config.laps)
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
        self.target_k = float(opts.target_k if opts.target_k is not None else c.target_k)
        self.target_coasting_k = float(opts.target_coasting_k if opts.target_coasting_k is not None
                                       else self.target_k)
        for name, value in (('target', self.target_k), ('target-coasting', self.target_coasting_k)):
            if not 250.0 < value < 1000.0:
                raise UserError(f'--{name} {value}: a target temperature in K must be in (250, 1000)')
        graph_path = opts.graph_config or default_graph_config()
        self.graph_cfg = _read_yaml(graph_path, 'graph config') if Path(graph_path).exists() else {}
        self.sim_time = bool(opts.lockstep or (opts.rate or 1.0) > 1.0)
        self.anti_windup = opts.anti_windup or self.graph_cfg.get('pid_controller', {}).get(
            'ros__parameters', {}).get('control', {}).get('pid', {}).get(
            'anti_windup', self.config.control.pid.anti_windup)
        if self.anti_windup not in mparams.ANTI_WINDUP_MODES:
            raise UserError(f'anti_windup "{self.anti_windup}" (allowed: {", ".join(mparams.ANTI_WINDUP_MODES)})')
        from thermal_mgmt.nodes.lap_player import LOOKAHEAD_STEPS
        ahead = self.graph_cfg.get('lap_player', {}).get('ros__parameters', {}).get(
            'lookahead_steps', LOOKAHEAD_STEPS)
        if opts.lockstep and not (isinstance(ahead, int) and ahead > 2 * LOCKSTEP_CLOCK_EVERY):
            raise UserError(f'{graph_path}: lap_player lookahead_steps {ahead!r}: must be an '
                            f'integer > {2 * LOCKSTEP_CLOCK_EVERY} (twice the lock-step /clock '
                            f'interval in steps)')
        self.candidates = self._candidates()
        self.ratio = self._ratio()
        self.plant = self._plant_facts()
        self.bag_dir = str(opts.bag_dir or _default_bag_dir()) if opts.record else None
        if self.bag_dir and Path(self.bag_dir).exists() and any(Path(self.bag_dir).iterdir()):
            raise UserError(f'--bag {self.bag_dir}: exists and is not empty; choose a new directory')
        self.nodes = self._nodes()
        self.tree = self._tree()
        self.info = dict(self._info(), parameters=self.tree)  # every node's parameters at start

    def _candidates(self):
        opts = self.opts
        if opts.candidates:
            names = list(dict.fromkeys(opts.candidates))
        elif opts.lockstep:
            names = [opts.controller]
        else:
            names = list(CANDIDATES)
        for name in names:
            if name not in CANDIDATES:
                raise UserError(f'unknown candidate "{name}" (allowed: {", ".join(CANDIDATES)})')
        fallback = self.graph_cfg.get('controller_manager', {}).get('ros__parameters', {}).get(
            'fallback', 'mechanical')
        for needed in (opts.controller, fallback):
            if needed not in names:
                names.append(needed)
        return names

    def _ratio(self):
        from thermal_mgmt.nodes.mechanical_pump import calibrated_ratio
        return float(calibrated_ratio(self.config, self.lap, self.laps))

    def _plant_facts(self):
        """Kind, positions and regions of the plant (built once here: bad input fails early)."""
        from thermal_mgmt.model.plant import make_plant
        plant = make_plant(self.config, self.opts.plant)
        resolved = plant.kind != 'lumped'   # the node publishes positions and regions then
        return {'kind': self.opts.plant, 'command_position': plant.command_position,
                'positions': list(plant.position_names) if resolved else [],
                'regions': list(plant.region_names) if resolved else []}

    def _nodes(self):
        mode = {'lockstep': self.opts.lockstep}
        cand_topics = [topics.candidate_command_topic(c) for c in self.candidates]
        nodes = [
            NodeSpec('lap_player', 'lap_player', 'LapPlayer',
                     dict(mode, steps=self.steps, wait_for_start=True,
                          **({'replay_bag': str(self.opts.replay_bag)} if self.opts.replay_bag
                             else {'lap_file': str(self.lap.source)})),
                     pubs=(topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD),
                     subs=(topics.CLOCK if self.opts.lockstep else topics.HEAD_TEMPERATURE,)),
            NodeSpec('engine_plant', 'engine_plant', 'EnginePlant',
                     dict(mode, steps=self.steps, wait_for_start=True,
                          rate=float(self.opts.rate or 1.0), publish_clock=self.sim_time,
                          answer_timeout_s=0.1 if self.sim_time and not self.opts.lockstep else 0.0,
                          clock_every_steps=LOCKSTEP_CLOCK_EVERY if self.opts.lockstep else 1,
                          plant=self.plant['kind']),
                     pubs=(topics.HEAD_TEMPERATURE, topics.WATER_TEMPERATURE, topics.HEAT_FLOW)
                     + ((topics.CLOCK,) if self.sim_time else ())
                     + tuple(map(topics.head_position_topic, self.plant['positions']))
                     + tuple(map(topics.region_heat_flow_topic, self.plant['regions'])),
                     subs=(topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD, topics.PUMP_FLOW)),
            NodeSpec('pump_actuator', 'pump_actuator', 'PumpActuator',
                     dict(mode, steps=self.steps, wait_for_start=True),
                     pubs=(topics.PUMP_FLOW,), subs=(topics.PUMP_COMMAND,)),
            NodeSpec('controller_manager', 'controller_manager', 'ControllerManager',
                     dict(mode, candidates=list(self.candidates), active=self.opts.controller),
                     pubs=(topics.PUMP_COMMAND,), subs=tuple(cand_topics)),
        ]
        targets = {'control.target_k': self.target_k,
                   'control.target_coasting_k': self.target_coasting_k}
        needs_ff = any(c in ('feedforward', 'ff_pid') for c in self.candidates)
        if needs_ff:
            ff_candidate = 'feedforward' in self.candidates
            nodes.append(NodeSpec('feedforward_controller', 'feedforward_controller',
                                  'FeedforwardController',
                                  dict(mode, publish_candidate=ff_candidate, **targets),
                                  pubs=(topics.NOMINAL_FLOW,) + (
                                      (topics.candidate_command_topic('feedforward'),)
                                      if ff_candidate else ()),
                                  subs=(topics.ENGINE_SPEED, topics.ENGINE_FULL_LOAD)))
        for cand in self.candidates:
            if cand == 'feedforward':
                continue
            name, module, cls, extra = CANDIDATE_NODES[cand]
            p = dict(mode, **extra)
            if cand == 'mechanical':
                p['ratio_kg_s_rpm'] = self.ratio
                pubs, subs = (topics.candidate_command_topic(cand),), (topics.ENGINE_SPEED,)
            else:
                p['control.pid.anti_windup'] = self.anti_windup
                if cand in ('pid', 'ff_pid'):
                    p.update(targets)
                elif self.opts.target_k is not None:
                    p['control.target_k'] = self.target_k
                    if self.opts.target_coasting_k is not None:
                        p['control.target_coasting_k'] = self.target_coasting_k
                pubs = (topics.candidate_command_topic(cand),)
                subs = (topics.HEAD_TEMPERATURE, topics.ENGINE_FULL_LOAD) + (
                    (topics.NOMINAL_FLOW,) if cand == 'ff_pid' else ())
            nodes.append(NodeSpec(name, module, cls, p, pubs=pubs, subs=subs))
        if self.bag_dir:
            nodes.append(NodeSpec('recorder', 'recorder', 'RecorderNode',
                                  {'bag_dir': self.bag_dir, 'compression': self.opts.compression}))
        return nodes

    def _info(self):
        o = self.opts
        hyd = self.config.hydraulics
        return {'controller': o.controller, 'target_k': self.target_k,
                'anti_windup': self.anti_windup,
                'target_coasting_k': self.target_coasting_k, 'laps': self.laps,
                'steps_per_lap': self.steps_per_lap, 'steps': self.steps,
                'lap_duration_s': self.lap.duration_s, 'dt_s': self.config.control.period_s,
                'simulated_s': self.steps * self.config.control.period_s,
                'lockstep': bool(o.lockstep), 'rate': None if o.lockstep else float(o.rate or 1.0),
                'single_process': bool(o.single_process), 'ratio_kg_s_rpm': self.ratio,
                'lap': str(self.lap.source), 'config': self.config_path,
                'candidates': list(self.candidates), 'bag': self.bag_dir,
                'nodes': [spec.name for spec in self.nodes], 'plant': self.plant,
                'hydraulics': {'reference_pressure_drop_pa': hyd.reference_pressure_drop_pa,
                               'reference_flow_kg_s': hyd.reference_flow_kg_s,
                               'water_density_kg_m3': hyd.water_density_kg_m3}}

    def _tree(self):
        model = _read_yaml(self.config_path, 'config')[mparams.WILDCARD]['ros__parameters']
        everyone = copy.deepcopy(model)
        # Lock-step nodes need no ROS time (stamps come from the plant, watchdogs use wall
        # time), so only the recorder follows /clock: 1 instead of N clock callbacks per step.
        everyone['use_sim_time'] = self.sim_time and not self.opts.lockstep
        tree = {mparams.WILDCARD: {'ros__parameters': everyone}}
        for spec in self.nodes:
            section = copy.deepcopy(self.graph_cfg.get(spec.name, {}).get('ros__parameters', {}))
            for key, value in spec.params.items():
                _set(section, key, value)
            if spec.name == 'recorder':
                # Log times on the graph's clock: /clock in the sim-time modes (in lock-step
                # the plant sends it every `clock_every_steps`, so log times are that coarse;
                # analysis aligns samples by step, not by log time).
                section['use_sim_time'] = self.sim_time
            tree[spec.name] = {'ros__parameters': section}
        return tree

    def expected_endpoints(self):
        """{topic: (publishers, subscribers)} the launcher waits for (recorder included)."""
        out = {}
        if self.bag_dir:
            for t in self.recorded_topics():
                out[t] = (0, 1)
        for spec in self.nodes:
            for t in spec.pubs:
                p, s = out.get(t, (0, 0))
                out[t] = (p + 1, s)
            for t in spec.subs:
                p, s = out.get(t, (0, 0))
                out[t] = (p, s + 1)
        return out

    def recorded_topics(self):
        """Topics the recorder must have subscribed before the start."""
        names = set()
        for spec in self.nodes:
            names.update(spec.pubs)
        return sorted(names)


class GraphRun:
    """A running graph (used by run_graph; tests and the bench get it via on_started)."""

    def __init__(self, plan, workdir):
        self.plan = plan
        self.workdir = workdir
        self.params_file = str(Path(workdir) / 'params.yaml')
        with open(self.params_file, 'w', encoding='utf-8') as f:
            yaml.safe_dump(plan.tree, f, sort_keys=False)
        self.processes = supervisor.Supervisor(Path(workdir) / 'logs')
        self.in_process = []
        self.monitor = None
        self.executor = None

    def environment(self):
        """The environment of every node (domain, discovery range, model defaults)."""
        env = dict(os.environ)
        o = self.plan.opts
        if o.domain_id is not None:
            env['ROS_DOMAIN_ID'] = str(o.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET',
                                                'off': 'OFF', 'system': 'SYSTEM_DEFAULT'}[o.discovery]
        env['THERMAL_MGMT_CONFIG'] = self.plan.config_path
        env.setdefault(FASTDDS_PROFILE_ENV, str(paths.fastdds_profile_path()))
        env.setdefault('PYTHONUNBUFFERED', '1')
        return env

    def out_of_process(self):
        """Specs run as child processes: all, or none with --single-process (the recorder in
        the same process too: its in-process deliveries cost less than a copy to another
        process for every message, 30x instead of 24x in lock-step)."""
        if self.plan.opts.single_process:
            return []
        return list(self.plan.nodes)

    def start_processes(self):
        """One child process per node (before rclpy.init of the launcher: fork-safe)."""
        env = self.environment()
        for spec in self.out_of_process():
            cmd = [sys.executable, '-m', f'thermal_mgmt.nodes.{spec.module}', '--ros-args',
                   '-r', f'__node:={spec.name}', '--params-file', self.params_file]
            # In real time the control ring goes first; in lock-step there is no deadline and a
            # recorder starved by the ring falls behind it (and would lose samples): same priority.
            nice = self.plan.opts.nice if spec.name != 'recorder' or self.plan.opts.lockstep else 0
            self.processes.spawn(spec.name, cmd, env, nice=nice)

    def create_in_process(self, context_args):
        """All nodes in this process (single-process mode)."""
        import importlib
        for spec in self.plan.nodes:
            if spec in self.out_of_process():
                continue
            module = importlib.import_module(f'thermal_mgmt.nodes.{spec.module}')
            self.in_process.append(getattr(module, spec.cls)(node_name=spec.name))


def _status_values(status):
    return {kv.key: kv.value for kv in status.values}


def _make_monitor(plan):
    """The launcher's own node: discovery checks, start signal, progress from /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from thermal_mgmt.nodes import common

    class Monitor(Node):
        def __init__(self):
            super().__init__('graph_launcher', start_parameter_services=False)
            self.step = 0
            self.done = False
            self.recorded = set()
            self.status = {}
            self.start_pub = self.create_publisher(String, START_TOPIC, common.LATCHED_QOS)
            self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag,
                                     common.DIAG_QOS)
            self.create_subscription(String, RECORDER_READY, self._on_ready, common.LATCHED_QOS)
            self.reports = {}
            self.create_subscription(String, common.READY_TOPIC, self._on_report, QoSProfile(
                depth=100, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))
            self.endpoints = plan.expected_endpoints()

        def _on_report(self, msg):
            try:
                report = json.loads(msg.data)
                self.reports[report['node']] = report
            except (ValueError, KeyError, TypeError):
                pass

        def _on_diag(self, msg):
            for status in msg.status:
                values = _status_values(status)
                level = status.level
                level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
                self.status[status.hardware_id] = (level, status.message, values)
                if status.hardware_id == 'engine_plant':
                    self.step = int(values.get('step', self.step))
                    self.done = self.done or values.get('done') == 'True'

        def _on_ready(self, msg):
            try:
                self.recorded = set(json.loads(msg.data))
            except ValueError:
                pass

        def missing(self):
            names = {n for n, _ in self.get_node_names_and_namespaces()}
            wanted = {s.name for s in plan.nodes}
            missing = sorted(wanted - names)
            if missing:
                return f'nodes {", ".join(missing)}'
            for topic, (p, s) in plan.expected_endpoints().items():
                if self.count_publishers(topic) < p or self.count_subscribers(topic) < s:
                    return f'endpoints of {topic}'
            if plan.bag_dir:
                lacking = sorted(set(plan.recorded_topics()) - self.recorded)
                if lacking:
                    return f'recorder subscriptions {", ".join(lacking)}'
            for spec in plan.nodes:   # every node has matched every peer (its own view)
                if spec.name == 'recorder':
                    continue
                report = self.reports.get(spec.name)
                if report is None:
                    return f'readiness of {spec.name}'
                for t in spec.pubs:
                    if report['pubs'].get(t, 0) < self.endpoints[t][1]:
                        return f'{spec.name}: subscribers of {t}'
                for t in spec.subs:
                    if report['subs'].get(t, 0) < self.endpoints[t][0]:
                        return f'{spec.name}: publishers of {t}'
            return ''

        def go(self):
            info = dict(plan.info, started_wall_s=time.time())
            self.start_pub.publish(String(data=json.dumps(info)))

    return Monitor()


def run_graph(opts):
    """Run the graph as planned by `opts`; returns a RunResult (raises UserError on bad input)."""
    plan = GraphPlan(opts)
    say = opts.progress or (lambda text: None)
    workdir = tempfile.mkdtemp(prefix='thermal_mgmt_run_')
    run = GraphRun(plan, workdir)
    env = run.environment()
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'THERMAL_MGMT_CONFIG',
                FASTDDS_PROFILE_ENV):
        if key in env:
            os.environ[key] = env[key]
    t0 = time.monotonic()
    interrupted = False
    crashed = []
    stats = {}
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _terminate(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    context_ok = False
    t_start = t_end = None
    try:
        run.start_processes()
        if not opts.single_process:
            say(f'started {len(plan.nodes)} node processes (logs in {workdir}/logs)')
            rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        else:
            rclpy.init(args=['--ros-args', '--params-file', run.params_file],
                       signal_handler_options=SignalHandlerOptions.NO)
        context_ok = True
        executor = EventsExecutor()
        run.executor = executor
        if opts.single_process:
            run.create_in_process(None)
            for node in run.in_process:
                executor.add_node(node)
        monitor = _make_monitor(plan)
        run.monitor = monitor
        executor.add_node(monitor)
        gc.collect()   # as in every node process: the long-lived setup out of the cyclic GC
        gc.freeze()

        def check_children():
            for name, code in run.processes.poll_exited():
                crashed.append({'node': name, 'exit_code': code,
                                't_s': round(time.monotonic() - t0, 3),
                                'log_tail': run.processes.log_tail(name)})
                say(f'node {name} exited with code {code} while the graph runs')

        deadline = time.monotonic() + opts.discovery_timeout_s
        while True:
            executor.spin_once(timeout_sec=0.05)
            check_children()
            missing = monitor.missing()
            if not missing:
                break
            if time.monotonic() > deadline:
                raise UserError(f'the graph did not come up within {opts.discovery_timeout_s} s '
                                f'(waiting for {missing}); node logs: {workdir}/logs')
            if any(c['node'] in ('engine_plant', 'lap_player', 'pump_actuator', 'controller_manager',
                                 'recorder') for c in crashed):
                raise UserError(f'node {crashed[0]["node"]} failed at start-up: '
                                f'{crashed[0]["log_tail"]}')
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.02)
        t_start = time.monotonic()
        monitor.go()
        say(f'graph up in {t_start - t0:.1f} s; running {plan.laps} lap(s), {plan.steps} steps')
        if opts.on_started:
            opts.on_started(run)
        last_step, last_progress = -1, time.monotonic()
        next_poll = 0.0
        while not monitor.done:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now < next_poll:
                continue
            next_poll = now + 0.05
            check_children()
            if monitor.step != last_step:
                last_step, last_progress = monitor.step, time.monotonic()
            elif time.monotonic() - last_progress > opts.stall_timeout_s:
                say(f'no progress for {opts.stall_timeout_s} s at step {monitor.step}: stopping')
                crashed.append({'node': 'graph', 'exit_code': None, 'stalled_at_step': monitor.step})
                break
        t_end = time.monotonic()
        drain = time.monotonic() + 0.5
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.02)
            check_children()
        stats = {k: {'level': v[0], 'message': v[1], 'values': v[2]}
                 for k, v in monitor.status.items()}
        if opts.on_finished:
            opts.on_finished(run)
    except KeyboardInterrupt:
        interrupted = True
        say('interrupted: stopping the graph')
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            _stop(run, context_ok)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    wall = time.monotonic() - t0
    run_s = (t_end - t_start) if (t_start and t_end) else 0.0
    metrics, info = {}, dict(plan.info)
    if plan.bag_dir and not interrupted and Path(plan.bag_dir).exists() \
            and plan.steps >= plan.steps_per_lap:
        from thermal_mgmt import analysis
        try:
            metrics, series = analysis.run_metrics(plan.bag_dir, plan.config)
        except UserError as exc:
            crashed.append({'node': 'analysis', 'error': str(exc)})
    ok = not crashed and not interrupted
    logs = None
    if ok and not opts.keep_logs:
        shutil.rmtree(workdir, ignore_errors=True)
    else:
        logs = str(Path(workdir) / 'logs')
    return RunResult(ok=ok, metrics=metrics, bag=plan.bag_dir, info=info, crashed=crashed,
                     wall_s=wall, run_s=run_s, startup_s=(t_start - t0) if t_start else wall,
                     interrupted=interrupted, logs=logs, stats=stats)


def _stop(run, context_ok):
    """Stop everything: plant, manager, pump and lap player first (so a controller that stops
    next is not taken for a failure and switched away from in the bag), then the controllers,
    the recorder last (its bag must close completely)."""
    import rclpy
    if run.processes.children:
        run.processes.stop(first=('engine_plant', 'controller_manager', 'pump_actuator', 'lap_player'),
                           last=('recorder',))
    for node in [n for n in run.in_process if n.get_name() != 'recorder'] + \
            [n for n in run.in_process if n.get_name() == 'recorder']:
        try:
            node.close()
        except Exception:  # noqa: BLE001 - teardown goes on
            pass
    for node in run.in_process + ([run.monitor] if run.monitor else []):
        try:
            node.destroy_node()
        except Exception:  # noqa: BLE001
            pass
    if context_ok:
        rclpy.try_shutdown()
