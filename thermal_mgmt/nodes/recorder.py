"""Recorder node: records discovered topics into a rosbag2-compatible MCAP bag.

Parameters:
  bag_dir (str, default `bags/<YYYY-mm-dd_HH-MM-SS>`): bag directory; must not hold a bag yet.
  include_regex (str, default `.*`): record topics whose full name matches (re.fullmatch).
  exclude_regex (str, default ``): skip topics whose name matches, even if included.
  record_rosout (bool, default False): /rosout is log traffic (kept in the ROS logs), so it is
      skipped unless this is set. /parameter_events is recorded (parameter changes matter).
  discovery_period_s (float, default 0.5): period of the topic discovery, on wall time.

Topics are subscribed raw (CDR bytes, no deserialisation) with KEEP_ALL history, RELIABLE if
every publisher is reliable, TRANSIENT_LOCAL if every publisher is; the publishers' offered QoS
profiles go into the channel metadata. A topic is subscribed once it has a publisher whose type
is installed here; QoS of publishers appearing later is not added.

Times: log_time is the node clock's now() when the callback runs, so with use_sim_time it is on
/clock time (0 before the first /clock message, like rosbag2). publish_time equals log_time: the
publisher's source timestamp is only in the message info, and this rclpy build's EventsExecutor
fails (SystemError) on (msg, msg_info) callbacks; it would also be on system time, not sim time.

Readiness: every time the set of recorded topics grows, the node logs `recording N topics: ...`
and publishes the sorted topic list as JSON (std_msgs/String, transient local) on `~/ready`;
in-process users read `RecorderNode.recorded_topics`. The open chunk is flushed every 0.1 s of
wall time (at most 0.35 s lost on SIGKILL); SIGINT/SIGTERM close the bag completely.
"""
import datetime
import json
import re
import signal

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from thermal_mgmt.bag import qos
from thermal_mgmt.bag.errors import UnknownTypeError
from thermal_mgmt.bag.msgdefs import message_class
from thermal_mgmt.bag.writer import BagWriter

ROSOUT = '/rosout'
_FLUSH_TIMER_S = 0.1
_READY_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def default_bag_dir():
    """`bags/<local time>`, the bag directory when the parameter is not set."""
    return f'bags/{datetime.datetime.now():%Y-%m-%d_%H-%M-%S}'


class RecorderNode(Node):
    """Discovers topics periodically and writes every message to a BagWriter."""

    def __init__(self, node_name='recorder', **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        self.declare_parameter('bag_dir', '')
        self.declare_parameter('include_regex', '.*')
        self.declare_parameter('exclude_regex', '')
        self.declare_parameter('record_rosout', False)
        self.declare_parameter('discovery_period_s', 0.5)
        self.bag_dir = self.get_parameter('bag_dir').value or default_bag_dir()
        self._include = re.compile(self.get_parameter('include_regex').value)
        exclude = self.get_parameter('exclude_regex').value
        self._exclude = re.compile(exclude) if exclude else None
        self._record_rosout = self.get_parameter('record_rosout').value
        self.writer = BagWriter(self.bag_dir)
        self._recorded = {}
        self._skipped = set()   # topics whose type is not installed (warned once)
        self._ready_pub = self.create_publisher(String, '~/ready', _READY_QOS)
        self._own_topics = {self._ready_pub.topic_name}
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.get_parameter('discovery_period_s').value, self.discover,
                          clock=wall)
        self.create_timer(_FLUSH_TIMER_S, self.writer.flush_if_due, clock=wall)
        self.get_logger().info(f'recording into {self.writer.path}')
        self.discover()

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
        """Subscribe to every new wanted topic that has a publisher."""
        added = []
        for name, types in self.get_topic_names_and_types():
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
            self._ready_pub.publish(String(data=json.dumps(topics)))

    def _subscribe(self, name, type_name, offered):
        try:
            msg_class = message_class(type_name)
            self.writer.add_topic(name, type_name, [qos.profile_to_dict(p) for p in offered])
        except UnknownTypeError as exc:
            self._skipped.add(name)
            self.get_logger().warning(f'not recording {name}: {exc}')
            return False
        clock = self.get_clock()
        write = self.writer.write

        def on_message(data):
            now = clock.now().nanoseconds
            write(name, data, now, now)

        self._recorded[name] = self.create_subscription(
            msg_class, name, on_message, qos.recording_profile(offered), raw=True)
        return True

    def close(self):
        """Finalise the bag (MCAP summary, metadata.yaml); the node stays usable for teardown."""
        for sub in self._recorded.values():
            self.destroy_subscription(sub)
        self._recorded.clear()
        self.writer.close()
        self.get_logger().info(f'closed {self.writer.path}')


def main(args=None):
    """Run a RecorderNode until SIGINT/SIGTERM, then close its bag while the context is valid."""
    stop = []
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    node = None
    try:
        node = RecorderNode()
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
