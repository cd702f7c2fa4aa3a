"""lap_player: engine speed (rpm) and load state of a lap file or a recorded bag, step by step.

Publishes the operating point of step k (`/engine/speed` std_msgs/Float64 rpm, `/engine/full_load`
std_msgs/Bool) ahead of the plant, so the plant and the controllers never wait for it. Real
time: op_0 at start, op_{k+1} when the plant's T_k arrives (nodes there use the latest value).
Lock-step (nodes queue every input, the k-th message is step k): op_0 .. op_{N-1} at start
(N = `lookahead_steps`), then, following the plant's /clock (k * dt, which the plant sends every
`clock_every_steps`, fewer than N/2), up to op_{k+N} in bursts, so the nodes downstream wake
once per burst instead of once per step. The sample of step k is `lap.step_samples(k, dt)`.

Parameters: lap_file (str, default config/default_lap.csv), replay_bag (str, default '': take
the lap from a bag's /engine/speed and /engine/full_load instead), steps (int, 0 = forever),
lookahead_steps (int, default 40; lock-step only: > twice the plant's clock interval,
`control.lockstep.check_lookahead`).
"""
import sys
import time

import numpy as np
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Temperature
from std_msgs.msg import Bool, Float64

from thermal_mgmt import paths, topics
from thermal_mgmt.control import lockstep
from thermal_mgmt.model import lap as lapmod
from thermal_mgmt.nodes import common


def declare_lap_parameters(node):
    """Declare `lap_file` and `replay_bag`: the one lap of a run, for every node that needs it."""
    node.declare_parameter('lap_file', str(paths.default_lap_path()), ParameterDescriptor(
        description='lap CSV (time s, speed rpm, load state)',
        read_only=True))
    node.declare_parameter('replay_bag', '', ParameterDescriptor(
        description="take the lap from this bag ('': lap_file)",
        read_only=True))


def declared_lap(node):
    """The lap a node's declared `lap_file` / `replay_bag` parameters name (steps checked).

    The lap player plays it; the engine plant starts its plant on it (`Plant.start`).
    """
    bag = node.get_parameter('replay_bag').value
    if bag:
        from thermal_mgmt import analysis
        lap, _ = analysis.lap_from_bag(bag, node.dt)
    else:
        lap = lapmod.load_lap(node.get_parameter('lap_file').value)
    lapmod.steps_per_lap(lap, node.dt)
    return lap


class LapPlayer(common.GraphNode):
    """Publishes op_k; driven by the plant's temperature samples (lock-step: its /clock)."""

    LEAN = True

    def __init__(self, node_name=topics.LAP_PLAYER_NODE, **kwargs):
        super().__init__(node_name, **kwargs)
        declare_lap_parameters(self)
        self.lap = declared_lap(self)
        self.declare_parameter('steps', 0, ParameterDescriptor(
            description='control periods to play (0: forever)',
            integer_range=[IntegerRange(from_value=0, to_value=common.INT64_MAX)],
            read_only=True))
        self.steps = int(self.get_parameter('steps').value)
        self.k = 0  # next step to publish
        # the samples of a finite run, computed once exactly as Simulator does
        self._table = (self.lap.step_samples(np.arange(self.steps), self.dt) if self.steps
                       else None)
        self._speed_pub = self.create_publisher(Float64, topics.ENGINE_SPEED, self.data_qos)
        self._load_pub = self.create_publisher(Bool, topics.ENGINE_FULL_LOAD, self.data_qos)
        self.declare_parameter('lookahead_steps', lockstep.LOOKAHEAD_STEPS, ParameterDescriptor(
            description='lock-step: operating points sent ahead of the plant',
            integer_range=[IntegerRange(from_value=1, to_value=common.INT64_MAX)],
            read_only=True))
        self._ahead = lockstep.check_lookahead(
            self.get_parameter('lookahead_steps').value, self.get_name()) \
            if self.lockstep else 1
        if self.lockstep:
            self.create_subscription(Clock, topics.CLOCK, self._on_clock, self.data_qos)
        else:
            self.create_subscription(Temperature, topics.HEAD_TEMPERATURE, self._on_temperature,
                                     self.data_qos)
        self._speed = Float64()
        self._load = Bool()
        self.count_periods(self.dt)
        if self.started:
            self.on_start()

    def on_start(self):
        """op_0 (real time) or the first lookahead burst (lock-step)."""
        self._publish_up_to(self._ahead)

    def _publish_up_to(self, k_end):
        while self.k < k_end and not (self.steps and self.k >= self.steps):
            self._publish_next()

    def _publish_next(self):
        if self._table is not None:
            speed, full = self._table[0][self.k], self._table[1][self.k]
        else:
            speed, full = self.lap.step_samples(self.k, self.dt)
        self._speed.data = float(speed)
        self._load.data = bool(full)
        self._load_pub.publish(self._load)
        self._speed_pub.publish(self._speed)
        self.k += 1

    def _on_temperature(self, msg):
        if self.periods is not None:
            self.periods.tick(time.monotonic_ns())
        if self.started:
            self._publish_up_to(self.k + 1)

    def _on_clock(self, msg):
        # the plant is at step k: refill to k + N once half of the lookahead is used up
        k = round((msg.clock.sec * 10**9 + msg.clock.nanosec) / (self.dt * 1e9))
        if self.started and self.k - k <= self._ahead // 2:
            self._publish_up_to(k + self._ahead)

    def diagnostic_status(self):
        """Step and lap."""
        return common.OK, 'playing', {'step': self.k, 'lap_duration_s': self.lap.duration_s,
                                      'lap': self.lap.source}


def main(args=None):
    """Console script `lap_player`."""
    return common.run_node(LapPlayer, args)


if __name__ == '__main__':
    sys.exit(main())
