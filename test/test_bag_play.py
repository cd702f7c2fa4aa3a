"""`thermal-mgmt play`: timing at the subscriber, controls through its services, /clock, offsets.

Timing bounds (docs/bags.md), player and listener under SCHED_FIFO, |received interval -
recorded interval / rate| pooled over a fixed number of runs (no retry): the median <= 0.2 ms
and the p99 <= 1 ms. The p99 is judged on the intervals during which the machine itself did not
stall: a bare SCHED_FIFO process sleeping 1 ms at a time runs alongside on each CPU (the stall
probe), and an interval in which one woke more than 1 ms late is the machine's (this shared VM
stalls such a sleeper by up to 10 ms about once a second), not the player's. At most a tenth
of the intervals may be set aside so; a machine that stalls more fails the test rather than
passing it empty.
Real-time priority is also the path where the player must not busy-wait.
"""
import json
import os
import pty
import random
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from test_bag_support import BIN, Graph, spawn, stop
from thermal_mgmt.bag import BagWriter, open_bag
from thermal_mgmt.bag.qos import profile_to_dict

TOPIC = '/bag_play_test/f'
OTHER = '/bag_play_test/g'
T0 = 1_700_000_000 * 10**9
RUNS = 2          # fixed number of timed runs per rate, pooled (no retry)
RT_PRIORITY = 80  # above the graph's ring (50-60) that other tests may run meanwhile
MEDIAN_BOUND_MS = 0.2
P99_BOUND_MS = 1.0
STALL_MS = 1.0            # a probe wake-up this late is a stall of the machine
MAX_STALLED_SHARE = 0.1   # of the intervals, set aside as the machine's
PLAYER = '/bag_player'

# A listener process: receive times (perf_counter ns) and values of `count` messages, as JSON.
_LISTENER = '''
import json, sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node('bag_play_listener')
count, got = int(sys.argv[2]), []
node.create_subscription(Float64, sys.argv[1],
                         lambda m: got.append((time.perf_counter_ns(), m.data)), count)
executor = EventsExecutor()
executor.add_node(node)
end = time.monotonic() + float(sys.argv[3])
while len(got) < count and time.monotonic() < end:
    executor.spin_once(timeout_sec=0.1)
print(json.dumps(got))
'''

# The stall probe, one per CPU: pinned to CPU argv[2], sleeps 1 ms at a time until SIGTERM; prints
# [[start ns, end ns], ...] of every wake-up more than STALL_MS late (perf_counter ns, the
# listener's clock). One per CPU: a stall of one virtual CPU (the host running something else on
# it) holds up only what runs there.
_PROBE = '''
import json, os, signal, sys, time
os.sched_setaffinity(0, {int(sys.argv[2])})
class Stop(Exception):
    pass
def stop(*_):
    raise Stop
signal.signal(signal.SIGTERM, stop)
late_ns, stalls = int(float(sys.argv[1]) * 1e6), []
print('ready', flush=True)
try:
    while True:
        due = time.perf_counter_ns() + 1_000_000
        time.sleep(0.001)
        woke = time.perf_counter_ns()
        if woke - due > late_ns:
            stalls.append((due, woke))
except Stop:
    pass
print(json.dumps(stalls), flush=True)
'''


def _write_bag(path, count):
    """`count` messages 5..15 ms apart (irregular: timing really reproduced) + another topic."""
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
    g = Graph('bag_play_client')
    yield g
    g.close()


def _recorded(bag_dir, topic=TOPIC):
    with open_bag(bag_dir) as bag:
        return [m.log_time_ns for m in bag.messages([topic])]


def _timed_run(bag_dir, rate, count):
    """One playback with player, listener and stall probe at SCHED_FIFO; (receive ns, values,
    stall windows ns)."""
    chrt = [shutil.which('chrt'), '-f', str(RT_PRIORITY)]
    probes = [subprocess.Popen(chrt + [sys.executable, '-c', _PROBE, str(STALL_MS), str(cpu)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True) for cpu in sorted(os.sched_getaffinity(0))]
    listener = subprocess.Popen(chrt + [sys.executable, '-c', _LISTENER, TOPIC, str(count), '60'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
    try:
        for probe in probes:
            assert probe.stdout.readline().strip() == 'ready', probe.stderr.read()
        player = subprocess.run(chrt + [os.path.join(BIN, 'thermal-mgmt'), 'play', str(bag_dir),
                                        '--rate', str(rate), '--topics', TOPIC, '--quiet',
                                        '--wait-subscribers', '10'],
                                capture_output=True, text=True, timeout=60)
        out, err = listener.communicate(timeout=30)
        stalls = []
        for probe in probes:
            probe.terminate()
            found, probe_err = probe.communicate(timeout=10)
            assert probe.returncode == 0, probe_err
            stalls += json.loads(found)
    finally:
        for proc in (listener, *probes):
            if proc.poll() is None:
                os.killpg(proc.pid, 9)
                proc.wait()
    assert player.returncode == 0, player.stdout + player.stderr
    assert listener.returncode == 0, err
    got = json.loads(out)
    return [t for t, _ in got], [v for _, v in got], stalls


def machine_stalled(times_ns, stalls):
    """Per received interval (times_ns[i], times_ns[i + 1]): True if a stall window overlaps it."""
    times = np.asarray(times_ns, dtype=np.int64)
    stalled = np.zeros(times.size - 1, dtype=bool)
    for start, end in stalls:
        # intervals [t_i, t_i+1] with t_i < end and t_i+1 > start
        first = max(int(np.searchsorted(times, start, side='right')) - 1, 0)
        last = int(np.searchsorted(times, end, side='left'))
        stalled[first:last] = True
    return stalled


def test_machine_stalled_marks_overlapping_intervals():
    times = [0, 10, 20, 30, 40]
    assert machine_stalled(times, []).tolist() == [False] * 4
    assert machine_stalled(times, [(12, 15)]).tolist() == [False, True, False, False]
    assert machine_stalled(times, [(18, 32)]).tolist() == [False, True, True, True]
    assert machine_stalled(times, [(-5, 1), (45, 50)]).tolist() == [True, False, False, False]


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which('chrt'),
                    reason='the timing bound is stated under SCHED_FIFO (needs root and chrt)')
@pytest.mark.parametrize('rate, bag', [(1.0, 'bag_dir'), (10.0, 'long_bag_dir')])
def test_play_timing_under_sched_fifo(realtime_alone_test, request, rate, bag):
    """Pooled over RUNS: median <= 0.2 ms; p99 <= 1 ms outside the machine's stalls."""
    bag_dir = request.getfixturevalue(bag)
    expected = np.diff(_recorded(bag_dir))
    errors, stalled, per_run = [], [], []
    for _ in range(RUNS):
        times, values, stalls = _timed_run(bag_dir, rate, len(expected) + 1)
        assert values == [float(k) for k in range(len(expected) + 1)]
        error_ms = np.abs(np.diff(times) - expected / rate) / 1e6
        errors.append(error_ms)
        stalled.append(machine_stalled(times, stalls))
        per_run.append(np.percentile(error_ms, [50, 99, 100]).round(3).tolist()
                       + [int(stalled[-1].sum())])
    errors, stalled = np.concatenate(errors), np.concatenate(stalled)
    facts = f'p50/p99/max (ms) and stalled intervals per run: {per_run}'
    assert np.median(errors) <= MEDIAN_BOUND_MS, f'pooled median {np.median(errors):.3f}; {facts}'
    assert stalled.mean() <= MAX_STALLED_SHARE, f'the machine stalled too often; {facts}'
    p99 = np.percentile(errors[~stalled], 99)
    print(f'rate {rate:g}: pooled p99 outside stalls {p99:.3f} ms; {facts}')   # with -s
    assert p99 <= P99_BOUND_MS, f'pooled p99 outside stalls {p99:.3f} ms; {facts}'


def _trigger(graph, name):
    client = graph.node.create_client(Trigger, f'{PLAYER}/{name}')
    assert client.wait_for_service(timeout_sec=10), name
    future = client.call_async(Trigger.Request())
    assert graph.spin_until(future.done, 10), name
    graph.node.destroy_client(client)
    return future.result()


def _set_rate(graph, value):
    client = graph.node.create_client(SetParameters, f'{PLAYER}/set_parameters')
    assert client.wait_for_service(timeout_sec=10)
    request = SetParameters.Request(parameters=[Parameter('rate', value=value).to_parameter_msg()])
    future = client.call_async(request)
    assert graph.spin_until(future.done, 10)
    graph.node.destroy_client(client)
    return future.result().results[0]


@pytest.mark.ros
@pytest.mark.slow
def test_controls_through_services(graph, long_bag_dir):
    """pause, play_next, the rate parameter, resume, toggle: every message once, in order."""
    received = []
    graph.node.create_subscription(Float64, TOPIC, lambda m: received.append(
        (time.monotonic(), m.data)), 3000)
    proc = spawn(['thermal-mgmt', 'play', str(long_bag_dir), '--topics', TOPIC,
                  '--wait-subscribers', '10'])
    try:
        assert graph.spin_until(lambda: len(received) >= 20, 30), 'playback did not start'
        assert _trigger(graph, 'pause').success
        assert _trigger(graph, 'is_paused').success
        graph.spin_for(0.3)                       # what was in flight arrives
        held = len(received)
        graph.spin_for(0.7)
        assert len(received) == held, 'messages kept coming while paused'
        for _ in range(3):
            assert _trigger(graph, 'play_next').success
        assert graph.spin_until(lambda: len(received) == held + 3, 5)
        graph.spin_for(0.3)
        assert len(received) == held + 3, 'play_next published more than one message each'
        assert _set_rate(graph, -1.0).successful is False
        assert _set_rate(graph, 4.0).successful
        assert _trigger(graph, 'resume').success
        assert not _trigger(graph, 'play_next').success    # only while paused
        start = len(received)
        assert graph.spin_until(lambda: len(received) >= start + 200, 20)
        assert _trigger(graph, 'toggle_paused').message == 'paused'
        fast = received[start + 20:start + 200]
        recorded = np.array(_recorded(long_bag_dir))
        span_recorded = (recorded[int(fast[-1][1])] - recorded[int(fast[0][1])]) / 1e9
        ratio = span_recorded / (fast[-1][0] - fast[0][0])
        assert 3.0 < ratio < 5.0, f'played at {ratio:.2f}x, asked for 4x'
        assert _trigger(graph, 'toggle_paused').message == 'playing'
        assert graph.spin_until(lambda: proc.poll() is not None, 30)
        graph.spin_for(0.2)
    finally:
        code, out = stop(proc)
    assert code == 0, out
    assert [d for _, d in received] == [float(k) for k in range(3000)]
    assert 'duration' in out and 'rate 4' in out     # the progress line (not --quiet)


@pytest.mark.ros
@pytest.mark.slow
def test_play_clock_offset_and_duration(graph, bag_dir):
    clocks, data = [], []
    graph.node.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(
            depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    graph.node.create_subscription(Float64, OTHER, lambda m: data.append(m.data), 100)
    proc = spawn(['thermal-mgmt', 'play', str(bag_dir), '--clock', '50', '--rate', '2',
                  '--topics', OTHER, '--start-offset', '1.0', '--playback-duration', '1.0',
                  '--wait-subscribers', '10', '--quiet'])
    graph.spin_until(lambda: proc.poll() is not None, 30)
    graph.spin_for(0.2)
    code, out = stop(proc)
    assert code == 0, out
    assert 'duration' not in out                   # --quiet
    with open_bag(bag_dir) as bag:
        start = bag.start_ns
        expected = [msg.data for m, msg in bag.decoded([OTHER])
                    if start + 10**9 <= m.log_time_ns <= start + 2 * 10**9]
    assert data == expected and expected
    assert len(clocks) >= 10 and clocks == sorted(clocks)
    assert T0 + 10**9 <= clocks[0] <= T0 + 10**9 + 10**8
    assert clocks[-1] <= T0 + 2 * 10**9 + 10**8


@pytest.mark.ros
@pytest.mark.slow
def test_playback_until(graph, bag_dir):
    data = []
    graph.node.create_subscription(Float64, TOPIC, lambda m: data.append(m.data), 300)
    until_s = (T0 + 500_000_000) / 1e9
    proc = spawn(['thermal-mgmt', 'play', str(bag_dir), '--rate', '5', '--topics', TOPIC,
                  '--playback-until', repr(until_s), '--wait-subscribers', '10', '--quiet'])
    graph.spin_until(lambda: proc.poll() is not None, 30)
    graph.spin_for(0.2)
    code, out = stop(proc)
    assert code == 0, out
    times = _recorded(bag_dir)
    assert data == [float(k) for k, t in enumerate(times) if t <= int(until_s * 1e9)]


@pytest.mark.ros
@pytest.mark.slow
def test_keyboard_on_a_terminal(graph, long_bag_dir):
    """Space pauses and resumes, right arrow plays one message, up arrow speeds up by 1.1."""
    received = []
    graph.node.create_subscription(Float64, TOPIC, lambda m: received.append(
        (time.monotonic(), m.data)), 3000)
    terminal, stdin = pty.openpty()
    proc = subprocess.Popen([os.path.join(BIN, 'thermal-mgmt'), 'play', str(long_bag_dir),
                             '--topics', TOPIC, '--wait-subscribers', '10', '--quiet'],
                            stdin=stdin, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    os.close(stdin)
    try:
        assert graph.spin_until(lambda: len(received) >= 20, 30), 'playback did not start'
        os.write(terminal, b' ')
        graph.spin_for(0.5)
        held = len(received)
        graph.spin_for(0.5)
        assert len(received) == held, 'space did not pause'
        os.write(terminal, b'\x1b[C')
        assert graph.spin_until(lambda: len(received) == held + 1, 5)
        os.write(terminal, b'\x1b[A' * 8 + b' ')        # 1.1^8 = 2.14x, then resume
        start = len(received)
        assert graph.spin_until(lambda: len(received) >= start + 150, 20)
        fast = received[start + 20:start + 150]
        recorded = np.array(_recorded(long_bag_dir))
        ratio = ((recorded[int(fast[-1][1])] - recorded[int(fast[0][1])]) / 1e9
                 / (fast[-1][0] - fast[0][0]))
        assert 1.6 < ratio < 2.8, f'played at {ratio:.2f}x after 8 x up arrow (2.14x)'
    finally:
        code, out = stop(proc)
        os.close(terminal)
    assert code == 130, out      # stopped with Ctrl-C (SIGINT) before the end
