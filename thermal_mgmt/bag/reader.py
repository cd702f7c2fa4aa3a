"""Reading rosbag2 MCAP bags (ours or `ros2 bag record`'s), never modifying them.

    with open_bag('bags/run1') as bag:              # a bag directory or one .mcap file
        for topic in bag.topics(): ...              # TopicInfo with message counts
        for m in bag.messages(['/x']): m.topic, m.type, m.log_time_ns, m.publish_time_ns, m.data
        for m, msg in bag.decoded(['/x']): ...      # msg: the rclpy message object
        bag.columns(['/x'])['/x'].fields['data']   # numpy columns (see columns.py)

A file without footer (writer killed) raises TruncatedBagError: run `thermal-mgmt bag recover`.
Topics of types not installed here are listed; only decoding them raises UnknownTypeError.
Damage is found, not read as data: chunk CRCs are checked, and a chunk, record or message that
does not decode raises DamagedBagError naming the file (and the topic and time of a message).
"""
import collections
import json
from pathlib import Path

from mcap.reader import SeekingReader
from rclpy.serialization import deserialize_message

from thermal_mgmt.bag import metadata as md
from thermal_mgmt.bag import msgdefs, qos
from thermal_mgmt.bag.columns import read_columns
from thermal_mgmt.bag.errors import (
    BagError,
    BagNotFoundError,
    DamagedBagError,
    NotMcapError,
    TruncatedBagError,
)

MAGIC = b'\x89MCAP0\r\n'
# A damaged file makes the MCAP library fail in whichever layer meets the damage first: a CRC
# or record check (McapError), the decompressor (zstd, lz4), a length read past the data
# (struct, EOF, IndexError), an id no record declared (KeyError), a nonsense size (MemoryError,
# OverflowError). Each of them means "this file is damaged here", never a bug of the caller.
DAMAGE_ERRORS = Exception

BagMessage = collections.namedtuple(
    'BagMessage', 'topic type log_time_ns publish_time_ns data')
BagMessage.__doc__ = 'One recorded message: topic, type name, times (ns) and CDR bytes.'


def check_mcap_file(path):
    """Raise NotMcapError / TruncatedBagError unless the file has MCAP magic at both ends."""
    path = Path(path)
    size = path.stat().st_size
    with open(path, 'rb') as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise NotMcapError(f'{path} is not an MCAP file')
        f.seek(max(size - len(MAGIC), 0))
        if size < 2 * len(MAGIC) or f.read() != MAGIC:
            raise TruncatedBagError(
                f'{path} is truncated (no MCAP footer: the recorder was killed?); '
                f'repair it with `thermal-mgmt bag recover {path}`')


def _storage_order(path):
    """`name_10.mcap` after `name_9.mcap` (rosbag2 numbers the files of a split bag)."""
    stem, _, index = path.stem.rpartition('_')
    return (stem, int(index)) if index.isdigit() else (path.stem, -1)


def bag_files(path):
    """The bag directory (or None) and its MCAP files, for a bag directory or an .mcap path."""
    path = Path(path)
    if not path.exists():
        raise BagNotFoundError(f'{path} does not exist')
    if path.is_file():
        return None, [path]
    meta = md.read_metadata_file(path)
    if meta and meta.get('relative_file_paths'):
        files = [path / Path(p).name for p in meta['relative_file_paths']]
        files = [f for f in files if f.exists()] or sorted(path.glob('*.mcap'),
                                                            key=_storage_order)
    else:
        files = sorted(path.glob('*.mcap'), key=_storage_order)
    if not files:
        raise BagError(f'{path} holds no .mcap file')
    return path, files


class Bag:
    """An open bag: topics, times and messages of its MCAP files (in file order)."""

    def __init__(self, path):
        self.path = Path(path)
        self.directory, self.files = bag_files(path)
        for file in self.files:
            check_mcap_file(file)
        self._streams = [open(f, 'rb') for f in self.files]
        try:
            self._readers = [SeekingReader(s, validate_crcs=True) for s in self._streams]
            self._summaries = [self._summary(r, f) for r, f in zip(self._readers, self.files)]
        except BaseException:
            self.close()
            raise
        self._topics = self._collect_topics()

    @staticmethod
    def _summary(reader, file):
        try:
            summary = reader.get_summary()
        except DAMAGE_ERRORS as exc:
            raise TruncatedBagError(f'{file} has an unreadable summary ({_describe(exc)}); '
                                    f'repair it with `thermal-mgmt bag recover {file}`') from None
        if summary is None:
            raise TruncatedBagError(f'{file} has no summary; repair it with '
                                    f'`thermal-mgmt bag recover {file}`')
        return summary

    def _collect_topics(self):
        topics = {}
        for summary in self._summaries:
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                info = topics.get(channel.topic)
                if info is None:
                    info = topics[channel.topic] = md.TopicInfo(
                        name=channel.topic, type=schema.name if schema else '',
                        serialization_format=channel.message_encoding,
                        offered_qos_profiles=qos.load_profiles(
                            channel.metadata.get('offered_qos_profiles', '')),
                        type_hash=channel.metadata.get('topic_type_hash', ''))
                info.message_count += counts.get(channel_id, 0)
        return topics

    def topics(self):
        """TopicInfo of every topic, sorted by name, with message counts."""
        return [self._topics[name] for name in sorted(self._topics)]

    @property
    def custom_data(self):
        """rosbag2's `custom_data` (str -> str): metadata.yaml's, else the files' records."""
        meta = md.read_metadata_file(self.directory) if self.directory else None
        if meta and meta.get('custom_data'):
            return dict(meta['custom_data'])
        merged = {}
        for reader in self._readers:
            for record in reader.iter_metadata():
                if record.name == 'rosbag2':
                    data = md.load_yaml(record.metadata.get('serialized_metadata', '')) or {}
                    merged.update(data.get('custom_data') or {})
        return merged

    @property
    def messages_lost(self):
        """{topic: messages the recorder's subscription missed} (only topics that lost some)."""
        text = self.custom_data.get(md.MESSAGES_LOST_KEY)
        return json.loads(text) if text else {}

    @property
    def message_count(self):
        """Number of messages in the bag."""
        return sum(s.statistics.message_count for s in self._summaries if s.statistics)

    @property
    def start_ns(self):
        """Log time of the first message (0 if empty)."""
        starts = [s.statistics.message_start_time for s in self._summaries
                  if s.statistics and s.statistics.message_count]
        return min(starts, default=0)

    @property
    def end_ns(self):
        """Log time of the last message (0 if empty)."""
        ends = [s.statistics.message_end_time for s in self._summaries
                if s.statistics and s.statistics.message_count]
        return max(ends, default=0)

    @property
    def duration_ns(self):
        """End minus start log time."""
        return self.end_ns - self.start_ns

    @property
    def size_bytes(self):
        """Total size of the MCAP files."""
        return sum(f.stat().st_size for f in self.files)

    def messages(self, topics=None, log_time_order=True, start_ns=None):
        """BagMessage of each message on `topics` (all if None), in log-time order per file.

        `log_time_order=False`: in file (write) order, which per topic is the recorder's
        receive order, and several times faster to read (no merge of the chunks by time).
        `start_ns`: only messages logged at or after it (chunks before it are not read).
        """
        wanted = None if topics is None else list(topics)
        for reader, file in zip(self._readers, self.files):
            yield from _file_messages(reader, file, wanted, log_time_order, start_ns)

    def columns(self, topics):
        """{topic: columns.Column} of `topics` (those recorded), in file order, as numpy arrays."""
        files = [(summary, stream, file,
                  lambda wanted, reader=reader, file=file: _file_messages(reader, file, wanted,
                                                                          False))
                 for reader, summary, stream, file in zip(self._readers, self._summaries,
                                                          self._streams, self.files)]
        try:
            return read_columns(files, topics)
        except DamagedBagError:
            raise
        except DAMAGE_ERRORS as exc:   # a damaged chunk: one line, as the message path says
            raise DamagedBagError(f'{", ".join(map(str, self.files))} is damaged '
                                  f'({_describe(exc)}); `thermal-mgmt bag recover` keeps what '
                                  f'precedes the damage') from None

    def decoded(self, topics=None, log_time_order=True):
        """(BagMessage, rclpy message) pairs; UnknownTypeError for a type not installed here."""
        for m in self.messages(topics, log_time_order):
            cls = msgdefs.message_class(m.type)
            try:
                msg = deserialize_message(m.data, cls)
            except DAMAGE_ERRORS:
                raise DamagedBagError(f'{self.path}: the {m.topic} message at log time '
                               f'{m.log_time_ns / 1e9:.3f} s is damaged (not a valid {m.type}); '
                               f'`thermal-mgmt bag recover` keeps what precedes the damage'
                               ) from None
            yield m, msg

    def close(self):
        """Close the files."""
        for stream in self._streams:
            stream.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _describe(exc):
    """`Type: message` of a library error, on one line."""
    text = ' '.join(str(exc).split())
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


def _file_messages(reader, file, topics, log_time_order, start_ns=None):
    """BagMessage of each message of one file on `topics` (all if None), from `start_ns` on.

    Only the library's reading is guarded: what the caller does with a message raises in the
    caller, not here; damage is one DamagedBagError naming the file and where.
    """
    records = reader.iter_messages(topics=topics, log_time_order=log_time_order,
                                   start_time=start_ns)
    last_ns = None
    while True:
        try:
            schema, channel, message = next(records)
        except StopIteration:
            return
        except DAMAGE_ERRORS as exc:
            after = '' if last_ns is None else f' after log time {last_ns / 1e9:.3f} s'
            raise DamagedBagError(f'{file} is damaged{after} ({_describe(exc)}); '
                                  f'`thermal-mgmt bag recover` keeps what precedes the '
                                  f'damage') from None
        last_ns = message.log_time
        yield BagMessage(channel.topic, schema.name if schema else '',
                         message.log_time, message.publish_time, message.data)

def open_bag(path):
    """Open a bag directory or MCAP file for reading (see module docstring)."""
    try:
        return Bag(path)
    except (IsADirectoryError, PermissionError) as exc:
        raise BagError(f'{path}: {exc}') from None
