"""Live view: a Foxglove WebSocket server that serves every topic of the graph, as it goes.

    foxglove_server --ros-args -p port:=8765 -p host:=127.0.0.1

The Foxglove app (desktop or web) connects to `ws://HOST:PORT` and sees one channel per graph
topic, with the `ros2msg` schema text rosbag2 stores (msgdefs) and the CDR bytes as received
(raw subscriptions, no deserialisation), so the same layout opens a live run and its bag.

ROS parameters:
  port (int, default 8765), host (str, default 127.0.0.1: this machine only; another address
      exposes the graph's data to the network without authentication);
  discovery_period_s (float, default 0.5): period of the topic discovery, on wall time;
  backlog (int, default 64): messages queued per client; when a client is slow the oldest are
      dropped (the graph never waits for a client);
  sim_time (bool, default False): the graph runs on /clock (server time and message times
      follow it; 0 before the first /clock, as the recorder's log times); else wall time;
  read_only (bool, default False): look, do not act: no services, no playback control, no
      parameter changes (parameters are still read);
  playback_range_ns (int array, default [0, 0]): [start, end] bag time of a playing bag
      (`play --foxglove`): Foxglove's playback controls drive the bag player.

Besides the topics it offers (foxglove_controls) the control services of the controller
manager and the bag player, every node's parameters (set through the node's own checks), and
playback control of `play`.

It stays off the control ring: a process of its own at normal priority (`run --foxglove`
starts it like the recorder, never in the ring's processes), subscriptions BEST_EFFORT with
depth 1 (a reliable reader could hold a writer's history; this one keeps only the latest
sample when it falls behind; latched topics are read RELIABLE / TRANSIENT_LOCAL, depth 1, for
their last value). Time follows the graph's clock (see sim_time).
"""
import math
import socket
import sys
import time

import foxglove
from foxglove import Capability, Channel, Schema
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterEvent,
)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg

from thermal_mgmt import topics
from thermal_mgmt.bag import msgdefs
from thermal_mgmt.bag.errors import UnknownTypeError
from thermal_mgmt.nodes import runtime
from thermal_mgmt.nodes.foxglove_controls import Controls, forwarded
from thermal_mgmt.nodes.parameters import INT64_MAX, TypedParameters
from thermal_mgmt.nodes.qos import LATCHED_QOS

LOCAL_HOSTS = ('127.0.0.1', 'localhost', '::1')
_SKIPPED = ('/rosout',)
_LIVE_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
_WALL_TIME_PERIOD_S = 0.1


def server_command(port, host=LOCAL_HOSTS[0], sim_time=False, read_only=False, playback=None):
    """The command that starts the server in a process of its own (`run/play --foxglove`).

    `playback`: (start ns, end ns) of the bag that `play` plays (None: a live graph).
    """
    start, end = playback or (0, 0)
    return [sys.executable, '-m', 'thermal_mgmt.nodes.foxglove_server', '--ros-args',
            '-r', '__node:=foxglove_server', '-p', f'port:={int(port)}', '-p', f'host:={host}',
            '-p', f'sim_time:={"true" if sim_time else "false"}',
            '-p', f'read_only:={"true" if read_only else "false"}',
            '-p', f'playback_range_ns:=[{int(start)}, {int(end)}]']


def check_port(host, port):
    """UserError unless HOST:PORT can be bound now (one line instead of a dead server process)."""
    from thermal_mgmt.errors import UserError
    if not 0 < port < 65536:
        raise UserError(f'--foxglove {port}: a TCP port is 1..65535')
    try:
        with socket.create_server((host, port), reuse_port=False):
            pass
    except OSError as exc:
        raise UserError(f'--foxglove {port}: cannot listen on {host}:{port} ({exc.strerror}); '
                        f'choose another port') from None


def exposure_warning(host, port):
    """The one warning line for a bind beyond this machine (None for a local address)."""
    if host in LOCAL_HOSTS:
        return None
    return (f'warning: the Foxglove server on {host}:{port} serves every topic of the graph to '
            f'the network, without authentication')


class FoxgloveServerNode(TypedParameters, Node):
    """Discovers the graph's topics and forwards their CDR messages to a Foxglove server."""

    def __init__(self, node_name=topics.FOXGLOVE_NODE, **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        self.declare_parameter('port', topics.FOXGLOVE_PORT, ParameterDescriptor(
            description='TCP port of the Foxglove WebSocket server',
            integer_range=[IntegerRange(from_value=0, to_value=65535)],
            read_only=True))
        self.declare_parameter('host', LOCAL_HOSTS[0], ParameterDescriptor(
            description='address to listen on',
            read_only=True))
        self.declare_parameter('discovery_period_s', 0.5, ParameterDescriptor(
            description='wall s between topic scans',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('backlog', 64, ParameterDescriptor(
            description='messages queued per client',
            integer_range=[IntegerRange(from_value=1, to_value=INT64_MAX)],
            read_only=True))
        self.declare_parameter('sim_time', False, ParameterDescriptor(
            description='stamp with the graph clock (/clock)',
            read_only=True))
        self.declare_parameter('read_only', False, ParameterDescriptor(
            description='no services, playback control or parameter changes',
            read_only=True))
        self.declare_parameter('playback_range_ns', [0, 0], ParameterDescriptor(
            description='[start, end] bag time of a playing bag, ns ([0, 0]: a live graph)',
            read_only=True))
        self.host = self.get_parameter('host').value
        self.sim_time = self.get_parameter('sim_time').value
        self.read_only = self.get_parameter('read_only').value
        start, end = (list(self.get_parameter('playback_range_ns').value) + [0, 0])[:2]
        self.controls = Controls(self, read_only=self.read_only)
        capabilities = [Capability.Time, Capability.Parameters]
        if not self.read_only:
            capabilities.append(Capability.Services)
        playback = (start, end) if end > start and not self.read_only else None
        self.server = foxglove.start_server(
            name='thermal_mgmt', host=self.host, port=self.get_parameter('port').value,
            capabilities=capabilities, supported_encodings=['cdr'],
            server_listener=self.controls, playback_time_range=playback,
            message_backlog_size=self.get_parameter('backlog').value)
        self.controls.server = self.server
        self.offered_services = set()     # ROS service names forwarded
        self.port = self.server.port
        self.channels = {}        # topic -> foxglove Channel
        self._live_subscriptions = {}
        self._skipped = set()
        self._clock_ns = None     # the graph's clock once /clock is heard
        self.create_subscription(ClockMsg, topics.CLOCK, self._on_clock, _LIVE_QOS, raw=True)
        # every node's parameter changes, to the clients that subscribed to those parameters
        self.create_subscription(ParameterEvent, '/parameter_events', self._on_parameter_event,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.get_parameter('discovery_period_s').value, self.discover,
                          clock=wall)
        self.create_timer(_WALL_TIME_PERIOD_S, self._broadcast_wall_time, clock=wall)
        self.get_logger().info(f'Foxglove server on ws://{self.host}:{self.port}')
        self.discover()

    def now_ns(self):
        """The graph's time: the last /clock with sim_time (0 before it), else wall time."""
        if self.sim_time:
            return self._clock_ns or 0
        return time.time_ns()

    def _on_parameter_event(self, event):
        changed = self.controls.parameter_event(event)
        if changed:
            self.server.publish_parameter_values(changed)

    def _on_clock(self, data):
        if self.sim_time:
            stamp = deserialize_message(data, ClockMsg).clock
            self._clock_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
            self.server.broadcast_time(self._clock_ns)
        channel = self.channels.get(topics.CLOCK)
        if channel is not None:
            channel.log(data, log_time=self.now_ns())

    def _broadcast_wall_time(self):
        if not self.sim_time:
            self.server.broadcast_time(time.time_ns())

    def discover(self):
        """Advertise a channel and subscribe for every new topic with a publisher.

        Also, unless read-only, offer every new control service (foxglove_controls.forwarded).
        """
        if not self.read_only:
            self._discover_services()
        for name, types in self.get_topic_names_and_types():
            if name in self.channels or name in self._skipped or name in _SKIPPED:
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue
            try:
                definition = msgdefs.message_definition(types[0])
                msg_class = msgdefs.message_class(types[0])
            except UnknownTypeError as exc:
                self._skipped.add(name)
                self.get_logger().warning(f'not serving {name}: {exc}')
                continue
            type_name = msgdefs.normalize_type_name(types[0])
            channel = Channel(name, message_encoding='cdr', schema=Schema(
                name=type_name, encoding='ros2msg', data=definition.encode()))
            self.channels[name] = channel
            if name == topics.CLOCK:
                continue   # forwarded by the clock subscription
            latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for p in publishers)
            self._live_subscriptions[name] = self.create_subscription(
                msg_class, name, self._forwarder(channel),
                LATCHED_QOS if latched else _LIVE_QOS, raw=True)

    def _discover_services(self):
        for name, types in self.get_service_names_and_types():
            if name in self.offered_services or not forwarded(name, types[0]):
                continue
            self.offered_services.add(name)
            try:
                self.server.add_services([self.controls.service(name, types[0])])
            except (UnknownTypeError, RuntimeError) as exc:
                self.get_logger().warning(f'not offering {name}: {exc}')

    def _forwarder(self, channel):
        def forward(data):
            channel.log(data, log_time=self.now_ns())
        return forward

    def close(self):
        """Stop the server (clients are disconnected)."""
        self.server.stop()
        self.controls.close()


def main(args=None):
    """Serve until SIGINT/SIGTERM."""
    return runtime.run_node(FoxgloveServerNode, args)


if __name__ == '__main__':
    sys.exit(main())
