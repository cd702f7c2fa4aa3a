"""QoS profiles in rosbag2's metadata version 9 form (policy names as strings, durations split).

A profile is a plain dict with the keys rosbag2 writes: history, depth, reliability, durability,
deadline, lifespan, liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions.
"""
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from thermal_mgmt.bag.metadata import dump_yaml, load_yaml

_NS = 1_000_000_000
_POLICIES = (('history', HistoryPolicy), ('reliability', ReliabilityPolicy),
             ('durability', DurabilityPolicy), ('liveliness', LivelinessPolicy))
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_KEY_ORDER = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
              'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


def _duration_dict(duration):
    ns = duration.nanoseconds
    return {'sec': ns // _NS, 'nsec': ns % _NS}


def profile_to_dict(profile):
    """An rclpy QoSProfile as a rosbag2 profile dict (e.g. from get_publishers_info_by_topic)."""
    out = {
        'history': HistoryPolicy(profile.history).name.lower(),
        'depth': int(profile.depth),
        'reliability': ReliabilityPolicy(profile.reliability).name.lower(),
        'durability': DurabilityPolicy(profile.durability).name.lower(),
        'deadline': _duration_dict(profile.deadline),
        'lifespan': _duration_dict(profile.lifespan),
        'liveliness': LivelinessPolicy(profile.liveliness).name.lower(),
        'liveliness_lease_duration': _duration_dict(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }
    return {key: out[key] for key in _KEY_ORDER}


def dump_profiles(profiles):
    """The YAML string rosbag2 puts in the `offered_qos_profiles` channel metadata."""
    if not profiles:
        return ''
    return dump_yaml(list(profiles))


def load_profiles(value):
    """Profile dicts from a channel metadata string or a metadata.yaml list (any version)."""
    if not value:
        return []
    items = load_yaml(value) if isinstance(value, str) else value
    return list(items or [])


def _policy(enum, value, default):
    # Pre-version-9 bags store policies as rmw enum integers; rmw and rclpy share the numbers.
    try:
        policy = enum(value) if isinstance(value, int) else enum[str(value).upper()]
    except (KeyError, ValueError):
        return default
    if policy in (enum.UNKNOWN, enum.SYSTEM_DEFAULT):
        return default
    return policy


def playback_profile(profiles, min_depth=100):
    """A QoSProfile to republish a topic recorded with these offered profiles.

    Reliability and durability follow the first recorded publisher (rosbag2 does the same);
    history is KEEP_LAST with at least `min_depth` so a burst at high rate is not dropped.
    Deadline, lifespan and liveliness are left unspecified: they do not affect delivery.
    """
    first = profiles[0] if profiles else {}
    depth = max(int(first.get('depth') or 0), min_depth)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=_policy(ReliabilityPolicy, first.get('reliability'),
                            ReliabilityPolicy.RELIABLE),
        durability=_policy(DurabilityPolicy, first.get('durability'), DurabilityPolicy.VOLATILE))


def recording_profile(publisher_profiles):
    """The subscription QoS that connects to every publisher without losing messages.

    RELIABLE only if all publishers are reliable and TRANSIENT_LOCAL only if all are (as
    rosbag2's adapt_request_to_offers); KEEP_ALL history so a slow take never drops.
    """
    reliable = bool(publisher_profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles)
    latched = bool(publisher_profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL, depth=1000,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        deadline=Duration(), lifespan=Duration(), liveliness=LivelinessPolicy.AUTOMATIC)
