"""`thermal-mgmt play` timing at the subscriber (p99 interval error <= 1 ms), topics, /clock."""
import random
import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from test_bag_support import Graph, spawn, stop

from thermal_mgmt.bag import BagWriter, open_bag
from thermal_mgmt.bag.qos import profile_to_dict

TOPIC = '/bag_play_test/f'
OTHER = '/bag_play_test/g'
T0 = 1_700_000_000 * 10**9
_ATTEMPTS = 8   # the shared machine has noisy spells of 10-20 s: runs of 3 s, retried


def _write_bag(path, count):
    """`count` messages 5..15 ms apart (irregular, so timing is really reproduced) + another topic."""
    rng = random.Random(1)
    with BagWriter(path) as bag:
        qos = [profile_to_dict(QoSProfile(depth=10))]
        bag.add_topic(TOPIC, 'std_msgs/msg/Float64', qos)
        bag.add_topic(OTHER, 'std_msgs/msg/Float64', qos)
        t = T0
        for k in range(count):
            bag.write_message(TOPIC, Float64(data=float(k)), t)
            if k % 10 == 0:
                bag.write_message(OTHER, Float64(data=float(k)), t + 1)
            t += rng.randint(5_000_000, 15_000_000)
    return path


@pytest.fixture(scope='module')
def bag_dir(tmp_path_factory):
    """3 s of messages."""
    return _write_bag(tmp_path_factory.mktemp('play') / 'src', 300)


@pytest.fixture(scope='module')
def long_bag_dir(tmp_path_factory):
    """30 s of messages: 3 s at rate 10, so a p99 at rate 10 rests on as many samples as at 1."""
    return _write_bag(tmp_path_factory.mktemp('play_long') / 'src', 3000)


@pytest.fixture
def graph():
    g = Graph('bag_play_listener')
    yield g
    g.close()


def _recorded_intervals_ns(bag_dir):
    with open_bag(bag_dir) as bag:
        return np.diff([m.log_time_ns for m in bag.messages([TOPIC])])


def _play_and_measure(graph, bag_dir, rate, expected):
    count = len(expected) + 1
    received = []
    sub = graph.node.create_subscription(
        Float64, TOPIC, lambda m: received.append((time.perf_counter_ns(), m.data)), count)
    proc = spawn(['thermal-mgmt', 'play', str(bag_dir), '--rate', str(rate),
                  '--topics', TOPIC, '--wait-subscribers', '10'])
    graph.spin_until(lambda: proc.poll() is not None, 60)
    graph.spin_for(0.1)
    code, out = stop(proc)
    graph.node.destroy_subscription(sub)
    assert code == 0, out
    assert [d for _, d in received] == [float(k) for k in range(count)]
    error_ms = np.abs(np.diff([t for t, _ in received]) - expected / rate) / 1e6
    return np.percentile(error_ms, [50, 99, 100])


@pytest.mark.parametrize('rate, bag', [(1.0, 'bag_dir'), (10.0, 'long_bag_dir')])
def test_play_timing(graph, request, rate, bag):
    """p99 of |received interval - recorded interval / rate| <= 1 ms.

    The machine is shared: another process's CPU burst preempts player, listener or a DDS
    thread for a scheduler slice (3-16 ms seen), and every message queued behind it counts;
    the playback lasts 3 s at either rate so that one such burst is not 1 % of the samples,
    and a run that still misses is repeated.
    """
    bag_dir = request.getfixturevalue(bag)
    expected = _recorded_intervals_ns(bag_dir)
    runs = []
    for _ in range(_ATTEMPTS):
        runs.append(_play_and_measure(graph, bag_dir, rate, expected))
        if runs[-1][1] <= 1.0:
            return
    pytest.fail(f'p50/p99/max interval error (ms) of each run: {runs}')


def test_play_clock_and_offset(graph, bag_dir):
    clocks, data = [], []
    graph.node.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(
            depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    graph.node.create_subscription(Float64, OTHER, lambda m: data.append(m.data), 100)
    proc = spawn(['thermal-mgmt', 'play', str(bag_dir), '--clock', '50', '--rate', '2',
                  '--topics', OTHER, '--start-offset', '1.0', '--wait-subscribers', '10'])
    graph.spin_until(lambda: proc.poll() is not None, 30)
    graph.spin_for(0.2)
    code, out = stop(proc)
    assert code == 0, out
    with open_bag(bag_dir) as bag:   # every message from 1 s into the bag on, none before
        expected = [msg.data for m, msg in bag.decoded([OTHER], log_time_order=True)
                    if m.log_time_ns >= T0 + 10**9]
    assert data == expected
    assert len(clocks) >= 10 and clocks == sorted(clocks)
    assert T0 + 10**9 <= clocks[0] <= T0 + 10**9 + 10**8
