"""Bag.columns (numpy columns from the chunks' bytes) against rosbags' reader and CDR decoder."""
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Temperature
from std_msgs.msg import Bool, Float64, Header, String
from test_bag_analyze import SAMPLE

from thermal_mgmt.bag import BagWriter, open_bag
from thermal_mgmt.bag.writer import CompressionType

T0 = 1_700_000_000_000_000_000
N = 700      # several chunks at the small chunk size below


def _write(path, compression, max_bag_size=0):
    """A bag of every fixed-layout type, frame ids of every length mod 8, and a String topic."""
    with BagWriter(path, compression=compression, chunk_size=4096,
                   max_bag_size=max_bag_size) as bag:
        for name, type_name in (('/f', 'std_msgs/msg/Float64'), ('/b', 'std_msgs/msg/Bool'),
                                ('/t', 'sensor_msgs/msg/Temperature'),
                                ('/h', 'std_msgs/msg/Header'), ('/s', 'std_msgs/msg/String'),
                                ('/empty', 'std_msgs/msg/Float64')):
            bag.add_topic(name, type_name)
        for i in range(N):
            t = T0 + i * 10_000_000
            stamp = {'sec': 1000 + i, 'nanosec': (i * 7_919_993) % 1_000_000_000}
            frame = 'x' * (i % 11)
            bag.write_message('/f', Float64(data=np.sin(i) * 1e3), t, t - i)
            bag.write_message('/b', Bool(data=bool(i % 3)), t + 1)
            msg = Temperature(temperature=80.0 + i / 7, variance=i * 0.01)
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp['sec'], stamp['nanosec']
            msg.header.frame_id = frame
            bag.write_message('/t', msg, t + 2)
            header = Header(frame_id=frame)
            header.stamp.sec, header.stamp.nanosec = stamp['sec'], stamp['nanosec']
            bag.write_message('/h', header, t + 3)
            if i % 50 == 0:
                bag.write_message('/s', String(data=f'event {i}'), t + 4)


def _rosbags(path):
    """{topic: [(log time, publish time or None, decoded message)]} read by rosbags."""
    store = get_typestore(Stores.ROS2_JAZZY)
    out = {}
    with AnyReader([path], default_typestore=store) as reader:
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
        for conn, log_ns, raw in reader.messages():
            out[conn.topic].append((log_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def _check(columns, expected):
    assert set(columns) == set(expected)
    for topic, rows in expected.items():
        col = columns[topic]
        assert len(col) == len(rows), topic
        assert col.log_time_ns.tolist() == [t for t, _ in rows], topic
        msgs = [m for _, m in rows]
        if col.type == 'std_msgs/msg/String':
            assert col.messages is not None and [m.data for m in col.messages] == \
                [m.data for m in msgs]
            continue
        assert col.messages is None, f'{topic}: expected the numpy path'
        if col.type in ('std_msgs/msg/Float64', 'std_msgs/msg/Bool'):
            assert col.fields['data'].tolist() == [m.data for m in msgs], topic
            continue
        headers = [m if col.type == 'std_msgs/msg/Header' else m.header for m in msgs]
        assert col.field('stamp_sec').tolist() == [h.stamp.sec for h in headers]
        assert col.field('stamp_nanosec').tolist() == [h.stamp.nanosec for h in headers]
        if col.type == 'sensor_msgs/msg/Temperature':
            assert col.fields['temperature'].tolist() == [m.temperature for m in msgs]
            assert col.fields['variance'].tolist() == [m.variance for m in msgs]


@pytest.mark.parametrize('compression', [CompressionType.NONE, CompressionType.ZSTD,
                                         CompressionType.LZ4])
def test_columns_equal_rosbags(tmp_path, compression):
    path = tmp_path / 'bag'
    _write(path, compression)
    expected = _rosbags(path)
    with open_bag(path) as bag:
        columns = bag.columns(list(expected))
        assert columns['/f'].publish_time_ns.tolist() == [T0 + i * 10_000_000 - i
                                                          for i in range(N)]
    _check(columns, expected)


def test_split_bag_is_one_column_per_topic(tmp_path):
    path = tmp_path / 'split'
    _write(path, CompressionType.NONE, max_bag_size=40_000)
    assert len(list(path.glob('*.mcap'))) > 2
    expected = _rosbags(path)
    with open_bag(path) as bag:
        _check(bag.columns(list(expected)), expected)


def test_sample_bag_fields_equal_rclpy_messages():
    """Every topic of the shipped run bag: the numpy fields are the rclpy messages' values."""
    with open_bag(SAMPLE) as bag:
        names = [t.name for t in bag.topics()]
        columns = bag.columns(names)
        by_topic = {}
        for m, msg in bag.decoded(names, log_time_order=False):
            by_topic.setdefault(m.topic, []).append((m.log_time_ns, msg))
    assert {t for t in names if by_topic.get(t)} == {t for t, c in columns.items() if len(c)}
    for topic, rows in by_topic.items():
        col = columns[topic]
        assert col.log_time_ns.tolist() == [t for t, _ in rows], topic
        if col.messages is not None:
            assert col.messages == [m for _, m in rows], topic
            continue
        for name in col.fields:
            assert col.field(name).tolist() == col.field(name).tolist()
            got = [_attr(m, name) for _, m in rows]
            assert col.fields[name].tolist() == got, (topic, name)


def _attr(msg, name):
    if name.startswith('stamp_'):
        stamp = msg.header.stamp if hasattr(msg, 'header') else msg.clock
        return getattr(stamp, name[len('stamp_'):])
    return getattr(msg, name)


def _messages_of_every_encoded_type():
    from rosgraph_msgs.msg import Clock
    out = []
    for i, frame in enumerate(['', 'a', 'abc', 'abcdefg', 'abcdefgh', 'head/exhaust_bridge']):
        msg = Temperature(temperature=120.0 + i / 3, variance=float(i))
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = 2**31 - 1 - i, 999_999_999 - i
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = i, 10_000_000 * i
        out += [msg, clock, Float64(data=-1.0 / (i + 3)), Float64(data=float('inf')),
                Bool(data=bool(i % 2))]
    return out


def test_encoders_give_what_rclpy_and_rosbags_decode():
    """bag.cdr's encoders: rclpy's deserialisation and rosbags' CDR decoder read the values back;
    the bytes are rclpy's own but for the alignment padding Fast CDR leaves unset."""
    from rclpy.serialization import deserialize_message, serialize_message

    from thermal_mgmt.bag import cdr
    store = get_typestore(Stores.ROS2_JAZZY)
    for msg in _messages_of_every_encoded_type():
        encode = cdr.encoder(type(msg))
        assert encode is not None, type(msg)
        data = encode(msg)
        assert deserialize_message(data, type(msg)) == msg
        theirs = serialize_message(msg)
        assert len(data) <= len(theirs) <= (len(data) + 3) // 4 * 4
        name = cdr.type_name(type(msg))
        decoded = store.deserialize_cdr(data, name)
        assert store.deserialize_cdr(theirs, name) == decoded
    assert cdr.encoder(String) is None and cdr.encoder(Header) is None


def test_decoders_read_what_rclpy_serialises():
    """bag.cdr's views hold the values of rclpy's message, from rclpy's bytes and from ours; a
    big-endian or short sample is left to rclpy (None)."""
    from rclpy.serialization import serialize_message

    from thermal_mgmt.bag import cdr
    for msg in _messages_of_every_encoded_type():
        decode = cdr.decoder(type(msg))
        for data in (serialize_message(msg), cdr.encoder(type(msg))(msg)):
            view = decode(data)
            if isinstance(msg, (Float64, Bool)):
                assert view.data == msg.data
            elif isinstance(msg, Temperature):
                assert (view.temperature, view.variance, view.header.frame_id) == \
                    (msg.temperature, msg.variance, msg.header.frame_id)
                assert (view.header.stamp.sec, view.header.stamp.nanosec) == \
                    (msg.header.stamp.sec, msg.header.stamp.nanosec)
            else:
                assert (view.clock.sec, view.clock.nanosec) == (msg.clock.sec, msg.clock.nanosec)
            assert decode(b'\x00\x00' + data[2:]) is None       # big-endian CDR
            assert decode(data[:4]) is None
