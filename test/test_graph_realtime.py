"""A real-time run under SCHED_FIFO: what each node got, its overrun counts, the bag's timing.

One recorded run of a 3 s lap at rate 1 with `--realtime on`; the timing figures of `analyze`
are checked against a computation of their own from the raw stamps (read with rosbags, plain
Python, no numpy and none of thermal_mgmt.analysis).
"""
import bisect
import json
import statistics
import subprocess

import pytest
from rosbags.highlevel import AnyReader

from conftest import cli_command, write_test_lap
from thermal_mgmt import realtime, topics
from thermal_mgmt.graph import ladder

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.usefixtures('realtime_alone'),
              pytest.mark.skipif(realtime.fifo_permission(60) != '',
                                 reason='SCHED_FIFO not permitted here')]

RING = ('lap_player', 'engine_plant', 'pump_actuator', 'controller_manager', 'pid_controller',
        'mechanical_pump')


@pytest.fixture(scope='module')
def rt_run(tmp_path_factory):
    """(run JSON, bag path) of one real-time run."""
    tmp = tmp_path_factory.mktemp('rt')
    lap = write_test_lap(tmp / 'lap.csv', duration_s=3.0)
    bag = tmp / 'bag'
    proc = subprocess.run(cli_command('run', '--json', '--controller', 'pid', '--laps', 1,
                                      '--lap', lap, '--bag', bag, '--realtime', 'on',
                                      '--candidates', 'pid,mechanical'),
                          capture_output=True, text=True, timeout=120, start_new_session=True)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), bag


def test_ring_runs_fifo_by_the_ladder(rt_run):
    """Every ring node's every thread is SCHED_FIFO at its rung, memory locked (read back)."""
    result, bag = rt_run
    for name in RING:
        values = result['stats'][name]['values']
        assert values['sched_policy'] == 'SCHED_FIFO', name
        assert int(values['sched_priority']) == ladder.ladder_priority(name, 50), name
        assert values['memory_locked'] == 'True', name
        assert values['threads_fifo'] == values['threads'], name
        for key in ('missed_periods', 'late_periods', 'worst_late_ms'):
            assert float(values[key]) >= 0, (name, key)
    with AnyReader([bag]) as reader:
        start = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            [c for c in reader.connections if c.topic == topics.GRAPH_START])]
    facts = json.loads(start[-1].data)['realtime']
    assert facts['policy'] == 'on'
    assert set(RING) <= set(facts['nodes'])
    assert all(facts['nodes'][n]['sched_policy'] == 'SCHED_FIFO' for n in RING)


def _percentile(values, q):
    """Linear interpolation between closest ranks (numpy's default), by hand."""
    values = sorted(values)
    pos = (len(values) - 1) * q / 100
    low = int(pos)
    high = min(low + 1, len(values) - 1)
    return values[low] + (values[high] - values[low]) * (pos - low)


def test_analyze_timing_from_raw_stamps(rt_run):
    """analyze's timing JSON = the same definitions computed from the raw stamps."""
    _, bag = rt_run
    proc = subprocess.run(cli_command('analyze', bag, '--json'), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    timing = json.loads(proc.stdout)['timing']
    stamps, answers = [], []
    with AnyReader([bag]) as reader:
        wanted = [c for c in reader.connections
                  if c.topic in (topics.HEAD_TEMPERATURE, topics.PUMP_FLOW_STAMP)]
        for conn, _, raw in reader.messages(wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp if conn.topic == topics.HEAD_TEMPERATURE else msg.stamp
            (stamps if conn.topic == topics.HEAD_TEMPERATURE else answers).append(
                stamp.sec * 10**9 + stamp.nanosec)
    stamps.sort()
    answers.sort()
    assert len(stamps) == 300 and len(answers) >= 299
    period = 10_000_000
    jitter, skipped, stale, latency = [], 0, 0, []
    for k in range(len(stamps) - 1):
        interval = stamps[k + 1] - stamps[k]
        jitter.append(abs(interval - period) / 1e6)
        if interval > 1.5 * period:
            skipped += round(interval / period) - 1
        i = bisect.bisect_left(answers, stamps[k])
        if i == len(answers) or answers[i] >= stamps[k + 1]:
            stale += 1
        if i < len(answers):
            latency.append((answers[i] - stamps[k]) / 1e6)
    missed = skipped + stale
    assert timing['missed_periods'] == missed
    assert timing['missed_pct'] == pytest.approx(100 * missed / (len(stamps) - 1 + skipped))
    assert timing['period_jitter_p50_ms'] == pytest.approx(statistics.median(jitter), abs=1e-9)
    assert timing['period_jitter_p99_ms'] == pytest.approx(_percentile(jitter, 99), abs=1e-9)
    assert timing['period_jitter_max_ms'] == pytest.approx(max(jitter), abs=1e-9)
    assert timing['sensor_to_actuator_p99_ms'] == pytest.approx(_percentile(latency, 99),
                                                                abs=1e-9)
    # a ring of four hops answers within the period in most steps, even on a shared machine
    assert statistics.median(latency) < period / 1e6
