"""Recorder node in a subprocess on real DDS: no loss at 100 Hz, SIGKILL + recover, sim time."""
import os
import signal
import subprocess
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Temperature
from std_msgs.msg import Float64

from test_bag_support import BIN, Graph, spawn, stop
from thermal_mgmt.bag import TruncatedBagError, open_bag, recover_bag
from thermal_mgmt.cli import main as cli_main

PREFIX = '/bag_test'
TOPICS = {f'{PREFIX}/f': Float64, f'{PREFIX}/t': Temperature, f'{PREFIX}/d': DiagnosticArray}


def _message(cls, k):
    if cls is Float64:
        return Float64(data=float(k))
    if cls is Temperature:
        return Temperature(temperature=float(k))
    return DiagnosticArray(status=[DiagnosticStatus(name=str(k))])


@pytest.fixture
def graph():
    g = Graph('bag_test_publishers')
    yield g
    g.close()


def _start_recorder(graph, bag_dir, topics, *extra):
    proc = spawn(['recorder', '--ros-args', '-p', f'bag_dir:={bag_dir}',
                  '-p', f'include_regex:={PREFIX}/.*', *extra])
    if not graph.wait_recorder_ready(topics):
        _, out = stop(proc, signal.SIGKILL)
        pytest.fail(f'recorder not ready:\n{out}')
    return proc


def _publish(graph, publishers, seconds, hz=100.0, on_tick=None):
    """Publish on every publisher at `hz`; returns [(k, monotonic time)].

    Starts once every publisher has matched the recorder's reader, plus a settling time (the
    writer sees the match before the reader takes data): `~/ready` only says subscribed.
    """
    assert graph.spin_until(lambda: all(p.get_subscription_count()
                                        for p in publishers.values()), 10)
    graph.spin_for(0.2)
    sent = []
    start = time.monotonic()
    k = 0
    while (now := time.monotonic()) < start + seconds:
        if now >= start + k / hz:
            for topic, pub in publishers.items():
                pub.publish(_message(TOPICS.get(topic, Float64), k))
            if on_tick:
                on_tick(k)
            sent.append((k, now))
            k += 1
        graph.executor.spin_once(timeout_sec=0.001)
    return sent


@pytest.mark.ros
@pytest.mark.slow
def test_records_every_message_at_100hz(graph, tmp_path):
    pubs = {t: graph.node.create_publisher(cls, t, 10) for t, cls in TOPICS.items()}
    proc = _start_recorder(graph, tmp_path / 'rec', list(pubs))
    sent = _publish(graph, pubs, 2.0)
    graph.spin_for(0.5)
    code, out = stop(proc)
    assert code == 0, out
    with open_bag(tmp_path / 'rec') as bag:
        counts = {t.name: t.message_count for t in bag.topics()}
        assert counts == {t: len(sent) for t in TOPICS}
        offered = bag.topics()[0].offered_qos_profiles
        assert [(p['reliability'], p['durability']) for p in offered] == [('reliable',
                                                                            'volatile')]
        values = [msg.data for _, msg in bag.decoded([f'{PREFIX}/f'])]
        stamps = [(m.publish_time_ns, m.log_time_ns) for m in bag.messages([f'{PREFIX}/f'])]
    assert values == [float(k) for k, _ in sent]
    # publish_time is the publisher's source timestamp, log_time the receive time (wall clock):
    # sent before received, a DDS hop apart, and 10 ms apart like the publisher's ticks.
    latencies = sorted(log - pub for pub, log in stamps)
    assert latencies[0] > 0 and latencies[len(latencies) // 2] < 20_000_000
    intervals = sorted(b[0] - a[0] for a, b in zip(stamps, stamps[1:]))
    assert 8_000_000 < intervals[len(intervals) // 2] < 12_000_000
    with Reader(tmp_path / 'rec') as reader:
        assert sum(1 for _ in reader.messages()) == 3 * len(sent)


@pytest.mark.slow
@pytest.mark.ros
def test_sigkill_then_recover_keeps_all_but_last_half_second(graph, tmp_path):
    topic = f'{PREFIX}/f'
    pub = {topic: graph.node.create_publisher(Float64, topic, 10)}
    bag_dir = tmp_path / 'killed'
    proc = _start_recorder(graph, bag_dir, [topic])
    sent = _publish(graph, pub, 1.5)
    t_kill = time.monotonic()
    stop(proc, signal.SIGKILL)
    with pytest.raises(TruncatedBagError):
        open_bag(bag_dir)
    assert not (bag_dir / 'metadata.yaml').exists()
    assert cli_main(['bag', 'recover', str(bag_dir)]) == 0
    assert (bag_dir / 'killed_0.mcap.orig').exists()
    with open_bag(bag_dir) as bag:
        kept = {int(msg.data) for _, msg in bag.decoded([topic])}
    must_keep = {k for k, t in sent if t < t_kill - 0.5}
    assert must_keep and must_keep <= kept, sorted(must_keep - kept)
    with Reader(bag_dir) as reader:
        assert sum(1 for _ in reader.messages()) == len(kept)
    assert recover_bag(bag_dir).backup is None  # now complete: nothing more to repair


@pytest.mark.ros
@pytest.mark.slow
def test_log_time_on_sim_time(graph, tmp_path):
    topic = f'{PREFIX}/f'
    clock_pub = graph.node.create_publisher(Clock, '/clock', 10)
    pub = {topic: graph.node.create_publisher(Float64, topic, 10)}
    sim_start_ns = 1000 * 10**9

    def tick(k):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(sim_start_ns + k * 10**7, 10**9)
        clock_pub.publish(msg)

    proc = _start_recorder(graph, tmp_path / 'sim', [topic], '-p', 'use_sim_time:=true')
    _publish(graph, pub, 0.2)  # before any /clock: recorded at time 0, never negative
    _publish(graph, {}, 0.5, on_tick=tick)  # the recorder's clock follows /clock first
    _publish(graph, pub, 1.0, on_tick=lambda k: tick(50 + k))
    graph.spin_for(0.3)
    code, out = stop(proc)
    assert code == 0, out
    with open_bag(tmp_path / 'sim') as bag:
        stamps = [(m.log_time_ns, m.publish_time_ns) for m in bag.messages([topic])]
    early = [s for s in stamps if s[0] == 0]
    times = [log for log, _ in stamps if log != 0]
    assert early and all(publish == 0 for _, publish in early)
    assert len(times) >= 90
    assert all(sim_start_ns <= t <= sim_start_ns + 2 * 10**9 for t in times), times[:3]


@pytest.mark.ros
@pytest.mark.slow
def test_message_loss_is_counted(graph, tmp_path):
    """A stalled recorder behind a best-effort burst: the rmw reports the gap, `bag info` and
    the bag's custom data carry the count, and recorded + lost = sent."""
    topic = f'{PREFIX}/f'
    pub = graph.node.create_publisher(Float64, topic, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    proc = _start_recorder(graph, tmp_path / 'lossy', [topic])
    sent = _publish(graph, {topic: pub}, 0.3)
    os.kill(proc.pid, signal.SIGSTOP)             # the recorder stalls (DDS threads too)
    try:
        burst = 20000
        for k in range(len(sent), len(sent) + burst):   # far more than its transport buffers
            pub.publish(Float64(data=float(k)))
    finally:
        os.kill(proc.pid, signal.SIGCONT)
    total = len(sent) + burst
    # a few more after the stall, slowly: a gap is seen only when a later sample arrives
    for k in range(total, total + 20):
        pub.publish(Float64(data=float(k)))
        graph.spin_for(0.02)
    total += 20
    graph.spin_for(0.5)
    code, out = stop(proc)
    assert code == 0, out
    assert 'message(s) lost' in out
    with open_bag(tmp_path / 'lossy') as bag:
        recorded = bag.topics()[0].message_count
        lost = bag.messages_lost
    assert set(lost) == {topic} and lost[topic] > 0 and recorded < total
    assert recorded + lost[topic] == total
    info = subprocess.run([os.path.join(BIN, 'thermal-mgmt'), 'bag', 'info',
                           str(tmp_path / 'lossy')], capture_output=True, text=True, timeout=60)
    assert f'Messages lost:     {topic}: {lost[topic]}' in info.stdout, info.stdout
    # `run` turns it into a failure (exit 1, FAILED on stderr) after the recorder closed
    from thermal_mgmt.graph.launcher import _losses
    assert _losses(tmp_path / 'lossy') == [{'node': 'recorder', 'messages_lost': lost}]
