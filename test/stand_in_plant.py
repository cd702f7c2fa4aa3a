"""A small multi-position plant for tests of the plumbing (twostage, the graph, analyze/plot).

The lumped head plus three positions that follow it through first-order lags of different time
constants and offsets, and its gas-side heat split over three regions by fixed fractions: a
`model.plant.Plant` with several positions and regions whose every figure the tests can compute
independently. Loaded as the plant kind `stand_in_plant:make`.
"""
import math

import numpy as np

from thermal_mgmt.model.plant import LumpedPlant, Plant, StepResult

POSITIONS = ('bridge_1', 'port_1', 'liner_1')
LAGS_S = (0.0, 2.0, 5.0)           # bridge_1 is the lumped head itself (the command position)
OFFSETS_K = (0.0, -8.0, -20.0)
REGIONS = ('deck', 'ports', 'liners')
REGION_SHARES = (0.2, 0.5, 0.3)


class StandInPlant(Plant):
    """The lumped head with lagged positions and a fixed regional split of the gas-side heat."""

    kind = 'stand_in'
    position_names = POSITIONS
    command_position = POSITIONS[0]
    region_names = REGIONS

    def __init__(self, config):
        self._head = LumpedPlant(config)
        self.reset()

    def reset(self, initial_temperature_k=None):
        """Uniform start: every position at the head's start plus its offset."""
        self._head.reset(initial_temperature_k)
        self._lagged = np.array([self._head.temperature_k + o for o in OFFSETS_K])

    @property
    def temperature_k(self):
        """T_k at the command position (the lumped head)."""
        return self._head.temperature_k

    def position_temperatures_k(self):
        """T_k at every position."""
        return self._lagged.copy()

    def get_state(self):
        """(head, lagged positions)."""
        return self._head.get_state(), self._lagged.copy()

    def set_state(self, state):
        """Continue from a `get_state`."""
        self._head.set_state(state[0])
        self._lagged = np.array(state[1], dtype=float)

    def step(self, flow_kg_s, speed_rpm, full_load, dt_s):
        """The lumped step; each position relaxes towards head + offset over its lag."""
        head = self._head.step(flow_kg_s, speed_rpm, full_load, dt_s)
        goal = head.temperature_k + np.array(OFFSETS_K)
        keep = np.array([0.0 if lag == 0 else math.exp(-dt_s / lag) for lag in LAGS_S])
        self._lagged = goal + (self._lagged - goal) * keep
        regions = head.region_heat_flow_w[0] * np.array(REGION_SHARES)
        return StepResult(head.temperature_k, head.water_temperature_k, head.heat_flow_w,
                          self._lagged.copy(), regions)


def make(config, **options):
    """The plant factory (`make_plant(config, 'stand_in_plant:make')`)."""
    return StandInPlant(config, **options)
