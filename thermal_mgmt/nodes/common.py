"""Shared helpers of the graph nodes: model parameters, QoS, step inputs, diagnostics, main loop.

Every node declares the model's dotted ROS parameters (defaults from the params-file named by the
environment variable THERMAL_MGMT_CONFIG, else config/thermal_mgmt.yaml), so `--ros-args
--params-file FILE` overrides them; run-time changes are validated through the model
(`params.parse_flat`), a rejected change keeps the old value and says why.

Time: `lockstep` (bool) nodes consume the k-th message of each input as step k (reliable, deep
queues, no message lost); otherwise they use the latest value of each input. With `use_sim_time`
the node clock follows /clock (published by the plant in `--rate R > 1` and lock-step modes).
"""
import ctypes
import math
import os
import signal
import time
from collections import deque

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Temperature

from thermal_mgmt import paths, topics
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import params

CONFIG_ENV = 'THERMAL_MGMT_CONFIG'
START_TOPIC = topics.GRAPH_START      # std_msgs/String JSON run info, transient local
READY_TOPIC = topics.GRAPH_READY      # std_msgs/String JSON matched endpoint counts, until start
# Data topics in real time: reliable, keep last 100 (1 s at 100 Hz; nodes use the latest value).
DATA_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
# Lock-step runs as fast as the ring goes, 3500 steps/s with the mechanical law: a writer keeps
# the last `depth` samples for a reader that lags (the recorder), so 100 were 30 ms of slack.
LOCKSTEP_DATA_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               history=HistoryPolicy.KEEP_LAST,
                               durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAG_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)

# a node process whose main loop (or clean-up) is stuck this long exits (s)
HANG_EXIT_S = 10.0

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)


def model_config_path():
    """The params-file whose model values are the declared defaults."""
    return os.environ.get(CONFIG_ENV) or str(paths.default_config_path())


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


def wall_clock():
    """A steady clock for timers that must run whatever the ROS time does."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def set_parent_death_signal(sig=signal.SIGTERM):
    """Linux: get `sig` when the parent dies (no orphan if the launcher is SIGKILLed)."""
    try:
        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.prctl(1, int(sig), 0, 0, 0)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class StepInputs:
    """Inputs of one node: lock-step queues (k-th message = step k) or latest values."""

    def __init__(self, lockstep, names):
        self.lockstep = lockstep
        self._queues = {name: deque() for name in names}
        self.latest = dict.fromkeys(names)
        self.counts = dict.fromkeys(names, 0)

    def put(self, name, value):
        """Store one message's value."""
        self.counts[name] += 1
        self.latest[name] = value
        if self.lockstep:
            self._queues[name].append(value)

    def ready(self, names=None):
        """Lock-step: every named queue holds a value; else: every named input was seen once."""
        names = self._queues if names is None else names
        if self.lockstep:
            return all(self._queues[n] for n in names)
        return all(self.latest[n] is not None for n in names)

    def take(self, names=None):
        """The values of this step (pops the lock-step queues), as a dict."""
        names = list(self._queues if names is None else names)
        if self.lockstep:
            return {n: self._queues[n].popleft() for n in names}
        return {n: self.latest[n] for n in names}

    def feed(self, name, value, trigger, compute):
        """Store a value, then call compute(**values) for every step that is complete.

        Lock-step: each step whose every queue holds a value. Real time: one step per message of
        the `trigger` input, with the latest value of every other input.
        """
        self.put(name, value)
        if self.lockstep:
            while self.ready():
                compute(**self.take())
        elif name == trigger and self.ready():
            compute(**self.take())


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


class GraphNode(Node):
    """A node with the model parameters declared and validated, diagnostics and clean shutdown."""

    #: hot nodes without run-time parameters: no parameter services, no /rosout (13-20 % faster)
    LEAN = False

    def __init__(self, node_name, *, model=True, **kwargs):
        if self.LEAN:
            kwargs.setdefault('start_parameter_services', False)
            kwargs.setdefault('enable_rosout', False)
        super().__init__(node_name, **kwargs)
        self._model_names = []
        self.config = None
        self.declare_parameter('lockstep', False)
        self.declare_parameter('wait_for_start', False)
        self.declare_parameter('diagnostics_period_s', 1.0)
        self.lockstep = bool(self.get_parameter('lockstep').value)
        self.data_qos = LOCKSTEP_DATA_QOS if self.lockstep else DATA_QOS
        if model:
            self._declare_model()
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DIAG_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        period = float(self.get_parameter('diagnostics_period_s').value)
        if period > 0:
            self.create_timer(period, self.publish_diagnostics, clock=wall_clock())
        self.started = not bool(self.get_parameter('wait_for_start').value)
        self.run_info = {}
        self._go = False
        from std_msgs.msg import String
        self._start_sub = self.create_subscription(String, START_TOPIC, self._on_start,
                                                   LATCHED_QOS)
        self._ready_pub = self.create_publisher(String, READY_TOPIC, LATCHED_QOS)
        self._ready_timer = self.create_timer(0.1, self._report_ready, clock=wall_clock())

    def _report_ready(self):
        """Until the start: matched endpoint counts, so the launcher knows discovery is complete."""
        import json
        from std_msgs.msg import String
        if self._go:
            self._ready_timer.cancel()
            return
        pubs = {p.topic_name: p.get_subscription_count() for p in self.publishers}
        subs = {s.topic_name: s.get_publisher_count() for s in self.subscriptions}
        self._ready_pub.publish(String(data=json.dumps(
            {'node': self.get_name(), 'pubs': pubs, 'subs': subs})))

    # -- model parameters -------------------------------------------------------------------
    def _declare_model(self):
        path = model_config_path()
        try:
            defaults = params.config_parameters(path)
        except UserError as exc:
            raise UserError(f'{self.get_name()}: {exc}') from None
        dynamic = ParameterDescriptor(dynamic_typing=True)
        for name, value in defaults.items():
            self.declare_parameter(name, value, dynamic)
        self._model_names = list(defaults)
        self.config = params.parse_flat(
            {n: self.get_parameter(n).value for n in self._model_names},
            source=f'{self.get_name()} parameters')

    @property
    def dt(self):
        """The control period, s."""
        return self.config.control.period_s

    def _on_set_parameters(self, changes):
        model_changes = {p.name: p.value for p in changes if p.name in self._model_names}
        other = [p for p in changes if p.name not in self._model_names]
        new_config = None
        if model_changes:
            if any(n.startswith(('engine.', 'combustion.', 'pump.', 'hydraulics.', 'simulation.'))
                   for n in model_changes) and self.executor is not None and self._running_model():
                return SetParametersResult(
                    successful=False,
                    reason='plant/pump/combustion parameters are fixed while the graph runs; '
                           'only control.* (targets, gains) may change')
            flat = {n: self.get_parameter(n).value for n in self._model_names}
            flat.update(model_changes)
            try:
                new_config = params.parse_flat(flat, source=f'{self.get_name()} parameters')
            except UserError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            if new_config.control.period_s != self.config.control.period_s:
                return SetParametersResult(successful=False,
                                           reason='control.period_s is fixed while running')
        reason = self.check_node_parameters(other)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        if new_config is not None:
            try:
                self.apply_config(new_config)
            except (UserError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.config = new_config
        self.apply_node_parameters(other)
        return SetParametersResult(successful=True)

    def _running_model(self):
        return True

    def check_node_parameters(self, changes):
        """Reason to reject node-specific parameter changes, or '' to accept (override)."""
        return ''

    def apply_node_parameters(self, changes):
        """Apply accepted node-specific parameter changes (override)."""

    def apply_config(self, config):
        """Apply an accepted model config change (override; raise ValueError to reject)."""

    # -- start gate -------------------------------------------------------------------------
    def _on_start(self, msg):
        self._go = True
        if self.started:
            return
        import json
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
        """Publish this node's status on /diagnostics."""
        level, message, values = self.diagnostic_status()
        status = DiagnosticStatus(level=level, name=f'thermal_mgmt: {self.get_name()}',
                                  message=message, hardware_id=self.get_name(),
                                  values=key_values(values))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def close(self):
        """Last words before destruction (override)."""


def finite(value):
    """True for a finite float."""
    return isinstance(value, float) and math.isfinite(value)


def _spin(node):
    """Spin `node` with an EventsExecutor via spin_once (its spin() busy-loops here) until
    shutdown; a main loop stuck for HANG_EXIT_S ends the process.

    A shutdown (SIGINT/SIGTERM) wakes spin_once at once, so the timeout is long (each empty
    wake-up costs CPU: 0.4 % of a core per node at 20 Hz). The hang guard is faulthandler's
    watchdog thread, which needs no GIL: a node blocked inside the middleware (e.g. on a lock of
    a SIGKILLed peer) still exits, with every thread's traceback in its log, instead of
    outliving the launcher.
    """
    import faulthandler
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor()
    executor.add_node(node)
    armed_s = -math.inf
    while rclpy.ok():
        now = time.monotonic()
        if now - armed_s > 1.0:          # re-arm once a second, not per event
            faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)
            armed_s = now
        executor.spin_once(timeout_sec=1.0)


def run_node(factory, args=None):
    """`main()` of a node: init, spin until SIGINT/SIGTERM or shutdown, clean up."""
    import faulthandler
    import gc
    import sys
    set_parent_death_signal()
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        # Everything built so far lives as long as the node: keep it out of the cyclic GC, whose
        # full collections would otherwise scan it all (a pause of milliseconds, a late step).
        gc.collect()
        gc.freeze()
        _spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except UserError as exc:
        print(f'{sys.argv[0]}: error: {exc}', file=sys.stderr)
        code = 2
    finally:
        faulthandler.dump_traceback_later(HANG_EXIT_S, exit=True)   # clean-up may hang too
        try:
            if node is not None:
                try:
                    node.close()
                finally:
                    node.destroy_node()
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code
