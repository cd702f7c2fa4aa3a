"""Typed, validated model parameters, loaded once from a ROS 2 params-file.

The file has the `node_name: ros__parameters: ...` layout, so the same YAML serves
`--ros-args --params-file` for the nodes. Model parameters sit under the wildcard node `/**`
(every node sees them); node-specific sections are read by the nodes themselves.
"""
import math
from dataclasses import dataclass, fields, replace

import yaml

from thermal_mgmt.errors import ConfigError, UserError

WILDCARD = '/**'
ANTI_WINDUP_MODES = ('none', 'conditional', 'back_calculation')
# a temperature given on the command line (targets), K: open interval
TEMPERATURE_RANGE_K = (250.0, 1000.0)


def check_temperature_k(value, what=''):
    """`value` as a float temperature in K; UserError (naming `what`) outside the range."""
    low, high = TEMPERATURE_RANGE_K
    where = f'{what} ' if what else ''
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise UserError(f'{where}"{value}" is not a temperature in K') from None
    if not (math.isfinite(number) and low < number < high):
        raise UserError(f'{where}{value}: a temperature in K must be in ({low:g}, {high:g})')
    return number


@dataclass(frozen=True)
class EngineParams:
    """Lumped-capacity cylinder head and its water jacket (paper eqs. DGL_MOdelLumped, TW_Approx)."""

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
    """Cycle-averaged combustion-side HTC <alpha_c> and ACT T_mod over engine speed, per load state."""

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
        return min(max(self.engine.reference_flow_kg_s, self.pump.min_flow_kg_s), self.pump.max_flow_kg_s)

    def with_pid(self, **changes):
        """A copy with some PID parameters replaced (validated)."""
        pid = replace(self.control.pid, **changes)
        _validate_pid(pid, self.source)
        return replace(self, control=replace(self.control, pid=pid))

    def with_control(self, **changes):
        """A copy with some control parameters replaced (validated)."""
        control = replace(self.control, **changes)
        _validate_control(control, self.source)
        return replace(self, control=control)


def _section(tree, key, where):
    value = tree.get(key)
    if not isinstance(value, dict):
        raise ConfigError(f'{where}: missing section "{key}" (a mapping)')
    return value


def _number(section, key, where, positive=False, nonnegative=False):
    if key not in section:
        raise ConfigError(f'{where}: missing key "{key}" (a number)')
    value = section[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f'{where}.{key}: {value!r} is not a finite number')
    if positive and value <= 0:
        raise ConfigError(f'{where}.{key}: {value!r} must be > 0')
    if nonnegative and value < 0:
        raise ConfigError(f'{where}.{key}: {value!r} must be >= 0')
    return float(value)


def _numbers(section, key, where, positive=False):
    value = section.get(key)
    if not isinstance(value, list) or len(value) < 2:
        raise ConfigError(f'{where}.{key}: must be a list of at least 2 numbers')
    out = []
    for i, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise ConfigError(f'{where}.{key}[{i}]: {item!r} is not a finite number')
        if positive and item <= 0:
            raise ConfigError(f'{where}.{key}[{i}]: {item!r} must be > 0')
        out.append(float(item))
    return tuple(out)


def _dataclass_from(cls, section, where, positive=(), nonnegative=(), strings=()):
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(section) - known)
    if unknown:
        raise ConfigError(f'{where}: unknown key "{unknown[0]}" (allowed: {", ".join(sorted(known))})')
    values = {}
    for f in fields(cls):
        if f.name in strings:
            if not isinstance(section.get(f.name), str):
                raise ConfigError(f'{where}: missing key "{f.name}" (a string)')
            values[f.name] = section[f.name]
        else:
            values[f.name] = _number(section, f.name, where, positive=f.name in positive,
                                     nonnegative=f.name in nonnegative)
    return cls(**values)


def _validate_pid(pid, where):
    if pid.anti_windup not in ANTI_WINDUP_MODES:
        raise ConfigError(f'{where}: control.pid.anti_windup "{pid.anti_windup}" '
                          f'(allowed: {", ".join(ANTI_WINDUP_MODES)})')
    for name in ('kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k'):
        value = getattr(pid, name)
        if not math.isfinite(value) or value > 0:
            raise ConfigError(f'{where}: control.pid.{name} = {value!r} must be finite and <= 0 '
                              '(error = target - temperature; hotter must mean more flow)')
    if not (pid.derivative_filter_s >= 0 and math.isfinite(pid.derivative_filter_s)):
        raise ConfigError(f'{where}: control.pid.derivative_filter_s must be >= 0')
    if not (pid.tracking_time_s > 0 and math.isfinite(pid.tracking_time_s)):
        raise ConfigError(f'{where}: control.pid.tracking_time_s must be > 0')


def _validate_control(control, where):
    for name in ('target_k', 'target_coasting_k', 'reference_max_temperature_k', 'period_s'):
        value = getattr(control, name)
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f'{where}: control.{name} = {value!r} must be finite and > 0')


def parse_config(params, source='<dict>'):
    """Validate the `/**: ros__parameters:` mapping of a params-file into a ModelConfig."""
    if not isinstance(params, dict) or WILDCARD not in params:
        raise ConfigError(f'{source}: expected a ROS params-file with a "{WILDCARD}:" section')
    node = params[WILDCARD]
    if not isinstance(node, dict) or not isinstance(node.get('ros__parameters'), dict):
        raise ConfigError(f'{source}: "{WILDCARD}" must hold "ros__parameters:" (a mapping)')
    tree = node['ros__parameters']
    where = f'{source}: {WILDCARD}.ros__parameters'

    engine = _dataclass_from(
        EngineParams, _section(tree, 'engine', where), f'{where}.engine',
        positive={f.name for f in fields(EngineParams)} - {'area_ratio_chi'},
        nonnegative={'area_ratio_chi'})
    if engine.initial_temperature_k <= engine.inlet_water_temperature_k:
        raise ConfigError(f'{where}.engine.initial_temperature_k must exceed inlet_water_temperature_k')
    if not 1e3 <= engine.coolant_pressure_pa <= 2e7:
        raise ConfigError(f'{where}.engine.coolant_pressure_pa: {engine.coolant_pressure_pa!r} must '
                          'be within 1e3..2e7 Pa (absolute)')

    comb = _section(tree, 'combustion', where)
    cwhere = f'{where}.combustion'
    known = {f.name for f in fields(CombustionMaps)}
    unknown = sorted(set(comb) - known)
    if unknown:
        raise ConfigError(f'{cwhere}: unknown key "{unknown[0]}" (allowed: {", ".join(sorted(known))})')
    maps = CombustionMaps(**{f.name: _numbers(comb, f.name, cwhere, positive=True)
                             for f in fields(CombustionMaps)})
    if any(b <= a for a, b in zip(maps.speed_rpm, maps.speed_rpm[1:])):
        raise ConfigError(f'{cwhere}.speed_rpm: must be strictly increasing')
    for f in fields(CombustionMaps):
        if len(getattr(maps, f.name)) != len(maps.speed_rpm):
            raise ConfigError(f'{cwhere}.{f.name}: needs {len(maps.speed_rpm)} values, one per speed_rpm')

    pump = _dataclass_from(PumpParams, _section(tree, 'pump', where), f'{where}.pump',
                           positive={'time_constant_s', 'min_flow_kg_s', 'max_flow_kg_s'})
    if pump.min_flow_kg_s >= pump.max_flow_kg_s:
        raise ConfigError(f'{where}.pump: min_flow_kg_s ({pump.min_flow_kg_s}) must be below '
                          f'max_flow_kg_s ({pump.max_flow_kg_s})')
    hydraulics = _dataclass_from(HydraulicParams, _section(tree, 'hydraulics', where),
                                 f'{where}.hydraulics',
                                 positive={f.name for f in fields(HydraulicParams)})

    ctl = _section(tree, 'control', where)
    pid_section = _section(ctl, 'pid', f'{where}.control')
    pid = _dataclass_from(PidParams, pid_section, f'{where}.control.pid', strings={'anti_windup'})
    _validate_pid(pid, source)
    ctl_values = {k: v for k, v in ctl.items() if k != 'pid'}
    control_fields = [f for f in fields(ControlParams) if f.name != 'pid']
    allowed = {f.name for f in control_fields} | {'pid'}
    unknown = sorted(set(ctl) - allowed)
    if unknown:
        raise ConfigError(f'{where}.control: unknown key "{unknown[0]}" (allowed: {", ".join(sorted(allowed))})')
    control = ControlParams(pid=pid, **{f.name: _number(ctl_values, f.name, f'{where}.control', positive=True)
                                        for f in control_fields})
    _validate_control(control, source)

    sim = _section(tree, 'simulation', where)
    unknown = sorted(set(sim) - {'laps', 'max_laps'})
    if unknown:
        raise ConfigError(f'{where}.simulation: unknown key "{unknown[0]}" (allowed: laps, max_laps)')
    laps, max_laps = sim.get('laps'), sim.get('max_laps')
    if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
        raise ConfigError(f'{where}.simulation.laps: {laps!r} must be an integer >= 1')
    if isinstance(max_laps, bool) or not isinstance(max_laps, int) or max_laps < laps:
        raise ConfigError(f'{where}.simulation.max_laps: {max_laps!r} must be an integer >= laps')
    return ModelConfig(engine=engine, combustion=maps, pump=pump, hydraulics=hydraulics,
                       control=control, laps=laps, max_laps=max_laps, source=source)


def load_config(path):
    """Read and validate a params-file; ConfigError names the file and key on any problem."""
    try:
        with open(path, encoding='utf-8') as stream:
            params = yaml.safe_load(stream)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read config ({exc.strerror})') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        at = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ConfigError(f'{path}: not valid YAML{at}') from None
    return parse_config(params, source=str(path))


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
        node[leaf] = list(value) if isinstance(value, (tuple, list)) or hasattr(value, 'tolist') else value
    return parse_config({WILDCARD: {'ros__parameters': tree}}, source=source)


def config_parameters(path):
    """The model's dotted ROS parameters of a params-file, for nodes to declare as defaults."""
    load_config(path)  # validate first: a node must not start on a broken file
    with open(path, encoding='utf-8') as stream:
        return flatten(yaml.safe_load(stream)[WILDCARD]['ros__parameters'])
