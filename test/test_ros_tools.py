"""`thermal-mgmt topic | param | record` against real nodes, checked against the bag they serve.

The graph here is `play` of the shipped sample bag (real publishers with the recorded QoS) and a
pid_controller node on its own; every figure is compared with an independent quantity: the bag's
own messages and counts, rclpy's params-file reader, the recorded bag read back.
"""
import json
import subprocess
import time

import pytest
import yaml
from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python

from conftest import REPO, cli_command, wait_for_line
from thermal_mgmt import topics
from thermal_mgmt.bag import open_bag
from thermal_mgmt.cli.record import record_selection
from thermal_mgmt.cli.ros import DISCOVERY_S

SAMPLE = REPO / 'bags' / 'sample_lap'
HEAD = topics.HEAD_TEMPERATURE
pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _cli(*args, timeout=60):
    return subprocess.run(cli_command(*args), capture_output=True, text=True, timeout=timeout,
                          cwd=REPO)


@pytest.fixture
def playing(spawned):
    """The sample bag on a loop at its recorded rate (until the test ends), once it publishes."""
    proc = spawned.start(cli_command('play', SAMPLE, '--loop', '--quiet', '--nice', '0'),
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 90
    while _cli('topic', 'echo', HEAD, '--once', '--timeout', '5').returncode != 0:
        assert proc.poll() is None and time.monotonic() < deadline, 'the player does not play'
    return proc


def _bag_facts():
    with open_bag(SAMPLE) as bag:
        types = {t.name: t.type for t in bag.topics()}
        counts = {t.name: t.message_count for t in bag.topics()}
        head = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m.temperature
                for _, m in bag.decoded([HEAD])}
        duration_s = bag.duration_ns / 1e9
    return types, counts, head, duration_s


def test_topic_list_echo_and_hz_show_what_the_bag_holds(playing):
    types, counts, head, duration_s = _bag_facts()
    listed = _cli('topic', 'list', '-t', '--json')
    assert listed.returncode == 0, listed.stderr
    listed = {t['name']: t['types'] for t in json.loads(listed.stdout)}
    for name, type_name in types.items():
        if counts[name]:
            assert listed.get(name) == [type_name], name

    once = _cli('topic', 'echo', HEAD, '--once')
    assert once.returncode == 0, once.stderr
    doc = yaml.safe_load(once.stdout.split('---')[0])
    stamp = doc['header']['stamp']['sec'] * 10**9 + doc['header']['stamp']['nanosec']
    assert doc['temperature'] == head[stamp]          # the very value of the bag, all digits
    assert list(doc) == ['header', 'temperature', 'variance']

    csv = _cli('topic', 'echo', HEAD, '--csv', '--header', '--timeout', '1')
    assert csv.returncode == 0, csv.stderr
    header, *rows = csv.stdout.splitlines()
    assert header == 'header.stamp.sec,header.stamp.nanosec,header.frame_id,temperature,variance'
    assert len(rows) > 20
    for row in rows:
        sec, nanosec, frame, temperature, variance = row.split(',')
        assert float(temperature) == head[int(sec) * 10**9 + int(nanosec)]

    hz = _cli('topic', 'hz', HEAD, '--duration', '4', '--json')
    assert hz.returncode == 0, hz.stderr
    rate = json.loads(hz.stdout)['rate_hz']
    expected = (counts[HEAD] - 1) / duration_s        # the recorded rate, played at rate 1
    assert abs(rate - expected) < 0.05 * expected, (rate, expected)


def test_topic_echo_of_nothing_is_one_line():
    result = _cli('topic', 'echo', '/no/such/topic', '--timeout', '1')
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f'thermal-mgmt topic: error: /no/such/topic: no publisher within {DISCOVERY_S:g} s '
        '(see `thermal-mgmt topic list`)']


@pytest.fixture
def pid_node(spawned):
    """A pid_controller node alone, once its parameter services answer."""
    proc = spawned.start([*cli_command()[:2], 'thermal_mgmt.nodes.pid_controller'],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while _cli('param', 'list', '/pid_controller').returncode != 0:  # each waits 10 s
        assert proc.poll() is None and time.monotonic() < deadline, 'no pid_controller'
    return proc


def test_param_get_set_dump_through_the_nodes_own_checks(pid_node, tmp_path):
    node, gain = '/pid_controller', 'control.pid.kp_kg_k_s'
    names = json.loads(_cli('param', 'list', node, '--json').stdout)
    assert gain in names and 'control.period_s' in names
    before = json.loads(_cli('param', 'get', node, gain, '--json').stdout)
    assert before < 0

    # a positive kP is outside the model's bound (kP <= 0): rclpy's range check refuses it
    refused = _cli('param', 'set', node, gain, '5')
    assert refused.returncode == 2
    assert 'out of range' in refused.stderr and len(refused.stderr.strip().splitlines()) == 1
    assert json.loads(_cli('param', 'get', node, gain, '--json').stdout) == before
    # read-only at run time: the control period
    fixed = _cli('param', 'set', node, 'control.period_s', '0.02')
    assert fixed.returncode == 2 and 'read-only' in fixed.stderr.lower(), fixed.stderr

    # an integer for a double parameter is taken as that double (as the params-files)
    assert _cli('param', 'set', node, gain, '-2').returncode == 0
    assert json.loads(_cli('param', 'get', node, gain, '--json').stdout) == -2.0

    out = tmp_path / 'pid.yaml'
    dumped = _cli('param', 'dump', node, '-o', out)
    assert dumped.returncode == 0, dumped.stderr
    # rclpy's own params-file reader takes it back, every value as `param get` gives it
    back = {name: parameter_value_to_python(p.value)
            for name, p in parameter_dict_from_yaml_file(str(out)).items()}
    assert set(back) == set(names)
    for name in (gain, 'control.target_k', 'control.pid.anti_windup', 'engine.area_ratio_chi'):
        assert back[name] == json.loads(_cli('param', 'get', node, name, '--json').stdout)


def test_record_splits_and_selects_like_ros2_bag_record(playing, spawned, tmp_path):
    bag_dir = tmp_path / 'rec'
    proc = spawned.start(cli_command('record', '-a', '-x', '/diagnostics|/engine/.*',
                                     '--exclude-topics', topics.PUMP_FLOW,
                                     '-d', '1', '-o', bag_dir))
    wait_for_line(proc.stderr, f'recording into {bag_dir}', 30)
    wait_for_line(proc.stderr, topics.PUMP_COMMAND, 30)      # subscribed to the bag's topics
    time.sleep(3.5)    # record more than three 1 s files' worth
    proc.send_signal(2)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err[-2000:]
    assert b'recorded' in out
    with open_bag(bag_dir) as bag:
        recorded = {t.name: t.message_count for t in bag.topics()}
        assert len(bag.files) >= 3                        # 1 s files over more than 3 s
        assert topics.PUMP_COMMAND in recorded and recorded[topics.PUMP_COMMAND] > 100
        assert not any(n.startswith('/engine/') for n in recorded)
        assert topics.DIAGNOSTICS not in recorded and topics.PUMP_FLOW not in recorded
        assert '/recorder/counts' not in recorded
    # the independent reader: rosbags opens the split bag and counts the same messages
    from rosbags.rosbag2 import Reader
    with Reader(bag_dir) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == recorded


def test_record_needs_a_selection_and_a_free_directory(tmp_path):
    nothing = _cli('record', '-o', tmp_path / 'x')
    assert nothing.returncode == 2 and 'say what to record' in nothing.stderr
    bad = _cli('record', '-e', '[', '-o', tmp_path / 'y')
    assert bad.returncode == 2 and '--regex' in bad.stderr
    taken = _cli('record', '-a', '-o', SAMPLE)
    assert taken.returncode == 2 and 'already holds a bag' in taken.stderr
    assert len(taken.stderr.strip().splitlines()) == 1


def test_record_selection_regexes():
    class Args:
        topics, more_topics, all, regex = ['/a.b'], ['/c'], False, None
        exclude_regex, exclude_topics = '/x.*', ['/y+']
    include, exclude = record_selection(Args)
    assert include == r'/a\.b|/c' and exclude == r'/y\+|/x.*'
