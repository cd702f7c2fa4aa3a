"""Recorder node: records discovered topics into a rosbag2-compatible MCAP bag.

ROS parameters:
  bag_dir (str, default `bags/<YYYY-mm-dd_HH-MM-SS>`): bag directory; must not hold a bag yet.
  include_regex (str, default `.*`): record topics whose full name matches (re.fullmatch).
  exclude_regex (str, default ``): skip topics whose name matches, even if included.
  record_rosout (bool, default False): /rosout is log traffic (kept in the ROS logs), so it is
      skipped unless this is set. /parameter_events is recorded (parameter changes matter).
  discovery_period_s (float, default 0.5): period of the topic discovery, on wall time.
  drain_period_s (float, default 0.02): period of taking received messages, on wall time
  (KEEP_ALL queues hold what arrives meanwhile; a longer period means fewer wake-ups).
  compression (str, default `none`): MCAP chunk compression, `none`, `zstd` or `lz4` (inside the
      file, as rosbag2's mcap storage does it; every MCAP reader decompresses it).
  max_bag_size (int, default 0): split the bag into files of at most this many bytes (0: no
      limit), as `ros2 bag record -b`.
  max_bag_duration_s (float, default 0): split the bag into files of at most this much log time
      (0: no limit), as `ros2 bag record -d`.

Message loss is counted, per topic: every subscription has the "message lost" QoS event
(RMW_EVENT_MESSAGE_LOST; rmw_fastrtps reports the samples its reader saw skipped, e.g. a
best-effort gap or a keep-last writer overwriting what a stalled reader had not acknowledged).
It is polled with the flush timer; a new loss is logged as an error; at close the counts go into
the bag's custom_data (`thermal_mgmt.messages_lost`, JSON {topic: count}) and `bag info` shows
them. `RecorderNode.messages_lost` has the counts so far.

Topics are subscribed raw (CDR bytes, no deserialisation) with KEEP_ALL history, RELIABLE if
every publisher is reliable, TRANSIENT_LOCAL if every publisher is; the publishers' offered QoS
profiles go into the channel metadata. A topic is subscribed once it has a publisher whose type
is installed here; QoS of publishers appearing later is not added.

In-process topics: a topic whose every publisher is a graph node of this process (the lock-step
graph in one process) is not subscribed; its publishers hand each message over as the bytes they
publish (`nodes.tap`), received = published (no latency). A publisher of it appearing in another
process later makes the recorder subscribe to it from then on (`discover`).

Times: both come from the raw subscription's message info. This rclpy build's EventsExecutor
fails (SystemError) on (msg, msg_info) callbacks, so the subscriptions live on a side node that no
executor spins, and a wall-clock timer drains them every `drain_period_s` with take_message,
which returns the message info. On wall time, log_time = the receive timestamp and
publish_time = the publisher's source timestamp (ns, system clock). With use_sim_time, log_time
is the sim time of the last /clock message received before the message (0 before the first, like
rosbag2), exact whatever the drain delay, and publish_time = log_time - (receive - source), the
measured latency carried over onto the sim clock.

Readiness: every time the set of recorded topics grows, the node logs `recording N topics: ...`;
whenever the topics or their matched publishers change it publishes {topic: matched publishers}
as JSON (std_msgs/String, transient local) on `~/ready` (a launcher starts a graph only once the
recorder has matched every publisher, its own or hardware's: a message sent before the match is
not in the bag); in-process users read `RecorderNode.recorded_topics`. Every `_COUNTS_PERIOD_S`
the node publishes the messages written per topic as JSON on `~/counts` (std_msgs/String): a
launcher stops the publishers only once the recorder has what they sent. The open chunk is
flushed every 0.1 s of wall time (at most 0.37 s lost on SIGKILL: 0.35 s of chunk, one drain
period); SIGINT/SIGTERM close the bag completely.
"""
import datetime
import json
import math
import re
import sys
from operator import itemgetter

from mcap.writer import CompressionType
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSSubscriptionEventType, UnsupportedEventTypeError
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from thermal_mgmt import topics
from thermal_mgmt.bag import qos
from thermal_mgmt.bag.errors import BagWriteError, UnknownTypeError
from thermal_mgmt.bag.metadata import MESSAGES_LOST_KEY
from thermal_mgmt.bag.msgdefs import message_class
from thermal_mgmt.bag.writer import BagWriter
from thermal_mgmt.nodes import runtime, tap
from thermal_mgmt.nodes.parameters import INT64_MAX, TypedParameters

ROSOUT = '/rosout'
COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
               'lz4': CompressionType.LZ4}
CLOCK = topics.CLOCK
_FLUSH_TIMER_S = 0.1
_COUNTS_PERIOD_S = 0.2
_READY_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _never_called(_):
    """Callback of the drained subscriptions (no executor spins their node)."""


def default_bag_dir():
    """`bags/<local time>`, the bag directory when the parameter is not set."""
    return f'bags/{datetime.datetime.now():%Y-%m-%d_%H-%M-%S}'


class RecorderNode(TypedParameters, Node):
    """Discovers topics periodically and writes every message to a BagWriter."""

    def __init__(self, node_name=topics.RECORDER_NODE, **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        self.declare_parameter('bag_dir', '', ParameterDescriptor(
            description="bag directory ('': a new one under bags/)",
            read_only=True))
        self.declare_parameter('include_regex', '.*', ParameterDescriptor(
            description='record topics matching this',
            read_only=True))
        self.declare_parameter('exclude_regex', '', ParameterDescriptor(
            description="skip topics matching this ('': none)",
            read_only=True))
        self.declare_parameter('record_rosout', False, ParameterDescriptor(
            description='record /rosout too',
            read_only=True))
        self.declare_parameter('discovery_period_s', 0.5, ParameterDescriptor(
            description='wall s between topic scans',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('drain_period_s', 0.02, ParameterDescriptor(
            description='wall s between writes of the queued messages',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('compression', 'none', ParameterDescriptor(
            description='MCAP chunk compression: none, zstd or lz4',
            read_only=True))
        self.declare_parameter('max_bag_size', 0, ParameterDescriptor(
            description='bytes per bag file before a split (0: no split)',
            integer_range=[IntegerRange(from_value=0, to_value=INT64_MAX)],
            read_only=True))
        self.declare_parameter('max_bag_duration_s', 0.0, ParameterDescriptor(
            description='s per bag file before a split (0: no split)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.bag_dir = self.get_parameter('bag_dir').value or default_bag_dir()
        self._include = re.compile(self.get_parameter('include_regex').value)
        exclude = self.get_parameter('exclude_regex').value
        self._exclude = re.compile(exclude) if exclude else None
        self._record_rosout = self.get_parameter('record_rosout').value
        compression = self.get_parameter('compression').value
        if compression not in COMPRESSION:
            raise ValueError(f'compression "{compression}" (allowed: {", ".join(COMPRESSION)})')
        self.writer = BagWriter(
            self.bag_dir, compression=COMPRESSION[compression],
            max_bag_size=self.get_parameter('max_bag_size').value,
            max_bag_duration_s=float(self.get_parameter('max_bag_duration_s').value))
        self.recording_failure = None   # BagWriteError text: the bag closed itself (disk full)
        self._recorded = {}     # topic -> raw subscription, or None: taken from `tap`
        self._tapped = []       # (system time ns, topic, CDR bytes) handed over by `tap`
        self._lost_events = {}  # topic -> message-lost event handle (None: not supported)
        self._lost = {}         # topic -> messages lost so far
        self._skipped = set()   # topics whose type is not installed (warned once)
        self._ready_pub = self.create_publisher(String, '~/ready', _READY_QOS)
        self._ready_report = None    # the report last published on ~/ready
        self._counts_pub = self.create_publisher(String, '~/counts', 10)
        self._own_topics = {self._ready_pub.topic_name, self._counts_pub.topic_name}
        # Raw subscriptions on a node that no executor spins: drained with their message info.
        self._taker = Node(f'{self.get_name()}_taker', namespace=self.get_namespace(),
                           context=self.context, start_parameter_services=False,
                           enable_rosout=False)
        self._sim_time = self.get_parameter('use_sim_time').value
        self._sim_now_ns = 0
        # On sim time /clock is always taken (it dates every message), recorded only if wanted.
        self._clock_sub = (self._taker.create_subscription(
            ClockMsg, CLOCK, _never_called, qos.recording_profile([]), raw=True)
            if self._sim_time else None)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.get_parameter('discovery_period_s').value, self.discover,
                          clock=wall)
        self.create_timer(self.get_parameter('drain_period_s').value, self.drain, clock=wall)
        self.create_timer(_FLUSH_TIMER_S, self._on_flush_timer, clock=wall)
        self.create_timer(_COUNTS_PERIOD_S, self._publish_counts, clock=wall)
        self.get_logger().info(f'recording into {self.writer.path}')
        self.discover()

    @property
    def messages_lost(self):
        """{topic: messages lost} for the topics that lost any (counted by the rmw)."""
        return {t: n for t, n in sorted(self._lost.items()) if n}

    def _publish_counts(self):
        counts = {t.name: t.message_count for t in self.writer.topics}
        self._counts_pub.publish(String(data=json.dumps(counts)))
        self._publish_ready()

    def _publish_ready(self):
        # matched publishers per topic, and the topics taken from `tap` (no subscription: the
        # start gate of any launcher must not wait for one)
        matched = {name: tap.publisher_count(name) if sub is None else sub.get_publisher_count()
                   for name, sub in sorted(self._recorded.items())}
        report = {'matched': matched,
                  'tapped': sorted(name for name, sub in self._recorded.items() if sub is None)}
        if report != self._ready_report:
            self._ready_report = report
            self._ready_pub.publish(String(data=json.dumps(report)))

    def _on_flush_timer(self):
        if self.recording_failure is None:
            try:
                self.writer.flush_if_due()
            except BagWriteError as exc:
                self._stop_recording(exc)
        self.count_losses()

    def _stop_recording(self, exc):
        """A write failed: the writer closed the bag with what it had; one line, no more."""
        self.recording_failure = str(exc)
        self.get_logger().error(str(exc))

    def _watch_losses(self, name, sub):
        try:
            with sub.handle:
                self._lost_events[name] = _rclpy.EventHandle(
                    sub.handle, QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST)
        except UnsupportedEventTypeError:
            self._lost_events[name] = None
            self.get_logger().warning(f'{name}: this rmw does not report message loss; '
                                      f'losses on it are not counted')

    def count_losses(self):
        """Poll every subscription's message-lost status; log each new loss as an error."""
        for name, event in self._lost_events.items():
            if event is None:
                continue
            with event:
                status = event.take_event()
            total = int(getattr(status, 'total_count', 0) or 0)
            if total > self._lost.get(name, 0):
                self.get_logger().error(f'{name}: {total - self._lost.get(name, 0)} message(s) '
                                        f'lost ({total} in all)')
                self._lost[name] = total

    @property
    def recorded_topics(self):
        """Names of the topics subscribed so far."""
        return sorted(self._recorded)

    def _wanted(self, name):
        if name in self._own_topics or name in self._recorded or name in self._skipped:
            return False
        if name == ROSOUT and not self._record_rosout:
            return False
        if self._exclude is not None and self._exclude.fullmatch(name):
            return False
        return bool(self._include.fullmatch(name))

    def discover(self):
        """Subscribe to every new wanted topic that has a publisher (or take it from `tap`)."""
        if self.recording_failure is not None:
            return
        added = []
        for name, types in self.get_topic_names_and_types():
            if self._recorded.get(name, False) is None:
                self._check_tapped(name, types[0])
            if not self._wanted(name):
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue
            if self._subscribe(name, types[0], [p.qos_profile for p in publishers]):
                added.append(name)
        if added:
            topics = self.recorded_topics
            self.get_logger().info(f'recording {len(topics)} topics: {", ".join(topics)}')
            self._publish_ready()

    def _subscribe(self, name, type_name, offered):
        try:
            msg_class = message_class(type_name)
            self.writer.add_topic(name, type_name, [qos.profile_to_dict(p) for p in offered])
        except BagWriteError as exc:
            self._stop_recording(exc)
            return False
        except UnknownTypeError as exc:
            self._skipped.add(name)
            self.get_logger().warning(f'not recording {name}: {exc}')
            return False
        if tap.claimable(name, len(offered)):
            self._recorded[name] = None
            tap.claim(name, self._tapped.append)
            if name == CLOCK and self._clock_sub is not None:   # dated from the tap's /clock
                self._taker.destroy_subscription(self._clock_sub)
                self._clock_sub = None
            return True
        self._subscribe_raw(name, msg_class, offered)
        return True

    def _subscribe_raw(self, name, msg_class, offered):
        self._recorded[name] = self._taker.create_subscription(
            msg_class, name, _never_called, qos.recording_profile(offered), raw=True)
        self._watch_losses(name, self._recorded[name])

    def _check_tapped(self, name, type_name):
        """A publisher of a tapped topic outside this process: subscribe to it from now on."""
        if self.count_publishers(name) <= tap.publisher_count(name):
            return
        publishers = self.get_publishers_info_by_topic(name)
        tap.release(name)
        self.drain()     # what the tap handed over so far, before the subscription's first
        self._subscribe_raw(name, message_class(type_name), [p.qos_profile for p in publishers])
        if name == CLOCK and self._sim_time:
            self._clock_sub = self._taker.create_subscription(
                ClockMsg, CLOCK, _never_called, qos.recording_profile([]), raw=True)
        self.get_logger().info(f'{name}: a publisher outside this process; subscribed')

    def drain(self):
        """Take every received message and write it with its log and publish times."""
        taken = []
        subscriptions = [(n, sub) for n, sub in self._recorded.items() if sub is not None]
        if self._clock_sub is not None:
            subscriptions.append((None, self._clock_sub))
        for name, sub in subscriptions:
            while True:
                item = sub.handle.take_message(sub.msg_type, True)
                if item is None:
                    break
                data, info = item
                taken.append((info['received_timestamp'], info['source_timestamp'], name, data))
        tapped, self._tapped[:] = self._tapped[:], ()
        if (not taken and not tapped) or self.recording_failure is not None:
            return   # after a failed write: taken (the queues must not grow) and dropped
        # handed over at publication: received = published (the same clock as the rmw's stamps)
        taken.extend((t, t, name, data) for t, name, data in tapped)
        taken.sort(key=itemgetter(0))
        try:
            self._write(taken)
        except BagWriteError as exc:
            self._stop_recording(exc)

    def _write(self, taken):
        """Write the taken messages in receive order, with their log and publish times."""
        write = self.writer.write
        clock_tapped = self._recorded.get(CLOCK, False) is None
        for received_ns, source_ns, name, data in taken:
            if not self._sim_time:
                write(name, data, received_ns, source_ns)
                continue
            if name is None or (name == CLOCK and clock_tapped):   # /clock dates what follows
                stamp = deserialize_message(data, ClockMsg).clock
                self._sim_now_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
                if name is None:
                    continue
            # Before the first /clock both are 0 (as rosbag2's log time); never negative.
            write(name, data, self._sim_now_ns,
                  max(self._sim_now_ns - (received_ns - source_ns), 0))

    def close(self):
        """Finalise the bag (MCAP summary, metadata.yaml); the node stays usable for teardown."""
        self.drain()
        self.count_losses()
        self.writer.custom_data[MESSAGES_LOST_KEY] = json.dumps(self.messages_lost)
        for event in self._lost_events.values():
            if event is not None:
                event.destroy_when_not_in_use()
        self._lost_events.clear()
        for name, sub in list(self._recorded.items()) + [(None, self._clock_sub)]:
            if sub is not None:
                self._taker.destroy_subscription(sub)
            elif name is not None:
                tap.release(name)
        self._recorded.clear()
        self._taker.destroy_node()
        self.writer.close()
        lost = self.messages_lost
        if lost:
            self.get_logger().error(f'closed {self.writer.path}: messages lost {lost}')
        else:
            self.get_logger().info(f'closed {self.writer.path}')


def main(args=None):
    """Run a RecorderNode until SIGINT/SIGTERM, then close its bag while the context is valid."""
    return runtime.run_node(RecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
