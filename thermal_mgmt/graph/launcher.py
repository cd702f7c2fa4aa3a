"""Run a planned graph: start the node processes, wait until all is up, go, watch, stop, measure.

    result = run_graph(RunOptions(controller='pid', laps=1, lockstep=True))

The launcher (no `ros2 launch` here) writes the plan's params-file (`plan.GraphPlan`), starts
the node processes of its layout (children in their own process group, each with
PR_SET_PDEATHSIG = SIGTERM so none survives the launcher, even a SIGKILLed one; with
`--processes single` every node runs in this process), waits until the monitor
(`monitor.Monitor`) sees every node and endpoint matched and the recorder subscribing every
topic, says go, waits until the plant reports the last step, stops the nodes (the recorder
last, so the bag is complete) and computes the metrics from the bag. A node that exits early is
reported; the run goes on if it can and the result is not ok.
"""
import faulthandler
import gc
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
from thermal_mgmt.control.flow_watch import FLOW_LOST_PERIODS
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph import ladder, supervisor
from thermal_mgmt.graph.names import ESSENTIAL_NODES, RECORDER_NODE
from thermal_mgmt.graph.options import (  # noqa: F401 - RunOptions: with run_graph, the public API
    DISCOVERY_RANGES,
    RunOptions,
)
from thermal_mgmt.graph.plan import GraphPlan
from thermal_mgmt.graph.split import GATE_NODE
from thermal_mgmt.interrupts import Deferred
from thermal_mgmt.nodes import bus
from thermal_mgmt.progress import ProgressLine

# the discovery profile (config/fastdds.xml) unless the user has one
FASTDDS_PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
# after the last step: how long to wait for the recorder to have every step (a lagging
# recorder loses what the stopped nodes' writers still held)
RECORDER_CATCH_UP_S = 20.0
# after the last step, how long the launcher waits for the nodes' last /diagnostics (s)
FINAL_STATUS_S = 0.5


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
        rtf = self.info.get('simulated_s', 0) / self.run_s if self.run_s else None
        return {'ok': self.ok, 'metrics': self.metrics, 'bag': self.bag, 'crashed': self.crashed,
                'wall_s': self.wall_s, 'run_s': self.run_s, 'startup_s': self.startup_s,
                'real_time_factor': rtf, 'interrupted': self.interrupted, 'logs': self.logs,
                'run': self.info, 'stats': self.stats}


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
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGES[o.discovery]
        env['THERMAL_MGMT_CONFIG'] = self.plan.config_path
        env.setdefault(FASTDDS_PROFILE_ENV, str(paths.fastdds_profile_path()))
        env.setdefault('PYTHONUNBUFFERED', '1')
        env.setdefault('OPENBLAS_NUM_THREADS', '1')   # no idle BLAS threads (locked stacks)
        return env

    def command(self, group):
        """The argv of one node process: the node's own module, or a container for a group."""
        from thermal_mgmt.graph.container import node_argument
        ros = ['--ros-args', '--params-file', self.params_file]
        if len(group) == 1:
            spec = group[0]
            # names only the module's own node (a plain `__node` remap would rename every node
            # of the process, the recorder's helper node too)
            return [sys.executable, '-m', f'thermal_mgmt.nodes.{spec.module}', ros[0],
                    '-r', f'{spec.module}:__node:={spec.name}', *ros[1:]]
        return [sys.executable, '-m', 'thermal_mgmt.graph.container',
                *map(node_argument, group), *ros]

    def start_processes(self):
        """One child process per group of the layout (before rclpy.init of the launcher)."""
        env = self.environment()
        for group in self.plan.groups:
            name = '+'.join(spec.name for spec in group)
            # In real time the control ring goes first; in lock-step there is no deadline and a
            # recorder starved by the ring falls behind it (and would lose samples): same priority.
            recorder_only = [spec.name for spec in group] == [RECORDER_NODE]
            nice = self.plan.opts.nice if not recorder_only or self.plan.opts.lockstep else 0
            self.processes.spawn(name, self.command(group), env, nice=nice)
        if self.plan.opts.foxglove_port is not None:
            # a viewer: its own process at normal priority, in every layout (never in the ring's)
            from thermal_mgmt.nodes.foxglove_server import server_command
            o = self.plan.opts
            self.processes.spawn(topics.FOXGLOVE_NODE, server_command(
                o.foxglove_port, o.foxglove_host, self.plan.sim_time,
                read_only=o.foxglove_read_only), env)

    def recording_failure(self):
        """The in-process recorder's failed write (a full disk: the bag closed itself), or None."""
        for node in self.in_process:
            failure = getattr(node, 'recording_failure', None)
            if failure:
                return failure
        return None

    def report_in_process(self):
        """Every node of this process publishes its /diagnostics now; their names."""
        nodes = [n for n in self.in_process if hasattr(n, 'publish_diagnostics')]
        for node in nodes:
            node.publish_diagnostics()
        return {node.get_name() for node in nodes}

    def create_in_process(self):
        """The layout's nodes of this process (every node with `--processes single`)."""
        from thermal_mgmt.graph.container import create_nodes
        self.in_process = create_nodes((s.module, s.cls, s.name) for s in self.plan.in_launcher)


def run_graph(opts):
    """Run the graph as planned by `opts`; returns a RunResult (raises UserError on bad input)."""
    plan = GraphPlan(opts)
    from thermal_mgmt.graph.monitor import Monitor
    say = opts.progress or (lambda text: None)
    if plan.rt_warning:
        say(plan.rt_warning)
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
    # Ctrl-C and SIGTERM stop the run at the next spin (interrupts.Deferred says why not at once)
    stop = Deferred().install()

    def spin(timeout_sec):
        stop.check()
        executor.spin_once(timeout_sec=timeout_sec)
        bus.raise_pending()
        stop.check()
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    context_ok = False
    t_start = t_end = None
    try:
        run.start_processes()
        if plan.groups:
            say(f'started {len(plan.groups)} node processes ({plan.layout}; logs in '
                f'{workdir}/logs)')
        if not plan.in_launcher:
            rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        else:
            rclpy.init(args=['--ros-args', '--params-file', run.params_file],
                       signal_handler_options=SignalHandlerOptions.NO)
        context_ok = True
        executor = EventsExecutor()
        run.executor = executor
        if plan.in_launcher:
            bus.enable(plan.delivered_in_launcher(), executor)
            run.create_in_process()
            for node in run.in_process:
                executor.add_node(node)
        monitor = Monitor(plan)
        run.monitor = monitor
        executor.add_node(monitor)
        gc.collect()   # as in every node process: the long-lived setup out of the cyclic GC
        gc.freeze()

        # a lost side of a split graph; only while the run goes (before, the plant of another
        # graph in the domain could be taken for ours)
        pump_here = topics.PUMP_NODE in plan.split.local
        pump_silent = False

        def check_faults():
            nonlocal pump_silent
            plant = monitor.status.get(GATE_NODE)
            lost = bool(plant) and plant[2].get('pump_lost') == 'True'
            if pump_here:
                # Our own pump child that goes silent is a stall (a crash is seen as its exit):
                # said, not a lost host; the plant steps with the fail-safe flow meanwhile.
                if lost and not pump_silent:
                    say(f'the pump was silent for {FLOW_LOST_PERIODS} periods at step '
                        f'{monitor.step} (a stall of its process?): the plant steps with its '
                        f'fail-safe flow until it answers')
                pump_silent = lost
            elif lost and not any(c.get('node') == topics.PUMP_NODE for c in crashed):
                crashed.append({'node': topics.PUMP_NODE, 'lost_at_step': monitor.step,
                                'error': f'no {topics.PUMP_FLOW} for {FLOW_LOST_PERIODS} '
                                         f'periods (its host lost?): the plant steps with the '
                                         f'pump\'s fail-safe flow'})
                say(f'the pump is lost at step {monitor.step}: no {topics.PUMP_FLOW} for '
                    f'{FLOW_LOST_PERIODS} periods; the plant steps with the pump\'s fail-safe '
                    f'flow (Ctrl-C ends the run)')
            # A pump's fail-safe in a whole graph is its own business (a start-up or a stall
            # under load can trip it for a moment); on a launcher without the plant (a split
            # graph) it means the other side went silent: the controllers' host lost.
            pump = monitor.status.get(topics.PUMP_NODE)
            if not plan.split.gives_start and monitor.step > 0 and pump \
                    and pump[2].get('fail_safe') == 'True' \
                    and not any(c.get('node') == topics.PUMP_NODE for c in crashed):
                crashed.append({'node': topics.PUMP_NODE, 'fail_safe_at_step': monitor.step,
                                'error': 'no flow command within its timeout: fail-safe, '
                                         'full flow (the controllers\' host lost?)'})
                say('the pump went fail-safe (no flow command within its timeout): full flow '
                    '(Ctrl-C ends the run)')

        def check_children():
            failure = run.recording_failure()
            if failure and not any(c.get('node') == RECORDER_NODE for c in crashed):
                crashed.append({'node': RECORDER_NODE, 'error': failure})
            for name, code in run.processes.poll_exited():
                crashed.append({'node': name, 'exit_code': code,
                                't_s': round(time.monotonic() - t0, 3),
                                'log_tail': run.processes.log_tail(name)})
                say(f'node {name} exited with code {code} while the graph runs')

        deadline = time.monotonic() + opts.discovery_timeout_s
        while True:
            spin(0.05)
            check_children()
            missing = monitor.missing()
            if not missing:
                break
            if time.monotonic() > deadline:
                raise UserError(f'the graph did not come up within {opts.discovery_timeout_s} s '
                                f'(waiting for {missing}); node logs: {workdir}/logs')
            if any(set(c['node'].split('+')) & set(ESSENTIAL_NODES) for c in crashed):
                first = crashed[0]
                raise UserError(f'node {first["node"]} failed at start-up: '
                                f'{first.get("error") or first.get("log_tail")}')
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            spin(0.02)
        if plan.rt_policy == 'on':   # the recorder's own process and the launcher
            ladder.place_off_ring([p.pid for n, p in run.processes.children.items()
                                   if n in ladder.OFF_RING] + [os.getpid()],
                                  opts.rt_priority, opts.cpu_affinity)
        if plan.split.gives_start:
            monitor.go()
        else:
            say('waiting for the launcher of the engine plant to start the graph')
            deadline = time.monotonic() + opts.discovery_timeout_s
            while not monitor.started:
                spin(0.05)
                check_children()
                if time.monotonic() > deadline:
                    raise UserError(f'no start on /graph/start within '
                                    f'{opts.discovery_timeout_s} s: is the launcher of the '
                                    f'engine plant running (same options, same domain)?')
        t_start = time.monotonic()
        say(f'graph up in {t_start - t0:.1f} s; running {plan.laps} lap(s), {plan.steps} steps')
        if opts.on_started:
            opts.on_started(run)
        last_step, last_progress = -1, time.monotonic()
        next_poll = 0.0
        line = ProgressLine(enabled=bool(plan.sim_time and not opts.quiet and opts.progress))
        while not monitor.done:
            spin(0.05)
            now = time.monotonic()
            if now < next_poll:
                continue
            next_poll = now + 0.05
            check_children()
            check_faults()
            if line.due(now):
                line.update(_progress_text(plan, monitor.step, now - t_start))
            if run.recording_failure():
                break   # no bag, no run: the graph stops at once (the recorder said why)
            if monitor.step != last_step:
                last_step, last_progress = monitor.step, time.monotonic()
            elif time.monotonic() - last_progress > opts.stall_timeout_s:
                say(f'no progress for {opts.stall_timeout_s} s at step {monitor.step}: stopping')
                crashed.append({'node': 'graph', 'exit_code': None,
                                'stalled_at_step': monitor.step})
                break
        t_end = time.monotonic()
        line.finish()
        # The nodes' last words: in this process each says its status now, and the drain ends
        # once the monitor has them; a node process says it on its own diagnostics period.
        monitor.heard.clear()
        asked = run.report_in_process()
        drain = time.monotonic() + FINAL_STATUS_S
        catch_up = time.monotonic() + RECORDER_CATCH_UP_S
        while not run.recording_failure() and (
                (time.monotonic() < drain and (plan.groups or not asked <= monitor.heard))
                or (monitor.recorder_behind() and time.monotonic() < catch_up)):
            spin(0.02)
            check_children()
        stats = monitor.statistics()
        if opts.on_finished:
            opts.on_finished(run)
    except KeyboardInterrupt:
        interrupted = True
        say('interrupted: stopping the graph')
        if run.monitor is not None:
            stats = run.monitor.statistics()   # what the nodes said last, faults included
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            # Normal priority before the stop: reaping a child runs the kernel's clean-up of its
            # /proc entries in the reaper's context, and a launcher doing so at FIFO was seen
            # spinning there for minutes, holding its CPU; the bag's analysis needs none either.
            ladder.leave_off_ring()
            _stop(run, context_ok)
        finally:
            bus.disable()
            stop.restore()
    wall = time.monotonic() - t0
    run_s = (t_end - t_start) if (t_start and t_end) else 0.0
    metrics, info = {}, dict(plan.info)
    recorded = not any(c.get('node') == RECORDER_NODE and 'error' in c for c in crashed)
    if plan.records and not interrupted and recorded and Path(plan.bag_dir).exists() \
            and plan.steps >= plan.steps_per_lap:
        from thermal_mgmt import analysis
        try:
            metrics, series = analysis.run_metrics(plan.bag_dir, plan.config)
        except UserError as exc:
            crashed.append({'node': 'analysis', 'error': str(exc)})
    if plan.records and Path(plan.bag_dir, 'metadata.yaml').exists():
        crashed.extend(_losses(plan.bag_dir))
    ok = not crashed and not interrupted
    logs = None
    if ok and not opts.keep_logs:
        shutil.rmtree(workdir, ignore_errors=True)
    else:
        logs = str(Path(workdir) / 'logs')
    return RunResult(ok=ok, metrics=metrics, bag=plan.bag_dir, info=info, crashed=crashed,
                     wall_s=wall, run_s=run_s, startup_s=(t_start - t0) if t_start else wall,
                     interrupted=interrupted, logs=logs, stats=stats)


def _progress_text(plan, step, wall_s):
    dt = plan.config.control.period_s
    speed = f'{step * dt / wall_s:.1f}x real time' if wall_s > 0 else ''
    return (f'step {step}/{plan.steps}  sim time {step * dt:.1f}/{plan.steps * dt:.1f} s  '
            f'{speed}')


def _losses(bag_dir):
    """A failure entry if the recorder lost messages of the run (the run is not ok then).

    /graph/ready is the start handshake (each node re-publishes its matched counts on a depth-1
    latched writer until the start): a report overwritten by a newer one is meant to be skipped.
    """
    from thermal_mgmt.bag import open_bag
    with open_bag(bag_dir) as bag:
        lost = {t: n for t, n in bag.messages_lost.items() if t != topics.GRAPH_READY}
    return [{'node': RECORDER_NODE, 'messages_lost': lost}] if lost else []


def _stop(run, context_ok):
    """Stop everything, the ring first, the recorder last.

    Plant, manager, pump and lap player first (so a controller that stops next is not taken for
    a failure and switched away from in the bag), then the controllers, the recorder last (its
    bag must close completely).
    """
    import rclpy

    from thermal_mgmt.nodes.runtime import HANG_EXIT_S, close_nodes
    if run.processes.children:
        first = (topics.ENGINE_PLANT_NODE, topics.MANAGER_NODE, topics.PUMP_NODE,
                 topics.LAP_PLAYER_NODE)
        names = list(run.processes.children)
        run.processes.stop(first=tuple(n for n in names if set(n.split('+')) & set(first)),
                           last=tuple(n for n in names if RECORDER_NODE in n.split('+')))
    close_nodes(run.in_process)   # an in-process recorder closes its bag here: not cut short
    # The middleware's teardown may hang (seen once after a peer was SIGKILLed): as in every
    # node process, a watchdog that needs no GIL ends the launcher then, with the stacks on
    # stderr, instead of leaving it running (the bag is closed by now).
    faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)
    try:
        if run.monitor is not None:
            try:
                run.monitor.destroy_node()
            except Exception:  # noqa: BLE001 - teardown goes on
                pass
        if context_ok:
            rclpy.try_shutdown()
    finally:
        faulthandler.cancel_dump_traceback_later()
