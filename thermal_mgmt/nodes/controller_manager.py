"""controller_manager: every candidate keeps computing, exactly one is forwarded to the pump.

Candidates publish std_msgs/Float64 kg/s on `/controller/<name>/flow_command`: the built-ins of
parameter `candidates` and any external node publishing on such a topic (discovered every
`discovery_period_s`, or registered with the switch service). The active one's commands are
forwarded to `/pump/flow_command`: on arrival in real/sim time; in lock-step the k-th command of
the active candidate for step k, exactly one per step.

Services (standard types only, JSON in strings):
- `~/switch_candidate` (rcl_interfaces/srv/SetParameters): request parameters `activate`
  (string, the candidate to activate), optional `deactivate` (string), `strict` (bool, default
  false), `timeout` (double s, default 0), `topic` (string: register `activate` as an external
  candidate on this topic first). Strict: every named candidate must exist, `deactivate` must be
  the active one and `activate` must be fresh, else nothing changes. Best effort: an unknown
  `deactivate` is ignored; if `activate` is not fresh yet and timeout > 0 the switch is pending
  until it is (at most timeout). Response: one SetParametersResult, `successful` and `reason` =
  JSON {"result": "switched"|"pending"|"rejected", "active", "previous", "requested_at_s",
  "message"}. The switch takes effect with the next forwarded command; `~/list_candidates`
  reports it (`last_switch.effective_at_s`, `effective_step`).
- `~/list_candidates` (std_srvs/srv/Trigger): `message` = JSON {"active", "fallback",
  "time_s", "step", "switches", "watchdog_trips", "last_switch", "candidates": [{"name", "topic",
  "state": "active"|"inactive", "fresh", "age_s", "last_command", "messages"}]}.
- `~/active_controller` (std_msgs/String, transient local): the active candidate's name.
- `~/switch_events` (std_msgs/String JSON): every switch request (`"event": "request"`, its
  parameters, the reply) and every switch (`"event": "switch"`, from, to, reason: request,
  pending, watchdog), with the node-clock time and the step.

Lock-step switch schedule: parameter `switch_schedule` ('STEP:NAME,...', set by `run --lockstep
--switch TIME:STRATEGY`): NAME becomes active exactly at step STEP, with the live swap's
handover (its answer for STEP is the first one forwarded).

Watchdog: the active candidate silent for more than `watchdog_periods` periods (node clock; in
lock-step `lockstep_timeout_s` of wall time) -> switch to `fallback` (default mechanical) if it is
fresh; if nothing fresh is left, forwarding stops and the pump goes fail-safe. The check runs on
each fallback message in real time (on a 10 ms wall timer in lock-step).

The rules (forwarding, freshness, requests, pending switches, watchdog) are
`thermal_mgmt.control.manager.SwitchRules`, pure and unit-tested; this node wires them to ROS.
"""
import json
import math
import sys
import time

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import parameter_value_to_python
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from thermal_mgmt import topics
from thermal_mgmt.control import lockstep, strategies
from thermal_mgmt.control.manager import Settings, SwitchRules
from thermal_mgmt.control.schedule import parse_schedule
from thermal_mgmt.errors import UserError
from thermal_mgmt.nodes import common

_PREFIX, _SUFFIX = '/controller/', '/flow_command'


class ControllerManager(common.GraphNode):
    """The manager node: ROS wiring of SwitchRules."""

    def __init__(self, node_name=topics.MANAGER_NODE, **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('candidates', list(strategies.CANDIDATES), ParameterDescriptor(
            description='the candidate controllers',
            read_only=True))
        self.declare_parameter('active', strategies.FALLBACK, ParameterDescriptor(
            description='the active controller at start',
            read_only=True))
        self.declare_parameter('fallback', strategies.FALLBACK, ParameterDescriptor(
            description='watchdog target when the active one goes silent',
            read_only=True))
        self.declare_parameter('watchdog_periods', 3.0, ParameterDescriptor(
            description='control periods of silence before the fallback',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter(
            'lockstep_timeout_s', lockstep.MANAGER_TIMEOUT_S, ParameterDescriptor(
                description='lock-step: wall s of silence before the fallback',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
                read_only=True))
        self.declare_parameter('discovery_period_s', 1.0, ParameterDescriptor(
            description='wall s between scans for external candidates',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('switch_schedule', '', ParameterDescriptor(
            description="lock-step switches 'STEP:NAME,...'",
            read_only=True))
        periods = float(self.get_parameter('watchdog_periods').value)
        try:
            schedule = parse_schedule(self.get_parameter('switch_schedule').value)
        except ValueError as exc:
            raise UserError(f'{self.get_name()}: {exc}') from None
        self.rules = SwitchRules(
            Settings(active=self.get_parameter('active').value,
                     fallback=self.get_parameter('fallback').value, lockstep=self.lockstep,
                     timeout_s=periods * self.dt, watchdog_steps=math.ceil(periods),
                     lockstep_timeout_s=float(self.get_parameter('lockstep_timeout_s').value),
                     schedule=schedule),
            now_s=self._now_s, wall_s=time.monotonic, forward=self._forward,
            notify=self._on_rule_event)
        self._candidate_subs = {}
        names = list(self.get_parameter('candidates').value)
        for name in names + [self.rules.active] + [n for _, n in schedule]:
            if name not in self.rules.candidates:
                self._add(name, topics.candidate_command_topic(name), builtin=True)
        self._cmd_pub = self.create_publisher(Float64, topics.PUMP_COMMAND, self.data_qos)
        self._active_pub = self.create_publisher(String, '~/active_controller',
                                                 common.LATCHED_QOS)
        # Every switch request with its result, and every switch (watchdog ones too), so a bag
        # explains itself: std_msgs/String JSON.
        self._events_pub = self.create_publisher(String, '~/switch_events', common.DIAG_QOS)
        self.create_service(SetParameters, f'~/{topics.SWITCH_SERVICE}', self._on_switch)
        self.create_service(Trigger, f'~/{topics.LIST_SERVICE}', self._on_list)
        self._msg = Float64()
        self.count_periods(self.dt)   # forwarded commands, real time
        if self.lockstep:
            self.create_timer(0.01, self.rules.watchdog, clock=common.wall_clock())
        # Real time: no timer. Silence only counts once the fallback has answered
        # watchdog_periods steps meanwhile, so the check runs on each fallback message (one
        # wake-up per step fewer); with a silent fallback too the pump's own watchdog acts.
        period = float(self.get_parameter('discovery_period_s').value)
        if period > 0:
            self.create_timer(period, self._discover, clock=common.wall_clock())
        self._publish_active()
        # Warm up what the first switch request uses (lazy type-support loading took ~10 ms,
        # a missed period, on the first request).
        SetParameters.Response(results=[SetParametersResult(successful=True, reason='')])
        Trigger.Response(success=True, message=json.dumps(self.rules.listing()))
        self.get_logger().info(f'candidates {", ".join(self.rules.candidates)}; active '
                               f'{self.rules.active}, fallback {self.rules.fallback}'
                               + (f'; schedule {schedule}' if schedule else ''))

    # -- candidates ---------------------------------------------------------------------------
    def _add(self, name, topic, builtin=False):
        self.rules.add(name, topic, builtin)
        self._candidate_subs[name] = self.create_subscription(
            Float64, topic, lambda m, n=name: self.rules.on_command(n, m.data), self.data_qos)

    def _discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic.startswith(_PREFIX) and topic.endswith(_SUFFIX) \
                    and 'std_msgs/msg/Float64' in types:
                name = topic[len(_PREFIX):-len(_SUFFIX)]
                if name and '/' not in name and name not in self.rules.candidates:
                    self._add(name, topic)
                    self.get_logger().info(f'registered external candidate {name} ({topic})')

    def _now_s(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _forward(self, value):
        self._msg.data = value
        self._cmd_pub.publish(self._msg)
        if self.periods is not None:
            self.periods.tick(time.monotonic_ns())

    def _publish_active(self):
        self._active_pub.publish(String(data=self.rules.active))

    def _event(self, kind, **fields):
        self._events_pub.publish(String(data=json.dumps(
            {'event': kind, 'time_s': self._now_s(), 'step': self.rules.forwarded, **fields})))

    def _on_rule_event(self, kind, **fields):
        if kind == 'switch':
            self.get_logger().info(f'active controller: {fields["previous"]} -> '
                                   f'{fields["active"]} ({fields["reason"]})')
            self._event('switch', **fields)
            self._publish_active()
            self.publish_diagnostics()
        elif kind == 'watchdog':
            self.get_logger().error(f'watchdog: {fields["message"]}')
        elif kind == 'pending_timeout':
            self.get_logger().warning(f'pending switch to {fields["name"]} timed out')

    # -- services -----------------------------------------------------------------------------
    def _on_switch(self, request, response):
        t_request = time.monotonic()
        args = {p.name: parameter_value_to_python(p.value) for p in request.parameters}
        name, topic = args.get('activate') or '', args.get('topic') or ''
        if topic and name and name not in self.rules.candidates:
            self._add(name, topic)
        result = self.rules.request(args)
        response.results = [SetParametersResult(successful=result['result'] != 'rejected',
                                                reason=json.dumps(result))]
        self._event('request', request=args, **result)
        last = self.rules.last_switch
        if result['result'] == 'switched' and last is not None:
            last['service_ms'] = (time.monotonic() - t_request) * 1e3
            last['since_last_forward_ms'] = (t_request - self.rules.last_forward_wall) * 1e3
        return response

    def _on_list(self, request, response):
        response.success = True
        response.message = json.dumps(self.rules.listing())
        return response

    def diagnostic_status(self):
        """Active candidate, switches, watchdog trips, forwarded commands."""
        r = self.rules
        values = {'active': r.active, 'fallback': r.fallback, 'switches': r.switches,
                  'watchdog_trips': r.watchdog_trips, 'forwarded': r.forwarded,
                  'candidates': ','.join(r.candidates)}
        if not r.active_fresh():
            return common.ERROR if r.forwarded else common.OK, \
                'active controller not fresh' if r.forwarded else 'waiting', values
        if r.watchdog_trips:
            return common.WARN, f'active {r.active} (after watchdog trips)', values
        return common.OK, f'active {r.active}', values


def main(args=None):
    """Console script `controller_manager`."""
    return common.run_node(ControllerManager, args)


if __name__ == '__main__':
    sys.exit(main())
