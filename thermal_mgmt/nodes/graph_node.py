"""GraphNode, the base of the graph's nodes: parameters, start gate, diagnostics, step counting.

Time: `lockstep` (bool) nodes consume the k-th message of each input as step k (reliable, deep
queues, no message lost); otherwise they use the latest value of each input. With `use_sim_time`
the node clock follows /clock (published by the plant in `--rate R > 1` and lock-step modes).

Real-time parameters (read by the process runtime, `runtime.run`, right after the node is
built): `realtime` (auto|on|off, default auto), `rt_priority` (int 0..99, default 50: this node's
SCHED_FIFO priority), `cpu_affinity` (CPU list, default '': unchanged). /diagnostics reports what
the process really got (`sched_policy`, `sched_priority`, `memory_locked`, `cpu_affinity`,
`threads_fifo` of `threads`) and, on the ring's nodes, the step counts of `periods.PeriodCounter`.
"""
import json
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Temperature
from std_msgs.msg import String

from thermal_mgmt import realtime, topics
from thermal_mgmt.bag import cdr
from thermal_mgmt.nodes import bus, tap
from thermal_mgmt.nodes.fault_host import FaultHost
from thermal_mgmt.nodes.parameters import ModelParameters
from thermal_mgmt.nodes.qos import DATA_QOS, DIAG_QOS, LATCHED_QOS, LOCKSTEP_DATA_QOS
from thermal_mgmt.periods import PeriodCounter

START_TOPIC = topics.GRAPH_START      # std_msgs/String JSON run info, transient local
READY_TOPIC = topics.GRAPH_READY      # std_msgs/String JSON matched endpoint counts, until start

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)


def wall_clock():
    """A steady clock for timers that must run whatever the ROS time does."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def key_values(values):
    """Diagnostic key/values from a dict (floats with 6 significant digits)."""
    out = []
    for key, value in values.items():
        if isinstance(value, float):
            text = f'{value:.6g}'
        else:
            text = str(value)
        out.append(KeyValue(key=key, value=text))
    return out


def _bytes_reader(msg_type, decode, callback):
    """callback(view of the CDR bytes), or of the rclpy message where `decode` has no view."""
    def on_bytes(data):
        view = decode(data) if decode is not None else None
        callback(view if view is not None else deserialize_message(data, msg_type))
    return on_bytes


class TargetPublisher:
    """A controller's target (sensor_msgs/Temperature, degC), published when it changes."""

    def __init__(self, node, topic):
        self._node = node
        self._pub = node.create_publisher(Temperature, topic, node.data_qos)
        self._msg = Temperature()
        self._last_k = None

    def publish(self, target_k):
        """Publish if `target_k` differs from the last one (and at the first step)."""
        if target_k != self._last_k:
            self._last_k = target_k
            self._msg.header.stamp = self._node.get_clock().now().to_msg()
            self._msg.temperature = topics.kelvin_to_celsius(target_k)
            self._pub.publish(self._msg)


class GraphNode(ModelParameters, Node):
    """A node with the model parameters declared and validated, diagnostics and clean shutdown."""

    #: hot nodes without run-time parameters: no parameter services, no /rosout
    LEAN = False

    def __init__(self, node_name, *, model=True, **kwargs):
        if self.LEAN:
            kwargs.setdefault('start_parameter_services', False)
            kwargs.setdefault('enable_rosout', False)
        super().__init__(node_name, **kwargs)
        self._model_names = []
        self.config = None
        self.declare_parameter('lockstep', False, ParameterDescriptor(
            description='consume the k-th message of each input as step k',
            read_only=True))
        self.declare_parameter('wait_for_start', False, ParameterDescriptor(
            description='wait for /graph/start before the first step',
            read_only=True))
        self.declare_parameter('diagnostics_period_s', 1.0, ParameterDescriptor(
            description='wall s between /diagnostics (0: none)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('realtime', 'auto', ParameterDescriptor(
            description='real-time setup: auto, on or off',
            read_only=True))
        self.declare_parameter('rt_priority', realtime.DEFAULT_PRIORITY, ParameterDescriptor(
            description='SCHED_FIFO priority of this node',
            integer_range=[IntegerRange(from_value=0, to_value=realtime.MAX_PRIORITY)],
            read_only=True))
        self.declare_parameter('cpu_affinity', '', ParameterDescriptor(
            description="CPU list, e.g. '1' or '0-1' ('': unchanged)",
            read_only=True))
        self.declare_parameter('hil_faults', '', ParameterDescriptor(
            description='HIL faults this node injects (JSON; set by thermal-mgmt test)',
            read_only=True))
        self.lockstep = bool(self.get_parameter('lockstep').value)
        self.data_qos = LOCKSTEP_DATA_QOS if self.lockstep else DATA_QOS
        if model:
            self.declare_model_parameters()
        #: the node's fault injectors (`fault_host.FaultHost`; None: no model, no faults)
        self.hil = FaultHost(self, self.get_parameter('hil_faults').value, self.dt) \
            if model else None
        #: the process's real-time Setup (set by the runtime; None: not set up by it)
        self.realtime_setup = None
        #: step counts of a ring node (None: the node does not count its periods)
        self.periods = None
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DIAG_QOS)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        period = float(self.get_parameter('diagnostics_period_s').value)
        if period > 0:
            self.create_timer(period, self.publish_diagnostics, clock=wall_clock())
        self.started = not bool(self.get_parameter('wait_for_start').value)
        self.run_info = {}
        self._go = False
        self._start_sub = self.create_subscription(String, START_TOPIC, self._on_start,
                                                   LATCHED_QOS)
        self._ready_pub = self.create_publisher(String, READY_TOPIC, LATCHED_QOS)
        self._ready_timer = self.create_timer(0.1, self._report_ready, clock=wall_clock())

    def create_publisher(self, *args, **kwargs):
        """A publisher a recorder of this process may take (`tap`), HIL faults in front of it."""
        publisher = tap.wrap(super().create_publisher(*args, **kwargs))
        hil = getattr(self, 'hil', None)
        return publisher if hil is None else hil.wrap(publisher)

    def destroy_publisher(self, publisher):
        """Destroy a publisher of this node (and its place in `tap`)."""
        if publisher in self.publishers:
            tap.unwrap(publisher)
        return super().destroy_publisher(publisher)

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """A subscription; a fixed-layout type is taken as bytes and read by `bag.cdr`.

        The callback gets a view with the message's attributes (`data`, `temperature`,
        `header.stamp`), or the rclpy message for bytes the view does not read. A topic the bus
        delivers in this process (`nodes.bus`, lock-step) is subscribed there, not in the
        middleware.
        """
        latched = getattr(qos_profile, 'durability', None) == DurabilityPolicy.TRANSIENT_LOCAL
        if bus.delivers(topic) and not latched and not kwargs.get('raw'):
            return bus.subscribe(topic, _bytes_reader(msg_type, cdr.decoder(msg_type), callback))
        # not /clock: rclpy's time source subscribes through here and wants its own message
        decode = None if kwargs.get('raw') or msg_type is ClockMsg else cdr.decoder(msg_type)
        if decode is None:
            return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        return super().create_subscription(msg_type, topic,
                                           _bytes_reader(msg_type, decode, callback),
                                           qos_profile, raw=True, **kwargs)

    def realtime_request(self):
        """The real-time setup this node's parameters ask for (validated)."""
        policy = realtime.check_policy(self.get_parameter('realtime').value,
                                       f'{self.get_name()}: parameter realtime')
        where = f'{self.get_name()}: parameter rt_priority'
        priority = realtime.check_priority(self.get_parameter('rt_priority').value, where)
        cpus = realtime.parse_cpus(self.get_parameter('cpu_affinity').value,
                                   f'{self.get_name()}: parameter cpu_affinity')
        return realtime.Request(policy=policy, priority=priority, cpus=cpus,
                                where=f'{self.get_name()}: realtime')

    def count_periods(self, period_s):
        """Count this node's missed and late steps of `period_s` (ring nodes, real time)."""
        if not self.lockstep:
            self.periods = PeriodCounter(int(round(period_s * 1e9)))
        return self.periods

    def realtime_values(self):
        """What the process really got (read back from the kernel): policy, priority, memory."""
        if self.realtime_setup is None:
            return {}
        r = self.realtime_setup.report()
        return {'sched_policy': r['policy'], 'sched_priority': r['priority'],
                'memory_locked': r['memory_locked'], 'cpu_affinity': r['cpu_affinity'],
                'threads': r['threads'], 'threads_fifo': r['threads_fifo']}

    def _report_ready(self):
        """Until the start: matched endpoints (discovery complete?) and the real-time setup."""
        if self._go:
            self._ready_timer.cancel()
            return
        pubs = {p.topic_name: p.get_subscription_count() for p in self.publishers}
        subs = {s.topic_name: s.get_publisher_count() for s in self.subscriptions}
        self._ready_pub.publish(String(data=json.dumps(
            {'node': self.get_name(), 'pubs': pubs, 'subs': subs,
             'realtime': self.realtime_values()})))

    # -- start gate -------------------------------------------------------------------------
    def _on_start(self, msg):
        self._go = True
        if self.started:
            return
        try:
            self.run_info = json.loads(msg.data)
        except ValueError:
            self.run_info = {}
        self.started = True
        self.on_start()

    def on_start(self):
        """Called once when the launcher says go (or never, without wait_for_start)."""

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostic_status(self):
        """(level, message, values dict) of this node (override)."""
        return OK, 'running', {}

    def publish_diagnostics(self):
        """Publish this node's status on /diagnostics (with its scheduling and step counts)."""
        level, message, values = self.diagnostic_status()
        values = dict(values, **self.realtime_values())
        if self.periods is not None:
            values.update(self.periods.values())
        status = DiagnosticStatus(level=level, name=f'thermal_mgmt: {self.get_name()}',
                                  message=message, hardware_id=self.get_name(),
                                  values=key_values(values))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def close(self):
        """Last words before destruction (override)."""
