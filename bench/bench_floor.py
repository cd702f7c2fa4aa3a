"""What rclpy and Fast DDS allow on this machine: lock-step rings of bare nodes, no model work.

    .venv/bin/python bench/bench_floor.py [--steps 5000] [--json]

A ring of N nodes passes one std_msgs/Float64 around (node i subscribes /floor_ring_i, publishes
/floor_ring_{i+1}), reliable, depth 100, EventsExecutor spun with spin_once, parameter services
and rosout off: one trip round the ring is one lock-step step. Measured as processes (one node
each, the graph's default) and as nodes in one process (`--single-process`). The real-time factor
is steps/s at a 10 ms step. The node graph does more per step than a bare ring (10 messages, 23
deliveries, the bag writer, the model), so these figures bound its lock-step speed from above.
"""
import argparse
import json
import os
import subprocess
import sys
import time

DT_S = 0.01
_QOS_DEPTH = 100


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


def single_process(n, steps):
    """Steps/s of an n-node ring in one process."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    rclpy.init()
    try:
        executor = EventsExecutor()
        ring = [_ring_node(i, n) for i in range(n)]
        for node, _, _ in ring:
            executor.add_node(node)
        _spin_until(executor, lambda: all(p.get_subscription_count() for _, p, _ in ring), 10)
        counter = ring[0][2]
        t0 = time.perf_counter()
        ring[-1][1].publish(Float64())
        _spin_until(executor, lambda: counter['k'] >= steps, 120)
        return steps / (time.perf_counter() - t0)
    finally:
        rclpy.try_shutdown()


def _child(i, n):
    """A ring member in its own process, until SIGTERM."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    rclpy.init()
    executor = EventsExecutor()
    node, _, _ = _ring_node(i, n)
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


def multi_process(n, steps):
    """Steps/s of an n-process ring (node 0 in this process)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    children = [subprocess.Popen([sys.executable, __file__, '--child', str(i), str(n)])
                for i in range(1, n)]
    rclpy.init()
    try:
        executor = EventsExecutor()
        node, pub, counter = _ring_node(0, n)
        executor.add_node(node)
        _spin_until(executor, lambda: all(
            node.count_publishers(f'/floor_ring_{i}') and node.count_subscribers(f'/floor_ring_{i}')
            for i in range(n)), 30)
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


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--steps', type=int, default=5000)
    p.add_argument('--json', action='store_true')
    p.add_argument('--child', nargs=2, type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.child:
        _child(*args.child)
        return 0
    rows = []
    for label, fn, n in (('processes', multi_process, 4), ('processes', multi_process, 8),
                         ('nodes in one process', single_process, 4),
                         ('nodes in one process', single_process, 10)):
        rate = fn(n, args.steps)
        rows.append({'ring': f'{n} {label}', 'steps_per_s': rate, 'rtf_at_10ms': rate * DT_S,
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
