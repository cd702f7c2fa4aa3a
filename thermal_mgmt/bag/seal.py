"""Close an MCAP file cut short, in place: `seal(path) -> SealResult`.

A writer that cannot write any more (a full disk) leaves its file ending inside a record. `seal`
reads the file's records from the start, keeps every complete one up to the first incomplete or
damaged record (a chunk that fails its CRC or does not decompress), truncates the file there and
appends what a complete file ends with: DataEnd, the summary (schemas, channels, statistics,
chunk and metadata indexes, summary offsets) and the footer. Unlike `recover` it needs no room
for a copy: the summary is all it writes (a few kB, plus ~70 bytes per chunk), so a writer that
keeps that much disk in reserve can close its bag on a full disk.
"""
import dataclasses
import io
import os
import struct
import zlib

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import get_chunk_data_stream

from thermal_mgmt.bag.errors import NotMcapError

MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEAD = struct.Struct('<BQ')   # opcode, body length


@dataclasses.dataclass
class SealResult:
    """What the sealed file holds: messages, last log time (ns), bytes kept and cut off."""

    message_count: int
    end_ns: int
    kept_bytes: int
    cut_bytes: int


class _Contents:
    """The records of the complete part, as the summary needs them."""

    def __init__(self):
        self.schemas, self.channels = {}, {}
        self.chunk_indexes, self.metadata_indexes = [], []
        self.counts = {}
        self.start_ns = self.end_ns = None
        self.open_index = None   # the ChunkIndex whose MessageIndex records follow
        self.message_indexes = {}   # channel id -> [(log time, offset)] of the last chunk

    def add_chunk(self, offset, length, body):
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        # raises on damage (CRC, compression): the cut is before this chunk
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        schemas, channels, message_indexes = {}, {}, {}
        while stream.count < size:
            at = stream.count
            opcode, record_length = stream.read1(), stream.read8()
            if opcode == Opcode.SCHEMA:
                record = Schema.read(stream)
                schemas[record.id] = record
            elif opcode == Opcode.CHANNEL:
                record = Channel.read(stream)
                channels[record.id] = record
            elif opcode == Opcode.MESSAGE:
                record = Message.read(stream, record_length)
                message_indexes.setdefault(record.channel_id, []).append((record.log_time, at))
            else:
                stream.read(record_length)
        self.schemas.update(schemas)
        self.channels.update(channels)
        for channel_id, entries in message_indexes.items():
            self.counts[channel_id] = self.counts.get(channel_id, 0) + len(entries)
            times = [t for t, _ in entries]
            self.start_ns = min([*times, self.start_ns] if self.start_ns is not None else times)
            self.end_ns = max([*times, self.end_ns] if self.end_ns is not None else times)
        self.message_indexes = message_indexes
        self.open_index = ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=offset, chunk_length=length, message_index_offsets={},
            message_index_length=0, compression=chunk.compression,
            compressed_size=len(chunk.data), uncompressed_size=chunk.uncompressed_size)
        self.chunk_indexes.append(self.open_index)

    def add(self, opcode, offset, length, body):
        """Take one complete record; False at a record that ends the data section."""
        if opcode == Opcode.CHUNK:
            self.add_chunk(offset, length, body)
            return True
        if opcode == Opcode.MESSAGE_INDEX:
            if self.open_index is not None:
                channel_id = struct.unpack_from('<H', body)[0]
                self.open_index.message_index_offsets[channel_id] = offset
                self.open_index.message_index_length += length
            return True
        self.open_index = None
        if opcode == Opcode.SCHEMA:
            record = Schema.read(ReadDataStream(io.BytesIO(body)))
            self.schemas[record.id] = record
        elif opcode == Opcode.CHANNEL:
            record = Channel.read(ReadDataStream(io.BytesIO(body)))
            self.channels[record.id] = record
        elif opcode == Opcode.METADATA:
            record = Metadata.read(ReadDataStream(io.BytesIO(body)))
            self.metadata_indexes.append(MetadataIndex(offset, length, record.name))
        elif opcode not in (Opcode.HEADER, Opcode.ATTACHMENT):
            return False   # DataEnd or a summary record: what follows is rewritten
        return True


def _scan(f, size):
    """(_Contents, end offset of the last complete record) of the file's data section."""
    contents, offset = _Contents(), len(MAGIC)
    while offset + _RECORD_HEAD.size <= size:
        f.seek(offset)
        opcode, body_length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
        length = _RECORD_HEAD.size + body_length
        if offset + length > size:
            break
        try:
            if not contents.add(opcode, offset, length, f.read(body_length)):
                break
        except Exception:  # noqa: BLE001 - a damaged record (any decoder's error): cut before it
            break
        offset += length
    last = contents.open_index
    if last is not None and set(last.message_index_offsets) != set(contents.message_indexes):
        # the last chunk is whole but its message indexes are not: cut after the chunk and
        # write them again (readers find a chunk's messages through them)
        offset = last.chunk_start_offset + last.chunk_length
        last.message_index_offsets, last.message_index_length = {}, 0
    else:
        contents.message_indexes = {}
    return contents, offset


def _message_indexes(contents, start):
    """The last chunk's MessageIndex records to append at `start` (b'' if it has them)."""
    builder = RecordBuilder()
    index = contents.open_index
    for channel_id, entries in contents.message_indexes.items():
        index.message_index_offsets[channel_id] = start + builder.count
        MessageIndex(channel_id=channel_id, records=entries).write(builder)
    if contents.message_indexes:
        index.message_index_length = builder.count
    return builder.end()


def _summary(contents, summary_start):
    """The summary section's bytes (schemas ... summary offsets) and where its offsets start."""
    builder, offsets = RecordBuilder(), []
    groups = ((Opcode.SCHEMA, contents.schemas.values()),
              (Opcode.CHANNEL, contents.channels.values()),
              (Opcode.STATISTICS, [Statistics(
                  attachment_count=0, channel_count=len(contents.channels),
                  channel_message_counts=dict(contents.counts),
                  chunk_count=len(contents.chunk_indexes),
                  message_count=sum(contents.counts.values()),
                  message_end_time=contents.end_ns or 0,
                  message_start_time=contents.start_ns or 0,
                  metadata_count=len(contents.metadata_indexes),
                  schema_count=len(contents.schemas))]),
              (Opcode.CHUNK_INDEX, contents.chunk_indexes),
              (Opcode.METADATA_INDEX, contents.metadata_indexes))
    for opcode, records in groups:
        start = builder.count
        for record in records:
            record.write(builder)
        offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                     group_length=builder.count - start))
    offset_start = summary_start + builder.count
    for record in offsets:
        record.write(builder)
    return builder.end(), offset_start


def seal(path):
    """Truncate `path` after its last complete record and append summary and footer."""
    with open(path, 'r+b') as f:
        size = os.fstat(f.fileno()).st_size
        if f.read(len(MAGIC)) != MAGIC:
            raise NotMcapError(f'{path} is not an MCAP file')
        contents, end = _scan(f, size)
        f.truncate(end)   # first: on a full disk this frees what the failed write took
        f.seek(end)
        f.write(_message_indexes(contents, end))
        tail = RecordBuilder()
        DataEnd(data_section_crc=0).write(tail)
        f.write(tail.end())
        summary_start = f.tell()
        summary, offset_start = _summary(contents, summary_start)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                     offset_start), crc)
        tail = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=offset_start,
               summary_crc=crc).write(tail)
        f.write(summary + tail.end() + MAGIC)
        f.flush()
        os.fsync(f.fileno())
    return SealResult(sum(contents.counts.values()), contents.end_ns or 0, end, size - end)
