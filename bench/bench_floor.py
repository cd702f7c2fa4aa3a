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
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DT_S = 0.01
_QOS_DEPTH = 100
# the graph's lock-step critical path, in ring order
RING = ('engine_plant', 'CONTROLLER', 'controller_manager', 'pump_actuator')


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=_QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def _ring_node(i, n):
    """Node i of an n-ring: forwards every message, +1."""
    import rclpy
    from std_msgs.msg import Float64
    node = rclpy.create_node(f'floor_ring_{i}', start_parameter_services=False,
                             enable_rosout=False)
    pub = node.create_publisher(Float64, f'/floor_ring_{(i + 1) % n}', _qos())
    out = Float64()
    counter = {'k': 0}

    def forward(msg):
        counter['k'] += 1
        out.data = msg.data + 1.0
        pub.publish(out)
    node.create_subscription(Float64, f'/floor_ring_{i}', forward, _qos())
    return node, pub, counter


def _spin_until(executor, predicate, timeout_s):
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            raise RuntimeError('ring did not come up / finish in time')
        executor.spin_once(timeout_sec=0.1)


def _child(members, n):
    """Ring members (node indices) in one process, until SIGTERM."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    rclpy.init()
    executor = EventsExecutor()
    for i in members:
        executor.add_node(_ring_node(i, n)[0])
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


def ring(groups, steps):
    """Steps/s of a ring whose nodes 0..n-1 run in processes `groups` (lists of indices).

    The group holding node 0 runs in this process; process hops per step = ring neighbours in
    different groups.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    n = sum(len(g) for g in groups)
    home = next(g for g in groups if 0 in g)
    children = [subprocess.Popen([sys.executable, __file__, '--child', ','.join(map(str, g)),
                                  str(n)]) for g in groups if g is not home]
    rclpy.init()
    try:
        executor = EventsExecutor()
        nodes = {i: _ring_node(i, n) for i in home}
        for node, _, _ in nodes.values():
            executor.add_node(node)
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
        start = counter['k']
        t0 = time.perf_counter()
        _spin_until(executor, lambda: counter['k'] >= start + steps, 300)
        return steps / (time.perf_counter() - t0)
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
    from thermal_mgmt.graph.candidates import CANDIDATE_NODES
    controller = CANDIDATE_NODES[plan.opts.controller][0]
    names = [controller if n == 'CONTROLLER' else n for n in RING]
    group_of = {s.name: gi for gi, g in enumerate([plan.in_launcher] + plan.groups) for s in g}
    groups = {}
    for i, name in enumerate(names):
        groups.setdefault(group_of[name], []).append(i)
    return list(groups.values())


def graph_lap(layout, controller, laps):
    """The graph's lock-step run in `layout`: run factor and the lap from the call to its end."""
    from thermal_mgmt.graph.launcher import RunOptions, run_graph
    bag = Path(tempfile.mkdtemp(prefix='bench_floor_')) / 'lockstep'
    went = []
    t0 = time.monotonic()
    result = run_graph(RunOptions(controller=controller, lockstep=True, laps=laps,
                                  processes=layout, bag_dir=str(bag),
                                  on_started=lambda run: went.append(time.monotonic())))
    shutil.rmtree(bag.parent, ignore_errors=True)
    sim = result.info['simulated_s']
    # from the call to the lap's last step: planning, start-up and run (the stop and the
    # metrics from the bag come after it)
    to_lap_end = (went[0] - t0 + result.run_s) if went else None
    return {'ok': result.ok, 'crashed': result.crashed,
            'rtf_run': sim / result.run_s if result.run_s else None,
            'to_lap_end_s': to_lap_end, 'startup_s': went[0] - t0 if went else None,
            'run_s': result.run_s,
            'simulated_s': sim,
            'processes': len(result.info['process_groups']) + bool(result.info['in_launcher'])}


def compare_graph(layouts, controller, laps, steps):
    """Rows of bare ring vs graph per layout."""
    from thermal_mgmt.graph.plan import GraphPlan, RunOptions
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


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--steps', type=int, default=5000)
    p.add_argument('--graph', action='store_true',
                   help='the graph in each layout against the bare ring with its process hops')
    p.add_argument('--layouts', default='per-node,single,plant_pump,lockstep',
                   help='comma-separated `run --processes` layouts (with --graph)')
    p.add_argument('--controller', default='ff_pid', help='active controller (with --graph)')
    p.add_argument('--laps', type=int, default=1, help='laps of the graph run (with --graph)')
    p.add_argument('--json', action='store_true')
    p.add_argument('--child', nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.child:
        _child([int(i) for i in args.child[0].split(',')], int(args.child[1]))
        return 0
    if args.graph:
        rows = compare_graph(args.layouts.split(','), args.controller, args.laps, args.steps)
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
