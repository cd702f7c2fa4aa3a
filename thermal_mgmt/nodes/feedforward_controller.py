"""feedforward_controller: the paper's feed-forward law (`physics.feedforward_flow`).

For each operating point (speed and load of step k) publishes the nominal flow on
`/controller/nominal_flow` (used by the ff_pid candidate) and the same value as candidate
`feedforward` on `/controller/feedforward/flow_command` (unless `publish_candidate` is false:
then only the nominal flow for ff_pid); the target it used (by load state:
control.target_k at full load, control.target_coasting_k coasting) on
`/controller/target_temperature` (sensor_msgs/Temperature degC) when it changes.
"""
import sys
import time

from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import Bool, Float64

from thermal_mgmt import topics
from thermal_mgmt.model import physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.nodes import common

SPEED, LOAD = 'speed', 'load'


class FeedforwardController(common.GraphNode):
    """Candidate `feedforward` and the nominal flow."""

    def __init__(self, node_name=topics.FEEDFORWARD_NODE, **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('candidate', 'feedforward', ParameterDescriptor(
            description='candidate name of the flow command topic',
            read_only=True))
        self.declare_parameter('publish_candidate', True, ParameterDescriptor(
            description='publish the feedforward as a candidate command',
            read_only=True))
        self.name = self.get_parameter('candidate').value
        self.publish_candidate = bool(self.get_parameter('publish_candidate').value)
        self.combustion = CombustionModel(self.config.combustion)
        self.inputs = common.StepInputs(self.lockstep, (SPEED, LOAD))
        self._nominal_pub = self.create_publisher(Float64, topics.NOMINAL_FLOW, self.data_qos)
        self._cmd_pub = (self.create_publisher(Float64, topics.candidate_command_topic(self.name),
                                               self.data_qos) if self.publish_candidate else None)
        self._target = common.TargetPublisher(self, topics.TARGET_TEMPERATURE)
        self.create_subscription(Float64, topics.ENGINE_SPEED,
                                 lambda m: self._on_input(SPEED, m.data), self.data_qos)
        self.create_subscription(Bool, topics.ENGINE_FULL_LOAD,
                                 lambda m: self._on_input(LOAD, m.data), self.data_qos)
        self._msg = Float64()
        self.last = float('nan')
        self.count = 0
        self.count_periods(self.dt)

    def _on_input(self, name, value):
        self.inputs.feed(name, value, SPEED, self._compute)

    def _compute(self, speed, load):
        if self.periods is not None:
            self.periods.tick(time.monotonic_ns())
        c, e, p = self.config.control, self.config.engine, self.config.pump
        target = physics.target_for_load(load, c.target_k, c.target_coasting_k)
        alpha_c, act = self.combustion.point(speed, load)
        self.last = physics.feedforward_flow(
            alpha_c, act, target, e.area_ratio_chi, e.reference_htc_w_m2_k, e.reference_flow_kg_s,
            e.reynolds_exponent, e.inlet_water_temperature_k, p.min_flow_kg_s, p.max_flow_kg_s)
        self._msg.data = self.last
        self._nominal_pub.publish(self._msg)
        if self.publish_candidate and (not self.hil.controller or self.hil.inject_command(
                self.count, self.last, self._cmd_pub, self._msg)):
            self._cmd_pub.publish(self._msg)
        self._target.publish(target)
        self.count += 1

    def diagnostic_status(self):
        """Nominal flow, saturation, targets, commands."""
        p = self.config.pump
        saturated = self.last in (p.min_flow_kg_s, p.max_flow_kg_s)
        return common.OK, 'running', {'FF': self.last, 'saturated': saturated,
                                      'target_k': self.config.control.target_k,
                                      'target_coasting_k': self.config.control.target_coasting_k,
                                      'commands': self.count}


def main(args=None):
    """Console script `feedforward_controller`."""
    return common.run_node(FeedforwardController, args)


if __name__ == '__main__':
    sys.exit(main())
