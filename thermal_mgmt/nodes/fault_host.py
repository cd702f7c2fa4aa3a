"""The ROS side of the HIL fault injectors (`thermal_mgmt.hil.faults`): a node's `hil_faults`.

Every GraphNode declares `hil_faults` (string, JSON list of faults; '' (default): none; set by
`thermal-mgmt test` for the nodes where each fault acts). `FaultHost` builds the node's
injectors from it; the node calls them in its step (the plant: `sensor`, the pump: `pump`, the
controller under test: `controller`); publishers of a faulted topic are wrapped so that their
n-th message goes through the topic's injector. When a fault window starts or ends the host
publishes the event on `/hil/fault_events` (std_msgs/String JSON {fault, kind, name, event
start|end, step, time_s}; transient local, so the recorder has every event whenever it joined).
"""
import copy as _copy
import os
import signal

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from thermal_mgmt import topics
from thermal_mgmt.errors import UserError
from thermal_mgmt.hil.faults import KILL, PASS, SILENT, injectors

EVENTS_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class FaultyPublisher:
    """A publisher whose messages pass a topic's injector first (the n-th message is step n)."""

    def __init__(self, publisher, injector, host):
        self._publisher, self._injector, self._host = publisher, injector, host
        self.n = 0

    def publish(self, msg):
        """Send the injector's message for this one (none if it is lost)."""
        n, self.n = self.n, self.n + 1
        self._host.report(self._injector, n)
        out = self._injector.publish(n, msg)
        if out is not None:
            self._publisher.publish(out)

    def __getattr__(self, name):
        return getattr(self._publisher, name)


class FaultHost:
    """The injectors of one node and its fault-event publisher."""

    def __init__(self, node, text, dt_s):
        try:
            found = injectors(text, dt_s, copy=_copy.deepcopy)
        except (ValueError, KeyError, TypeError) as exc:
            raise UserError(f'{node.get_name()}: parameter hil_faults: {exc}') from None
        self.sensor = found.get('sensor')
        self.pump = found.get('pump')
        self.controller = found.get('controller')
        self.topics = found['topics']
        self._events = None
        if self.sensor or self.pump or self.controller or self.topics:
            self._events = node.create_publisher(String, topics.HIL_FAULT_EVENTS, EVENTS_QOS)

    def wrap(self, publisher):
        """The publisher itself, or a FaultyPublisher if its topic has faults."""
        injector = self.topics.get(publisher.topic_name)
        return publisher if injector is None else FaultyPublisher(publisher, injector, self)

    def inject_command(self, k, value, publisher, msg):
        """The controller fault of step k: True to publish `value` as usual.

        False when the fault did instead: nothing (silent), its own command (NaN, out of
        range) on `publisher` with `msg`; a kill ends the process here, as SIGKILL would.
        """
        self.report(self.controller, k)
        action = self.controller.action(k)
        if action == PASS:
            return True
        if action == KILL:
            os.kill(os.getpid(), signal.SIGKILL)
        if action != SILENT:
            msg.data = float(action)
            publisher.publish(msg)
        return False

    def report(self, injector, k):
        """Publish the events of `injector` at step k."""
        import json
        for event in injector.events(k):
            self._events.publish(String(data=json.dumps(event)))
