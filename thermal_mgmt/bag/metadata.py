"""rosbag2 BagMetadata (version 9): metadata.yaml and the MCAP `rosbag2` metadata record.

Both are built from the same TopicInfo list so readers that cross-check them (rosbags matches
channels to metadata topics by name, type and QoS) see identical data.
"""
import dataclasses
import os
from pathlib import Path

import yaml

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
STORAGE_ID = 'mcap'
# custom_data key: JSON {topic: count} of messages the recorder's subscriptions reported lost
MESSAGES_LOST_KEY = 'thermal_mgmt.messages_lost'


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


@dataclasses.dataclass
class FileInfo:
    """One storage file of a bag: its name (relative to the bag directory), times and count."""

    path: str
    start_ns: int = 0
    end_ns: int = 0
    message_count: int = 0

    def entry(self):
        """The `files` entry of metadata.yaml."""
        return {'path': self.path,
                'starting_time': {'nanoseconds_since_epoch': self.start_ns
                                  if self.message_count else 0},
                'duration': {'nanoseconds': max(self.end_ns - self.start_ns, 0)
                             if self.message_count else 0},
                'message_count': self.message_count}


def build_metadata(files, topics, custom_data=None):
    """The BagMetadata mapping (without the `rosbag2_bagfile_information` wrapper).

    `files`: FileInfo of every storage file in order; `custom_data`: str -> str or None.
    """
    used = [f for f in files if f.message_count]
    message_count = sum(f.message_count for f in files)
    start = min((f.start_ns for f in used), default=0)
    duration = max((f.end_ns for f in used), default=0) - start if used else 0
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
        'relative_file_paths': [f.path for f in files],
        'files': [f.entry() for f in files],
        'custom_data': dict(custom_data) if custom_data else None,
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


# libyaml's parser where PyYAML has it (the same documents, 10-20x faster than pure Python)
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def load_yaml(text):
    """yaml.safe_load of `text`, with libyaml's parser where available."""
    return yaml.load(text, Loader=_SAFE_LOADER)


def read_metadata_file(bag_dir):
    """The BagMetadata mapping of a bag directory, or None if it has no readable metadata.yaml."""
    path = Path(bag_dir) / METADATA_FILE
    try:
        data = load_yaml(path.read_text())
    except (OSError, yaml.YAMLError):
        return None
    if not isinstance(data, dict):
        return None
    return data.get('rosbag2_bagfile_information')
