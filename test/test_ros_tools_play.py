"""`play --start-paused`, seek and set-rate through services, `--exclude`; `bag info` against
rosbag2's metadata.yaml as rosbags reads it.
"""
import json
import subprocess

import pytest
import test_bag_play
import yaml
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rosbags.rosbag2 import Reader
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from test_bag_play import OTHER, TOPIC, _recorded

from conftest import REPO, cli_command
from test_bag_support import spawn, stop

PLAYER = '/bag_player'
# the play tests' fixtures: the 3000-message bag (about 30 s, values = index), a client node
long_bag_dir = test_bag_play.long_bag_dir
graph = test_bag_play.graph
SAMPLE = REPO / 'bags' / 'sample_lap'


def _call(graph, srv_type, name, request):
    client = graph.node.create_client(srv_type, f'{PLAYER}/{name}')
    assert client.wait_for_service(timeout_sec=15), name
    future = client.call_async(request)
    assert graph.spin_until(future.done, 10), name
    graph.node.destroy_client(client)
    return future.result()


def _set(graph, name, **values):
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
    return _call(graph, SetParameters, name, request).results[0]


@pytest.mark.ros
@pytest.mark.slow
def test_start_paused_seek_and_set_rate(graph, long_bag_dir):
    bag_dir = long_bag_dir
    recorded = _recorded(bag_dir)
    received = []
    graph.node.create_subscription(Float64, TOPIC, lambda m: received.append(m.data), 3000)
    proc = spawn(['thermal-mgmt', 'play', str(bag_dir), '--topics', TOPIC, '--start-paused',
                  '--wait-subscribers', '10', '--quiet'])
    try:
        assert _call(graph, Trigger, 'is_paused', Trigger.Request()).success
        graph.spin_for(1.0)
        assert received == [], 'published while started paused'
        # seek while paused: it stays paused, at the new bag time
        reply = _set(graph, 'seek', time_ns=recorded[2000])
        assert reply.successful and json.loads(reply.reason) == {
            'bag_time_ns': recorded[2000], 'rate': 1.0, 'paused': True}
        assert not _set(graph, 'seek').successful               # no time given
        assert not _set(graph, 'set_rate', rate=0.0).successful
        reply = _set(graph, 'set_rate', rate=4.0)
        assert reply.successful and json.loads(reply.reason)['rate'] == 4.0
        assert _call(graph, Trigger, 'resume', Trigger.Request()).success
        assert graph.spin_until(lambda: len(received) >= 50, 20), 'no playback after resume'
        # a seek while playing, forward in seconds (as bag info prints times)
        reply = _set(graph, 'seek', time_s=recorded[2800] / 1e9)
        assert reply.successful
        assert graph.spin_until(lambda: proc.poll() is not None, 30), 'playback did not end'
        graph.spin_for(0.3)
    finally:
        code, out = stop(proc)
    assert code == 0, out
    # every message from the first seek on, once and in order, until the second seek; then
    # from the message at (or after) the second seek's time to the end
    jump = next(i for i in range(1, len(received)) if received[i] != received[i - 1] + 1)
    assert received[:jump] == [float(k) for k in range(2000, 2000 + jump)]
    # time_s is a double: ~0.2 us of rounding, so the first message is 2800 or the next one
    assert received[jump] in (2800.0, 2801.0)
    assert received[jump:] == [float(k) for k in range(int(received[jump]), 3000)]


def _played(args):
    result = subprocess.run(cli_command('play', *args, '--quiet', '--nice', '0'),
                            capture_output=True, text=True, timeout=120, cwd=REPO)
    assert result.returncode == 0, result.stderr
    return int(result.stdout.split()[1])


@pytest.mark.ros
@pytest.mark.slow
def test_exclude_regex_and_topics(long_bag_dir):
    bag_dir = long_bag_dir
    with Reader(bag_dir) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert _played([bag_dir, '--rate', '50', '--exclude-topics', OTHER]) == counts[TOPIC]
    assert _played([bag_dir, '--rate', '50', '-x', '/bag_play_test/[f]']) == counts[OTHER]
    assert _played([bag_dir, '--rate', '50', '--exclude', '/bag_play_test/.*']) == 0
    bad = subprocess.run(cli_command('play', bag_dir, '--exclude', '('), capture_output=True,
                         text=True, timeout=60, cwd=REPO)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


@pytest.mark.parametrize('bag', ['sample', 'split'])
def test_bag_info_is_what_rosbag2_metadata_says(bag, tmp_path):
    if bag == 'sample':
        path = SAMPLE
    else:   # several files: the bag of test_bag_split's kind
        from rclpy.qos import QoSProfile

        from thermal_mgmt.bag import BagWriter
        from thermal_mgmt.bag.qos import profile_to_dict
        path = tmp_path / 'split'
        with BagWriter(path, max_bag_duration_s=0.5) as writer:
            writer.add_topic(TOPIC, 'std_msgs/msg/Float64', [profile_to_dict(QoSProfile(depth=1))])
            for k in range(200):
                writer.write_message(TOPIC, Float64(data=float(k)), 10**18 + k * 10**7)
    result = subprocess.run(cli_command('bag', 'info', path, '--json'), capture_output=True,
                            text=True, timeout=60, cwd=REPO)
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    # rosbag2's version-9 keys, as `ros2 bag info` reads them
    assert meta['version'] == 9 and meta['storage_identifier'] == info['storage_id'] == 'mcap'
    assert meta['duration']['nanoseconds'] == info['duration_ns']
    assert meta['starting_time']['nanoseconds_since_epoch'] == info['start_ns']
    assert meta['message_count'] == info['message_count']
    assert [str(path / f) for f in meta['relative_file_paths']] == info['files']
    assert [str(path / f['path']) for f in meta['files']] == info['files']
    assert sum(f['message_count'] for f in meta['files']) == info['message_count']
    by_topic = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    for topic in info['topics']:
        entry = by_topic[topic['name']]
        assert entry['message_count'] == topic['count']
        assert entry['topic_metadata']['type'] == topic['type']
        assert entry['topic_metadata']['serialization_format'] == topic['serialization_format']
        assert entry['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    # rosbags (its own metadata parser): the same facts; its end time is exclusive (+1 ns)
    with Reader(path) as reader:
        assert reader.start_time == info['start_ns']
        assert reader.duration == info['duration_ns'] + 1
        assert reader.end_time == info['end_ns'] + 1
        assert reader.message_count == info['message_count']
        assert {c.topic: c.msgcount for c in reader.connections} == {
            t['name']: t['count'] for t in info['topics']}
    if bag == 'split':
        assert len(info['files']) >= 3
