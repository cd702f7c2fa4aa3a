"""pid_controller: the paper's PID (`model.pid.Pid`), optionally on top of the feed-forward flow.

One instance per candidate: `pid` (fixed target), `ff_pid` (use_feedforward: adds
`/controller/nominal_flow`), `anticyclical` (its own coasting target). For each temperature sample
T_k it publishes u_k on `/controller/<candidate>/flow_command`; the target by load state is
control.target_k (full load) / control.target_coasting_k (coasting), published on
`/controller/<candidate>/target_temperature` when it changes.

Handover (`model.switching.PidCandidate`, the rules of `simulate --switch`): while the manager's
`~/active_controller` names another candidate, the PID `track`s the last command forwarded to
the pump (u_{k-1}; m_0 before the first) and publishes that value; its first active step
`take_over`s from it, so P, I, D and FF are each continuous. Active from the first step, it
starts from its bias (`pid.start_bias`), as the offline kernel does.

Lock-step (`active` set, as `run` does): the candidate active at step k is known in advance, the
run's controller `active` and then `switch_schedule` ('STEP:NAME,...', the manager's), and the
command applied at step k-1 is the (k-1)-th on `/pump/flow_command` (m_0 before the first), a
step input like the temperature: the handover is the offline one (`simulate --switch`) exactly.
A candidate active at every step of the schedule never uses it and does not subscribe to it.

Stale input: without a temperature for `input_timeout_periods` periods it reports STALE and, being
driven by the temperature, stops publishing, so the manager's watchdog treats it as failed.
HIL controller faults (`hil_faults`): killed, silent, NaN or out-of-range commands from their step.
Gains and targets (control.pid.*, control.target_k, control.target_coasting_k) can be set at run
time; they are validated by the model (a rejected value keeps the old one, the reason says why).
"""
import math
import sys
import time

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from sensor_msgs.msg import Temperature
from std_msgs.msg import Bool, Float64, String

from thermal_mgmt import topics
from thermal_mgmt.control.schedule import active_at, parse_schedule
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import physics
from thermal_mgmt.model.switching import PidCandidate
from thermal_mgmt.nodes import common

TEMP, LOAD, NOMINAL, APPLIED = 'temperature', 'load', 'nominal', 'applied'
ACTIVE_TOPIC = topics.ACTIVE_CONTROLLER


class PidController(common.GraphNode):
    """A PID candidate."""

    def __init__(self, node_name=topics.PID_NODE, **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('candidate', 'pid', ParameterDescriptor(
            description='candidate name of the flow command topic',
            read_only=True))
        self.declare_parameter('use_feedforward', False, ParameterDescriptor(
            description='add the feedforward flow (FF + PID)',
            read_only=True))
        self.declare_parameter('input_timeout_periods', 3.0, ParameterDescriptor(
            description='control periods before a temperature is stale',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('active_topic', ACTIVE_TOPIC, ParameterDescriptor(
            description='topic naming the active controller',
            read_only=True))
        self.declare_parameter('active', '', ParameterDescriptor(
            description='the active controller at start (lock-step)',
            read_only=True))
        self.declare_parameter('switch_schedule', '', ParameterDescriptor(
            description="lock-step switches 'STEP:NAME,...'",
            read_only=True))
        self.name = self.get_parameter('candidate').value
        self.use_ff = bool(self.get_parameter('use_feedforward').value)
        self.input_timeout_s = float(self.get_parameter('input_timeout_periods').value) * self.dt
        pump = self.config.pump
        self.candidate = PidCandidate(self.config.control.pid, pump.min_flow_kg_s,
                                      pump.max_flow_kg_s, self.use_ff,
                                      self.config.initial_flow_kg_s)
        self.pid = self.candidate.pid
        names = (TEMP, LOAD, NOMINAL) if self.use_ff else (TEMP, LOAD)
        initial = self.get_parameter('active').value
        self.schedule = None        # lock-step: (initial active, ((step, name), ...))
        self.needs_applied = True   # u_{k-1} is an input (lock-step: a step input)
        if self.lockstep and initial:
            try:
                self.schedule = (initial, parse_schedule(
                    self.get_parameter('switch_schedule').value))
            except ValueError as exc:
                raise UserError(f'{self.get_name()}: {exc}') from None
            # Active at every step, it never tracks nor takes over, so u_{k-1} is not used:
            # one delivery per step fewer (a process hop off the critical path per step).
            self.needs_applied = not (initial == self.name and all(
                name == self.name for _, name in self.schedule[1]))
            if self.needs_applied:
                names += (APPLIED,)
        self.inputs = common.StepInputs(self.lockstep, names)
        if self.schedule is not None and self.needs_applied:
            self.inputs.put(APPLIED, self.config.initial_flow_kg_s)   # u_{-1} = m_0
        self.step = 0
        self.active = None          # name of the manager's active candidate
        self.applied = None         # last forwarded command (kg/s)
        self.tracking = False
        self.output = float('nan')
        self.feedforward = 0.0
        self.target_k = self.config.control.target_k
        self.count = 0
        self.fresh = False
        self._last_input_s = None
        self._pub = self.create_publisher(Float64, topics.candidate_command_topic(self.name),
                                          self.data_qos)
        self._target = common.TargetPublisher(self, f'/controller/{self.name}/target_temperature')
        self.create_subscription(Temperature, topics.HEAD_TEMPERATURE,
                                 lambda m: self._on_input(
                                     TEMP, topics.celsius_to_kelvin(m.temperature)),
                                 self.data_qos)
        self.create_subscription(Bool, topics.ENGINE_FULL_LOAD,
                                 lambda m: self._on_input(LOAD, m.data), self.data_qos)
        if self.use_ff:
            self.create_subscription(Float64, topics.NOMINAL_FLOW,
                                     lambda m: self._on_input(NOMINAL, m.data), self.data_qos)
        if self.needs_applied:
            self.create_subscription(Float64, topics.PUMP_COMMAND, self._on_applied,
                                     self.data_qos)
        self.create_subscription(String, self.get_parameter('active_topic').value,
                                 self._on_active, common.LATCHED_QOS)
        self.create_timer(5 * self.dt, self._check_fresh)
        self._msg = Float64()
        self.count_periods(self.dt)

    def apply_config(self, config):
        """New gains (validated again by Pid)."""
        self.pid.params = config.control.pid  # validated again by Pid

    def _on_active(self, msg):
        self.active = msg.data

    def _on_applied(self, msg):
        if math.isfinite(msg.data):     # the pump holds its last valid command otherwise
            p = self.config.pump
            self.applied = min(max(msg.data, p.min_flow_kg_s), p.max_flow_kg_s)
        if self.schedule is not None:
            value = self.config.initial_flow_kg_s if self.applied is None else self.applied
            self.inputs.feed(APPLIED, value, TEMP, self._compute)

    def _on_input(self, name, value):
        self.inputs.feed(name, value, TEMP, self._compute)

    def _compute(self, temperature, load, nominal=0.0, applied=None):
        if self.periods is not None:
            self.periods.tick(time.monotonic_ns())
        self._last_input_s = self.get_clock().now().nanoseconds * 1e-9
        self.fresh = True
        c = self.config.control
        target = physics.target_for_load(load, c.target_k, c.target_coasting_k)
        ff = nominal if self.use_ff else 0.0
        self.feedforward, self.target_k = ff, target
        if self.schedule is not None:       # lock-step: this step's active (and u_{k-1})
            active = active_at(self.step, *self.schedule) == self.name
        else:
            active = self.active is None or self.active == self.name
            applied = self.config.initial_flow_kg_s if self.applied is None else self.applied
        self.step += 1
        try:
            self.output = self.candidate.step(active, applied, target, temperature, self.dt, ff)
            self.tracking = self.candidate.tracking
        except ValueError as exc:
            self.get_logger().warning(f'input rejected: {exc}')
            return
        if self.hil.controller and not self.hil.inject_command(self.step - 1, self.output,
                                                               self._pub, self._msg):
            return
        self._msg.data = self.output
        self._pub.publish(self._msg)
        self._target.publish(target)
        self.count += 1

    def _check_fresh(self):
        if self._last_input_s is None:
            return
        age = self.get_clock().now().nanoseconds * 1e-9 - self._last_input_s
        if self.fresh and age > self.input_timeout_s and not self.lockstep:
            self.fresh = False
            self.get_logger().warning(f'temperature input stale for {age:.3f} s')
            self.publish_diagnostics()

    def diagnostic_status(self):
        """PID components, tracking, freshness."""
        p, i, d = self.pid.components
        values = {'P': p, 'I': i, 'D': d, 'FF': self.feedforward, 'output': self.output,
                  'saturated': self.pid.saturated, 'tracking': self.tracking,
                  'active': self.active == self.name, 'fresh': self.fresh,
                  'target_k': self.target_k, 'commands': self.count}
        if self.count and not self.fresh:
            return common.STALE, 'temperature input stale', values
        return common.OK, 'tracking' if self.tracking else 'running', values


def main(args=None):
    """Console script `pid_controller`."""
    return common.run_node(PidController, args)


if __name__ == '__main__':
    sys.exit(main())
