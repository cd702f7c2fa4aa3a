"""Typed model parameters, loaded once from a ROS 2 params-file (the checks: `validation`).

The file has the `node_name: ros__parameters: ...` layout, so the same YAML serves
`--ros-args --params-file` for the nodes. Model parameters sit under the wildcard node `/**`
(every node sees them); node-specific sections are read by the nodes themselves. The nodes hold
them as dotted ROS parameter names (`flatten`, `parse_flat`, `config_parameters`).
"""
from dataclasses import dataclass, fields, replace

import yaml

from thermal_mgmt.errors import ConfigError
from thermal_mgmt.model import validation as check

# Part of this module's API: the modes, the temperature check of targets, and the PID check
# under the name model.pid imports.
from thermal_mgmt.model.validation import (  # noqa: F401
    ANTI_WINDUP_MODES,  # noqa: F401
    TEMPERATURE_RANGE_K,
    check_temperature_k,
)
from thermal_mgmt.model.validation import validate_pid as _validate_pid  # noqa: F401

WILDCARD = '/**'


@dataclass(frozen=True)
class EngineParams:
    """Lumped cylinder head and its water jacket (paper eqs. DGL_MOdelLumped, TW_Approx)."""

    solid_heat_capacity_j_kg_k: float
    solid_density_kg_m3: float
    wall_thickness_m: float
    area_ratio_chi: float
    reference_htc_w_m2_k: float
    reference_flow_kg_s: float
    reynolds_exponent: float
    water_wetted_area_m2: float
    inlet_water_temperature_k: float
    water_heat_capacity_j_kg_k: float
    initial_temperature_k: float
    coolant_pressure_pa: float

    @property
    def capacity_j_m2_k(self):
        """Heat capacity per water-wetted area, C_v * rho * dx."""
        return self.solid_heat_capacity_j_kg_k * self.solid_density_kg_m3 * self.wall_thickness_m

    def plant_args(self):
        """The engine parameters in `physics.plant_step`'s argument order (after dt)."""
        return (self.capacity_j_m2_k, self.area_ratio_chi, self.reference_htc_w_m2_k,
                self.reference_flow_kg_s, self.reynolds_exponent, self.water_wetted_area_m2,
                self.water_heat_capacity_j_kg_k, self.inlet_water_temperature_k)


@dataclass(frozen=True)
class CombustionMaps:
    """Cycle-averaged combustion-side HTC <alpha_c> and ACT T_mod over speed, per load state."""

    speed_rpm: tuple
    full_load_htc_w_m2_k: tuple
    full_load_act_k: tuple
    coasting_htc_w_m2_k: tuple
    coasting_act_k: tuple


@dataclass(frozen=True)
class PumpParams:
    """Electric pump: first-order lag and flow limits."""

    time_constant_s: float
    min_flow_kg_s: float
    max_flow_kg_s: float


@dataclass(frozen=True)
class HydraulicParams:
    """Circuit model for hydraulic power: pressure drop ~ flow^2, P = dp * flow / rho."""

    reference_pressure_drop_pa: float
    reference_flow_kg_s: float
    water_density_kg_m3: float


@dataclass(frozen=True)
class PidParams:
    """Parallel PID kP + kI/s + kD*s, error = target - temperature (negative gains cool more)."""

    kp_kg_k_s: float
    ki_kg_k_s2: float
    kd_kg_k: float
    derivative_filter_s: float
    anti_windup: str
    tracking_time_s: float


@dataclass(frozen=True)
class ControlParams:
    """Targets, the PID and the mechanical reference."""

    period_s: float
    target_k: float
    target_coasting_k: float
    reference_max_temperature_k: float
    pid: PidParams


@dataclass(frozen=True)
class ModelConfig:
    """Everything the model needs; `source` names the file for error messages."""

    engine: EngineParams
    combustion: CombustionMaps
    pump: PumpParams
    hydraulics: HydraulicParams
    control: ControlParams
    laps: int
    max_laps: int
    source: str = '<defaults>'

    @property
    def initial_flow_kg_s(self):
        """m_0: the reference flow clipped to the pump limits (start of every run)."""
        return min(max(self.engine.reference_flow_kg_s, self.pump.min_flow_kg_s),
                   self.pump.max_flow_kg_s)

    def with_pid(self, **changes):
        """A copy with some PID parameters replaced (validated)."""
        pid = replace(self.control.pid, **changes)
        check.validate_pid(pid, self.source)
        return replace(self, control=replace(self.control, pid=pid))

    def with_control(self, **changes):
        """A copy with some control parameters replaced (validated)."""
        control = replace(self.control, **changes)
        check.validate_control(control, self.source)
        return replace(self, control=control)


def parse_config(params, source='<dict>'):
    """Validate the `/**: ros__parameters:` mapping of a params-file into a ModelConfig."""
    if not isinstance(params, dict) or WILDCARD not in params:
        raise ConfigError(f'{source}: expected a ROS params-file with a "{WILDCARD}:" section')
    node = params[WILDCARD]
    if not isinstance(node, dict) or not isinstance(node.get('ros__parameters'), dict):
        raise ConfigError(f'{source}: "{WILDCARD}" must hold "ros__parameters:" (a mapping)')
    tree = node['ros__parameters']
    where = f'{source}: {WILDCARD}.ros__parameters'

    engine = check.dataclass_from(EngineParams, check.section(tree, 'engine', where),
                                  f'{where}.engine', 'engine')
    check.validate_engine(engine, where)

    comb = check.section(tree, 'combustion', where)
    cwhere = f'{where}.combustion'
    check.no_unknown_keys(comb, {f.name for f in fields(CombustionMaps)}, cwhere)
    maps = CombustionMaps(**{f.name: check.numbers(comb, f.name, cwhere,
                                                   check.bounds(f'combustion.{f.name}'))
                             for f in fields(CombustionMaps)})
    check.validate_maps(maps, cwhere)

    pump = check.dataclass_from(PumpParams, check.section(tree, 'pump', where), f'{where}.pump',
                                'pump')
    check.validate_pump(pump, where)
    hydraulics = check.dataclass_from(HydraulicParams, check.section(tree, 'hydraulics', where),
                                      f'{where}.hydraulics', 'hydraulics')

    ctl = check.section(tree, 'control', where)
    pid = check.dataclass_from(PidParams, check.section(ctl, 'pid', f'{where}.control'),
                               f'{where}.control.pid', strings={'anti_windup'})
    check.validate_pid(pid, source)
    control_fields = [f.name for f in fields(ControlParams) if f.name != 'pid']
    check.no_unknown_keys(ctl, set(control_fields) | {'pid'}, f'{where}.control')
    control = ControlParams(pid=pid, **{name: check.number(ctl, name, f'{where}.control',
                                                           check.bounds(f'control.{name}'))
                                        for name in control_fields})
    check.validate_control(control, source)

    sim = check.section(tree, 'simulation', where)
    check.no_unknown_keys(sim, {'laps', 'max_laps'}, f'{where}.simulation')
    laps = check.laps(sim.get('laps'), where)
    max_laps = sim.get('max_laps')
    if isinstance(max_laps, bool) or not isinstance(max_laps, int) or max_laps < laps:
        raise ConfigError(f'{where}.simulation.max_laps: {max_laps!r} must be an integer '
                          '>= laps')
    return ModelConfig(engine=engine, combustion=maps, pump=pump, hydraulics=hydraulics,
                       control=control, laps=laps, max_laps=max_laps, source=source)


def read_params_file(path):
    """The YAML tree of a params-file; ConfigError names the file (and line) on any problem."""
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read config ({exc.strerror})') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        at = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ConfigError(f'{path}: not valid YAML{at}') from None


def load_config(path):
    """Read and validate a params-file; ConfigError names the file and key on any problem."""
    return parse_config(read_params_file(path), source=str(path))


def flatten(tree, prefix=''):
    """Nested ros__parameters mapping -> ROS parameter names with dots ({'a.b': value})."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def parse_flat(flat, source='ROS parameters'):
    """A ModelConfig from dotted ROS parameter names (as nodes hold them), validated."""
    tree = {}
    for name, value in flat.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        listed = isinstance(value, (tuple, list)) or hasattr(value, 'tolist')
        node[leaf] = list(value) if listed else value
    return parse_config({WILDCARD: {'ros__parameters': tree}}, source=source)


def config_parameters(path):
    """The model's dotted ROS parameters of a params-file, for nodes to declare as defaults."""
    load_config(path)  # validate first: a node must not start on a broken file
    with open(path, encoding='utf-8') as stream:
        return flatten(yaml.safe_load(stream)[WILDCARD]['ros__parameters'])
