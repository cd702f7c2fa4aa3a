"""Repair a bag whose writer was killed or whose file was damaged: `recover_bag(path)`.

The MCAP file is read sequentially (mcap StreamReader, chunk CRCs checked) up to the first
incomplete or damaged record; every
schema, channel, metadata record and message of complete chunks is rewritten through BagWriter
into a temporary directory inside the bag, which then replaces the bag's file and metadata.yaml
by rename. The original file is kept as `<file>.orig`; nothing is deleted. A split bag is
repaired file by file (the killed writer's last file is the one without footer). A bag that is
already complete (every chunk decodes) only gets its metadata.yaml regenerated from the MCAP
files.
"""
import dataclasses
import os
import shutil
from pathlib import Path

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from thermal_mgmt.bag import metadata as md
from thermal_mgmt.bag import qos
from thermal_mgmt.bag.errors import BagError, DamagedBagError, TruncatedBagError
from thermal_mgmt.bag.reader import DAMAGE_ERRORS, bag_files, open_bag
from thermal_mgmt.bag.writer import RESERVE_FILE, BagWriter, write_metadata_from_files

BACKUP_SUFFIX = '.orig'
_TMP_DIR = '.recover.tmp'


@dataclasses.dataclass
class RecoverResult:
    """What recover did: the repaired file, its message count, the backup (None if untouched)."""

    path: Path
    message_count: int
    backup: Path | None
    stopped_at: str = ''   # why reading stopped early ('' if the file was complete)


def _salvage(file):
    """Schemas, channels, metadata records and messages readable from the start of `file`."""
    schemas, channels, extra_metadata, messages = {}, {}, [], []
    stopped_at = 'file ends without footer'
    try:
        with open(file, 'rb') as stream:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Metadata) and record.name != 'rosbag2':
                    extra_metadata.append(record)
    except DAMAGE_ERRORS as exc:
        stopped_at = ' '.join(f'{type(exc).__name__}: {exc}'.split())
    return schemas, channels, extra_metadata, messages, stopped_at


def _rewrite(file, tmp_dir):
    schemas, channels, extra_metadata, messages, stopped_at = _salvage(file)
    writer = BagWriter(tmp_dir, file_name=file.name)
    try:
        for channel in channels.values():
            schema = schemas.get(channel.schema_id)
            writer.add_topic(
                channel.topic, schema.name if schema else 'unknown/msg/Unknown',
                qos.load_profiles(channel.metadata.get('offered_qos_profiles', '')),
                type_hash=channel.metadata.get('topic_type_hash', ''),
                definition=schema.data.decode() if schema else '',
                definition_encoding=schema.encoding if schema else '',
                serialization_format=channel.message_encoding)
        for record in extra_metadata:
            writer.add_metadata(record.name, record.metadata)
        for message in messages:
            channel = channels.get(message.channel_id)
            if channel is not None:
                writer.write(channel.topic, message.data, message.log_time, message.publish_time)
    finally:
        writer.close()
    return len(messages), stopped_at


def _regenerate_metadata(bag_dir, files):
    """metadata.yaml from the (complete) files; custom data of an old metadata.yaml is kept."""
    old = md.read_metadata_file(bag_dir) or {}
    return write_metadata_from_files(bag_dir, files, old.get('custom_data'))


def _complete(file):
    """True if the file has its summary and every chunk decodes."""
    try:
        with open_bag(file) as bag:
            for _ in bag.messages(log_time_order=False):
                pass
            return True
    except (TruncatedBagError, DamagedBagError):
        return False


def recover_bag(path):
    """Make the bag at `path` (directory or .mcap file) complete; see module docstring.

    Returns the RecoverResult of the repaired file (of the last one if several were), or of
    the bag's last file if nothing needed repair.
    """
    bag_dir, files = bag_files(path)
    bag_dir = bag_dir or files[0].parent
    result = None
    for file in files:
        if not _complete(file):
            result = _recover_file(bag_dir, file)
    count = _regenerate_metadata(bag_dir, files)
    (bag_dir / RESERVE_FILE).unlink(missing_ok=True)   # a killed writer's disk reserve
    return result or RecoverResult(files[-1], count, None)


def _recover_file(bag_dir, file):
    backup = file.with_name(file.name + BACKUP_SUFFIX)
    if backup.exists():
        raise BagError(f'{backup} exists (an earlier recover?); move it away first')
    tmp_dir = bag_dir / _TMP_DIR
    shutil.rmtree(tmp_dir, ignore_errors=True)
    try:
        count, stopped_at = _rewrite(file, tmp_dir)
        os.replace(file, backup)
        os.replace(tmp_dir / file.name, file)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return RecoverResult(file, count, backup, stopped_at)
