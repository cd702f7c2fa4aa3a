"""controller_manager: every candidate keeps computing, exactly one is forwarded to the pump.

Candidates publish std_msgs/Float64 kg/s on `/controller/<name>/flow_command`: the built-ins of
parameter `candidates` and any external node publishing on such a topic (discovered every
`discovery_period_s`, or registered with the switch service). The active one's commands are
forwarded to `/pump/flow_command`: on arrival in real/sim time; in lock-step the k-th command of
the active candidate for step k, exactly one per step.

Services (standard types only, JSON in strings):
- `~/switch_controller` (rcl_interfaces/srv/SetParameters): request parameters `activate`
  (string, the candidate to activate), optional `deactivate` (string), `strict` (bool, default
  false), `timeout` (double s, default 0), `topic` (string: register `activate` as an external
  candidate on this topic first). Strict: every named candidate must exist, `deactivate` must be
  the active one and `activate` must be fresh, else nothing changes. Best effort: an unknown
  `deactivate` is ignored; if `activate` is not fresh yet and timeout > 0 the switch is pending
  until it is (at most timeout). Response: one SetParametersResult, `successful` and `reason` =
  JSON {"result": "switched"|"pending"|"rejected", "active", "previous", "requested_at_s",
  "message"}. The switch takes effect with the next forwarded command; `~/list_controllers`
  reports it (`last_switch.effective_at_s`, `effective_step`).
- `~/list_controllers` (std_srvs/srv/Trigger): `message` = JSON {"active", "fallback",
  "time_s", "step", "switches", "watchdog_trips", "last_switch", "candidates": [{"name", "topic",
  "state": "active"|"inactive", "fresh", "age_s", "last_command", "messages"}]}.
- `~/active_controller` (std_msgs/String, transient local): the active candidate's name.
- `~/switch_events` (std_msgs/String JSON): every switch request (`"event": "request"`, its
  parameters, the reply) and every switch (`"event": "switch"`, from, to, reason: request,
  pending, watchdog), with the node-clock time and the step.

Watchdog: the active candidate silent for more than `watchdog_periods` periods (node clock; in
lock-step `lockstep_timeout_s` of wall time) -> switch to `fallback` (default mechanical) if it is
fresh; if nothing fresh is left, forwarding stops and the pump goes fail-safe. Silence counts
only while the fallback keeps answering (a stall of the whole ring silences every candidate
alike), so the check runs on each fallback message in real time (on a 10 ms wall timer in
lock-step); a check that comes a timeout after the previous one (the manager itself was
stalled) defers its verdict, so commands queued during the stall are seen first.
"""
import json
import math
import sys
import time
from collections import OrderedDict

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from thermal_mgmt import topics
from thermal_mgmt.nodes import common

BUILTIN = ('mechanical', 'feedforward', 'pid', 'ff_pid', 'anticyclical')
_PREFIX, _SUFFIX = '/controller/', '/flow_command'


class Candidate:
    """One candidate controller as the manager sees it."""

    def __init__(self, name, topic, builtin):
        self.name, self.topic, self.builtin = name, topic, builtin
        self.count = 0
        self.offset = 0 if builtin else None
        self.last_value = float('nan')
        self.last_s = None          # node-clock time of the last message
        self.last_wall = None
        self.buffer = OrderedDict()  # lock-step: step index -> value
        self.subscription = None


class ControllerManager(common.GraphNode):
    """The manager node."""

    def __init__(self, node_name='controller_manager', **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('candidates', list(BUILTIN))
        self.declare_parameter('active', 'mechanical')
        self.declare_parameter('fallback', 'mechanical')
        self.declare_parameter('watchdog_periods', 3.0)
        self.declare_parameter('lockstep_timeout_s', 0.5)
        self.declare_parameter('discovery_period_s', 1.0)
        self.fallback = self.get_parameter('fallback').value
        self.timeout_s = float(self.get_parameter('watchdog_periods').value) * self.dt
        self.watchdog_steps = math.ceil(float(self.get_parameter('watchdog_periods').value))
        self.lockstep_timeout_s = float(self.get_parameter('lockstep_timeout_s').value)
        self.candidates = {}
        for name in self.get_parameter('candidates').value:
            self._add(name, topics.candidate_command_topic(name), builtin=True)
        self.active = self.get_parameter('active').value
        if self.active not in self.candidates:
            self._add(self.active, topics.candidate_command_topic(self.active), builtin=True)
        self.next_step = 0
        self.forwarded = 0
        self.switches = 0
        self.watchdog_trips = 0
        self._last_tick_s = None
        self._last_tick_wall = None
        self._fallback_count_at_active = 0   # fallback messages seen when the active last spoke
        self.last_switch = None
        self.pending = None
        self._tripped = None
        self._last_forward_wall = time.monotonic()
        self._cmd_pub = self.create_publisher(Float64, topics.PUMP_COMMAND, self.data_qos)
        self._active_pub = self.create_publisher(String, '~/active_controller', common.LATCHED_QOS)
        # Every switch request with its result, and every switch (watchdog ones too), so a bag
        # explains itself: std_msgs/String JSON.
        self._events_pub = self.create_publisher(String, '~/switch_events', common.DIAG_QOS)
        self.create_service(SetParameters, '~/switch_controller', self._on_switch)
        self.create_service(Trigger, '~/list_controllers', self._on_list)
        self._msg = Float64()
        self.count_periods(self.dt)   # forwarded commands, real time
        if self.lockstep:
            self.create_timer(0.01, self._watchdog, clock=common.wall_clock())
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
        Trigger.Response(success=True, message=json.dumps(self.listing()))
        self.get_logger().info(f'candidates {", ".join(self.candidates)}; active {self.active}, '
                               f'fallback {self.fallback}')

    # -- candidates ---------------------------------------------------------------------------
    def _add(self, name, topic, builtin=False):
        cand = Candidate(name, topic, builtin)
        cand.subscription = self.create_subscription(
            Float64, topic, lambda m, c=cand: self._on_candidate(c, m.data), self.data_qos)
        self.candidates[name] = cand
        return cand

    def _discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic.startswith(_PREFIX) and topic.endswith(_SUFFIX) and 'std_msgs/msg/Float64' in types:
                name = topic[len(_PREFIX):-len(_SUFFIX)]
                if name and '/' not in name and name not in self.candidates:
                    self._add(name, topic)
                    self.get_logger().info(f'registered external candidate {name} ({topic})')

    def _now_s(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def is_fresh(self, cand):
        """Whether a candidate's output is recent enough to be forwarded."""
        if cand.last_s is None:
            return False
        if self.lockstep:
            if cand.offset is None or cand.count + cand.offset < self.next_step:
                return time.monotonic() - cand.last_wall <= self.lockstep_timeout_s
            return True
        return self._now_s() - cand.last_s <= self.timeout_s

    def _on_candidate(self, cand, value):
        if self._tripped == cand.name:
            self._tripped = None
        cand.last_s = self._now_s()
        cand.last_wall = time.monotonic()
        cand.last_value = value
        if self.lockstep:
            if cand.offset is None:     # external: its first message answers the current step
                cand.offset = self.next_step - cand.count
            index = cand.count + cand.offset
            cand.count += 1
            if index >= self.next_step:
                cand.buffer[index] = value
                while len(cand.buffer) > 200:
                    cand.buffer.popitem(last=False)
            self._check_pending()
            self._forward_lockstep()
        else:
            cand.count += 1
            self._check_pending()
            if cand.name == self.active:
                self._mark_active_spoke()
                self._forward(value)
            elif cand.name == self.fallback:
                self._watchdog()

    def _mark_active_spoke(self):
        fallback = self.candidates.get(self.fallback)
        self._fallback_count_at_active = fallback.count if fallback is not None else 0

    def _forward_lockstep(self):
        cand = self.candidates.get(self.active)
        while cand is not None and self.next_step in cand.buffer:
            value = cand.buffer.pop(self.next_step)
            for other in self.candidates.values():
                while other.buffer and next(iter(other.buffer)) <= self.next_step:
                    other.buffer.popitem(last=False)
            self._forward(value)
            self.next_step += 1

    def _forward(self, value):
        self._msg.data = value
        self._cmd_pub.publish(self._msg)
        if self.periods is not None:
            self.periods.tick(time.monotonic_ns())
        wall = time.monotonic()
        if self.last_switch is not None and self.last_switch.get('effective_at_s') is None:
            self.last_switch.update(
                effective_at_s=self._now_s(), effective_step=self.forwarded,
                first_command=value, gap_ms=(wall - self._last_forward_wall) * 1e3)
        self._last_forward_wall = wall
        self._last_forwarded = value
        self.forwarded += 1

    # -- switching ----------------------------------------------------------------------------
    def _publish_active(self):
        self._active_pub.publish(String(data=self.active))

    def switch_to(self, name, reason):
        """Make `name` the active candidate (effective with its next forwarded command)."""
        previous = self.active
        if name == previous:
            return
        self.active = name
        self.switches += 1
        self.last_switch = {'from': previous, 'to': name, 'reason': reason,
                            'requested_at_s': self._now_s(), 'effective_at_s': None,
                            'effective_step': None,
                            'last_command': getattr(self, '_last_forwarded', None)}
        self.get_logger().info(f'active controller: {previous} -> {name} ({reason})')
        self._event('switch', previous=previous, active=name, reason=reason)
        self._mark_active_spoke()
        self._publish_active()
        if self.lockstep:
            self._forward_lockstep()
        else:
            # The new candidate may have answered this step already (the old one not yet):
            # forward that answer now instead of waiting a period for its next one (no gap).
            cand = self.candidates[name]
            if cand.last_wall is not None and cand.last_wall > self._last_forward_wall:
                self._forward(cand.last_value)
        self.publish_diagnostics()

    def _event(self, kind, **fields):
        self._events_pub.publish(String(data=json.dumps(
            {'event': kind, 'time_s': self._now_s(), 'step': self.forwarded, **fields})))

    def _check_pending(self):
        if self.pending is None:
            return
        name, deadline = self.pending
        cand = self.candidates.get(name)
        if cand is not None and cand.last_s is not None and self.is_fresh(cand):
            self.pending = None
            self.switch_to(name, 'request (pending, now fresh)')
        elif time.monotonic() > deadline:
            self.pending = None
            self.get_logger().warning(f'pending switch to {name} timed out')

    def _on_switch(self, request, response):
        self._switch_wall = time.monotonic()
        args = {}
        for p in request.parameters:
            v = p.value
            args[p.name] = {1: v.bool_value, 2: v.integer_value, 3: v.double_value,
                            4: v.string_value}.get(v.type)
        result = self.handle_switch(args)
        response.results = [SetParametersResult(successful=result['result'] != 'rejected',
                                                reason=json.dumps(result))]
        self._event('request', request=args, **result)
        if result['result'] == 'switched' and self.last_switch is not None:
            self.last_switch['service_ms'] = (time.monotonic() - self._switch_wall) * 1e3
            self.last_switch['since_last_forward_ms'] = (
                self._switch_wall - self._last_forward_wall) * 1e3
        self.get_logger().debug(f'switch request handled in '
                               f'{(time.monotonic() - self._switch_wall) * 1e3:.2f} ms; last forward '
                               f'{(self._switch_wall - self._last_forward_wall) * 1e3:.2f} ms before it')
        return response

    def handle_switch(self, args):
        """Process a switch request dict; returns the reply dict."""
        name = args.get('activate') or ''
        deactivate = args.get('deactivate') or ''
        strict = bool(args.get('strict') or False)
        timeout = float(args.get('timeout') or 0.0)
        topic = args.get('topic') or ''
        reply = {'active': self.active, 'previous': self.active, 'requested_at_s': self._now_s()}

        def reject(message):
            reply.update(result='rejected', message=message)
            return reply
        if topic and name and name not in self.candidates:
            self._add(name, topic)
        if not name and not deactivate:
            return reject('nothing to do: give "activate" (and optionally "deactivate")')
        if name and name not in self.candidates:
            return reject(f'unknown controller "{name}" (known: {", ".join(sorted(self.candidates))})')
        if deactivate and deactivate != self.active:
            if strict:
                return reject(f'"{deactivate}" is not active (active: {self.active})')
            deactivate = ''
        if not name:  # deactivate only: fall back
            name = self.fallback
        cand = self.candidates[name]
        if not self.is_fresh(cand):
            if strict or timeout <= 0:
                return reject(f'"{name}" is not fresh (no recent command); nothing changed')
            self.pending = (name, time.monotonic() + timeout)
            reply.update(result='pending', message=f'switch to "{name}" once it is fresh '
                                                   f'(at most {timeout} s)')
            return reply
        self.switch_to(name, 'request')
        reply.update(result='switched', active=self.active,
                     message=f'"{name}" is active from its next command')
        return reply

    def _on_list(self, request, response):
        response.success = True
        response.message = json.dumps(self.listing())
        return response

    def listing(self):
        """The state of every candidate (the list_controllers reply)."""
        now = self._now_s()
        cands = []
        for c in self.candidates.values():
            cands.append({'name': c.name, 'topic': c.topic,
                          'state': 'active' if c.name == self.active else 'inactive',
                          'fresh': self.is_fresh(c),
                          'age_s': None if c.last_s is None else now - c.last_s,
                          'last_command': None if math.isnan(c.last_value) else c.last_value,
                          'messages': c.count})
        return {'active': self.active, 'fallback': self.fallback, 'time_s': now,
                'step': self.forwarded, 'switches': self.switches,
                'watchdog_trips': self.watchdog_trips, 'last_switch': self.last_switch,
                'pending': self.pending[0] if self.pending else None, 'candidates': cands}

    # -- watchdog -----------------------------------------------------------------------------
    def _watchdog(self):
        self._check_pending()
        cand = self.candidates.get(self.active)
        if self.lockstep:
            if cand is not None and self.next_step in cand.buffer:
                return
            now = time.monotonic()
            # As in real time: a tick after a manager stall judges nothing (answers may be
            # queued), and silence counts only once the fallback has answered this step, so a
            # stall upstream of every candidate (plant, lap player) is no controller failure.
            stalled = self._last_tick_wall is not None and \
                now - self._last_tick_wall > self.lockstep_timeout_s
            self._last_tick_wall = now
            fallback = self.candidates.get(self.fallback)
            if stalled or fallback is not None and self.active != self.fallback and \
                    self.next_step not in fallback.buffer:
                return
            silent = now - self._last_forward_wall
            if silent <= self.lockstep_timeout_s or self.forwarded == 0 and cand.last_s is None:
                return
        else:
            now = self._now_s()
            # If this tick comes a timeout after the last one, the manager itself was not
            # running (a machine stall): the commands sent meanwhile are still queued, so judge
            # at the next tick. A dead controller is still caught within timeout + one tick.
            stalled = self._last_tick_s is not None and now - self._last_tick_s > self.timeout_s
            self._last_tick_s = now
            if stalled or cand is None or cand.last_s is None:
                return
            silent = now - cand.last_s
            if silent <= self.timeout_s:
                return
            # Silence counts only while the graph goes on without the active candidate: the
            # fallback has answered watchdog_periods steps since the active one last did. A
            # stall of the whole ring (every candidate is driven by the plant's temperature)
            # silences all alike and is no controller failure.
            fallback = self.candidates.get(self.fallback)
            if fallback is not None and self.active != self.fallback and \
                    fallback.count - self._fallback_count_at_active < self.watchdog_steps:
                return
        if self.active == self.fallback or self._tripped == self.active:
            return
        fallback = self.candidates.get(self.fallback)
        self.watchdog_trips += 1
        self.get_logger().error(f'watchdog: {self.active} silent for {silent:.3f} s')
        if fallback is not None and self.is_fresh(fallback):
            self.switch_to(self.fallback, f'watchdog: {self.active} silent {silent:.3f} s')
        else:
            self._tripped = self.active   # once per silence: until it speaks again
            self.get_logger().error('watchdog: fallback not fresh either; pump will go fail-safe')

    def diagnostic_status(self):
        values = {'active': self.active, 'fallback': self.fallback, 'switches': self.switches,
                  'watchdog_trips': self.watchdog_trips, 'forwarded': self.forwarded,
                  'candidates': ','.join(self.candidates)}
        cand = self.candidates.get(self.active)
        if cand is None or not self.is_fresh(cand):
            return common.ERROR if self.forwarded else common.OK, \
                'active controller not fresh' if self.forwarded else 'waiting', values
        if self.watchdog_trips:
            return common.WARN, f'active {self.active} (after watchdog trips)', values
        return common.OK, f'active {self.active}', values


def main(args=None):
    """Console script `controller_manager`."""
    return common.run_node(ControllerManager, args)


if __name__ == '__main__':
    sys.exit(main())
