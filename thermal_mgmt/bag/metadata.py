"""rosbag2 BagMetadata (version 9): the `metadata.yaml` of a bag directory and the MCAP `rosbag2`
metadata record, both built from the same TopicInfo list so readers that cross-check them
(rosbags matches channels to metadata topics by name, type and QoS) see identical data.
"""
import dataclasses
import os
from pathlib import Path

import yaml

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
STORAGE_ID = 'mcap'


@dataclasses.dataclass
class TopicInfo:
    """One recorded topic: what `ros2 bag info` lists and what a channel's metadata holds."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: list = dataclasses.field(default_factory=list)
    type_hash: str = ''
    message_count: int = 0


def ros_distro():
    """The ROS distribution recorded in bags (ROS_DISTRO, else the one these wheels are)."""
    return os.environ.get('ROS_DISTRO', 'jazzy')


def build_metadata(file_name, topics, start_ns, end_ns, message_count):
    """The BagMetadata mapping (without the `rosbag2_bagfile_information` wrapper)."""
    duration = max(end_ns - start_ns, 0) if message_count else 0
    start = start_ns if message_count else 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': message_count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name,
                'type': t.type,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': list(t.offered_qos_profiles),
                'type_description_hash': t.type_hash,
            },
            'message_count': t.message_count,
        } for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{
            'path': file_name,
            'starting_time': {'nanoseconds_since_epoch': start},
            'duration': {'nanoseconds': duration},
            'message_count': message_count,
        }],
        'custom_data': None,
        'ros_distro': ros_distro(),
    }


class _Dumper(yaml.SafeDumper):
    """Block-style YAML without anchors (shared QoS dicts would otherwise become aliases)."""

    def ignore_aliases(self, data):
        return True


def dump_yaml(data):
    """YAML text in key order, block style, no aliases."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False)


def dump_metadata(metadata):
    """YAML text of a BagMetadata mapping (the `serialized_metadata` value)."""
    return dump_yaml(metadata)


def write_metadata_file(bag_dir, metadata):
    """Write `<bag_dir>/metadata.yaml` atomically (temp file + rename)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(dump_metadata({'rosbag2_bagfile_information': metadata}))
    os.replace(tmp, path)
    return path


def read_metadata_file(bag_dir):
    """The BagMetadata mapping of a bag directory, or None if it has no readable metadata.yaml."""
    path = Path(bag_dir) / METADATA_FILE
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return None
    if not isinstance(data, dict):
        return None
    return data.get('rosbag2_bagfile_information')
