"""The launcher's own node: is the graph up (discovery), go (/graph/start), progress, status.

It checks that every planned node is there, that every topic has its publishers and
subscribers, that the recorder subscribes every topic and has matched the publishers of
hardware, which reports no matches itself (`/recorder/ready`), and that every node has matched
each of its peers (their `/graph/ready` reports), says go on `/graph/start`
(std_msgs/String JSON run info, transient local, recorded with the run) and follows the plant's
step and every node's status on /diagnostics.
"""
import json
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from thermal_mgmt import topics
from thermal_mgmt.graph.names import RECORDER_NODE
from thermal_mgmt.nodes import common

RECORDER_READY = f'/{RECORDER_NODE}/ready'
RECORDER_COUNTS = f'/{RECORDER_NODE}/counts'
_REPORTS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _status_values(status):
    return {kv.key: kv.value for kv in status.values}


class Monitor(Node):
    """Discovery checks, the start signal and progress of one planned run."""

    def __init__(self, plan):
        super().__init__(topics.LAUNCHER_NODE, start_parameter_services=False)
        self.plan = plan
        self.step = 0
        self.done = False
        self.recorded = {}      # the recorder's topics: {topic: matched publishers}
        self.status = {}
        self.heard = set()     # the nodes whose /diagnostics came (cleared by whoever waits)
        self.reports = {}
        self.endpoints = plan.expected_endpoints()
        self.start_pub = self.create_publisher(String, topics.GRAPH_START, common.LATCHED_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag,
                                 common.DIAG_QOS)
        self.create_subscription(String, RECORDER_READY, self._on_ready, common.LATCHED_QOS)
        self.create_subscription(String, common.READY_TOPIC, self._on_report, _REPORTS_QOS)
        self.started = False      # another launcher's go (a graph split with --only)
        self.create_subscription(String, topics.GRAPH_START, self._on_start, common.LATCHED_QOS)
        self.recorder_counts = {}
        self.create_subscription(String, RECORDER_COUNTS, self._on_counts, 10)

    def _on_start(self, _msg):
        self.started = True

    def _on_counts(self, msg):
        try:
            self.recorder_counts = json.loads(msg.data)
        except ValueError:
            pass

    def recorder_behind(self):
        """True while this launcher's recorder has fewer plant steps than the plant sent."""
        if not self.plan.records:
            return False
        # a sensor that is not ideal may send fewer readings than steps (a dropout): the
        # solid's temperature beside it has one per step
        head = topics.HEAD_TEMPERATURE_TRUE if topics.HEAD_TEMPERATURE_TRUE in \
            self.recorder_counts else topics.HEAD_TEMPERATURE
        return any(self.recorder_counts.get(t, 0) < self.step for t in (head, topics.HEAT_FLOW))

    def _on_report(self, msg):
        try:
            report = json.loads(msg.data)
            self.reports[report['node']] = report
        except (ValueError, KeyError, TypeError):
            pass

    def _on_diag(self, msg):
        for status in msg.status:
            self.heard.add(status.hardware_id)
            values = _status_values(status)
            level = status.level
            level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
            self.status[status.hardware_id] = (level, status.message, values)
            if status.hardware_id == topics.ENGINE_PLANT_NODE:
                self.step = int(values.get('step', self.step))
                self.done = self.done or values.get('done') == 'True'

    def _on_ready(self, msg):
        try:
            report = json.loads(msg.data)
            recorded, tapped = dict(report['matched']), set(report['tapped'])
        except (ValueError, TypeError, KeyError):
            return
        self.recorded = recorded
        # the recorder (here or in another launcher) says which topics it takes from `tap`
        self.endpoints = self.plan.expected_endpoints(tapped)

    def missing(self):
        """What the graph still lacks before the start ('' once everything is matched)."""
        plan = self.plan
        names = {n for n, _ in self.get_node_names_and_namespaces()}
        missing = sorted(set(plan.split.expected) - names)
        if missing:
            return f'nodes {", ".join(missing)}'
        for topic, (p, s) in self.endpoints.items():
            if self.count_publishers(topic) < p or self.count_subscribers(topic) < s:
                return f'endpoints of {topic}'
        if plan.bag_dir:
            lacking = sorted(set(plan.recorded_topics()) - set(self.recorded))
            if lacking:
                return f'recorder subscriptions {", ".join(lacking)}'
            # Hardware reports no matches of its own: the recorder's view of its publishers.
            for spec in plan.nodes:
                if spec.name in plan.split.hardware:
                    for t in spec.pubs:
                        if self.recorded.get(t, 0) < self.endpoints[t][0]:
                            return f'recorder: publishers of {t}'
        for spec in plan.nodes:   # every node has matched every peer (its own view)
            if spec.name == RECORDER_NODE or spec.name in plan.split.hardware:
                continue
            report = self.reports.get(spec.name)
            if report is None:
                return f'readiness of {spec.name}'
            for t in spec.pubs:
                if report['pubs'].get(t, 0) < self.endpoints[t][1]:
                    return f'{spec.name}: subscribers of {t}'
            for t in spec.subs:
                if plan.bus_subscribes(spec, t):
                    continue
                if report['subs'].get(t, 0) < self.endpoints[t][0]:
                    return f'{spec.name}: publishers of {t}'
        return ''

    def go(self):
        """Publish the run info on /graph/start: every node starts."""
        info = dict(self.plan.info, started_wall_s=time.time())
        info['realtime'] = dict(info['realtime'], nodes={   # what each node really got
            name: r.get('realtime', {}) for name, r in sorted(self.reports.items())})
        self.start_pub.publish(String(data=json.dumps(info)))

    def statistics(self):
        """{node: {level, message, values}} of the last /diagnostics of every node."""
        return {k: {'level': v[0], 'message': v[1], 'values': v[2]}
                for k, v in self.status.items()}
