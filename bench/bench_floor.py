"""What rclpy and Fast DDS allow on this machine: lock-step rings of bare nodes, no model work.

    .venv/bin/python bench/bench_floor.py [--steps 5000] [--json]
    .venv/bin/python bench/bench_floor.py --graph [--layouts per-node,single,lockstep] [--laps 1]

A ring of N nodes passes one std_msgs/Float64 around (node i subscribes /floor_ring_i, publishes
/floor_ring_{i+1}), reliable, depth 100, EventsExecutor spun with spin_once, parameter services
and rosout off: one trip round the ring is one lock-step step. The nodes are grouped into
processes like the graph's (one node each, all in one, or any grouping); the real-time factor is
steps/s at a 10 ms step.

`--graph`: for each process layout of the graph (`run --processes`), the bare ring of its
critical path (plant -> active controller -> manager -> pump -> plant) with the same nodes in
the same processes, so the same process hops per step, then the graph's lock-step lap in that
layout (`run_graph`, recorder on): the graph's real-time factor over the ring's, in one run, and
the lap from the call to its last step (start-up included). The graph does more per step than
the bare ring (about 10 messages and 20 deliveries, the bag, the model), so the ring bounds it
from above.

`--breakdown`: where a lock-step step's time goes beyond the bare ring, per layout, as ratios
of one call. Rings built up towards the graph: the bare 4-node ring; the same with a sink node
that subscribes every ring topic where the graph's recorder runs (one more delivery per
message); with each node's model call (plant step, PID step, pump step); the 3-node ring
without the manager's hop. Then the graph's lock-step run (`--max-steps` steps of ff_pid)
without the recorder, with it, and `pid` without the feed-forward node and the recorder.

`--against TREE`: the graph's lock-step run of this tree and of another checkout, in turns in
fresh processes, per layout: CPU per step, real-time factor and their ratios pair by pair.

`--messages`: CPU per message of the paths a step takes about ten times (publish, delivery,
the recorder's take, the bag write), the graph's own against rclpy's and mcap's, in turns.

`--profile`: cProfile of the graph's lock-step run in one process (`single`), the time per step
grouped by what it is (executor and DDS delivery, publish, recorder, model, node code).
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common

DT_S = 0.01
_QOS_DEPTH = 100
# the graph's lock-step critical path, in ring order
RING = ('engine_plant', 'CONTROLLER', 'controller_manager', 'pump_actuator')


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def _model_work(role):
    """The model call of ring node `role` (RING's names) per step, as the graph's node makes it."""
    from thermal_mgmt import paths
    from thermal_mgmt.model import params as mparams
    from thermal_mgmt.model import physics
    from thermal_mgmt.model.factory import make_plant
    from thermal_mgmt.model.switching import PidCandidate
    config = mparams.load_config(paths.default_config_path())
    dt, pump, flow = config.control.period_s, config.pump, config.initial_flow_kg_s
    speed = config.combustion.speed_rpm[0]
    if role == 'engine_plant':
        plant = make_plant(config, 'lumped')
        return lambda x: plant.step(flow, speed, True, dt).temperature_k
    if role == 'CONTROLLER':
        pid = PidCandidate(config.control.pid, pump.min_flow_kg_s, pump.max_flow_kg_s, True, flow)
        return lambda x: pid.step(True, flow, config.control.target_k, 360.0, dt, flow)
    if role == 'pump_actuator':
        limits = (pump.time_constant_s, pump.min_flow_kg_s, pump.max_flow_kg_s)
        return lambda x: physics.pump_step(flow, flow, dt, *limits)
    return None


def _cpu_s(pids):
    """User + system CPU of these processes (every thread), s; gone ones count 0."""
    import psutil
    total = 0.0
    for pid in pids:
        try:
            t = psutil.Process(pid).cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += t.user + t.system
    return total


def _ring_node(i, n, work=False):
    """Node i of an n-ring: forwards every message, +1 (after its model call with `work`)."""
    import rclpy
    from std_msgs.msg import Float64
    node = rclpy.create_node(f'floor_ring_{i}', start_parameter_services=False,
                             enable_rosout=False)
    pub = node.create_publisher(Float64, f'/floor_ring_{(i + 1) % n}', _qos())
    out = Float64()
    counter = {'k': 0}
    call = _model_work(_roles(n)[i]) if work else None

    def forward(msg):
        counter['k'] += 1
        if call is not None:
            call(msg.data)
        out.data = msg.data + 1.0
        pub.publish(out)
    node.create_subscription(Float64, f'/floor_ring_{i}', forward, _qos())
    return node, pub, counter


def _roles(n):
    """The graph's node each index of an n-ring stands for (4: RING; 3: without the manager)."""
    if n == len(RING):
        return RING
    if n == len(RING) - 1:
        return tuple(r for r in RING if r != 'controller_manager')
    return ('',) * n


def _sink_node(n):
    """A node that takes every ring topic (the recorder's one extra delivery per message)."""
    import rclpy
    from std_msgs.msg import Float64
    node = rclpy.create_node('floor_sink', start_parameter_services=False, enable_rosout=False)
    for i in range(n):
        node.create_subscription(Float64, f'/floor_ring_{i}', lambda m: None, _qos())
    return node


def _spin_rounds(executor, counter, rounds, pub, timeout_s=60.0, lost_s=2.0):
    """Spin until `counter['k']` reaches `rounds`. A round takes milliseconds: no progress for
    `lost_s` means the token was lost (a member that matched its neighbour late), so a new one
    goes in; there is never more than one in flight."""
    from std_msgs.msg import Float64
    end = time.monotonic() + timeout_s
    last, since = counter['k'], time.monotonic()
    while counter['k'] < rounds:
        now = time.monotonic()
        if now > end:
            raise RuntimeError(f'ring made {counter["k"]} of {rounds} rounds in {timeout_s} s')
        if counter['k'] != last:
            last, since = counter['k'], now
        elif now - since > lost_s:
            print(f'bench_floor: token lost after {counter["k"]} rounds, a new one sent (this '
                  f'ring\'s figure includes {lost_s} s idle)', file=sys.stderr)
            pub.publish(Float64())
            since = now
        executor.spin_once(timeout_sec=0.05)


def _spin_until(executor, predicate, timeout_s):
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            raise RuntimeError('ring did not come up / finish in time')
        executor.spin_once(timeout_sec=0.1)


def _child(members, n, flags):
    """Ring members (node indices, 'sink') in one process, until SIGTERM."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    rclpy.init()
    executor = EventsExecutor()
    for i in members:
        executor.add_node(_sink_node(n) if i == 'sink' else
                          _ring_node(int(i), n, 'work' in flags)[0])
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:   # a message still in flight when SIGTERM shut the context down
        pass
    finally:
        rclpy.try_shutdown()


def ring(groups, steps, work=False, cpu_per_step=None):
    """Steps/s of a ring whose nodes 0..n-1 run in processes `groups` (lists of indices).

    The group holding node 0 runs in this process; process hops per step = ring neighbours in
    different groups. A group may also hold 'sink' (`_sink_node`); `work`: each node makes its
    model call (`_model_work`). `cpu_per_step` ([x]): set to the CPU s per step of every
    process of the ring.
    """
    cpu_per_step = [0.0] if cpu_per_step is None else cpu_per_step
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    n = sum(i != 'sink' for g in groups for i in g)
    flags = 'work' if work else '-'
    home = next(g for g in groups if 0 in g)
    children = [subprocess.Popen([sys.executable, __file__, '--child', ','.join(map(str, g)),
                                  str(n), flags]) for g in groups if g is not home]
    rclpy.init()
    try:
        executor = EventsExecutor()
        nodes = {i: _ring_node(i, n, work) for i in home if i != 'sink'}
        for node, _, _ in nodes.values():
            executor.add_node(node)
        if 'sink' in home:
            executor.add_node(_sink_node(n))
        node, _, counter = nodes[0]
        pub = nodes[n - 1][1] if n - 1 in nodes else node.create_publisher(
            Float64, '/floor_ring_0', _qos())
        _spin_until(executor, lambda: all(
            node.count_publishers(f'/floor_ring_{i}')
            and node.count_subscribers(f'/floor_ring_{i}') for i in range(n)), 30)
        # One token goes round. Discovery is seen before every member has matched its
        # neighbour, so a token can be lost: kick again until one has made it round.
        for _ in range(15):
            pub.publish(Float64())
            try:
                _spin_until(executor, lambda: counter['k'] >= 1, 2)
                break
            except RuntimeError:
                continue
        pids = [os.getpid()] + [c.pid for c in children]
        start, cpu0 = counter['k'], _cpu_s(pids)
        t0 = time.perf_counter()
        _spin_rounds(executor, counter, start + steps, pub)
        wall = time.perf_counter() - t0
        cpu_per_step[0] = (_cpu_s(pids) - cpu0) / (counter['k'] - start)
        return steps / wall
    finally:
        rclpy.try_shutdown()
        for child in children:
            child.terminate()
        for child in children:
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()


def process_hops(groups):
    """Ring neighbours in different processes (the hops per step)."""
    where = {i: gi for gi, g in enumerate(groups) for i in g}
    n = len(where)
    return sum(where[i] != where[(i + 1) % n] for i in range(n))


def ring_groups(plan):
    """The graph plan's critical path as ring-index groups: which ring nodes share a process."""
    group_of = {s.name: gi for gi, g in enumerate([plan.in_launcher] + plan.groups) for s in g}
    groups = {}
    for i, name in enumerate(ring_names(plan)):
        groups.setdefault(group_of[name], []).append(i)
    return list(groups.values())


def graph_lap(layout, controller, laps, record=True, max_steps=None):
    """The graph's lock-step run in `layout`: run factor and the lap from the call to its end."""
    from thermal_mgmt.graph.launcher import RunOptions, run_graph
    bag = Path(tempfile.mkdtemp(prefix='bench_floor_')) / 'lockstep'
    went, cpu = [], []

    def started(run):
        went.append(time.monotonic())
        cpu.append(_cpu_s([os.getpid()] + list(run.processes.pids().values())))

    def finished(run):
        cpu.append(_cpu_s([os.getpid()] + list(run.processes.pids().values())))
    t0 = time.monotonic()
    result = run_graph(RunOptions(controller=controller, lockstep=True, laps=laps,
                                  processes=layout, bag_dir=str(bag), record=record,
                                  max_steps=max_steps, quiet=True, on_started=started,
                                  on_finished=finished))
    shutil.rmtree(bag.parent, ignore_errors=True)
    sim = result.info['simulated_s']
    # from the call to the lap's last step: planning, start-up and run (the stop and the
    # metrics from the bag come after it)
    to_lap_end = (went[0] - t0 + result.run_s) if went else None
    return {'ok': result.ok, 'crashed': result.crashed,
            'rtf_run': sim / result.run_s if result.run_s else None,
            'to_lap_end_s': to_lap_end, 'startup_s': went[0] - t0 if went else None,
            'run_s': result.run_s,
            # CPU of every process per step (the drain after the last step included)
            'cpu_us_per_step': (cpu[1] - cpu[0]) / result.info['steps'] * 1e6
            if len(cpu) == 2 else None,
            'simulated_s': sim,
            'processes': len(result.info['process_groups']) + bool(result.info['in_launcher'])}


def compare_graph(layouts, controller, laps, steps):
    """Rows of bare ring vs graph per layout."""
    from thermal_mgmt.graph.options import RunOptions
    from thermal_mgmt.graph.plan import GraphPlan
    rows = []
    for layout in layouts:
        plan = GraphPlan(RunOptions(controller=controller, lockstep=True, laps=laps,
                                    processes=layout, record=False))
        groups = ring_groups(plan)
        floor = ring(groups, steps) * DT_S
        graph = graph_lap(layout, controller, laps)
        rows.append({'layout': layout, 'process_hops': process_hops(groups),
                     'ring_groups': groups, 'ring_rtf': floor, **graph,
                     'ratio': graph['rtf_run'] / floor if graph['rtf_run'] else None})
    return rows


def _with_sink(plan, groups):
    """`groups` with the sink where the plan's recorder runs (a process of its own, or with the
    ring nodes it shares a process with)."""
    recorder = [gi for gi, g in enumerate([plan.in_launcher] + plan.groups)
                if any(s.name == 'recorder' for s in g)][0]
    names = ring_names(plan)
    group_of = {s.name: gi for gi, g in enumerate([plan.in_launcher] + plan.groups) for s in g}
    out = [list(g) for g in groups]
    for g in out:
        if group_of[names[g[0]]] == recorder:
            g.append('sink')
            return out
    return out + [['sink']]


def ring_names(plan):
    """The node names of the 4-ring, in ring order."""
    from thermal_mgmt.control import strategies
    controller = strategies.BY_NAME[plan.opts.controller].node
    return [controller if n == 'CONTROLLER' else n for n in RING]


def _without_manager(groups):
    """The 4-ring's groups as the 3-ring's (plant, controller, pump), same processes."""
    renumber = {0: 0, 1: 1, 3: 2}
    out = [[renumber[i] for i in g if i in renumber] for g in groups]
    return [g for g in out if g]


def _ring_measure(groups, steps, work=False):
    """(real-time factor, CPU us per step) of a ring, or None if it did not come up."""
    cpu = [None]
    try:
        rtf = ring(groups, steps, work, cpu) * DT_S
    except RuntimeError as exc:     # a token lost at start-up: this round has no figure
        print(f'ring {groups}: {exc}', file=sys.stderr)
        return None
    return rtf, cpu[0] * 1e6


def _graph_measure(layout, controller, record, graph_steps):
    """(real-time factor, CPU us per step) of a lock-step graph run, or None if it failed."""
    g = graph_lap(layout, controller, 1, record, graph_steps)
    if not g['ok'] and g['crashed']:
        return None
    return g['rtf_run'], g['cpu_us_per_step']


def breakdown(layouts, controller, steps, graph_steps, repeats):
    """Per layout: ring variants and graph variants, real-time factor (the best of `repeats`
    interleaved rounds: the machine is shared, the best round is the least disturbed one) and
    CPU us per step of all the variant's processes (the least)."""
    from thermal_mgmt.graph.options import RunOptions
    from thermal_mgmt.graph.plan import GraphPlan
    rows = []
    for layout in layouts:
        plan = GraphPlan(RunOptions(controller=controller, lockstep=True, laps=1,
                                    processes=layout))
        groups = ring_groups(plan)
        three = _without_manager(groups)
        row = {'layout': layout, 'process_hops': process_hops(groups),
               'ring3_hops': process_hops(three), 'rtf': {}, 'cpu_us': {}}
        variants = {
            'ring': lambda: _ring_measure(groups, steps),
            'ring+sink': lambda: _ring_measure(_with_sink(plan, groups), steps),
            'ring+model': lambda: _ring_measure(groups, steps, work=True),
            'ring3': lambda: _ring_measure(three, steps),
            'graph_norec': lambda: _graph_measure(layout, controller, False, graph_steps),
            'graph': lambda: _graph_measure(layout, controller, True, graph_steps),
            'graph_pid_norec': lambda: _graph_measure(layout, 'pid', False, graph_steps)}
        for _ in range(repeats):
            for label, measure in variants.items():
                got = measure()
                if got is None:
                    continue
                rtf, cpu = got
                row['rtf'][label] = max(row['rtf'].get(label, 0.0), rtf)
                row['cpu_us'][label] = min(row['cpu_us'].get(label, math.inf), cpu)
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


# cProfile's own time grouped by (first match wins): file or built-in name -> what it is
_PROFILE_GROUPS = (
    ('recorder and bag (take, MCAP write)', ('nodes/recorder.py', 'thermal_mgmt/bag/', '/mcap',
                                            'take_message', 'zstd', 'write')),
    ('publish (serialise, DDS write)', ('publish',)),
    ('executor (wait, take, deserialise, dispatch)', ('spin_once', 'rclpy/', 'executor')),
    ('model (plant, PID, pump, lap)', ('thermal_mgmt/model/', 'numpy', 'interp')),
    ('node code (callbacks, step inputs, manager rules)', ('thermal_mgmt/nodes/',
                                                          'thermal_mgmt/control/')),
)


def profile_single(controller, graph_steps):
    """Per-step time of the lock-step graph in one process, by group (cProfile)."""
    import cProfile
    import pstats
    profiler = cProfile.Profile()
    state = {}

    def started(_run):
        state['t0'] = time.perf_counter()
        profiler.enable()

    def finished(_run):
        profiler.disable()
        state['t1'] = time.perf_counter()
    from thermal_mgmt.graph.launcher import RunOptions, run_graph
    bag = Path(tempfile.mkdtemp(prefix='bench_floor_')) / 'lockstep'
    run_graph(RunOptions(controller=controller, lockstep=True, laps=1, processes='single',
                         bag_dir=str(bag), max_steps=graph_steps, quiet=True,
                         on_started=started, on_finished=finished))
    shutil.rmtree(bag.parent, ignore_errors=True)
    stats = pstats.Stats(profiler).stats
    groups = dict.fromkeys([g for g, _ in _PROFILE_GROUPS] + ['other'], 0.0)
    calls = {}
    for (path, _, name), (_, ncalls, tottime, _, _) in stats.items():
        where = f'{path}:{name}'
        group = next((g for g, keys in _PROFILE_GROUPS if any(k in where for k in keys)),
                     'other')
        groups[group] += tottime
        if 'thermal_mgmt/nodes/' in path:
            calls[f'{Path(path).stem}.{name}'] = ncalls / graph_steps
    total = sum(groups.values())
    return {'steps': graph_steps, 'profiled_s': state['t1'] - state['t0'],
            'us_per_step': {g: t / graph_steps * 1e6 for g, t in groups.items()},
            'share': {g: t / total for g, t in groups.items()},
            'node_calls_per_step': dict(sorted(calls.items(), key=lambda kv: -kv[1])[:16])}


def message_costs(count, rounds):
    """CPU us per message of the paths one lock-step step takes about ten times, in one process,
    each variant timed in turns (`rounds` x `count` messages; the median kept):

    publish: rclpy's publish of a Float64 / bag.cdr's encoder + publish of the bytes;
    deliver: publish + the executor's delivery to a callback, rclpy's message / bag.cdr's view
    (GraphNode.create_subscription);
    record: publish + the recorder's raw subscription and take / nodes.tap's hand-over;
    write: BagWriter.write through mcap's add_message / through the writer's own appender.
    """
    import statistics

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from thermal_mgmt.bag import BagWriter, cdr
    from thermal_mgmt.bag import writer as bag_writer
    from thermal_mgmt.nodes import tap
    rclpy.init()
    node = rclpy.create_node('bench_messages', start_parameter_services=False,
                             enable_rosout=False)
    qos = _qos()
    keep_all = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE)
    pubs = {name: node.create_publisher(Float64, f'/bench_{name}', qos)
            for name in ('plain', 'typed', 'view', 'recorded', 'tapped')}
    tap.wrap(pubs['tapped'])
    handed = []
    tap.claim('/bench_tapped', handed.append)
    got = []
    node.create_subscription(Float64, '/bench_typed', lambda m: got.append(m.data), qos)
    decode = cdr.decoder(Float64)
    node.create_subscription(Float64, '/bench_view', lambda b: got.append(decode(b).data), qos,
                             raw=True)
    taker = rclpy.create_node('bench_taker', start_parameter_services=False, enable_rosout=False)
    recorded = taker.create_subscription(Float64, '/bench_recorded', lambda m: None, keep_all,
                                         raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    time.sleep(1.0)
    msg, encode = Float64(data=1.5), cdr.encoder(Float64)
    workdir = Path(tempfile.mkdtemp(prefix='bench_messages_'))

    def publish(pub, typed):
        return lambda: pub.publish(msg if typed else encode(msg))

    def deliver(pub, typed):
        def run():
            got.clear()
            for i in range(count):
                pub.publish(msg if typed else encode(msg))
                if i % 10 == 9:
                    while len(got) <= i:
                        executor.spin_once(timeout_sec=0.1)
        return run

    def record(via_tap):
        def run():
            for i in range(count):
                (pubs['tapped'] if via_tap else pubs['recorded']).publish(msg)
                if i % 20 == 19:
                    if via_tap:
                        handed.clear()
                    while recorded.handle.take_message(recorded.msg_type, True) is not None:
                        pass
        return run

    def write(appender):
        def run():
            if not appender:
                original = bag_writer._MessageAppender.for_writer
                bag_writer._MessageAppender.for_writer = classmethod(lambda cls, w, size: None)
            try:
                bag = BagWriter(Path(tempfile.mkdtemp(dir=workdir)) / 'b')
            finally:
                if not appender:
                    bag_writer._MessageAppender.for_writer = original
            bag.add_topic('/x', 'std_msgs/msg/Float64')
            data = encode(msg)
            for i in range(count):
                bag.write('/x', data, i, i)
            bag.close()
        return run

    variants = {
        'publish: rclpy message': (lambda f: lambda: [f() for _ in range(count)])(
            publish(pubs['plain'], True)),
        'publish: cdr encoder + bytes': (lambda f: lambda: [f() for _ in range(count)])(
            publish(pubs['plain'], False)),
        'publish + delivery: rclpy message': deliver(pubs['typed'], True),
        'publish + delivery: cdr encoder, view': deliver(pubs['view'], False),
        'publish + recorder: subscription, take': record(False),
        'publish + recorder: tap hand-over': record(True),
        'BagWriter.write: mcap add_message': write(False),
        'BagWriter.write: own appender': write(True),
    }
    times = {name: [] for name in variants}
    for _ in range(rounds):
        for name, run in variants.items():
            t0 = time.process_time()
            run()
            times[name].append((time.process_time() - t0) / count * 1e6)
    shutil.rmtree(workdir, ignore_errors=True)
    rclpy.try_shutdown()
    return {name: statistics.median(v) for name, v in times.items()}


def _fmt(values, digits=0):
    return '[' + ', '.join('-' if v is None else f'{v:.{digits}f}' for v in values) + ']'


_AGAINST_CODE = (
    'import json, sys; sys.path[:0] = [{root!r}, {root!r} + "/bench"]; import bench_floor; '
    'r = bench_floor.graph_lap({layout!r}, {controller!r}, 1, True, {steps}); '
    'print("RESULT " + json.dumps(r))')


def against(other, layouts, controller, steps, repeats):
    """The graph's lock-step run of this tree and of the tree `other` (a checkout of another
    revision), in turns in fresh processes: CPU us per step and real-time factor, the ratio of
    each pair (this / other) and the medians. Ratios of neighbouring runs hold on a loaded
    machine; the absolute figures do not."""
    import statistics
    trees = {'this': str(Path(__file__).resolve().parents[1]), 'other': str(Path(other).resolve())}
    rows = []
    for layout in layouts:
        got = {name: [] for name in trees}
        for i in range(repeats):
            order = list(trees) if i % 2 == 0 else list(trees)[::-1]
            for name in order:
                code = _AGAINST_CODE.format(root=trees[name], layout=layout,
                                            controller=controller, steps=steps)
                proc = subprocess.run([sys.executable, '-c', code], cwd=trees[name],
                                      capture_output=True, text=True, timeout=1800)
                line = [x for x in proc.stdout.splitlines() if x.startswith('RESULT ')]
                r = json.loads(line[0][len('RESULT '):]) if line else None
                got[name].append(r if r and r['ok'] else None)
                if got[name][-1] is None:
                    print(f'{layout} {name}: run failed {proc.stderr[-500:]}', file=sys.stderr)
        pairs = [(a['cpu_us_per_step'] / b['cpu_us_per_step'], a['rtf_run'] / b['rtf_run'])
                 for a, b in zip(got['this'], got['other']) if a and b]
        row = {'layout': layout, 'steps': steps,
               'cpu_us_per_step': {n: [r and r['cpu_us_per_step'] for r in v]
                                   for n, v in got.items()},
               'rtf': {n: [r and r['rtf_run'] for r in v] for n, v in got.items()},
               'cpu_ratio_pairs': [p[0] for p in pairs], 'rtf_ratio_pairs': [p[1] for p in pairs],
               'cpu_ratio_median': statistics.median(p[0] for p in pairs) if pairs else None,
               'rtf_ratio_median': statistics.median(p[1] for p in pairs) if pairs else None}
        rows.append(row)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--steps', type=int, default=5000)
    p.add_argument('--graph', action='store_true',
                   help='the graph in each layout against the bare ring with its process hops')
    p.add_argument('--layouts', default='per-node,single,plant_pump,lockstep',
                   help='comma-separated `run --processes` layouts (with --graph)')
    p.add_argument('--controller', default='ff_pid', help='active controller (with --graph)')
    p.add_argument('--laps', type=int, default=1, help='laps of the graph run (with --graph)')
    p.add_argument('--breakdown', action='store_true',
                   help='per layout, ring and graph variants: where a step\'s time goes')
    p.add_argument('--max-steps', type=int, default=4000,
                   help='steps of each graph run (with --breakdown)')
    p.add_argument('--profile', action='store_true',
                   help='cProfile of the graph in one process: where a step\'s time goes')
    p.add_argument('--repeats', type=int, default=3,
                   help='interleaved rounds, the best of each kept (with --breakdown)')
    p.add_argument('--against', metavar='TREE',
                   help='the graph of this tree and of TREE (another revision\'s checkout), '
                        'in turns: CPU per step and real-time factor, ratio per pair '
                        '(--layouts, --max-steps, --repeats)')
    p.add_argument('--messages', action='store_true',
                   help='CPU per message of publish, delivery, recording and bag write, the '
                        'graph\'s paths against rclpy\'s and mcap\'s (--steps messages, '
                        '--repeats rounds)')
    p.add_argument('--json', action='store_true')
    p.add_argument('--child', nargs=3, help=argparse.SUPPRESS)
    _common.add_options(p)
    args = p.parse_args()
    if args.record and not (args.messages or args.graph):
        p.error('--record: with --messages or --graph (the other modes print their figures)')
    if args.smoke:     # the bare rings, a few hundred steps each
        args.steps = 200
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.child:
        _child(args.child[0].split(','), int(args.child[1]), args.child[2])
        return 0
    if args.profile:
        print(json.dumps(profile_single(args.controller, args.max_steps), indent=2))
        return 0
    if args.messages:
        costs = message_costs(args.steps, max(args.repeats, 3))
        _common.save(args, 'bench_floor_messages', costs)
        if args.json:
            print(json.dumps(costs, indent=2))
            return 0
        for name, us in costs.items():
            print(f'{name:42s} {us:7.2f} us per message')
        return 0
    if args.against:
        rows = against(args.against, args.layouts.split(','), args.controller, args.max_steps,
                       args.repeats)
        if args.json:
            print(json.dumps(rows, indent=2))
            return 0
        for r in rows:
            cpu = r['cpu_us_per_step']
            print(f'{r["layout"]}: CPU us/step this {_fmt(cpu["this"])}, other '
                  f'{_fmt(cpu["other"])}; this/other per pair {_fmt(r["cpu_ratio_pairs"], 2)}'
                  f' (median {r["cpu_ratio_median"] or float("nan"):.2f}); real-time factor '
                  f'this/other median {r["rtf_ratio_median"] or float("nan"):.2f}', flush=True)
        return 0
    if args.breakdown:
        rows = breakdown(args.layouts.split(','), args.controller, args.steps, args.max_steps,
                         args.repeats)
        for r in rows:
            rtf, cpu = r['rtf'], r['cpu_us']
            print(f'{r["layout"]} ({r["process_hops"]} process hops; 3-ring '
                  f'{r["ring3_hops"]}): real-time factor, its ratio to the ring, CPU us/step')
            for label in rtf:
                print(f'  {label:16s} {rtf[label]:6.1f}x  {rtf[label] / rtf["ring"]:5.2f}  '
                      f'{cpu[label]:7.0f} us', flush=True)
        return 0
    if args.graph:
        rows = compare_graph(args.layouts.split(','), args.controller, args.laps, args.steps)
        _common.save(args, 'bench_floor_graph', {r['layout']: {
            key: r[key] for key in ('processes', 'process_hops', 'ring_rtf', 'rtf_run', 'ratio',
                                    'cpu_us_per_step', 'to_lap_end_s', 'startup_s', 'ok')}
            for r in rows})
        if args.json:
            print(json.dumps(rows, indent=2))
            return 0
        for r in rows:
            print(f'{r["layout"]:10s} {r["processes"]:2d} processes, {r["process_hops"]} process '
                  f'hops/step: bare ring {r["ring_rtf"]:5.1f}x, graph {r["rtf_run"]:5.1f}x = '
                  f'{r["ratio"]:.2f} of the ring; {r["simulated_s"]:g} s lap in '
                  f'{r["to_lap_end_s"]:.2f} s from the call ({r["startup_s"]:.2f} s plan and '
                  f'start-up)'
                  + ('' if r['ok'] else f'  (run not ok: {r["crashed"]})'), flush=True)
        return 0
    rows = []
    for label, groups in (('4 processes', [[0], [1], [2], [3]]),
                          ('3 processes', [[0], [1], [2]]),
                          ('8 processes', [[i] for i in range(8)]),
                          ('4 nodes in one process', [[0, 1, 2, 3]]),
                          ('10 nodes in one process', [list(range(10))])):
        rate = ring(groups, args.steps)
        n = sum(len(g) for g in groups)
        rows.append({'ring': label, 'steps_per_s': rate, 'rtf_at_10ms': rate * DT_S,
                     'us_per_hop': 1e6 / rate / n})
        if not args.json:
            r = rows[-1]
            print(f'{r["ring"]:24s} {r["steps_per_s"]:8.0f} steps/s = {r["rtf_at_10ms"]:5.1f}x '
                  f'at 10 ms, {r["us_per_hop"]:6.1f} us per hop', flush=True)
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
