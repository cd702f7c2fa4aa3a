"""The pythonfmu slave of the exported FMU: the lumped plant (and its pump and controller).

This file is the FMU's script; `thermal_mgmt.fmi.export` builds it with the pure modules it
imports (`thermal_mgmt.model`, `thermal_mgmt.control.strategies`, `thermal_mgmt.fmi.naming`)
as project files and the run's
settings in `resources/thermal_mgmt_fmu.json`. One `do_step(t, h)` is one step of the ring
(`model/plant.py`): the inputs are held over the step, the solid goes T_k -> T_{k+1} with
`physics.plant_step`, the outputs after it are T_{k+1} and the water temperature and heat flows
of the step. With the pump inside (`pump_command_kg_s` input) the pump first advances to
m_{k+1} with `physics.pump_advance`; with a controller inside, the controller's law of
`model.plant_loop.PlantLoop` (the laws of `model.physics` and `model.pid`) gives the command from
T_k and the step's operating point first.
"""
import json
import os
from types import SimpleNamespace
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment

from thermal_mgmt.control import strategies
from thermal_mgmt.fmi import naming
from thermal_mgmt.model import physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.params import PidParams
from thermal_mgmt.model.pid import Pid, start_bias

SETTINGS_FILE = 'thermal_mgmt_fmu.json'


class UnitReal(Real):
    """A Real with an FMI unit attribute and an exact start value.

    pythonfmu's Real has no unit, and writes the start with 16 significant digits, which can
    lose the last bit of a double (a tool that sets the start it read would run another model).
    """

    def __init__(self, name, unit=None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        """Pythonfmu's element with `unit` on the Real child."""
        element = super().to_xml()
        real = element.find('Real')
        if self.unit:
            real.set('unit', self.unit)
        if self.start is not None:
            real.set('start', repr(float(self.start)))
        return element


class ThermalMgmtLumpedPlant(Fmi2Slave):
    """The paper's lumped cylinder head as an FMI 2.0 co-simulation slave."""

    author = 'thermal_mgmt developers'
    description = 'Lumped cylinder head, water jacket (and pump, controller) of thermal_mgmt'
    license = 'Apache-2.0'

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        with open(os.path.join(self.resources, SETTINGS_FILE), encoding='utf-8') as stream:
            settings = json.load(stream)
        self.settings = settings
        self.controller = settings['controller']
        self.pump_inside = settings['input'] == 'command' or self.controller is not None
        self.p = dict(settings['parameters'])
        self.default_experiment = DefaultExperiment(
            start_time=0.0, stop_time=settings['stop_time_s'], step_size=settings['step_s'])
        self.u = {naming.SPEED: settings['start_speed_rpm'], naming.FULL_LOAD: True,
                  naming.FLOW: self._initial_flow(), naming.PUMP_COMMAND: self._initial_flow()}
        self.y = {}
        self._units = {}
        if self.controller is None:
            self._real(naming.SPEED, Fmi2Causality.input, self.u)
            self._boolean_input()
            self._real(naming.PUMP_COMMAND if self.pump_inside else naming.FLOW,
                       Fmi2Causality.input, self.u)
        else:
            self._real(naming.SPEED, Fmi2Causality.input, self.u)
            self._boolean_input()
        outputs = [naming.HEAD_TEMPERATURE, naming.WATER_TEMPERATURE, naming.HEAT_FLOW,
                   naming.GAS_HEAT_FLOW]
        if self.pump_inside:
            outputs.append(naming.FLOW)
        if self.controller is not None:
            outputs.append(naming.PUMP_COMMAND)
        self._start()
        for name in outputs:
            self._real(name, Fmi2Causality.output, self.y)
        for name in self.p:
            self._real(name, Fmi2Causality.parameter, self.p, Fmi2Variability.fixed)

    # ------------------------------------------------------------------ variables
    def _real(self, name, causality, store, variability=None):
        unit = naming.unit_of(name)
        if unit is not None:
            self._units[unit[0]] = unit
        self.register_variable(UnitReal(
            name, unit=unit[0] if unit else None, causality=causality, variability=variability,
            getter=lambda: store[name], setter=lambda v: store.__setitem__(name, float(v))),
            nested=False)

    def _boolean_input(self):
        def setter(value):
            self.u[naming.FULL_LOAD] = bool(value)
        self.register_variable(Boolean(naming.FULL_LOAD, causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.u[naming.FULL_LOAD], setter=setter),
                               nested=False)

    def to_xml(self, model_options=None):
        """Pythonfmu's model description with units and the outputs as initial unknowns.

        FMI 2.0 lists every output whose initial value is calculated (ours: from the
        parameters) under ModelStructure/InitialUnknowns; pythonfmu lists them only as Outputs.
        """
        root = super().to_xml(model_options or {})
        structure = root.find('ModelStructure')
        initial = SubElement(structure, 'InitialUnknowns')
        for index, variable in enumerate(self.vars.values(), start=1):
            if variable.causality == Fmi2Causality.output:
                SubElement(initial, 'Unknown', {'index': str(index)})
        units = Element('UnitDefinitions')
        for name, exponents, factor in sorted(self._units.values()):
            unit = SubElement(units, 'Unit', {'name': name})
            base = {key: str(value) for key, value in exponents.items()}
            if factor != 1.0:
                base['factor'] = repr(factor)
            SubElement(unit, 'BaseUnit', base)
        root.insert(1, units)    # after CoSimulation, as the FMI 2.0 schema orders them
        return root

    # ------------------------------------------------------------------ model
    def _list(self, key):
        values, i = [], 1
        while f'{key}[{i}]' in self.p:
            values.append(self.p[f'{key}[{i}]'])
            i += 1
        return values

    def _initial_flow(self):
        p = self.p
        return min(max(p['engine.reference_flow_kg_s'], p['pump.min_flow_kg_s']),
                   p['pump.max_flow_kg_s'])

    def _engine_args(self):
        p = self.p
        capacity = (p['engine.solid_heat_capacity_j_kg_k'] * p['engine.solid_density_kg_m3']
                    * p['engine.wall_thickness_m'])
        return (capacity, p['engine.area_ratio_chi'], p['engine.reference_htc_w_m2_k'],
                p['engine.reference_flow_kg_s'], p['engine.reynolds_exponent'],
                p['engine.water_wetted_area_m2'], p['engine.water_heat_capacity_j_kg_k'],
                p['engine.inlet_water_temperature_k'])

    def _start(self):
        """The state at the start of a run (`Plant.start` of the lumped plant; pump at m_0)."""
        p = self.p
        maps = SimpleNamespace(**{key: self._list(f'combustion.{key}') for key in (
            'speed_rpm', 'full_load_htc_w_m2_k', 'full_load_act_k', 'coasting_htc_w_m2_k',
            'coasting_act_k')})
        self._combustion = CombustionModel(maps)
        self._engine = self._engine_args()
        self.temperature_k = p['engine.initial_temperature_k']
        self.flow_kg_s = self._initial_flow()
        self.pid = None
        law = strategies.BY_NAME.get(self.controller)
        if law is not None and law.uses_pid:
            gains = PidParams(p['control.pid.kp_kg_k_s'], p['control.pid.ki_kg_k_s2'],
                              p['control.pid.kd_kg_k'], p['control.pid.derivative_filter_s'],
                              self.settings['anti_windup'], p['control.pid.tracking_time_s'])
            self.pid = Pid(gains, p['pump.min_flow_kg_s'], p['pump.max_flow_kg_s'])
            self.pid.start(start_bias(law.uses_feedforward, self.flow_kg_s))
        flow = self.flow_kg_s if self.pump_inside else self.u[naming.FLOW]
        self._outputs(self.temperature_k, flow, 0.0, self.flow_kg_s)

    def _outputs(self, temperature_k, flow_kg_s, dt_s, command_kg_s):
        """Step the solid over dt_s (0: the outputs at the current state) and set the outputs."""
        alpha_c, act = self._combustion.point(self.u[naming.SPEED], self.u[naming.FULL_LOAD])
        p = self.p
        gas_w = (p['engine.area_ratio_chi'] * alpha_c * (act - temperature_k)
                 * p['engine.water_wetted_area_m2'])
        t_next, water_k, heat_w = physics.plant_step(temperature_k, flow_kg_s, alpha_c, act, dt_s,
                                                     *self._engine)
        self.y.update({naming.HEAD_TEMPERATURE: t_next, naming.WATER_TEMPERATURE: water_k,
                       naming.HEAT_FLOW: heat_w, naming.GAS_HEAT_FLOW: gas_w,
                       naming.FLOW: flow_kg_s, naming.PUMP_COMMAND: command_kg_s})
        return t_next

    def _command(self, dt_s):
        """The controller's command of this step from T_k (PlantLoop's order)."""
        p = self.p
        speed, full_load = self.u[naming.SPEED], self.u[naming.FULL_LOAD]
        law = strategies.BY_NAME[self.controller]
        if self.controller == strategies.MECHANICAL:
            return physics.mechanical_flow(speed, p['control.mechanical_ratio_kg_s_rpm'])
        target = physics.target_for_load(full_load, p['control.target_k'],
                                         p['control.target_coasting_k'])
        ff = 0.0
        if law.uses_feedforward:
            alpha_c, act = self._combustion.point(speed, full_load)
            ff = physics.feedforward_flow(
                alpha_c, act, target, p['engine.area_ratio_chi'],
                p['engine.reference_htc_w_m2_k'], p['engine.reference_flow_kg_s'],
                p['engine.reynolds_exponent'], p['engine.inlet_water_temperature_k'],
                p['pump.min_flow_kg_s'], p['pump.max_flow_kg_s'])
        if not law.uses_pid:
            return ff
        return self.pid.update(target, self.temperature_k, dt_s, ff)

    def exit_initialization_mode(self):
        """Parameters are fixed now: the run starts from them."""
        self._start()

    def do_step(self, current_time, step_size):
        """One step of the ring (module docstring)."""
        p = self.p
        command = self.u[naming.PUMP_COMMAND]
        if self.controller is not None:
            command = self._command(step_size)
        if self.pump_inside:
            decay = physics.pump_decay(step_size, p['pump.time_constant_s'])
            self.flow_kg_s = physics.pump_advance(self.flow_kg_s, command, decay,
                                                  p['pump.min_flow_kg_s'], p['pump.max_flow_kg_s'])
        else:
            self.flow_kg_s = self.u[naming.FLOW]
        self.temperature_k = self._outputs(self.temperature_k, self.flow_kg_s, step_size, command)
        return True
