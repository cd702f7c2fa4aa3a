"""Recorder benchmark: in-graph throughput without drops, and bag size of one 110 s lap.

    .venv/bin/python bench/bench_recorder.py [--rates 2000 5000 10000 15000] [--seconds 3]

Throughput: for each offered rate (msg/s over 10 Float64 topics), a recorder process records
publishers of this process for `--seconds`; drops = published - recorded (RELIABLE, deep
histories on both sides, so a drop means the recorder fell behind). Size: a 110 s lap of
10 topics at 100 Hz (6 Float64, 4 sensor_msgs/Temperature) written with BagWriter.
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import _common

os.environ.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import rclpy  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Temperature  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

import thermal_mgmt  # noqa: E402,F401
from thermal_mgmt.bag import BagWriter, open_bag  # noqa: E402
from thermal_mgmt.bag.qos import profile_to_dict  # noqa: E402

N_TOPICS = 10
PREFIX = '/bench'
PUB_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


def _wait_ready(node, executor, topics, timeout=20):
    seen = set()
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sub = node.create_subscription(String, '/recorder/ready',
                                   lambda m: seen.update(json.loads(m.data)['matched']), latched)
    end = time.monotonic() + timeout
    while not set(topics) <= seen and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    node.destroy_subscription(sub)
    return set(topics) <= seen


def throughput_run(node, executor, publishers, rate, seconds, workdir):
    """Offer `rate` msg/s for `seconds`; returns (published, recorded, achieved rate)."""
    bag_dir = os.path.join(workdir, f'rate_{rate}')
    proc = subprocess.Popen(
        [os.path.join(os.path.dirname(sys.executable), 'recorder'), '--ros-args',
         '-p', f'bag_dir:={bag_dir}', '-p', f'include_regex:={PREFIX}/.*'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        if not _wait_ready(node, executor, list(publishers)):
            raise RuntimeError('recorder did not subscribe')
        pubs = list(publishers.values())
        msg = Float64(data=1.0)
        published = 0
        start = time.perf_counter()
        end = start + seconds
        while (now := time.perf_counter()) < end:
            due = int((now - start) * rate)
            while published < due:
                pubs[published % len(pubs)].publish(msg)
                published += 1
            executor.spin_once(timeout_sec=0.0005)
        achieved = published / (time.perf_counter() - start)
        time.sleep(1.0)  # let the recorder drain its queues
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    with open_bag(bag_dir) as bag:
        recorded = bag.message_count
    return published, recorded, achieved


def lap_size(workdir, seconds=110.0, hz=100.0):
    """Bytes of a bag of one lap: 10 topics at `hz` for `seconds`."""
    qos = [profile_to_dict(PUB_QOS)]
    path = os.path.join(workdir, 'lap')
    count = 0
    with BagWriter(path) as bag:
        topics = [(f'{PREFIX}/f{i}', Float64) for i in range(6)] + \
                 [(f'{PREFIX}/t{i}', Temperature) for i in range(4)]
        for name, cls in topics:
            bag.add_topic(name, f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}', qos)
        t0 = time.time_ns()
        for k in range(int(seconds * hz)):
            t = t0 + int(k * 1e9 / hz)
            for name, cls in topics:
                msg = Float64(data=k * 0.1) if cls is Float64 else Temperature(temperature=90.0)
                if cls is Temperature:
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 10**9)
                bag.write_message(name, msg, t)
                count += 1
    size = sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))
    return size, count


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=int, nargs='+', default=[2000, 5000, 10000, 15000])
    parser.add_argument('--seconds', type=float, default=3.0)
    _common.add_options(parser, figures=False)
    args = parser.parse_args()
    if args.smoke:
        args.rates, args.seconds = [500], 0.5
    workdir = tempfile.mkdtemp(prefix='bench_recorder_')
    try:
        size, count = lap_size(workdir)
        print(f'lap bag: {count} messages, {size / 2**20:.2f} MiB per 110 s lap '
              f'({size / count:.1f} B/message)')
        rclpy.init()
        node = rclpy.create_node('bench_publishers')
        executor = EventsExecutor()
        executor.add_node(node)
        publishers = {f'{PREFIX}/f{i}': node.create_publisher(Float64, f'{PREFIX}/f{i}', PUB_QOS)
                      for i in range(N_TOPICS)}
        print(f'{"offered msg/s":>14} {"achieved":>9} {"published":>10} {"recorded":>9} '
              f'{"dropped":>8}')
        for rate in args.rates:
            published, recorded, achieved = throughput_run(node, executor, publishers, rate,
                                                           args.seconds, workdir)
            print(f'{rate:>14} {achieved:>9.0f} {published:>10} {recorded:>9} '
                  f'{published - recorded:>8}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == '__main__':
    main()
