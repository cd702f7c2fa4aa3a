"""BagWriter: a rosbag2-layout MCAP bag, as `ros2 bag record -s mcap` writes it on Jazzy.

    with BagWriter('bags/run1') as bag:            # -> bags/run1/run1_0.mcap + metadata.yaml
        bag.add_topic('/x', 'std_msgs/msg/Float64', qos_profiles=[profile_dict])
        bag.write('/x', cdr_bytes, log_time_ns, publish_time_ns)
        bag.write_message('/x', Float64(data=1.0), log_time_ns)

Splitting (rosbag2's `--max-bag-size` / `--max-bag-duration`): with `max_bag_size` bytes or
`max_bag_duration_s` seconds of log time, a message that would take the open file past either
limit goes into the next file `<name>_1.mcap`, `<name>_2.mcap`, ... Every file is a complete MCAP
file with every schema and channel (so each one opens alone); metadata.yaml lists every file.

Loss on a crash is bounded: the open chunk is written out once it is `flush_period_s` old (on
the next write or `flush_if_due()`, which a recorder calls from a timer), so a SIGKILL loses at
most that much wall time. Closing a file writes its `rosbag2` metadata record, summary and
footer; `close()` also writes `metadata.yaml`; a killed writer leaves its open file without
footer and no metadata.yaml (see `recover`).

A write that fails (a full disk, an I/O error) ends the recording, not the bag: the writer keeps
RESERVE_BYTES of disk in a reserve file beside the bag and frees it then, cuts the open file
after its last complete chunk, appends the summary and footer there (`seal`) and writes
metadata.yaml, so the bag opens in every reader with every message written before the failure;
the write raises BagWriteError (one line: the file, the cause, what was kept), as does every
later write.
"""
import dataclasses
import errno
import os
import struct
import time
from pathlib import Path

import mcap
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message

from thermal_mgmt.bag import metadata as md
from thermal_mgmt.bag import msgdefs, qos
from thermal_mgmt.bag.errors import BagError, BagWriteError
from thermal_mgmt.bag.reader import open_bag
from thermal_mgmt.bag.seal import seal

PROFILE = 'ros2'
LIBRARY = f'thermal_mgmt.bag (rosbag2_storage_mcap layout); mcap-python {mcap.__version__}'
DEFAULT_FLUSH_PERIOD_S = 0.25
DEFAULT_CHUNK_SIZE = 1024 * 1024
# bytes a message adds to a file besides its data: its record (opcode, length, channel, sequence,
# two times: 31) and its entry in the chunk's message index (time, offset: 16)
_MESSAGE_OVERHEAD = 47
# disk kept free for closing a bag whose disk fills: the summary (schemas, channels, ~70 bytes
# per chunk: 1 MiB chunks of a day's recording) and metadata.yaml (~1 kB per topic)
RESERVE_BYTES = 512 * 1024
RESERVE_FILE = '.reserve'


# a Message record's fixed part: opcode, record length, channel id, sequence, log and publish time
_MESSAGE_RECORD = struct.Struct('<BQHIQQ')
_MESSAGE_OPCODE = 0x05


class _MessageAppender:
    """mcap-python's `Writer.add_message` without its objects per message: the same bytes.

    A recorder writes about a thousand messages a second; the library's path (a Message
    dataclass, five small writes and a seek per record) cost about as much as receiving them.
    This appends each record in one write to the library's open chunk and keeps its statistics
    and message index exactly as `add_message` does (test_bag_roundtrip.py compares the files
    byte for byte). It reaches into the writer's private state, so `for_writer` returns None for
    a library whose internals differ, and the writer then uses `add_message`.
    """

    def __init__(self, chunk_builder, statistics, finalize, chunk_size):
        self._chunk = chunk_builder
        self._stats = statistics
        self._finalize = finalize
        self._chunk_size = chunk_size

    @classmethod
    def for_writer(cls, writer, chunk_size):
        """An appender for this mcap Writer, or None (no chunking, unknown internals)."""
        chunk = getattr(writer, '_Writer__chunk_builder', None)
        stats = getattr(writer, '_Writer__statistics', None)
        finalize = getattr(writer, '_Writer__maybe_finalize_chunk', None)
        records = getattr(chunk, 'record_writer', None)
        if (chunk is None or stats is None or finalize is None
                or not hasattr(records, '_buffer') or not hasattr(chunk, 'message_indices')
                or not hasattr(chunk, 'num_messages')
                or not isinstance(getattr(stats, 'channel_message_counts', None), dict)):
            return None
        return cls(chunk, stats, finalize, chunk_size)

    def add(self, channel_id, log_time, data, publish_time):
        """As Writer.add_message(channel_id, log_time, data, publish_time, sequence=0)."""
        stats = self._stats
        if stats.message_count == 0:
            stats.message_start_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        counts = stats.channel_message_counts
        counts[channel_id] = counts.get(channel_id, 0) + 1
        stats.message_count += 1
        chunk = self._chunk
        if chunk.num_messages == 0:
            chunk.message_start_time = log_time
        elif log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id,
                                                                     records=[])
        buffer = chunk.record_writer._buffer
        index.records.append((log_time, buffer.tell()))
        chunk.num_messages += 1
        buffer.write(_MESSAGE_RECORD.pack(_MESSAGE_OPCODE, 22 + len(data), channel_id, 0,
                                          log_time, publish_time))
        buffer.write(data)
        if buffer.tell() > self._chunk_size:
            self._finalize()


def bag_file_name(bag_dir, index=0):
    """`<name>_<index>.mcap`, the storage file names rosbag2 derives from its directory."""
    return f'{Path(bag_dir).resolve().name}_{index}.mcap'


def write_metadata_from_files(bag_dir, files, custom_data=None):
    """metadata.yaml of `bag_dir` read from its complete MCAP `files`; the message count."""
    infos, topics = [], {}
    for path in files:
        with open_bag(path) as bag:
            infos.append(md.FileInfo(path.name, bag.start_ns, bag.end_ns, bag.message_count))
            for t in bag.topics():
                if t.name in topics:
                    topics[t.name].message_count += t.message_count
                else:
                    topics[t.name] = t
    md.write_metadata_file(bag_dir, md.build_metadata(infos, list(topics.values()), custom_data))
    return sum(f.message_count for f in infos)


class _FileStats:
    """What one storage file holds (the `files` entries of metadata.yaml)."""

    def __init__(self, path):
        self.path = path
        self.start_ns = None
        self.end_ns = 0
        self.count = 0
        self.topic_counts = {}

    def add(self, topic, log_time_ns):
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if log_time_ns > self.end_ns:
            self.end_ns = log_time_ns
        self.count += 1
        self.topic_counts[topic] = self.topic_counts.get(topic, 0) + 1


class BagWriter:
    """Writes one rosbag2 bag directory: one MCAP file, or several with a split limit.

    `file_name` overrides `<dir name>_0.mcap` (recover writes under a temporary directory; no
    splitting then). `max_bag_size` (bytes) and `max_bag_duration_s` (log time) are the split
    limits, 0 = none. `custom_data` (str -> str) goes into metadata.yaml as rosbag2's
    `custom_data`.
    """

    def __init__(self, bag_dir, *, flush_period_s=DEFAULT_FLUSH_PERIOD_S,
                 chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.NONE,
                 file_name=None, monotonic=time.monotonic, max_bag_size=0,
                 max_bag_duration_s=0.0):
        if max_bag_size < 0 or max_bag_duration_s < 0:
            raise BagError('split limits must be >= 0 (0 = no splitting)')
        self.bag_dir = Path(bag_dir)
        self._file_name = file_name
        first = self.bag_dir / (file_name or bag_file_name(bag_dir))
        if first.exists():
            raise BagError(f'{first} already exists; choose another bag directory')
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self._chunk_size = chunk_size
        self._compression = compression
        self._max_size = int(max_bag_size)
        self._max_duration_ns = int(max_bag_duration_s * 1e9)
        self._schemas = {}      # type name -> (encoding, text)  (registered again per file)
        self._topics = {}       # topic -> TopicInfo
        self._channel_args = {}  # topic -> (type name, channel metadata)
        self._extra_metadata = []   # (name, dict) MCAP metadata records, in every file
        self.custom_data = {}
        self._files = []        # _FileStats of every file, the open one last
        self._count = 0
        self._flush_period_s = flush_period_s
        self._monotonic = monotonic
        self._pending_since = None  # monotonic time of the oldest unflushed write
        self._unflushed_bytes = 0
        self._closed = False
        self.failure = None     # the BagWriteError's text once a write failed
        self._reserve = self.bag_dir / RESERVE_FILE
        self._guarded(self._make_reserve)
        self._guarded(self._open_file, first)

    def _make_reserve(self):
        with open(self._reserve, 'wb') as f:
            try:
                os.posix_fallocate(f.fileno(), 0, RESERVE_BYTES)
            except OSError as exc:
                if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL):
                    raise
                f.write(bytes(RESERVE_BYTES))   # a file system without fallocate

    def _guarded(self, action, *args):
        """Run a step that writes to disk; an OSError ends the recording (see module doc)."""
        if self.failure is not None:
            raise BagWriteError(self.failure)
        try:
            return action(*args)
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc):
        """Seal the open file where the last complete chunk ends; raise BagWriteError."""
        cause = exc.strerror or str(exc)
        self._reserve.unlink(missing_ok=True)
        self._closed = True
        if not self._files:
            self.failure = f'{self.bag_dir}: {cause}: nothing could be recorded'
            raise BagWriteError(self.failure) from None
        try:
            self._stream.close()   # flushing what is buffered fails again: the seal cuts it
        except (OSError, AttributeError):
            pass
        try:
            sealed = seal(self.path)
            self._write_metadata_from_files()
        except OSError as again:
            self.failure = (f'{self.path}: {cause}; the file could not be closed either '
                            f'({again.strerror or again}): `thermal-mgmt bag recover` it '
                            f'where there is room')
        else:
            self.failure = (f'{self.path}: {cause}: recording stopped; the bag is closed with '
                            f'the {sealed.message_count} messages written before (log time up '
                            f'to {sealed.end_ns / 1e9:.3f} s)')
        raise BagWriteError(self.failure) from None

    def _write_metadata_from_files(self):
        write_metadata_from_files(self.bag_dir, self.files, self.custom_data)

    def _open_file(self, path):
        self.path = path
        self._stream = open(path, 'wb')
        self._writer = Writer(self._stream, chunk_size=self._chunk_size,
                              compression=self._compression)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._append = _MessageAppender.for_writer(self._writer, self._chunk_size)
        self._stream.flush()  # a writer killed before its first chunk still leaves an MCAP file
        self._file_schemas = {}     # type name -> schema id in this file
        self._channels = {}         # topic -> channel id in this file
        self._files.append(_FileStats(path))
        for topic in self._topics:
            self._register_channel(topic)
        for name, data in self._extra_metadata:
            self._writer.add_metadata(name, data)

    def _register_channel(self, topic):
        type_name, metadata = self._channel_args[topic]
        if type_name not in self._file_schemas:
            encoding, text = self._schemas[type_name]
            self._file_schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=encoding, data=text.encode())
        info = self._topics[topic]
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding=info.serialization_format,
            schema_id=self._file_schemas[type_name], metadata=metadata)

    def _finish_file(self):
        """Metadata record, summary and footer of the open file (its own counts and times)."""
        stats = self._files[-1]
        topics = [dataclasses.replace(t, message_count=stats.topic_counts.get(t.name, 0))
                  for t in self._topics.values()]
        own = md.build_metadata([self._file_entry(stats)], topics, self.custom_data)
        self._writer.add_metadata('rosbag2', {'serialized_metadata': md.dump_metadata(own)})
        self._writer.finish()
        self._stream.close()

    @staticmethod
    def _file_entry(stats):
        return md.FileInfo(stats.path.name, stats.start_ns or 0, stats.end_ns, stats.count)

    def _split_due(self, log_time_ns, size):
        stats = self._files[-1]
        if not stats.count or self._file_name:
            return False
        if self._max_size and self._stream.tell() + self._unflushed_bytes + size \
                > self._max_size:
            return True
        return bool(self._max_duration_ns
                    and log_time_ns - stats.start_ns >= self._max_duration_ns)

    def _split(self):
        self._finish_file()
        self._pending_since = None
        self._unflushed_bytes = 0
        self._open_file(self.bag_dir / bag_file_name(self.bag_dir, len(self._files)))

    @property
    def files(self):
        """Paths of the storage files written so far, the open one last."""
        return [f.path for f in self._files]

    @property
    def topics(self):
        """TopicInfo of every topic added, with the message counts written so far."""
        return list(self._topics.values())

    def add_topic(self, name, type_name, qos_profiles=None, *, type_hash=None,
                  definition=None, definition_encoding='ros2msg', serialization_format='cdr'):
        """Register a topic (schema once per type, one channel per topic); returns the channel id.

        `qos_profiles` are rosbag2 profile dicts (see `qos.profile_to_dict`). The definition and
        type hash are looked up from the installed message files unless given.
        """
        if name in self._channels:
            raise BagError(f'topic {name} was already added to {self.path}')
        type_name = msgdefs.normalize_type_name(type_name)
        if type_name not in self._schemas:
            text = msgdefs.message_definition(type_name) if definition is None else definition
            self._schemas[type_name] = (definition_encoding if text else '', text)
        if type_hash is None:
            type_hash = msgdefs.type_hash(type_name)
        info = md.TopicInfo(name=name, type=type_name, serialization_format=serialization_format,
                            offered_qos_profiles=list(qos_profiles or []), type_hash=type_hash)
        self._topics[name] = info
        self._channel_args[name] = (type_name, {
            'offered_qos_profiles': qos.dump_profiles(info.offered_qos_profiles),
            'topic_type_hash': type_hash})
        self._guarded(self._register_channel, name)
        self._mark_pending()
        return self._channels[name]

    def add_metadata(self, name, data):
        """Add an MCAP metadata record (str -> str) to every file; `rosbag2` is reserved."""
        if name == 'rosbag2':
            raise BagError('the rosbag2 metadata record is written by close()')
        self._extra_metadata.append((name, dict(data)))
        self._guarded(self._writer.add_metadata, name, dict(data))

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """Write one serialized message; publish time defaults to the log time."""
        if topic not in self._channels:
            raise BagError(f'topic {topic} was not added to {self.path}')
        if type(data) is not bytes:
            data = bytes(data)
        if (self._max_size or self._max_duration_ns) and self._split_due(log_time_ns, len(data)):
            self._guarded(self._split)
        publish_time_ns = log_time_ns if publish_time_ns is None else publish_time_ns
        if self.failure is not None:
            raise BagWriteError(self.failure)
        try:   # the hot path: no _guarded call per message
            if self._append is not None:
                self._append.add(self._channels[topic], log_time_ns, data, publish_time_ns)
            else:
                self._writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns,
                                         data=data, publish_time=publish_time_ns)
        except OSError as exc:
            self._fail(exc)
        self._unflushed_bytes += len(data) + _MESSAGE_OVERHEAD
        self._topics[topic].message_count += 1
        self._files[-1].add(topic, log_time_ns)
        self._count += 1
        self._mark_pending()
        self.flush_if_due()

    def write_message(self, topic, msg, log_time_ns, publish_time_ns=None):
        """Serialize a ROS message (CDR) and write it."""
        self.write(topic, serialize_message(msg), log_time_ns, publish_time_ns)

    def _mark_pending(self):
        if self._pending_since is None:
            self._pending_since = self._monotonic()

    def flush_if_due(self):
        """Write out the open chunk if its oldest record is `flush_period_s` old."""
        if (self._pending_since is not None
                and self._monotonic() - self._pending_since >= self._flush_period_s):
            self.flush()

    def flush(self):
        """Write out the open chunk and flush the file (survives a kill, not a power cut)."""
        self._guarded(self._writer.flush)
        self._pending_since = None
        self._unflushed_bytes = 0

    def metadata(self):
        """The BagMetadata mapping of what was written so far (every file)."""
        return md.build_metadata([self._file_entry(f) for f in self._files], self.topics,
                                 self.custom_data)

    def close(self):
        """Finish the open MCAP file (metadata record, summary, footer), write metadata.yaml.

        After a failed write the file is closed already: only metadata.yaml is written again
        (with the custom data set since), if there is room.
        """
        if self.failure is not None:
            try:
                self._write_metadata_from_files()
            except OSError:
                pass   # the one written at the failure stays
            return
        if self._closed:
            return
        self._closed = True
        self._guarded(self._finish_file)
        self._guarded(md.write_metadata_file, self.bag_dir, self.metadata())
        self._reserve.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
