"""mechanical_pump: the reference law, flow = ratio * engine speed (`physics.mechanical_flow`).

Publishes on `/controller/mechanical/flow_command` (candidate name parameter `candidate`) one
command per `/engine/speed` sample. Parameter `ratio_kg_s_rpm` (kg/s per rpm); 0 (default)
calibrates it at start with `model.mechanical_ratio.calibrated_ratio` (lap maximum =
control.reference_max_temperature_k) on the lap of `lap_file` (the launcher computes it once and
passes it instead).
"""
import math
import sys
import time

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from std_msgs.msg import Float64

from thermal_mgmt import topics
from thermal_mgmt.control import strategies
from thermal_mgmt.model import physics
from thermal_mgmt.nodes import common
from thermal_mgmt.nodes.lap_player import declare_lap_parameters, declared_lap


class MechanicalPump(common.GraphNode):
    """Candidate `mechanical`."""

    def __init__(self, node_name=topics.MECHANICAL_NODE, **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('candidate', strategies.MECHANICAL, ParameterDescriptor(
            description='candidate name of the flow command topic',
            read_only=True))
        self.declare_parameter('ratio_kg_s_rpm', 0.0, ParameterDescriptor(
            description='kg/s per rpm (0: calibrate on the lap at start)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)]))
        declare_lap_parameters(self)   # the lap of the calibration
        self.ratio = float(self.get_parameter('ratio_kg_s_rpm').value)
        if not self.ratio > 0:
            from thermal_mgmt.model.mechanical_ratio import calibrated_ratio
            self.ratio = calibrated_ratio(self.config, declared_lap(self))
            self.get_logger().info(f'calibrated ratio {self.ratio:.6g} kg/s/rpm')
        self.name = self.get_parameter('candidate').value
        self._pub = self.create_publisher(Float64, topics.candidate_command_topic(self.name),
                                          self.data_qos)
        self.create_subscription(Float64, topics.ENGINE_SPEED, self._on_speed, self.data_qos)
        self._msg = Float64()
        self.count = 0
        self.last = float('nan')
        self.count_periods(self.dt)

    def check_node_parameters(self, changes):
        """A new ratio_kg_s_rpm must be > 0 (0 calibrates, at the declaration only)."""
        for p in changes:
            if p.name == 'ratio_kg_s_rpm' and self.executor is not None and not p.value > 0:
                return 'ratio_kg_s_rpm must be > 0 while running'
        return ''

    def apply_node_parameters(self, changes):
        """A new ratio_kg_s_rpm."""
        for p in changes:
            if p.name == 'ratio_kg_s_rpm':
                self.ratio = p.value

    def _on_speed(self, msg):
        if self.periods is not None:
            self.periods.tick(time.monotonic_ns())
        self.last = physics.mechanical_flow(msg.data, self.ratio)
        if self.hil.controller and not self.hil.inject_command(self.count, self.last,
                                                               self._pub, self._msg):
            self.count += 1
            return
        self._msg.data = self.last
        self._pub.publish(self._msg)
        self.count += 1

    def diagnostic_status(self):
        """The last command and the ratio."""
        return common.OK, 'running', {'FF': self.last, 'ratio_kg_s_rpm': self.ratio,
                                      'commands': self.count, 'saturated': False}


def main(args=None):
    """Console script `mechanical_pump`."""
    return common.run_node(MechanicalPump, args)


if __name__ == '__main__':
    sys.exit(main())
