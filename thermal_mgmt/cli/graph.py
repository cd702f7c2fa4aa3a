"""`thermal-mgmt run | replay | switch | status`: the node graph from the command line."""
import json
import os
import sys
import time

from thermal_mgmt import realtime, topics
from thermal_mgmt.cli.common import add_anti_windup_option
from thermal_mgmt.cli.foxglove_options import add_foxglove_options, check_foxglove
from thermal_mgmt.cli.session import Session
from thermal_mgmt.control.strategies import CONTROLLERS
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.options import DISCOVERY_RANGES, RunOptions
from thermal_mgmt.model.plant_kinds import BUILTIN_PLANTS, FMU_PREFIX

MANAGER = f'/{topics.MANAGER_NODE}'
_IMPORTED = time.monotonic()
DISCOVERY_CHOICES = tuple(DISCOVERY_RANGES)
# the run options' defaults: argparse takes them from RunOptions, their one home
RUN = RunOptions()


def _common_run_args(p):
    p.add_argument('--target', type=float, help='target temperature, K (default: config)')
    p.add_argument('--target-coasting', type=float,
                   help='coasting target, K (default: = --target; anticyclical keeps its own)')
    time_mode = p.add_mutually_exclusive_group()
    time_mode.add_argument('--rate', type=float, default=RUN.rate,
                           help='1 = wall clock (HIL, default); R > 1: sim time on /clock, '
                                'R x real time')
    time_mode.add_argument('--lockstep', action='store_true',
                           help='as fast as possible, each step waits for the controllers')
    p.add_argument('--processes', metavar='LAYOUT',
                   help='nodes into processes: per-node, single, a shipped layout '
                        '(config/layouts/NAME.yaml, e.g. lockstep) or a FILE (a YAML list of '
                        'groups of node names); default per-node in real time, single in '
                        'lock-step')
    p.add_argument('--single-process', action='store_true',
                   help='all nodes in this process, one executor (= --processes single)')
    p.add_argument('--switch', action='append', metavar='TIME:STRATEGY',
                   help='lock-step: switch the active controller at the first step at or after '
                        'TIME s, with the live swap\'s handover, as simulate --switch '
                        '(repeatable)')
    p.add_argument('--config', help='model params-file (default config/thermal_mgmt.yaml)')
    p.add_argument('--graph-config', help='node params-file (default config/graph.yaml)')
    p.add_argument('--candidates', help='comma-separated candidate controllers to start '
                   '(default: all five; in --lockstep only the chosen one and the fallback)')
    p.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID of the graph (default: inherited)')
    p.add_argument('--discovery', choices=DISCOVERY_CHOICES, default=RUN.discovery,
                   help=f'ROS_AUTOMATIC_DISCOVERY_RANGE (default {RUN.discovery}: no commands '
                        'from the network; subnet to reach a rig)')
    p.add_argument('--nice', type=int, default=RUN.nice,
                   help='priority adjustment of the node processes '
                        f'(default {RUN.nice}: ahead of other load when permitted; 0 = off; '
                        'the recorder stays at 0 in real time)')
    p.add_argument('--realtime', choices=realtime.POLICIES, default=RUN.realtime,
                   help='SCHED_FIFO and locked memory for the control ring '
                        f'(default {RUN.realtime}: where permitted, else one warning; on: exit 2 '
                        'if not permitted; sim time: off)')
    p.add_argument('--rt-priority', type=int, default=RUN.rt_priority, metavar='N',
                   help='base FIFO priority 1..99 of the ring\'s priority ladder '
                        f'(default {RUN.rt_priority}; see docs/realtime.md)')
    p.add_argument('--cpu-affinity', default=RUN.cpu_affinity, metavar='LIST',
                   help='CPUs of the node processes, e.g. 1 or 0-1 (default: unchanged)')
    p.add_argument('--keep-logs', action='store_true', help='keep the node logs')
    add_anti_windup_option(p)
    p.add_argument('--compression', choices=('none', 'zstd', 'lz4'), default=RUN.compression,
                   help=f'MCAP chunk compression of the bag (default {RUN.compression})')
    p.add_argument('--max-bag-size', type=int, default=RUN.max_bag_size, metavar='BYTES',
                   help='split the bag into files of at most BYTES (as ros2 bag record -b; '
                        'default 0: one file)')
    p.add_argument('--max-bag-duration', type=float, default=RUN.max_bag_duration_s, metavar='S',
                   help='split the bag into files of at most S seconds (as ros2 bag record -d; '
                        'default 0: one file)')
    add_foxglove_options(p)
    p.add_argument('--without', metavar='NODE[,NODE]',
                   help='do not start these nodes: hardware takes their place (their topics '
                        'are waited for); real time only')
    p.add_argument('--only', metavar='NODE[,NODE]',
                   help='start only these nodes; another launcher with the same options '
                        'starts the rest (the one with engine_plant gives the start)')
    p.add_argument('--plant', default=RUN.plant, metavar='KIND',
                   help=f'engine plant: {RUN.plant} (default), '
                        f'{", ".join(k for k in BUILTIN_PLANTS if k != RUN.plant)}, '
                        f'{FMU_PREFIX}FILE.fmu (docs/fmi.md) or package.module:factory')
    p.add_argument('--plot', metavar='PNG', help='plot the last lap from the recorded bag')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.add_argument('--quiet', action='store_true',
                   help='no progress line (shown on stderr when not real time)')


def register(sub):
    """Add run, replay, switch, status."""
    p = sub.add_parser('run',
                       help='start the node graph, drive N laps, record a bag, print metrics')
    p.add_argument('--controller', default=RUN.controller,
                   help=f'active controller: {", ".join(CONTROLLERS)} (default {RUN.controller})')
    p.add_argument('--lap', help='lap file (default config/default_lap.csv)')
    p.add_argument('--laps', type=int, help='number of laps (default: config simulation.laps)')
    p.add_argument('--bag', help='bag directory to record (default bags/run_<time>)')
    p.add_argument('--no-bag', action='store_true', help='do not record (no metrics)')
    _common_run_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser('replay',
                       help="drive the plant from a recorded bag's lap under a controller")
    p.add_argument('source_bag', metavar='BAG',
                   help='a run bag (its /engine/speed and /engine/full_load)')
    p.add_argument('--controller', required=True, help=', '.join(CONTROLLERS))
    p.add_argument('--laps', type=int, help='laps (default: as recorded)')
    p.add_argument('--bag', required=True, help='the new bag directory')
    _common_run_args(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser('switch', help='change the active controller of a running graph')
    p.add_argument('name', help='candidate to activate (see `thermal-mgmt status`)')
    p.add_argument('--strict', action='store_true',
                   help='fail unless NAME is fresh (and --deactivate is the active one)')
    p.add_argument('--deactivate', help='the controller expected to be active')
    p.add_argument('--timeout', type=float, default=2.0,
                   help='seconds to wait for NAME to be fresh and for the switch to take effect')
    p.add_argument('--topic', help='register NAME as an external candidate on this topic')
    p.add_argument('--domain-id', type=int)
    p.add_argument('--discovery', choices=DISCOVERY_CHOICES, default='localhost')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_switch)

    p = sub.add_parser('status',
                       help='inspect a running graph: nodes, active controller, candidates')
    p.add_argument('--domain-id', type=int)
    p.add_argument('--discovery', choices=DISCOVERY_CHOICES, default='localhost')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_status)


def _progress(args):
    """Status lines on stderr (also with --json: the JSON result goes to stdout)."""
    return lambda text: print(f'thermal-mgmt {args.command}: {text}', file=sys.stderr, flush=True)


def _names(value):
    return [n.strip() for n in value.split(',') if n.strip()] if value else None


def _options(args, **extra):
    from thermal_mgmt.graph.launcher import RunOptions
    cands = [c.strip() for c in args.candidates.split(',')] if args.candidates else None
    if args.max_bag_size < 0 or args.max_bag_duration < 0:
        raise UserError('--max-bag-size / --max-bag-duration: must be >= 0 (0 = no splitting)')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise UserError(f'--domain-id {args.domain_id}: must be in 0..232')
    check_foxglove(args)
    return RunOptions(controller=args.controller, target_k=args.target,
                      target_coasting_k=args.target_coasting, laps=args.laps,
                      rate=None if args.lockstep else args.rate, lockstep=args.lockstep,
                      single_process=args.single_process, processes=args.processes,
                      switches=args.switch, config_path=args.config,
                      graph_config=args.graph_config, domain_id=args.domain_id,
                      discovery=args.discovery, candidates=cands, keep_logs=args.keep_logs,
                      nice=args.nice, compression=args.compression, anti_windup=args.anti_windup,
                      realtime=args.realtime, rt_priority=args.rt_priority,
                      cpu_affinity=args.cpu_affinity,
                      progress=_progress(args), quiet=args.quiet,
                      max_bag_size=args.max_bag_size, max_bag_duration_s=args.max_bag_duration,
                      foxglove_port=args.foxglove, foxglove_host=args.foxglove_host,
                      foxglove_read_only=args.foxglove_read_only,
                      without=_names(args.without), only=_names(args.only), plant=args.plant,
                      **extra)


def command_seconds():
    """Seconds since this process started (its start as the kernel counts it, 10 ms steps)."""
    try:
        with open('/proc/self/stat', encoding='ascii') as f:
            start_ticks = int(f.read().rsplit(')', 1)[1].split()[19])
        return time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError, AttributeError):   # not Linux: since the import
        return time.monotonic() - _IMPORTED


def _report(args, result, plotter=None):
    """Print the run's report; with --plot, the figure first (by `plotter`, a PlotWorker)."""
    from thermal_mgmt.model.metrics import METRIC_KEYS
    # the figure is written before anything is printed, so that with --json its path is a key of
    # the one JSON document on stdout
    plot_error = plotted = None
    if args.plot and result.metrics and not result.interrupted:
        from thermal_mgmt.cli.bags import draw_bag_plot
        try:
            if plotter is not None:
                plotter.draw(result.bag, args.plot)
            else:
                draw_bag_plot(result.bag, args.plot)
            plotted = args.plot
        except UserError as exc:   # the run's report first, then the one line
            plot_error = exc
    # the whole command: start-up, the graph, its stop, the bag's analysis and the plot
    command_s = command_seconds()
    if args.json:
        print(json.dumps(dict(result.to_dict(), plot=plotted, command_s=command_s), indent=2))
    else:
        info = result.info
        mode = 'lock-step' if info['lockstep'] else f'rate {info["rate"]:g}'
        procs = {'single': 'single process', 'per-node': 'one process per node'}.get(
            info['processes'], f'{len(info["process_groups"])} processes ({info["processes"]})')
        rtf = result.to_dict()['real_time_factor']
        print(f'{info["controller"]} target {info["target_k"]:g} K, {info["laps"]} lap(s) of '
              f'{info["lap_duration_s"]:g} s, {mode}, {procs}: {result.run_s:.1f} s run '
              f'({rtf:.1f}x real time), {command_s:.1f} s in all (graph up in '
              f'{result.startup_s:.1f} s)' if rtf else
              f'{info["controller"]}: interrupted after {command_s:.1f} s')
        if result.metrics:
            print('metrics of the last lap:')
            for key in METRIC_KEYS:
                print(f'  {key:24s} {result.metrics[key]:12.4f}')
        if result.bag:
            print(f'bag: {result.bag}')
        _print_nodes({k: v['values'] for k, v in result.stats.items()})
        if plotted:
            print(f'plot: {plotted}')
    # what went wrong goes to stderr with --json too (stdout holds only the JSON)
    for c in result.crashed:
        print(f'FAILED: {json.dumps(c)}', file=sys.stderr)
    if result.logs:
        print(f'node logs: {result.logs}', file=sys.stderr)
    if result.interrupted:
        return 130
    if plot_error:
        raise plot_error
    return 0 if result.ok else 1


def cmd_run(args):
    """`thermal-mgmt run`."""
    from thermal_mgmt.graph.launcher import run_graph
    if args.plot and args.no_bag:
        raise UserError('--plot needs the bag: drop --no-bag')
    opts = _options(args, lap_file=args.lap, bag_dir=args.bag, record=not args.no_bag)
    if not args.plot:
        return _report(args, run_graph(opts))
    from thermal_mgmt.cli.plot_worker import PlotWorker
    with PlotWorker() as plotter:      # matplotlib imported beside the run, not after it
        return _report(args, run_graph(opts), plotter)


def cmd_replay(args):
    """`thermal-mgmt replay`."""
    from pathlib import Path

    from thermal_mgmt.graph.launcher import run_graph
    if not Path(args.source_bag).exists():
        raise UserError(f'{args.source_bag}: no such bag')
    opts = _options(args, replay_bag=args.source_bag, bag_dir=args.bag)
    return _report(args, run_graph(opts))


# -- clients of a running graph -------------------------------------------------------------
class _Client(Session):
    """A session with the running graph's services and latched facts."""

    def __init__(self, args):
        super().__init__(args)
        self.clients = {}

    def call(self, srv_type, name, request, timeout_s=3.0, discovery_s=10.0):
        client = self.clients.get(name)
        if client is None:
            client = self.clients[name] = self.node.create_client(srv_type, name)
            # A new participant in a graph of ten processes: discovery can take several seconds.
            deadline = time.monotonic() + discovery_s
            while not client.wait_for_service(timeout_sec=0.1):
                self._stop.check()
                if time.monotonic() > deadline:
                    raise UserError(f'no graph answers on {name} within {discovery_s:g} s (is '
                                    '`thermal-mgmt run` running, same --domain-id?)')
            # wait_for_service sees the server's request reader; give discovery time to match its
            # response writer with our reader too, else the server's rmw blocks its (single)
            # thread on the first response and the manager misses a period.
            settle = time.monotonic() + 0.5
            while time.monotonic() < settle:
                self.spin(0.05)
        return self.wait(client.call_async(request), timeout_s, name)

    def run_info(self, timeout_s=2.0):
        """The run facts `run` latched on /graph/start ({} for a graph it did not start)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_msgs.msg import String
        got = []
        sub = self.node.create_subscription(
            String, topics.GRAPH_START, lambda m: got.append(m.data),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        deadline = time.monotonic() + timeout_s
        while not got and time.monotonic() < deadline:
            self.spin(0.05)
        self.node.destroy_subscription(sub)
        try:
            return json.loads(got[-1]) if got else {}
        except ValueError:
            return {}

    def diagnostics(self, timeout_s=1.5):
        """{node: latest /diagnostics values} heard within timeout_s (nodes report every 1 s)."""
        from diagnostic_msgs.msg import DiagnosticArray

        from thermal_mgmt.nodes.qos import DIAG_QOS
        got = {}

        def on_diag(msg):
            for status in msg.status:
                got[status.hardware_id] = {kv.key: kv.value for kv in status.values}
        sub = self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag,
                                            DIAG_QOS)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.spin(0.05)
        self.node.destroy_subscription(sub)
        return got

    def listing(self):
        from std_srvs.srv import Trigger
        reply = self.call(Trigger, f'{MANAGER}/{topics.LIST_SERVICE}', Trigger.Request())
        return json.loads(reply.message)


def _param(name, value):
    """An rcl_interfaces/Parameter of the switch request (type from the Python value)."""
    from rclpy.parameter import Parameter
    return Parameter(name, value=value).to_parameter_msg()


def _flow(value):
    """A flow for people: 1 g/s resolution (JSON keeps full precision)."""
    return '-' if value is None else f'{value:.3f}'


def run_position(step, info):
    """Where step `step` is in the run, from the run facts of /graph/start (dt, lap length)."""
    dt, per_lap = info.get('dt_s'), info.get('steps_per_lap')
    if step is None or not dt:
        return f'step {step}'
    text = f'step {step}, {step * dt:.2f} s into the run'
    if per_lap:
        lap, in_lap = divmod(int(step), int(per_lap))
        text += f' (lap {lap + 1} at {in_lap * dt:.2f} s)'
    return text


_NODE_KEYS = ('sched_policy', 'sched_priority', 'memory_locked', 'threads_fifo', 'threads',
              'missed_periods', 'late_periods', 'worst_late_ms')


def _print_nodes(values):
    """Scheduling each node really got and its overrun counts, one line per node."""
    rows = {n: v for n, v in sorted(values.items()) if 'sched_policy' in v}
    if not rows:
        return
    print(f'  {"node":24s} {"policy":11s} {"prio":>4s} {"mlock":5s} {"FIFO thr":>8s} '
          f'{"missed":>6s} {"late":>5s} {"worst late ms":>13s}')
    for name, v in rows.items():
        threads = f'{v.get("threads_fifo", "-")}/{v.get("threads", "-")}'
        print(f'  {name:24s} {v["sched_policy"]:11s} {v.get("sched_priority", "-"):>4s} '
              f'{v.get("memory_locked", "-"):5s} {threads:>8s} {v.get("missed_periods", "-"):>6s} '
              f'{v.get("late_periods", "-"):>5s} {v.get("worst_late_ms", "-"):>13s}')


def cmd_switch(args):
    """`thermal-mgmt switch NAME`: waits for NAME to be fresh, switches, reports when effective."""
    from rcl_interfaces.srv import SetParameters
    client = _Client(args)
    try:
        t_request = time.monotonic()
        request = SetParameters.Request(parameters=[
            _param('activate', args.name), _param('strict', bool(args.strict)),
            _param('timeout', float(args.timeout))]
            + ([_param('deactivate', args.deactivate)] if args.deactivate else [])
            + ([_param('topic', args.topic)] if args.topic else []))
        reply = client.call(SetParameters, f'{MANAGER}/{topics.SWITCH_SERVICE}', request,
                            timeout_s=max(args.timeout, 3.0))
        result = json.loads(reply.results[0].reason)
        if result['result'] == 'rejected':
            raise UserError(f'switch to {args.name} rejected: {result["message"]}')
        effective = None
        deadline = time.monotonic() + max(args.timeout, 0.5)
        while time.monotonic() < deadline:
            listing = client.listing()
            last = listing.get('last_switch') or {}
            if listing['active'] == args.name and last.get('to') == args.name \
                    and last.get('effective_at_s') is not None:
                effective = last
                break
            time.sleep(0.02)
        out = {'requested': args.name, 'reply': result, 'effective': effective,
               'client_wait_s': time.monotonic() - t_request}
        if args.json:
            print(json.dumps(out, indent=2))
        elif effective:
            delay = (effective['effective_at_s'] - effective['requested_at_s']) * 1e3
            where = run_position(effective['effective_step'], client.run_info(timeout_s=1.0))
            print(f'switched {effective["from"]} -> {effective["to"]}: took effect at {where}, '
                  f't={effective["effective_at_s"]:.3f} s (graph clock), {delay:.1f} ms after '
                  f'the request; command {_flow(effective.get("last_command"))} -> '
                  f'{_flow(effective.get("first_command"))} kg/s, '
                  f'gap {effective.get("gap_ms", 0):.1f} ms')
        else:
            print(f'switch to {args.name}: {result["result"]} ({result["message"]}); '
                  f'not effective within {args.timeout} s')
        return 0 if effective else 1
    finally:
        client.close()


def cmd_status(args):
    """`thermal-mgmt status`: nodes, active controller, candidates and their freshness."""
    client = _Client(args)
    try:
        listing = client.listing()          # waits for the manager: discovery is under way
        info = client.run_info()
        expected = set(info.get('nodes', ()))
        nodes, stable_since, deadline = [], time.monotonic(), time.monotonic() + 10.0
        while time.monotonic() < deadline:
            now = sorted(f'{ns.rstrip("/")}/{n}' for n, ns in
                         client.node.get_node_names_and_namespaces() if n != 'thermal_mgmt_cli')
            if now != nodes:
                nodes, stable_since = now, time.monotonic()
            names = {n.rsplit('/', 1)[-1] for n in nodes}
            # A graph started by `run` names its nodes in /graph/start; wait for all of them.
            # Otherwise: until the list has not grown for a second.
            if (expected and expected <= names) or (
                    not expected and time.monotonic() - stable_since > 1.0):
                break
            time.sleep(0.1)
        listing = client.listing()
        diags = client.diagnostics()
        if args.json:
            print(json.dumps({'nodes': nodes, **listing, 'scheduling': {
                n: {k: v.get(k) for k in _NODE_KEYS} for n, v in diags.items()}}, indent=2))
            return 0
        print(f'nodes ({len(nodes)}): {", ".join(nodes)}')
        print(f'active controller: {listing["active"]} (fallback {listing["fallback"]}), '
              f'{listing["switches"]} switch(es), {listing["watchdog_trips"]} watchdog trip(s)')
        print(f'{run_position(listing["step"], info)}, t={listing["time_s"]:.3f} s (graph clock)')
        print(f'  {"candidate":14s} {"state":9s} {"fresh":6s} {"age ms":>9s} '
              f'{"command kg/s":>13s}  topic')
        for c in listing['candidates']:
            age = '-' if c['age_s'] is None else f'{c["age_s"] * 1e3:9.1f}'
            print(f'  {c["name"]:14s} {c["state"]:9s} {str(c["fresh"]):6s} {age:>9s} '
                  f'{_flow(c["last_command"]):>13s}  {c["topic"]}')
        _print_nodes(diags)
        return 0
    finally:
        client.close()
