"""Split bags (--max-bag-size / --max-bag-duration): layout, readers, analyze/plot/replay/play.

The run's own split (`run --max-bag-duration`) is in test_live_foxglove.py's run.
"""
import json
import subprocess
import sys
import textwrap

import pytest
import yaml
from rosbags.rosbag2 import Reader
from std_msgs.msg import Float64
from test_bag_analyze import SAMPLE, cli

from test_bag_support import Graph, spawn, stop
from thermal_mgmt.analysis import lap_from_bag, run_metrics
from thermal_mgmt.bag import BagWriter, open_bag, recover_bag
from thermal_mgmt.bag.errors import TruncatedBagError
from thermal_mgmt.bag.reader import MAGIC
from thermal_mgmt.cli.bags import plot_bag

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.usefixtures('realtime_alone')]

SPLIT_S = 30.0


def _copy(source, target, **limits):
    """Rewrite a bag through BagWriter with split limits; returns the target."""
    with open_bag(source) as bag, BagWriter(target, **limits) as out:
        for t in bag.topics():
            out.add_topic(t.name, t.type, t.offered_qos_profiles, type_hash=t.type_hash)
        for m in bag.messages(log_time_order=False):
            out.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    return target


@pytest.fixture(scope='module')
def split_sample(tmp_path_factory):
    """The sample lap (113.9 s) split every 30 s of log time: 4 files."""
    return _copy(SAMPLE, tmp_path_factory.mktemp('split') / 'sample_split',
                 max_bag_duration_s=SPLIT_S)


def test_split_by_duration_layout(split_sample):
    names = [f'sample_split_{i}.mcap' for i in range(4)]
    assert sorted(p.name for p in split_sample.iterdir()) == sorted(names + ['metadata.yaml'])
    meta = yaml.safe_load((split_sample / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == names
    with open_bag(SAMPLE) as whole:
        assert info['message_count'] == whole.message_count
        assert info['duration']['nanoseconds'] == whole.duration_ns
        total = whole.message_count
    assert sum(f['message_count'] for f in info['files']) == total
    for entry in info['files']:
        assert entry['duration']['nanoseconds'] < SPLIT_S * 1e9
        with open_bag(split_sample / entry['path']) as part:   # each file opens alone
            assert part.message_count == entry['message_count']
            assert {t.name for t in part.topics()} == {t['topic_metadata']['name']
                                                        for t in info['topics_with_message_count']}
    with open_bag(split_sample) as bag:
        assert bag.message_count == total and len(bag.files) == 4
        times = [m.log_time_ns for m in bag.messages(['/engine/speed'])]
        assert times == sorted(times) and len(times) == 11400
    with Reader(split_sample) as reader:   # rosbags reads it as one bag
        assert sum(1 for _ in reader.messages()) == total


def test_split_by_size(tmp_path):
    limit = 64 * 1024
    bag_dir = tmp_path / 'sized'
    with BagWriter(bag_dir, max_bag_size=limit) as bag:
        bag.add_topic('/x', 'std_msgs/msg/Float64')
        for k in range(20000):
            bag.write_message('/x', Float64(data=float(k)), 10**9 + k * 10**6)
    with open_bag(bag_dir) as bag:
        files = bag.files
        assert [msg.data for _, msg in bag.decoded()] == [float(k) for k in range(20000)]
    assert len(files) >= 5
    sizes = [f.stat().st_size for f in files]
    # the limit counts messages and chunk data; each file's summary (about 1 KiB) comes on top
    assert all(limit / 2 < s <= limit + 4096 for s in sizes[:-1]), sizes


def test_recover_split_bag_of_a_killed_writer(tmp_path):
    bag_dir = tmp_path / 'killed'
    script = textwrap.dedent(f'''
        import os
        from std_msgs.msg import Float64
        from thermal_mgmt.bag import BagWriter
        bag = BagWriter({str(bag_dir)!r}, max_bag_duration_s=1.0)
        bag.add_topic('/x', 'std_msgs/msg/Float64')
        for k in range(350):
            bag.write_message('/x', Float64(data=float(k)), 10**9 + k * 10**7)
        bag.flush()
        os._exit(0)   # killed: the last file has no footer, there is no metadata.yaml
    ''')
    subprocess.run([sys.executable, '-c', script], check=True, timeout=60)
    files = sorted(bag_dir.glob('*.mcap'))
    assert len(files) == 4 and not (bag_dir / 'metadata.yaml').exists()
    assert files[-1].read_bytes()[-len(MAGIC):] != MAGIC
    with pytest.raises(TruncatedBagError):
        open_bag(bag_dir)
    result = recover_bag(bag_dir)
    assert result.path == bag_dir / 'killed_3.mcap' and result.backup.exists()
    with open_bag(bag_dir) as bag:
        assert [msg.data for _, msg in bag.decoded()] == [float(k) for k in range(350)]
        assert len(bag.files) == 4


def test_analyze_plot_and_replay_read_a_split_bag_as_one(split_sample, tmp_path):
    """The same metrics, figure input and replayed lap as from the one-file bag."""
    split = cli('analyze', split_sample, '--json')          # the command, once
    assert split.returncode == 0, split.stderr
    whole_metrics, _ = run_metrics(SAMPLE)
    assert json.loads(split.stdout)['metrics'] == whole_metrics
    png = tmp_path / 'split.png'
    plot_bag(split_sample, png)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # replay drives the graph from the bag's lap: the lap read from both is the same
    lap_split, info_split = lap_from_bag(split_sample, 0.01)
    lap_whole, info_whole = lap_from_bag(SAMPLE, 0.01)
    assert info_split == info_whole
    assert (lap_split.time_s == lap_whole.time_s).all()
    assert (lap_split.speed_rpm == lap_whole.speed_rpm).all()
    assert (lap_split.full_load == lap_whole.full_load).all()


def test_play_of_a_split_bag_crosses_files(split_sample):
    graph = Graph('split_play_listener')
    try:
        got = []
        graph.node.create_subscription(Float64, '/engine/speed', lambda m: got.append(m.data),
                                       12000)
        # 40 s of bag time: two file boundaries, at rate 40
        proc = spawn(['thermal-mgmt', 'play', str(split_sample), '--topics', '/engine/speed',
                      '--rate', '40', '--playback-duration', '40', '--wait-subscribers', '10',
                      '--quiet'])
        graph.spin_until(lambda: proc.poll() is not None, 60)
        graph.spin_for(0.3)
        code, out = stop(proc)
    finally:
        graph.close()
    assert code == 0, out
    with open_bag(SAMPLE) as bag:
        start = bag.start_ns
        expected = [msg.data for m, msg in bag.decoded(['/engine/speed'])
                    if m.log_time_ns <= start + 40 * 10**9]
    assert got == expected
