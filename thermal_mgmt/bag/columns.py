"""A bag's topics as numpy columns, read without a Python object per message.

    with open_bag('bags/run1') as bag:
        cols = bag.columns(['/engine/heat_flow', '/engine/cylinder_head_temperature'])
        cols['/engine/heat_flow'].fields['data']              # float64 array, file order
        cols['/engine/cylinder_head_temperature'].fields['stamp_sec']

Why: the analysis of a three-lap run reads ~240 000 messages; one Python object per MCAP record
and one rclpy message per sample made that 10-20 s. Here each chunk is read (and decompressed)
once, its message index gives every record's offset, and the fields of the fixed-layout types
the graph publishes (Float64, Bool, Temperature, Header, Clock) are gathered from the chunk's
bytes with numpy. Any other type, a big-endian sample, or a sample whose size does not match its
layout is decoded by rclpy (`Column.messages`), and a file whose message indexes do not count
every message of its summary is read record by record by the mcap reader: the values are the
same either way (test_bag_columns.py compares them with `rosbags`' reader).

Order: file order (the writer's, which per topic is the recorder's receive order), as
`Bag.messages(log_time_order=False)`.
"""
import struct
from dataclasses import dataclass, field

import numpy as np
from rclpy.serialization import deserialize_message

from thermal_mgmt.bag import cdr, msgdefs
from thermal_mgmt.bag.errors import BagError

# a Message record: opcode 1, record length 8, channel id 2, sequence 4, log time 8, publish time 8
_MESSAGE_HEADER = 31
_CHUNK_OPCODE = 0x06
_MESSAGE_INDEX_OPCODE = 0x07
_CDR_LE = cdr.ENCAPSULATION[:2]   # the encapsulation kind: little-endian plain CDR
_ENCAPSULATION = cdr.HEADER_SIZE
_FIXED, _STAMPED = cdr.FIXED, cdr.STAMPED


@dataclass
class Column:
    """One topic's messages in file order: times (int64 ns) and either fields or messages."""

    topic: str
    type: str
    log_time_ns: np.ndarray
    publish_time_ns: np.ndarray
    fields: dict = field(default_factory=dict)   # {name: array} for fixed-layout types
    messages: list = None                        # rclpy messages for any other type

    def __len__(self):
        return int(self.log_time_ns.size)

    def field(self, name, dtype=None):
        """One field as an array: a numpy field, or read from the rclpy messages.

        Names as in `fields`: `data`, `temperature`, ..., and `stamp_sec` / `stamp_nanosec` for
        the header stamp (of a Header, a Clock or a stamped message).
        """
        if self.messages is None:
            values = self.fields[name]
            return values if dtype is None else values.astype(dtype)
        return np.array([_attribute(msg, name) for msg in self.messages], dtype=dtype)


def _attribute(msg, name):
    if name.startswith('stamp_'):
        stamp = (msg.header.stamp if hasattr(msg, 'header')
                 else msg.clock if hasattr(msg, 'clock') else msg.stamp)
        return getattr(stamp, name[len('stamp_'):])
    return getattr(msg, name)


def _gather(buf, starts, dtype):
    """The values of `dtype` at byte offsets `starts` of the uint8 array `buf`."""
    dtype = np.dtype(dtype)
    if not starts.size:
        return np.empty(0, dtype)
    idx = starts[:, None] + np.arange(dtype.itemsize)
    return buf[idx].view(dtype).reshape(-1)


def _fits(sizes, end):
    """Whether every sample ends at `end` (scalar or per sample), or after padding to 4 bytes.

    Some serialisers pad the CDR data to a multiple of 4 (rclpy's serialize_message does).
    """
    return bool(((sizes >= end) & (sizes <= (end + 3) // 4 * 4)).all())


def _decode_fixed(type_name, buf, data_at, sizes):
    """{field: array} of the samples at `data_at` (offsets of their CDR data), or None."""
    kind = buf[data_at[:, None] + np.arange(2)]
    if not (kind == np.frombuffer(_CDR_LE, np.uint8)).all():
        return None
    body = data_at + _ENCAPSULATION
    if type_name in _FIXED:
        layout, size = _FIXED[type_name]
        if not _fits(sizes, size):
            return None
        return {name: _gather(buf, body + offset, dtype) for name, dtype, offset in layout}
    doubles = _STAMPED[type_name]
    if (sizes < _ENCAPSULATION + 12).any():
        return None
    name_len = _gather(buf, body + 8, '<u4').astype(np.int64)
    after_name = 12 + name_len
    first_double = (after_name + 7) // 8 * 8 if doubles else after_name
    if not _fits(sizes, _ENCAPSULATION + first_double + 8 * len(doubles)):
        return None
    out = {'stamp_sec': _gather(buf, body, '<i4'), 'stamp_nanosec': _gather(buf, body + 4, '<u4')}
    for i, name in enumerate(doubles):
        out[name] = _gather(buf, body + first_double + 8 * i, '<f8')
    return out


def _chunk_bytes(stream, index):
    """The records of the chunk of a ChunkIndex, decompressed."""
    stream.seek(index.chunk_start_offset)
    record = stream.read(index.chunk_length)
    if len(record) != index.chunk_length or record[0] != _CHUNK_OPCODE:
        raise BagError(f'chunk at {index.chunk_start_offset}: not a chunk record')
    at = 1 + 8 + 8 + 8 + 8 + 4
    (name_len,) = struct.unpack_from('<I', record, at)
    at += 4 + name_len
    (data_len,) = struct.unpack_from('<Q', record, at)
    data = record[at + 8:at + 8 + data_len]
    if index.compression == 'zstd':
        import zstandard
        return zstandard.decompress(data, index.uncompressed_size)
    if index.compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    if index.compression:
        raise BagError(f'chunk at {index.chunk_start_offset}: unknown compression '
                       f'{index.compression!r}')
    return data


def _offsets(stream, index, channel_ids):
    """{channel id: record offsets in the chunk} from the chunk's message index records."""
    out = {}
    for channel_id, at in index.message_index_offsets.items():
        if channel_id not in channel_ids:
            continue
        stream.seek(at)
        head = stream.read(1 + 8 + 2 + 4)
        if len(head) != 15 or head[0] != _MESSAGE_INDEX_OPCODE:
            raise BagError(f'message index at {at}: not a message index record')
        (records_len,) = struct.unpack_from('<I', head, 11)
        entries = np.frombuffer(stream.read(records_len), dtype='<u8').reshape(-1, 2)
        out[channel_id] = entries[:, 1].astype(np.int64)
    return out


def _indexed_parts(stream, summary, wanted):
    """{topic: (type, [part])} of one file from its message indexes, or None to read it slowly.

    A part is (the file's chunks' bytes as uint8, offsets of the samples' CDR data in it, their
    sizes, log times, publish times), in file order.
    """
    channels = {cid: ch for cid, ch in summary.channels.items() if ch.topic in wanted}
    counts = summary.statistics.channel_message_counts if summary.statistics else None
    if counts is None or (channels and not summary.chunk_indexes):
        return None
    out = {}
    for cid, ch in channels.items():
        schema = summary.schemas.get(ch.schema_id)
        out.setdefault(ch.topic, (schema.name if schema else '', []))
    # the chunks that hold a wanted topic, joined into one buffer: one gather per topic
    chunks, at_by_channel, base = [], {cid: [] for cid in channels}, 0
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if not channels.keys() & index.message_index_offsets.keys():
            continue
        offsets = _offsets(stream, index, channels)
        data = _chunk_bytes(stream, index)
        for cid, at in offsets.items():
            at_by_channel[cid].append(at + base)
        chunks.append(data)
        base += len(data)
    buf = np.frombuffer(b''.join(chunks), dtype=np.uint8)
    found = {cid: sum(a.size for a in parts) for cid, parts in at_by_channel.items()}
    for topic, (_, topic_parts) in out.items():
        at = [a for cid, ch in channels.items() if ch.topic == topic for a in at_by_channel[cid]]
        at = np.sort(np.concatenate(at)) if at else np.empty(0, np.int64)
        if at.size:
            length = _gather(buf, at + 1, '<u8').astype(np.int64)
            topic_parts.append((buf, at + _MESSAGE_HEADER, length - (_MESSAGE_HEADER - 9),
                                _gather(buf, at + 15, '<u8').astype(np.int64),
                                _gather(buf, at + 23, '<u8').astype(np.int64)))
    if any(found[cid] != counts.get(cid, 0) for cid in channels):
        return None    # a message index does not cover its chunk's messages
    return out


def _record_parts(messages):
    """{topic: (type, [part])} from BagMessages (a file read record by record)."""
    rows = {}
    for m in messages:
        rows.setdefault(m.topic, (m.type, []))[1].append(m)
    out = {}
    for topic, (type_name, ms) in rows.items():
        sizes = np.array([len(m.data) for m in ms], dtype=np.int64)
        out[topic] = (type_name, [(
            np.frombuffer(b''.join(m.data for m in ms), dtype=np.uint8),
            np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.int64), sizes,
            np.array([m.log_time_ns for m in ms], dtype=np.int64),
            np.array([m.publish_time_ns for m in ms], dtype=np.int64))])
    return out


def _column(topic, type_name, parts):
    """A Column from its parts: numpy fields if every part has the type's layout, else messages."""
    log = np.concatenate([p[3] for p in parts]) if parts else np.empty(0, np.int64)
    pub = np.concatenate([p[4] for p in parts]) if parts else np.empty(0, np.int64)
    if type_name in _FIXED or type_name in _STAMPED:
        decoded = [_decode_fixed(type_name, buf, data_at, sizes)
                   for buf, data_at, sizes, _, _ in parts]
        if all(d is not None for d in decoded):
            return Column(topic, type_name, log, pub, fields={
                name: np.concatenate([d[name] for d in decoded]) if decoded
                else np.empty(0, dtype) for name, dtype in _field_types(type_name)})
    cls = msgdefs.message_class(type_name)
    return Column(topic, type_name, log, pub, messages=[
        deserialize_message(bytes(buf[a:a + s]), cls)
        for buf, data_at, sizes, _, _ in parts
        for a, s in zip(data_at.tolist(), sizes.tolist())])


def _field_types(type_name):
    """[(field name, numpy type)] of a fixed-layout type."""
    if type_name in _FIXED:
        return [(name, dtype) for name, dtype, _ in _FIXED[type_name][0]]
    return [('stamp_sec', '<i4'), ('stamp_nanosec', '<u4')] + [
        (name, '<f8') for name in _STAMPED[type_name]]


def read_columns(files, topics):
    """{topic: Column} of the `topics` present in a bag's files (see the module docstring).

    `files`: (summary, seekable binary stream, path, function returning the file's BagMessages
    of given topics), one per storage file, in order.
    """
    wanted = set(topics)
    merged = {}
    for summary, stream, path, messages in files:
        try:
            parts = _indexed_parts(stream, summary, wanted)
        except (struct.error, ValueError, IndexError, EOFError) as exc:
            raise BagError(f'{path}: unreadable message data ({exc})') from None
        if parts is None:
            parts = _record_parts(messages(sorted(wanted)))
        for topic, (type_name, topic_parts) in parts.items():
            merged.setdefault(topic, (type_name, []))[1].extend(topic_parts)
    return {topic: _column(topic, type_name, parts)
            for topic, (type_name, parts) in merged.items()}
