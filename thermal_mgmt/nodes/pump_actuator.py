"""pump_actuator: the electric pump, a first-order lag with limits (physics.pump_step), fail-safe.

Each command on `/pump/flow_command` (std_msgs/Float64 kg/s) advances the pump by one step,
m_{k+1} = pump_step(m_k, u_k, dt), and publishes `/pump/flow` (kg/s): the k-th flow message is
m_{k+1}, the answer to u_k (m_0, the engine's reference flow clipped, is the initial state).
In real time each answer's time goes out too, on `/pump/flow_stamp` (std_msgs/Header, the node
clock when m_{k+1} was published): `analyze` measures sensor-to-actuator latency from it.
A command that is not finite (NaN, inf) is rejected, never
applied: the step holds the last valid command; an out-of-range command is clamped to
[min, max]; both are counted and reported on /diagnostics.

Watchdog: when no command arrives for `command_timeout_periods` periods (node clock; on wall time
`lockstep_timeout_s` in lock-step; checked every half timeout) the pump enters fail-safe: it
steps itself every period (10 ms of wall time in lock-step) with the maximum flow as command
(engine protection) until commands come back. With `steps` (int, 0 = forever: the run's
length, set by `run`) the watchdog ends after the last step's command. In lock-step a check
that comes more than a timeout after the previous one (this process was stalled) defers its
verdict: silence counts anew from it.

HIL pump faults (`hil_faults`, `hil.faults.PumpFaults`: reduced maximum flow, stuck, dead time,
failure) replace `pump_step` of the steps they act on.
"""
import math
import sys
import time

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from std_msgs.msg import Float64, Header

from thermal_mgmt import topics
from thermal_mgmt.control import lockstep
from thermal_mgmt.model import physics
from thermal_mgmt.nodes import common


class PumpActuator(common.GraphNode):
    """The pump node."""

    LEAN = True

    def __init__(self, node_name=topics.PUMP_NODE, **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter("command_timeout_periods", 6.0, ParameterDescriptor(
            description='control periods of silence before fail-safe',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('lockstep_timeout_s', lockstep.PUMP_TIMEOUT_S, ParameterDescriptor(
            description='lock-step: wall s of silence before fail-safe',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('steps', 0, ParameterDescriptor(
            description='control periods of the run (0: forever)',
            integer_range=[IntegerRange(from_value=0, to_value=common.INT64_MAX)],
            read_only=True))
        self.steps = int(self.get_parameter('steps').value)
        self.done = False
        pump = self.config.pump
        self._limits = (pump.time_constant_s, pump.min_flow_kg_s, pump.max_flow_kg_s)
        self.flow = self.config.initial_flow_kg_s
        self.last_command = self.flow
        self.commands = self.rejected = self.clamped = 0
        self.fail_safe = False
        self.fail_safe_entries = 0
        self.fail_safe_steps = 0
        self._steps = 0
        self._last_ns = None
        self._last_wall = None
        self._last_check = None
        self._pub = self.create_publisher(Float64, topics.PUMP_FLOW, self.data_qos)
        self.create_subscription(Float64, topics.PUMP_COMMAND, self._on_command, self.data_qos)
        self._msg = Float64()
        self._stamp_pub = (None if self.lockstep else self.create_publisher(
            Header, topics.PUMP_FLOW_STAMP, self.data_qos))
        self._stamp = Header(frame_id=self.get_name())
        self.count_periods(self.dt)
        # the longest wall time between two commands (s): a running maximum, so that memory and
        # the diagnostics' cost stay constant however long the run
        self._max_gap_s = None
        # Lock-step: commands that come before this node has the start signal (the other nodes
        # may have it first, and the mechanical law answers the lap player's first burst at
        # once); the k-th command is step k, so they are applied at the start, not dropped.
        self._early = []
        if self.lockstep:
            self.timeout_s = float(self.get_parameter('lockstep_timeout_s').value)
            clock, step_s = common.wall_clock(), 0.01
        else:
            self.timeout_s = float(self.get_parameter('command_timeout_periods').value) * self.dt
            clock, step_s = self.get_clock(), self.dt
        # Silence is checked twice per timeout (not every period: a wake-up per step less);
        # only in fail-safe does the pump step itself every period.
        self.create_timer(self.timeout_s / 2, self._watchdog, clock=clock)
        self._fail_safe_timer = self.create_timer(step_s, self._fail_safe_step, clock=clock)
        self._fail_safe_timer.cancel()
        if self.started:
            self.on_start()

    def _now_s(self):
        if self.lockstep:
            return time.monotonic()
        return self.get_clock().now().nanoseconds * 1e-9

    def on_start(self):
        """Apply the commands that came before the start (lock-step)."""
        self._last_ns = self._now_s()
        for command in self._early:
            self._step(command)
        self._early.clear()

    def _publish(self):
        self._msg.data = self.flow
        self._pub.publish(self._msg)
        if self._stamp_pub is not None:
            self._stamp.stamp = self.get_clock().now().to_msg()
            self._stamp_pub.publish(self._stamp)

    def _step(self, command):
        if self.hil.pump:    # HIL pump faults: the k-th step applied is step k
            self.hil.report(self.hil.pump, self._steps)
            self.flow = self.hil.pump.step(self._steps, self.flow, command, self.dt,
                                           *self._limits)
        else:
            self.flow = physics.pump_step(self.flow, command, self.dt, *self._limits)
        self._steps += 1
        self._publish()

    def _on_command(self, msg):
        wall = time.monotonic()
        if self.periods is not None:
            self.periods.tick(time.monotonic_ns())
        if self._last_wall is not None:
            gap = wall - self._last_wall
            if self._max_gap_s is None or gap > self._max_gap_s:
                self._max_gap_s = gap
        self._last_wall = wall
        self.commands += 1
        value = msg.data
        _, low, high = self._limits
        if not math.isfinite(value):
            self.rejected += 1
            command = self.last_command
        else:
            if value < low or value > high:
                self.clamped += 1
            command = min(max(value, low), high)
            self.last_command = command
        if self.fail_safe:
            self.fail_safe = False
            self._fail_safe_timer.cancel()
            self.get_logger().info('commands are back: fail-safe ended')
        self._last_ns = self._now_s()
        if self.started:
            self._step(command)
        elif self.lockstep:
            self._early.append(command)
        if self.steps and self.commands >= self.steps and not self.done:
            self.done = True    # the run's last step: silence from now on is no fault
            self.publish_diagnostics()

    def _watchdog(self):
        if not self.started or self._last_ns is None or self.done:
            return
        now = self._now_s()
        if self.lockstep:
            # A check more than a timeout after the previous one: this process was stalled (a
            # busy machine), not the commands; silence counts anew from here (as the manager's
            # watchdog does), else the fail-safe's wall-time steps would enter the lock-step run.
            stalled = self._last_check is not None and now - self._last_check > self.timeout_s
            self._last_check = now
            if stalled:
                self._last_ns = max(self._last_ns, now)
                return
        silent = now - self._last_ns
        if silent > self.timeout_s and not self.fail_safe:
            self.fail_safe = True
            self.fail_safe_entries += 1
            self.get_logger().warning(
                f'no flow command for {silent:.3f} s: fail-safe, ramping to max flow')
            self.publish_diagnostics()
            self._fail_safe_step()
            self._fail_safe_timer.reset()

    def _fail_safe_step(self):
        if self.fail_safe:
            self.fail_safe_steps += 1
            self._step(self._limits[2])

    def diagnostic_status(self):
        """Flow, command counts, fail-safe."""
        values = {'flow_kg_s': self.flow, 'commands': self.commands, 'rejected': self.rejected,
                  'clamped': self.clamped, 'fail_safe': self.fail_safe,
                  'fail_safe_entries': self.fail_safe_entries,
                  'fail_safe_steps': self.fail_safe_steps}
        if self._max_gap_s is not None:
            values['max_command_gap_ms'] = self._max_gap_s * 1e3
        if self.fail_safe:
            return common.ERROR, 'fail-safe: no commands, max flow', values
        if self.rejected or self.clamped:
            return common.WARN, 'invalid commands seen', values
        return common.OK, 'done' if self.done else 'running', values


def main(args=None):
    """Console script `pump_actuator`."""
    return common.run_node(PumpActuator, args)


if __name__ == '__main__':
    sys.exit(main())
