"""engine_plant: the engine plant (`model.plant`, parameter `plant`), stepped as simulate does.

Step k (the ring of the offline kernel): the plant publishes T_k
(`/engine/cylinder_head_temperature`, sensor_msgs/Temperature degC, header.stamp = step time);
the controllers answer u_k; the pump applies it and reports m_{k+1}; the plant then integrates
T_{k+1} = plant_step(T_k, m_{k+1}, op_k, dt) with that flow held and publishes the water
temperature and heat flow to the water (W) of step k (at T_k with m_{k+1}), then T_{k+1}.

Pacing: lock-step (`lockstep`: step k closes as soon as m_{k+1} and op_k arrived) or a steady
timer of period dt / `rate` that closes the step with the latest inputs. With `answer_timeout_s`
> 0 (sim time, `--rate R > 1`) a step closes at its tick only once the pump's answer m_{k+1} is
in (else it closes when the answer arrives), waiting at most that long (wall) before going on
with the latest flow; one tick starts at most one step, so sim time runs at R x real time or as
fast as the ring answers, whichever is slower, and the result does not depend on the machine's
load (unless a node fails, which the watchdogs then handle). With `publish_clock` it publishes
/clock = k * dt before each step (every `clock_every_steps` steps: lock-step nodes do not need
it). `steps` (0 = forever) ends the run; the plant then reports `done` on /diagnostics.

At rate 1 a pump silent for `FLOW_LOST_PERIODS` periods (its host lost) is taken as lost
(`control.flow_watch.FlowWatch`): the plant steps with the pump's fail-safe flow (its maximum),
logs an error and publishes ERROR diagnostics at once (`pump_lost`, `pump_lost_events`), until
answers return.

At rate 1 its diagnostics carry the tick's period jitter, the steps closed without a fresh pump
answer (`stale_flow_steps`) and its missed and late periods against the timer's own schedule
(`periods.PeriodCounter`: the slot of each tick is the timer's, so a tick that rcl skipped is a
missed period).

Plant (`plant`: lumped (default), detailed or package.module:factory; `model.factory.make_plant`):
it starts with `Plant.start(lap)` on the lap of `lap_file` / `replay_bag` (the lap player's
parameters: the detailed plant's start is the steady state of that lap's mean boundary), and
each step is one `Plant.step`, the call of the offline loop. A plant other than the lumped one
also publishes every position's T_k with T_k (`/engine/head/<position>`, sensor_msgs/Temperature
degC, frame_id = the position, same stamp) and, with step k's water temperature, its gas-side
heat flow per region (`/engine/heat_flow/<region>`, std_msgs/Float64, W).

Sensor (`model.sensor.Thermocouple`, parameters `sensor.time_constant_s`, `sensor.noise_sigma_k`,
`sensor.quantisation_k`, `sensor.seed`; all 0: ideal, the default) and HIL sensor faults
(`hil_faults`, `hil.faults.SensorFaults`): the controllers see the reading, not the solid. Where
the sensor is not ideal, `/engine/cylinder_head_temperature` carries the reading of T_k (no
message in a dropout) and `/engine/true/cylinder_head_temperature` the solid's T_k, same stamp.
"""
import math
import sys
import time

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Temperature
from std_msgs.msg import Bool, Float64

from thermal_mgmt import topics
from thermal_mgmt.control.flow_watch import FlowWatch
from thermal_mgmt.errors import UserError
from thermal_mgmt.model.factory import make_plant
from thermal_mgmt.model.plant_kinds import LUMPED
from thermal_mgmt.model.sensor import SENSOR_PARAMETERS, Thermocouple
from thermal_mgmt.nodes import common
from thermal_mgmt.nodes.lap_player import declare_lap_parameters, declared_lap
from thermal_mgmt.periods import JitterHistogram

SPEED, LOAD, FLOW = 'speed', 'load', 'flow'


class EnginePlant(common.GraphNode):
    """The plant node."""

    LEAN = True

    def __init__(self, node_name=topics.ENGINE_PLANT_NODE, **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('rate', 1.0, ParameterDescriptor(
            description='simulated s per wall s (lock-step: ignored)',
            # > 0: the smallest positive float is the closed range's low end
            floating_point_range=[FloatingPointRange(from_value=math.ulp(0.0), to_value=math.inf)],
            read_only=True))
        self.declare_parameter('steps', 0, ParameterDescriptor(
            description='control periods to run (0: forever)',
            integer_range=[IntegerRange(from_value=0, to_value=common.INT64_MAX)],
            read_only=True))
        self.declare_parameter('publish_clock', False, ParameterDescriptor(
            description='publish /clock (rate > 1 and lock-step)',
            read_only=True))
        self.declare_parameter('answer_timeout_s', 0.0, ParameterDescriptor(
            description='wall s to wait for the answer of a step (0: real time)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            read_only=True))
        self.declare_parameter('clock_every_steps', 1, ParameterDescriptor(
            description='steps per /clock message',
            integer_range=[IntegerRange(from_value=1, to_value=common.INT64_MAX)],
            read_only=True))
        self.declare_parameter('plant', LUMPED, ParameterDescriptor(
            description='plant model: lumped or detailed',
            read_only=True))
        declare_lap_parameters(self)   # the lap the plant starts on (the player's)
        for name, (default, description) in SENSOR_PARAMETERS.items():
            self.declare_parameter(f'sensor.{name}', default, ParameterDescriptor(
                description=description, read_only=True))
        self.rate = float(self.get_parameter('rate').value)
        self.steps = int(self.get_parameter('steps').value)
        self.publish_clock = bool(self.get_parameter('publish_clock').value)
        self.answer_timeout_s = float(self.get_parameter('answer_timeout_s').value)
        self.clock_every = max(int(self.get_parameter('clock_every_steps').value), 1)
        self._waiting_since = None
        self._flow_new = False          # a pump answer arrived since the last step closed
        self.plant = make_plant(self.config, str(self.get_parameter('plant').value))
        # A compiled plant's first step compiles or loads its kernels (seconds): take it here,
        # before the graph runs, so that no step of the ring pays for it.
        self.plant.step(self.config.initial_flow_kg_s, self.config.combustion.speed_rpm[0],
                        True, self.dt)
        self.plant.start(declared_lap(self))   # the start of every run (offline too)
        self.temperature_k = self.plant.temperature_k
        self._positions = self.plant.position_temperatures_k()
        try:
            self.sensor = Thermocouple(**{name: self.get_parameter(f'sensor.{name}').value
                                          for name in SENSOR_PARAMETERS})
        except UserError as exc:
            raise UserError(f'{self.get_name()}: {exc}') from None
        self.sensor.reset(self.temperature_k)
        self.k = 0
        self.done = False
        self.inputs = common.StepInputs(self.lockstep, (SPEED, LOAD, FLOW))
        self._t_pub = self.create_publisher(Temperature, topics.HEAD_TEMPERATURE, self.data_qos)
        self._w_pub = self.create_publisher(Temperature, topics.WATER_TEMPERATURE, self.data_qos)
        self._q_pub = self.create_publisher(Float64, topics.HEAT_FLOW, self.data_qos)
        self._clock_pub = (self.create_publisher(ClockMsg, topics.CLOCK, self.data_qos)
                           if self.publish_clock else None)
        # A sensor that is not ideal (its model or a HIL fault): the head temperature topic is
        # its reading, the solid's goes beside it. Transient local: the recorder, which the
        # launcher does not wait for on this topic, gets every sample whenever it matched.
        self._true_pub = None
        if not self.sensor.ideal or self.hil.sensor:
            self._true_pub = self.create_publisher(Temperature, topics.HEAD_TEMPERATURE_TRUE,
                                                   QoSProfile(
                depth=self.data_qos.depth, reliability=self.data_qos.reliability,
                history=self.data_qos.history, durability=DurabilityPolicy.TRANSIENT_LOCAL))
            self._true_msg = Temperature()
        # The lumped plant's one position and region are the head topics already.
        resolved = self.plant.kind != LUMPED
        self._position_pubs = [
            (self.create_publisher(Temperature, topics.head_position_topic(name), self.data_qos),
             self._frame(Temperature(), name))
            for name in (self.plant.position_names if resolved else ())]
        self._region_pubs = [
            (self.create_publisher(Float64, topics.region_heat_flow_topic(name), self.data_qos),
             Float64()) for name in (self.plant.region_names if resolved else ())]
        self.create_subscription(Float64, topics.ENGINE_SPEED,
                                 lambda m: self._on_input(SPEED, m.data), self.data_qos)
        self.create_subscription(Bool, topics.ENGINE_FULL_LOAD,
                                 lambda m: self._on_input(LOAD, m.data), self.data_qos)
        self.create_subscription(Float64, topics.PUMP_FLOW,
                                 lambda m: self._on_input(FLOW, m.data), self.data_qos)
        self._timer = None
        self._t_msg, self._w_msg, self._q_msg = Temperature(), Temperature(), Float64()
        self._clock_msg = ClockMsg()
        # bench statistics
        self.stale_steps = 0
        self.flow_watch = FlowWatch(fail_safe_flow=self.config.pump.max_flow_kg_s)
        self._period_ns = int(round(self.dt / self.rate * 1e9))
        self.jitter = JitterHistogram(self._period_ns)   # constant memory however long the run
        if self.answer_timeout_s <= 0:       # paced by the tick alone: every tick is a step
            self.count_periods(self.dt / self.rate)
        self._start_ns = 0
        if self.started:
            self.on_start()

    def _on_input(self, name, value):
        self.inputs.put(name, value)
        if self.lockstep:
            self._advance_lockstep()
        elif name == FLOW:
            self._flow_new = True
            if self._waiting_since is not None:
                self._close_paced(time.monotonic_ns())

    def on_start(self):
        """Publish T_0; lock-step: step as inputs come; else: start the timer."""
        if self.lockstep:
            self._publish_temperature()
            self._advance_lockstep()
        else:
            self._start_ns = self._next_ns = time.monotonic_ns()
            self._timer = self.create_timer(self.dt / self.rate, self._on_timer,
                                            clock=common.wall_clock())
            self._publish_temperature()

    def _advance_lockstep(self):
        while self.started and not self.done and self.inputs.ready():
            self._integrate(self.inputs.take())

    def _on_timer(self):
        """Paced mode: close step k with the latest flow, then publish T_{k+1}."""
        if self.done:
            return
        now = time.monotonic_ns()
        if self.answer_timeout_s > 0:      # sim time: wait (bounded) for the pump's answer
            if not self._flow_new:
                if self._waiting_since is None:
                    self._waiting_since = now
                    return
                if now - self._waiting_since < self.answer_timeout_s * 1e9:
                    return
            self._close_paced(now)
            return
        self._close_paced(now)

    def _close_paced(self, now):
        self._waiting_since = None
        self.jitter.tick(now)
        if self.periods is not None:
            # the slot rcl scheduled this tick for (it keeps the phase and skips missed slots)
            until_ns = self._timer.time_until_next_call()
            if until_ns is not None:
                self.periods.observe(now + until_ns - self._period_ns, now)
        if not self._flow_new:
            self.stale_steps += 1
        change = self.flow_watch.tick(self._flow_new) if self.answer_timeout_s <= 0 else None
        self._flow_new = False
        values = self.inputs.take()
        if values[FLOW] is None:
            values[FLOW] = self.config.initial_flow_kg_s
        values[FLOW] = self.flow_watch.flow(values[FLOW])
        if change:
            self._report_pump(change)
        if values[SPEED] is None or values[LOAD] is None:
            self.stale_steps += 1
            return
        self._integrate(values)

    def _publish_reading(self, stamp):
        """The sensor's reading of T_k (none in a dropout) and the solid's T_k beside it."""
        msg = self._true_msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp.sec, stamp.nanosec
        msg.temperature = topics.kelvin_to_celsius(self.temperature_k)
        self._true_pub.publish(msg)
        reading = self.sensor.measure(self.temperature_k, self.dt)
        if self.hil.sensor:
            self.hil.report(self.hil.sensor, self.k)
            reading = self.hil.sensor.read(self.k, reading)
        if reading is not None:
            self._t_msg.temperature = topics.kelvin_to_celsius(reading)
            self._t_pub.publish(self._t_msg)

    def _report_pump(self, change):
        if change == 'lost':
            self.get_logger().error(
                f'pump lost: no {topics.PUMP_FLOW} for {self.flow_watch.silent} periods; '
                f'stepping with the fail-safe flow {self.flow_watch.fail_safe_flow:g} kg/s')
        else:
            self.get_logger().warning(f'pump back: {topics.PUMP_FLOW} answers again')
        self.publish_diagnostics()

    @staticmethod
    def _frame(msg, frame_id):
        msg.header.frame_id = frame_id
        return msg

    def _stamp(self):
        if self._clock_pub is not None:
            stamp_ns = int(round(self.k * self.dt * 1e9))
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(stamp_ns, 10**9)
            return self._clock_msg.clock
        return self.get_clock().now().to_msg()

    def _publish_temperature(self):
        """Start of step k: publish /clock (sim modes) and T_k."""
        stamp = self._stamp()
        if self._clock_pub is not None and self.k % self.clock_every == 0:
            self._clock_pub.publish(self._clock_msg)
        self._t_msg.header.stamp.sec, self._t_msg.header.stamp.nanosec = stamp.sec, stamp.nanosec
        if self._true_pub is None:
            self._t_msg.temperature = topics.kelvin_to_celsius(self.temperature_k)
            self._t_pub.publish(self._t_msg)
        else:
            self._publish_reading(stamp)
        for (pub, msg), value in zip(self._position_pubs, self._positions):
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp.sec, stamp.nanosec
            msg.temperature = topics.kelvin_to_celsius(float(value))
            pub.publish(msg)

    def _integrate(self, values):
        """End of step k: T_{k+1} with the pump's answer m_{k+1} held; water and heat of step k.

        T_{k+1} goes out first (it is on the ring's critical path), then step k's water
        temperature and heat flow.
        """
        result = self.plant.step(values[FLOW], values[SPEED], bool(values[LOAD]), self.dt)
        stamp = self._t_msg.header.stamp
        self._w_msg.header.stamp.sec, self._w_msg.header.stamp.nanosec = stamp.sec, stamp.nanosec
        self._w_msg.temperature = topics.kelvin_to_celsius(result.water_temperature_k)
        self._q_msg.data = result.heat_flow_w
        self.temperature_k = result.temperature_k
        self._positions = result.position_temperatures_k
        self.k += 1
        if self.steps and self.k >= self.steps:
            self.done = True
            if self._timer is not None:
                self._timer.cancel()
        else:
            self._publish_temperature()
        self._w_pub.publish(self._w_msg)
        self._q_pub.publish(self._q_msg)
        for (pub, msg), value in zip(self._region_pubs, result.region_heat_flow_w):
            msg.data = float(value)
            pub.publish(msg)
        if self.done:
            self.publish_diagnostics()

    def jitter_stats(self):
        """Plant period deviations (p50, p99, max) in ms over the run."""
        return self.jitter.values()

    def diagnostic_status(self):
        """Step, temperature, stale answers, tick jitter."""
        values = {'step': self.k, 'done': self.done, 'temperature_k': self.temperature_k,
                  'stale_flow_steps': self.stale_steps, 'pump_lost': self.flow_watch.lost,
                  'pump_lost_events': self.flow_watch.lost_count}
        values.update(self.jitter_stats())
        monitor = getattr(self.plant, 'boiling', None)
        if monitor is not None:   # the detailed plant's saturation margin since its start
            values.update({f'boiling_{k}': v for k, v in monitor.report().items()
                           if v is not None})
        level = common.OK if not self.stale_steps else common.WARN
        if self.flow_watch.lost:
            level = common.ERROR
        return level, 'done' if self.done else ('running' if self.k else 'waiting'), values


def main(args=None):
    """Console script `engine_plant`."""
    return common.run_node(EnginePlant, args)


if __name__ == '__main__':
    sys.exit(main())
