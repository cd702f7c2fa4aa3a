"""An FMI 2.0 co-simulation FMU as the engine plant (`make_plant(config, 'fmu:FILE.fmu')`).

The FMU runs through fmpy. Its variables are found by the naming rule of `fmi.naming` (the names
the exported FMU has), or through a mapping file, `fmu:FILE.fmu:MAP.yaml`: a YAML mapping from
our names to the FMU's (`head_temperature_k: T_head`); a name it does not map keeps the rule.
An input or output the plant needs that the FMU lacks is one error line naming it; an FMU
variable that declares a unit other than ours (degC for a `_k` name) is one too.

One `step(flow, speed, full_load, dt)` sets the inputs and calls fmi2DoStep(t, dt): the FMU's
outputs after the step are T_{k+1} (`head_temperature_k`) and the water temperature and heat
flows of the step, as the exported FMU defines them (an FMU without the optional outputs gives
NaN for them). `reset()` resets the FMU (fmi2Reset): the config's values are set on every FMU
parameter named like one of them (`engine.initial_temperature_k`, `combustion.speed_rpm[1]`),
then the FMU is initialised at t = 0; an initial temperature other than the config's needs an
`engine.initial_temperature_k` parameter. The state (`get_state`) is the FMU's own
fmi2GetFMUstate where the FMU can (canGetAndSetFMUstate), else an error line.

An FMU file is unpacked once per process and every plant of it loads that one copy of its
binary, and a plant is instantiated once and reset for every run: pythonfmu's binary crashes the
process when an instance is made again while a second copy of such a binary is loaded (two
unpacked copies of one FMU, e.g. the graph launcher's plant for its plan and the engine_plant
node's own, or two pythonfmu FMUs).
"""
import atexit
import math
import os
import shutil
import sys

import numpy as np

from thermal_mgmt.errors import UserError
from thermal_mgmt.fmi import naming
from thermal_mgmt.model.plant import Plant, StepResult
from thermal_mgmt.model.plant_kinds import FMU_PREFIX as PREFIX

INITIAL_TEMPERATURE = 'engine.initial_temperature_k'
_PARAMETERS = ('parameter',)
_UNPACKED = {}     # (absolute path, mtime) -> the directory the FMU was unpacked to


def _unpacked(path):
    import fmpy
    key = (os.path.abspath(path), os.stat(path).st_mtime_ns)
    if key not in _UNPACKED:
        _UNPACKED[key] = fmpy.extract(path)
        atexit.register(shutil.rmtree, _UNPACKED[key], ignore_errors=True)
    return _UNPACKED[key]


def parse_kind(kind):
    """(FMU path, mapping path or None) of a plant kind `fmu:FILE.fmu[:MAP.yaml]`."""
    spec = kind[len(PREFIX):]
    head, sep, tail = spec.rpartition(':')
    if sep and tail.endswith(('.yaml', '.yml')):
        return head, tail
    return spec, None


def load_mapping(path):
    """{our name: FMU name} of a mapping file (names checked against the naming rule)."""
    if path is None:
        return {}
    import yaml
    try:
        with open(path, encoding='utf-8') as stream:
            mapping = yaml.safe_load(stream) or {}
    except OSError as exc:
        raise UserError(f'{path}: cannot read the FMU mapping ({exc.strerror})') from None
    except yaml.YAMLError:
        raise UserError(f'{path}: not valid YAML') from None
    known = naming.REQUIRED + naming.OPTIONAL + (INITIAL_TEMPERATURE,)
    if not isinstance(mapping, dict) or not all(isinstance(v, str) for v in mapping.values()):
        raise UserError(f'{path}: expected a mapping of our names to FMU variable names')
    unknown = sorted(set(mapping) - set(known))
    if unknown:
        raise UserError(f'{path}: unknown name {unknown[0]} (allowed: {", ".join(known)})')
    return mapping


class FmuPlant(Plant):
    """The plant interface over an FMI 2.0 co-simulation FMU (module docstring)."""

    kind = 'fmu'
    position_names = ('head',)
    command_position = 'head'
    region_names = ('head',)

    def __init__(self, config, path, mapping=None):
        try:
            import fmpy
            from fmpy.fmi2 import FMU2Slave
        except ImportError:
            raise UserError('an FMU plant needs fmpy: pip install ".[fmi]"') from None
        self.config, self.path = config, path
        try:
            md = fmpy.read_model_description(path)
        except FileNotFoundError:
            raise UserError(f'plant "fmu:{path}": no such file') from None
        except Exception as exc:   # fmpy raises plain Exceptions for a broken archive or XML
            raise UserError(f'plant "fmu:{path}": not a readable FMU ({exc})') from None
        if md.fmiVersion != '2.0' or md.coSimulation is None:
            raise UserError(f'plant "fmu:{path}": an FMI 2.0 co-simulation FMU is needed '
                            f'(this one is FMI {md.fmiVersion}'
                            f'{", model exchange only" if md.coSimulation is None else ""})')
        self.description = md
        self._mapping = dict(mapping or {})
        self._vars = {v.name: v for v in md.modelVariables}
        self._in = {name: self._variable(name, 'input') for name in naming.INPUTS}
        self._out = {naming.HEAD_TEMPERATURE: self._variable(naming.HEAD_TEMPERATURE, 'output')}
        for name in naming.OPTIONAL:
            found = self._variable(name, 'output', required=False)
            if found is not None:
                self._out[name] = found
        self._out_names = list(self._out)
        self._out_refs = [v.valueReference for v in self._out.values()]
        self._parameters = {name: v for name, v in self._vars.items()
                            if v.causality in _PARAMETERS}
        self._init_parameter = self._parameters.get(self._fmu_name(INITIAL_TEMPERATURE))
        self._can_save = bool(md.coSimulation.canGetAndSetFMUstate)
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=_unpacked(path),
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName='thermal_mgmt_plant')
        self._instantiated = False
        self._time_s = 0.0
        self._outputs = {}
        self.reset()

    # ------------------------------------------------------------------ variables
    def _fmu_name(self, name):
        return self._mapping.get(name, name)

    def _variable(self, name, causality, required=True):
        fmu_name = self._fmu_name(name)
        variable = self._vars.get(fmu_name)
        if variable is None or variable.causality != causality:
            if not required:
                return None
            via = f' (mapped from {name})' if fmu_name != name else ''
            raise UserError(f'plant "fmu:{self.path}": no {causality} variable "{fmu_name}"'
                            f'{via}; the plant needs {", ".join(naming.REQUIRED)} '
                            '(docs/fmi.md, "The naming rule"; map other names with a mapping '
                            'file, fmu:FILE.fmu:MAP.yaml)')
        expected = naming.unit_of(name)
        declared = variable.unit or (variable.declaredType.unit if variable.declaredType else None)
        if expected is not None and declared and declared != expected[0]:
            raise UserError(f'plant "fmu:{self.path}": variable "{fmu_name}" is in {declared}, '
                            f'{name} needs {expected[0]}')
        wanted_type = 'Boolean' if name == naming.FULL_LOAD else 'Real'
        if variable.type != wanted_type:
            raise UserError(f'plant "fmu:{self.path}": variable "{fmu_name}" is {variable.type}, '
                            f'{name} needs {wanted_type}')
        return variable

    def _set_parameters(self, initial_temperature_k):
        from thermal_mgmt.fmi.export import fmu_parameters
        values = fmu_parameters(self.config)
        if initial_temperature_k is not None:
            if self._init_parameter is None:
                raise UserError(f'plant "fmu:{self.path}": no parameter '
                                f'"{self._fmu_name(INITIAL_TEMPERATURE)}" to start at '
                                f'{initial_temperature_k} K')
            values[INITIAL_TEMPERATURE] = float(initial_temperature_k)
        refs, numbers = [], []
        for name, value in values.items():
            variable = self._parameters.get(self._fmu_name(name))
            if variable is not None and variable.type == 'Real':
                refs.append(variable.valueReference)
                numbers.append(value)
        if refs:
            self._fmu.setReal(refs, numbers)

    # ------------------------------------------------------------------ the Plant interface
    def reset(self, initial_temperature_k=None):
        """The FMU reset (fmi2Reset), the config's parameters set, initialised at t = 0.

        Reset, not a new instance: pythonfmu's binary crashes the process when an instance is
        made again while another copy of such a binary is loaded (another pythonfmu FMU).
        """
        if self._instantiated:
            self._fmu.reset()     # fmi2Reset: the state right after instantiation
        else:
            # A pythonfmu FMU puts its resources (with its own copy of the pure thermal_mgmt
            # modules) first on sys.path when it is instantiated in this process; left there,
            # it shadows the package for every process spawned later (a Dask worker then
            # imports the copy and fails). Its modules are loaded by now: take it off again.
            path = list(sys.path)
            try:
                self._fmu.instantiate()
            finally:
                sys.path[:] = path
            self._instantiated = True
        self._set_parameters(initial_temperature_k)
        self._fmu.setupExperiment(startTime=0.0)
        self._fmu.enterInitializationMode()
        self._fmu.exitInitializationMode()
        self._time_s = 0.0
        self._read_outputs()

    def _read_outputs(self):
        self._outputs = dict(zip(self._out_names, self._fmu.getReal(self._out_refs)))

    @property
    def temperature_k(self):
        """T_k: the FMU's head temperature output now."""
        return self._outputs[naming.HEAD_TEMPERATURE]

    def position_temperatures_k(self):
        """The one position's T_k."""
        return np.array([self.temperature_k])

    def get_state(self):
        """The FMU's state (fmi2GetFMUstate) and its time."""
        if not self._can_save:
            raise UserError(f'plant "fmu:{self.path}": this FMU cannot save its state '
                            '(canGetAndSetFMUstate is false)')
        return self._fmu.getFMUState(), self._time_s, dict(self._outputs)

    def set_state(self, state):
        """Continue from a state `get_state` returned."""
        fmu_state, self._time_s, outputs = state
        self._fmu.setFMUState(fmu_state)
        self._outputs = dict(outputs)

    def step(self, flow_kg_s, speed_rpm, full_load, dt_s):
        """Set the inputs, fmi2DoStep over dt_s, read the outputs (a StepResult)."""
        fmu = self._fmu
        fmu.setReal([self._in[naming.SPEED].valueReference, self._in[naming.FLOW].valueReference],
                    [float(speed_rpm), float(flow_kg_s)])
        fmu.setBoolean([self._in[naming.FULL_LOAD].valueReference], [bool(full_load)])
        fmu.doStep(currentCommunicationPoint=self._time_s, communicationStepSize=dt_s)
        self._time_s += dt_s
        self._read_outputs()
        out = self._outputs
        t_next = out[naming.HEAD_TEMPERATURE]
        return StepResult(t_next, out.get(naming.WATER_TEMPERATURE, math.nan),
                          out.get(naming.HEAT_FLOW, math.nan), np.array([t_next]),
                          np.array([out.get(naming.GAS_HEAT_FLOW, math.nan)]))

    def close(self):
        """End the instance (the unpacked FMU stays for the process's other plants)."""
        if self._instantiated:
            self._fmu.terminate()
            self._fmu.freeInstance()
            self._instantiated = False

    def __del__(self):
        try:
            self.close()
        except Exception:   # interpreter shutdown: the library may be gone already
            pass


def make_fmu_plant(config, kind, **options):
    """The FmuPlant of a plant kind `fmu:FILE.fmu[:MAP.yaml]` (no options)."""
    if options:
        raise UserError(f'plant "{kind}" takes no options (got {", ".join(sorted(options))})')
    path, mapping = parse_kind(kind)
    return FmuPlant(config, path, load_mapping(mapping))
