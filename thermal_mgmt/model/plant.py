"""The engine plant interface: what the offline loop and the engine_plant node step.

A plant holds the solid's state T_k. One `step(flow_kg_s, speed_rpm, full_load, dt_s)` is one
step of the ring (model/kernel.py, nodes/engine_plant.py): the pump's answer m_{k+1} and the
operating point op_k are held over the step, and the plant advances T_k -> T_{k+1}. The result
carries T_{k+1} at the command position and at every measurement position, and the water
temperature, heat flow to the water and gas-side heat flow per region *of step k*, as the plant's
integration scheme defines them (the lumped plant: at T_k, as `physics.plant_step` returns them;
the detailed plant, Crank-Nicolson: at the step's mid-state, so its lap energy closes exactly).

Implementations: `lumped` (the paper's lumped capacity, `physics.plant_step`), `detailed` (the
3D finite-volume head, `model.detailed`) and `fmu:FILE.fmu` (an FMI 2.0 co-simulation FMU
through fmpy, `thermal_mgmt.fmi.plant`, docs/fmi.md). A further plant is any class with this
interface; `make_plant(config, 'package.module:factory')` (model/factory.py) imports it, so
neither nodes nor controllers change (docs/detailed_model.md, "Your own plant").

Every run, offline (`model.plant_loop.PlantLoop` callers) or in the graph (engine_plant), starts
the solid with `Plant.start(lap)`: its one home per plant.
"""
from dataclasses import dataclass

import numpy as np

from thermal_mgmt.model import physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.plant_kinds import LUMPED


@dataclass(frozen=True)
class StepResult:
    """What one plant step reports (SI, K and W).

    `temperature_k` and `position_temperatures_k` are T_{k+1} (after the step);
    `water_temperature_k`, `heat_flow_w` (solid -> water) and `region_heat_flow_w` (gas -> solid,
    per region, in `Plant.region_names` order) belong to step k.
    """

    temperature_k: float
    water_temperature_k: float
    heat_flow_w: float
    position_temperatures_k: np.ndarray
    region_heat_flow_w: np.ndarray


class Plant:
    """Interface of an engine plant (subclass it or provide the same attributes and methods).

    Attributes: `kind` (str), `position_names` (tuple, fixed order), `command_position` (one of
    them: the temperature the controllers see), `region_names` (tuple, fixed order).
    """

    kind = 'abstract'
    position_names = ()
    command_position = ''
    region_names = ()

    def reset(self, initial_temperature_k=None):
        """Start again from a uniform solid at `initial_temperature_k` (default: config)."""
        raise NotImplementedError

    def start(self, lap, dt_s=None, flow_kg_s=None):
        """The solid at the start of a run on `lap` (offline and in the graph alike).

        The pump then starts at m_0 and a PID at its bias whatever the plant; this default is the
        uniform `reset()` (the lumped plant's start).
        """
        self.reset()

    @property
    def temperature_k(self):
        """T_k at the command position."""
        raise NotImplementedError

    def position_temperatures_k(self):
        """T_k at every measurement position (array in `position_names` order)."""
        raise NotImplementedError

    def get_state(self):
        """A copy of the solid's state (opaque; for `set_state`, e.g. a snapshot)."""
        raise NotImplementedError

    def set_state(self, state):
        """Continue from a state `get_state` returned."""
        raise NotImplementedError

    def step(self, flow_kg_s, speed_rpm, full_load, dt_s):
        """Advance one step with the flow m_{k+1} and operating point op_k held; a StepResult."""
        raise NotImplementedError


class LumpedPlant(Plant):
    """The paper's lumped head (eqs. DGL_MOdelLumped, TW_Approx): one position, one region.

    The region heat flow is the combustion side chi <alpha_c> (T_mod - T_k) A_w.
    """

    kind = LUMPED
    position_names = ('head',)
    command_position = 'head'
    region_names = ('head',)

    def __init__(self, config):
        self.config = config
        self._combustion = CombustionModel(config.combustion)
        self._engine = config.engine.plant_args()
        self.reset()

    def reset(self, initial_temperature_k=None):
        """Start from `initial_temperature_k` (default: config engine.initial_temperature_k)."""
        self._t = float(self.config.engine.initial_temperature_k if initial_temperature_k is None
                        else initial_temperature_k)

    @property
    def temperature_k(self):
        """T_k of the lumped head."""
        return self._t

    def position_temperatures_k(self):
        """The one position's T_k."""
        return np.array([self._t])

    def get_state(self):
        """The head temperature T_k."""
        return self._t

    def set_state(self, state):
        """Continue from a head temperature."""
        self._t = float(state)

    def step(self, flow_kg_s, speed_rpm, full_load, dt_s):
        """`physics.plant_step` (exact exponential step); water and heat at T_k."""
        alpha_c, act = self._combustion.point(speed_rpm, full_load)
        engine = self.config.engine
        gas_w = engine.area_ratio_chi * alpha_c * (act - self._t) * engine.water_wetted_area_m2
        t_next, water_k, heat_w = physics.plant_step(self._t, flow_kg_s, alpha_c, act, dt_s,
                                                     *self._engine)
        self._t = t_next
        return StepResult(t_next, water_k, heat_w, np.array([t_next]), np.array([gas_w]))
