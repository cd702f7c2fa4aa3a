"""BagWriter output read back by mcap, mcap_ros2 and rosbags; schema text; info; bad input."""
import hashlib
import json
import os
import subprocess

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sensor_msgs.msg import Temperature
from std_msgs.msg import Float64

from test_bag_support import BIN
from thermal_mgmt.bag import BagWriter, open_bag
from thermal_mgmt.bag.qos import profile_to_dict
from thermal_mgmt.cli import main as cli_main

T0 = 1_700_000_000_000_000_000
N = 20
QOS = [profile_to_dict(QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))]
SHARE = os.path.join(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0], 'share')


def _diag(i):
    return DiagnosticArray(status=[DiagnosticStatus(
        level=bytes([i % 3]), name=f'pump{i}', message='ok',
        values=[KeyValue(key='flow', value=str(i * 0.5))])])


@pytest.fixture(scope='module')
def bag_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run1'
    with BagWriter(path) as bag:
        bag.add_topic('/f', 'std_msgs/msg/Float64', QOS)
        bag.add_topic('/t', 'sensor_msgs/msg/Temperature', QOS)
        bag.add_topic('/d', 'diagnostic_msgs/msg/DiagnosticArray', QOS)
        for i in range(N):
            t = T0 + i * 10_000_000
            bag.write_message('/f', Float64(data=i * 1.5), t, t - 100)
            bag.write_message('/t', Temperature(temperature=80.0 + i, variance=0.1), t + 1)
            bag.write_message('/d', _diag(i), t + 2)
    return path


def _check_values(by_topic):
    assert [m.data for m in by_topic['/f']] == [i * 1.5 for i in range(N)]
    assert [m.temperature for m in by_topic['/t']] == [80.0 + i for i in range(N)]
    assert [m.status[0].name for m in by_topic['/d']] == [f'pump{i}' for i in range(N)]
    assert [m.status[0].values[0].value for m in by_topic['/d']] == [str(i * 0.5)
                                                                      for i in range(N)]


def test_layout_and_mcap_records(bag_dir):
    assert sorted(os.listdir(bag_dir)) == ['metadata.yaml', 'run1_0.mcap']
    with open(bag_dir / 'run1_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            'std_msgs/msg/Float64': 'ros2msg', 'sensor_msgs/msg/Temperature': 'ros2msg',
            'diagnostic_msgs/msg/DiagnosticArray': 'ros2msg'}
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            assert 'reliability: reliable' in channel.metadata['offered_qos_profiles']
        assert summary.statistics.message_count == 3 * N
        meta = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert 'version: 9' in meta[0].metadata['serialized_metadata']
        by_topic = {}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append(decoded)
            if channel.topic == '/f':
                assert message.publish_time == message.log_time - 100
    _check_values(by_topic)


@pytest.mark.slow
@pytest.mark.parametrize('which', ['dir', 'file'])
def test_rosbags_reads_everything(bag_dir, which):
    store = get_typestore(Stores.ROS2_JAZZY)
    path = bag_dir if which == 'dir' else bag_dir / 'run1_0.mcap'
    with Reader(path) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {'/f': N, '/t': N, '/d': N}
        by_topic = {}
        for conn, _, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
    _check_values(by_topic)


def test_own_reader(bag_dir):
    with open_bag(bag_dir) as bag:
        assert [(t.name, t.message_count) for t in bag.topics()] == [('/d', N), ('/f', N),
                                                                     ('/t', N)]
        assert bag.start_ns == T0 and bag.end_ns == T0 + (N - 1) * 10_000_000 + 2
        by_topic = {}
        for m, msg in bag.decoded():
            by_topic.setdefault(m.topic, []).append(msg)
    _check_values(by_topic)


def _msg(pkg, name):
    with open(os.path.join(SHARE, pkg, 'msg', f'{name}.msg')) as f:
        return f.read()


def test_schema_text_of_nested_type(bag_dir):
    sep = '=' * 80 + '\n'
    expected = (_msg('diagnostic_msgs', 'DiagnosticArray')
                + '\n' + sep + 'MSG: diagnostic_msgs/DiagnosticStatus\n'
                + _msg('diagnostic_msgs', 'DiagnosticStatus')
                + '\n' + sep + 'MSG: diagnostic_msgs/KeyValue\n'
                + _msg('diagnostic_msgs', 'KeyValue')
                + '\n' + sep + 'MSG: std_msgs/Header\n' + _msg('std_msgs', 'Header')
                + '\n' + sep + 'MSG: builtin_interfaces/Time\n'
                + _msg('builtin_interfaces', 'Time'))
    with open(bag_dir / 'run1_0.mcap', 'rb') as f:
        schemas = make_reader(f).get_summary().schemas.values()
    text = next(s.data.decode() for s in schemas if s.name.endswith('DiagnosticArray'))
    assert text == expected


def test_info_text_and_json(bag_dir, capsys):
    assert cli_main(['bag', 'info', str(bag_dir)]) == 0
    out = capsys.readouterr().out
    assert 'Storage id:        mcap' in out and 'Messages:          60' in out
    assert 'Topic: /t | Type: sensor_msgs/msg/Temperature | Count: 20 | ' \
           'Serialization Format: cdr' in out
    assert cli_main(['bag', 'info', str(bag_dir / 'run1_0.mcap'), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['message_count'] == 60 and info['duration_ns'] == (N - 1) * 10_000_000 + 2
    assert {t['name']: t['count'] for t in info['topics']} == {'/d': N, '/f': N, '/t': N}


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
@pytest.mark.parametrize('case', ['not_mcap', 'truncated', 'missing'])
def test_bad_input_is_one_line_exit_2(bag_dir, tmp_path, case):
    if case == 'not_mcap':
        target = tmp_path / 'x.mcap'
        target.write_text('hello\n')
        expected = 'not an MCAP file'
    elif case == 'truncated':
        target = tmp_path / 'cut_0.mcap'
        data = (bag_dir / 'run1_0.mcap').read_bytes()
        target.write_bytes(data[:len(data) // 2])
        expected = 'thermal-mgmt bag recover'
    else:
        target = tmp_path / 'nowhere'
        expected = 'does not exist'
    before = _digest(target) if target.exists() else None
    for argv in (['bag', 'info', str(target)], ['play', str(target)]):
        run = subprocess.run([os.path.join(BIN, 'thermal-mgmt'), *argv], capture_output=True,
                             text=True, timeout=30)
        assert run.returncode == 2, run.stderr
        assert run.stdout == '' and len(run.stderr.splitlines()) == 1
        assert expected in run.stderr and 'Traceback' not in run.stderr
    assert (_digest(target) if target.exists() else None) == before


def test_reads_foreign_bag_and_lists_unknown_types(tmp_path, capsys):
    """A bag by another rosbag2 writer (rosbags) with a type not installed here."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from thermal_mgmt.bag import UnknownTypeError

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('int32 x', 'foo_msgs/msg/Bar'))
    path = tmp_path / 'foreign'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        known = writer.add_connection('/f', 'std_msgs/msg/Float64', typestore=store)
        unknown = writer.add_connection('/bar', 'foo_msgs/msg/Bar', typestore=store)
        for i in range(5):
            writer.write(known, T0 + i, store.serialize_cdr(
                store.types['std_msgs/msg/Float64'](data=float(i)), 'std_msgs/msg/Float64'))
            writer.write(unknown, T0 + i, store.serialize_cdr(
                store.types['foo_msgs/msg/Bar'](x=i), 'foo_msgs/msg/Bar'))
    with open_bag(path) as bag:
        assert [(t.name, t.type, t.message_count) for t in bag.topics()] == [
            ('/bar', 'foo_msgs/msg/Bar', 5), ('/f', 'std_msgs/msg/Float64', 5)]
        assert [msg.data for _, msg in bag.decoded(['/f'])] == [0.0, 1.0, 2.0, 3.0, 4.0]
        assert len(list(bag.messages(['/bar']))) == 5
        with pytest.raises(UnknownTypeError):
            next(bag.decoded(['/bar']))
    assert cli_main(['bag', 'info', str(path)]) == 0
    assert 'Type: foo_msgs/msg/Bar | Count: 5' in capsys.readouterr().out


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_message_appender_writes_the_libraries_bytes(tmp_path, monkeypatch, compression):
    """The writer's own message path gives the file mcap's Writer.add_message gives, byte for
    byte: chunk boundaries, message indexes, statistics, summary, split files."""
    from mcap.writer import CompressionType

    from thermal_mgmt.bag import writer as bag_writer

    def write(path):
        with BagWriter(path, chunk_size=2000, max_bag_size=30_000, flush_period_s=1e9,
                       compression={'none': CompressionType.NONE,
                                    'zstd': CompressionType.ZSTD}[compression]) as bag:
            bag.add_topic('/f', 'std_msgs/msg/Float64', QOS)
            bag.add_topic('/t', 'sensor_msgs/msg/Temperature', QOS)
            for i in range(600):
                # log times out of order now and then (a late sample), publish times apart
                t = T0 + (i - 3 * (i % 7 == 0)) * 10_000_000
                bag.write_message('/f', Float64(data=i * 0.25), t, t - 1000)
                if i % 3:
                    bag.write_message('/t', Temperature(temperature=float(i)), t + 1)
        return {p.name: p.read_bytes() for p in sorted(path.glob('*.mcap'))}

    fast = write(tmp_path / 'a' / 'run')
    monkeypatch.setattr(bag_writer._MessageAppender, 'for_writer',
                        classmethod(lambda cls, writer, size: None))
    library = write(tmp_path / 'b' / 'run')
    assert len(fast) > 1 and list(fast) == list(library)
    for name in fast:
        assert fast[name] == library[name], name
