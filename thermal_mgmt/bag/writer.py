"""BagWriter: a rosbag2-layout MCAP bag, as `ros2 bag record -s mcap` writes it on Jazzy.

    with BagWriter('bags/run1') as bag:            # -> bags/run1/run1_0.mcap + metadata.yaml
        bag.add_topic('/x', 'std_msgs/msg/Float64', qos_profiles=[profile_dict])
        bag.write('/x', cdr_bytes, log_time_ns, publish_time_ns)
        bag.write_message('/x', Float64(data=1.0), log_time_ns)

Loss on a crash is bounded: the open chunk is written out once it is `flush_period_s` old (on
the next write or `flush_if_due()`, which a recorder calls from a timer), so a SIGKILL loses at
most that much wall time. `close()` writes the `rosbag2` metadata record, the summary and
`metadata.yaml`; a killed writer leaves no footer and no metadata.yaml (see `recover`).
"""
import time
from pathlib import Path

import mcap
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message

from thermal_mgmt.bag import metadata as md
from thermal_mgmt.bag import msgdefs, qos
from thermal_mgmt.bag.errors import BagError

PROFILE = 'ros2'
LIBRARY = f'thermal_mgmt.bag (rosbag2_storage_mcap layout); mcap-python {mcap.__version__}'
DEFAULT_FLUSH_PERIOD_S = 0.25
DEFAULT_CHUNK_SIZE = 1024 * 1024


def bag_file_name(bag_dir):
    """`<name>_0.mcap`, the first (only) storage file rosbag2 names after its directory."""
    return f'{Path(bag_dir).resolve().name}_0.mcap'


class BagWriter:
    """Writes one rosbag2 bag directory with a single MCAP file (no splitting).

    `file_name` overrides `<dir name>_0.mcap` (recover writes under a temporary directory).
    """

    def __init__(self, bag_dir, *, flush_period_s=DEFAULT_FLUSH_PERIOD_S,
                 chunk_size=DEFAULT_CHUNK_SIZE, compression=CompressionType.NONE,
                 file_name=None, monotonic=time.monotonic):
        self.bag_dir = Path(bag_dir)
        self.path = self.bag_dir / (file_name or bag_file_name(bag_dir))
        if self.path.exists():
            raise BagError(f'{self.path} already exists; choose another bag directory')
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.path, 'wb')
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._stream.flush()  # a writer killed before its first chunk still leaves an MCAP file
        self._schemas = {}      # type name -> schema id
        self._channels = {}     # topic -> channel id
        self._topics = {}       # topic -> TopicInfo
        self._start_ns = None
        self._end_ns = 0
        self._count = 0
        self._flush_period_s = flush_period_s
        self._monotonic = monotonic
        self._pending_since = None  # monotonic time of the oldest unflushed write
        self._closed = False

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
            encoding = definition_encoding if text else ''
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=encoding, data=text.encode())
        if type_hash is None:
            type_hash = msgdefs.type_hash(type_name)
        info = md.TopicInfo(name=name, type=type_name, serialization_format=serialization_format,
                            offered_qos_profiles=list(qos_profiles or []), type_hash=type_hash)
        self._channels[name] = self._writer.register_channel(
            topic=name, message_encoding=serialization_format, schema_id=self._schemas[type_name],
            metadata={'offered_qos_profiles': qos.dump_profiles(info.offered_qos_profiles),
                      'topic_type_hash': type_hash})
        self._topics[name] = info
        self._mark_pending()
        return self._channels[name]

    def add_metadata(self, name, data):
        """Add an MCAP metadata record (str -> str); the name `rosbag2` is reserved."""
        if name == 'rosbag2':
            raise BagError('the rosbag2 metadata record is written by close()')
        self._writer.add_metadata(name, dict(data))

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """Write one serialized message; publish time defaults to the log time."""
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f'topic {topic} was not added to {self.path}')
        publish_time_ns = log_time_ns if publish_time_ns is None else publish_time_ns
        self._writer.add_message(channel_id=channel, log_time=log_time_ns, data=bytes(data),
                                 publish_time=publish_time_ns)
        self._topics[topic].message_count += 1
        self._count += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns,
                                                                         log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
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
        """Write out the open chunk and flush the file (survives a process kill, not a power cut)."""
        self._writer.flush()
        self._pending_since = None

    def metadata(self):
        """The BagMetadata mapping of what was written so far."""
        return md.build_metadata(self.path.name, self.topics, self._start_ns or 0, self._end_ns,
                                 self._count)

    def close(self):
        """Finish the MCAP file (metadata record, summary, footer) and write metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        bag_metadata = self.metadata()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': md.dump_metadata(bag_metadata)})
        self._writer.finish()
        self._stream.close()
        md.write_metadata_file(self.bag_dir, bag_metadata)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
