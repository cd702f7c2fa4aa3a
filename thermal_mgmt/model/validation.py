"""Checks of parameter values, each failing with a ConfigError that names the file and the key.

`params.parse_config` reads a params-file's mapping with these; `ModelConfig.with_pid` and
`with_control` re-check a changed section with `validate_pid` / `validate_control`.
"""
import math
from dataclasses import fields

from thermal_mgmt.errors import ConfigError, UserError

ANTI_WINDUP_MODES = ('none', 'conditional', 'back_calculation')
# a temperature given on the command line (targets), K: open interval
TEMPERATURE_RANGE_K = (250.0, 1000.0)

# Closed bounds (low, high) of the model's numbers. The checks here use them, and the graph's
# nodes declare them as ROS parameter ranges (thermal_mgmt.nodes.parameters). "> 0" has the
# smallest positive float as its low end, so a closed range says it exactly; integer ends mark
# a count.
POSITIVE = (math.ulp(0.0), math.inf)
NONNEGATIVE = (0.0, math.inf)
NONPOSITIVE = (-math.inf, 0.0)
COOLANT_PRESSURE_RANGE_PA = (1e3, 2e7)     # absolute
INT64_MAX = 2**63 - 1              # the largest count (a 64-bit integer, as ROS parameters)
LAPS_RANGE = (1, INT64_MAX)

# The bounds of each dotted model parameter; `section.*`: every other number of the section.
# Cross-field rules (min below max flow, max_laps >= laps, ...) are checked below only.
BOUNDS = {
    'engine.*': POSITIVE,
    'engine.area_ratio_chi': NONNEGATIVE,
    'engine.coolant_pressure_pa': COOLANT_PRESSURE_RANGE_PA,
    'combustion.*': POSITIVE,
    'pump.*': POSITIVE,
    'hydraulics.*': POSITIVE,
    'control.*': POSITIVE,
    'control.pid.kp_kg_k_s': NONPOSITIVE,
    'control.pid.ki_kg_k_s2': NONPOSITIVE,
    'control.pid.kd_kg_k': NONPOSITIVE,
    'control.pid.derivative_filter_s': NONNEGATIVE,
    'control.pid.tracking_time_s': POSITIVE,
    'simulation.*': LAPS_RANGE,
}


def bounds(name):
    """The closed (low, high) bounds of a dotted model parameter, or None (not a number)."""
    if name in BOUNDS:
        return BOUNDS[name]
    section, _, key = name.rpartition('.')
    if key == 'anti_windup':
        return None
    return BOUNDS.get(f'{section}.*')


def describe_bounds(low_high):
    """The bounds in words: '> 0', '>= 0', '<= 0', '>= LOW' (a count) or 'within LOW..HIGH'."""
    words = {POSITIVE: '> 0', NONNEGATIVE: '>= 0', NONPOSITIVE: '<= 0'}
    low, high = low_high
    if high in (math.inf, INT64_MAX) and (low, high) not in words:
        return f'>= {low:g}'
    return words.get((low, high), f'within {low:g}..{high:g}')


def _in_bounds(value, low_high):
    return low_high is None or low_high[0] <= value <= low_high[1]


def _finite_number(value):
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value))


def section(tree, key, where):
    """The mapping `tree[key]` (ConfigError if it is missing or not a mapping)."""
    value = tree.get(key)
    if not isinstance(value, dict):
        raise ConfigError(f'{where}: missing section "{key}" (a mapping)')
    return value


def no_unknown_keys(mapping, allowed, where):
    """ConfigError naming the first key of `mapping` that is not in `allowed`."""
    unknown = sorted(set(mapping) - set(allowed))
    if unknown:
        raise ConfigError(f'{where}: unknown key "{unknown[0]}" '
                          f'(allowed: {", ".join(sorted(allowed))})')


def number(mapping, key, where, low_high=None):
    """`mapping[key]` as a float: present, finite and within the closed bounds, if given."""
    if key not in mapping:
        raise ConfigError(f'{where}: missing key "{key}" (a number)')
    value = mapping[key]
    if not _finite_number(value):
        raise ConfigError(f'{where}.{key}: {value!r} is not a finite number')
    if not _in_bounds(value, low_high):
        raise ConfigError(f'{where}.{key}: {value!r} must be {describe_bounds(low_high)}')
    return float(value)


def numbers(mapping, key, where, low_high=None):
    """`mapping[key]` as a tuple of at least 2 finite floats, each within the bounds, if given."""
    value = mapping.get(key)
    if not isinstance(value, list) or len(value) < 2:
        raise ConfigError(f'{where}.{key}: must be a list of at least 2 numbers')
    for i, item in enumerate(value):
        if not _finite_number(item):
            raise ConfigError(f'{where}.{key}[{i}]: {item!r} is not a finite number')
        if not _in_bounds(item, low_high):
            raise ConfigError(f'{where}.{key}[{i}]: {item!r} must be '
                              f'{describe_bounds(low_high)}')
    return tuple(float(item) for item in value)


def dataclass_from(cls, mapping, where, section=None, strings=()):
    """An instance of the dataclass `cls` from a mapping with exactly its field names.

    With `section` (the dotted name of the mapping), every number is held to its `bounds`.
    """
    no_unknown_keys(mapping, {f.name for f in fields(cls)}, where)
    values = {}
    for f in fields(cls):
        if f.name in strings:
            if not isinstance(mapping.get(f.name), str):
                raise ConfigError(f'{where}: missing key "{f.name}" (a string)')
            values[f.name] = mapping[f.name]
        else:
            low_high = bounds(f'{section}.{f.name}') if section else None
            values[f.name] = number(mapping, f.name, where, low_high)
    return cls(**values)


def validate_engine(engine, where):
    """The head must start above the inlet water."""
    if engine.initial_temperature_k <= engine.inlet_water_temperature_k:
        raise ConfigError(f'{where}.engine.initial_temperature_k must exceed '
                          'inlet_water_temperature_k')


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


def check_targets(target_k, target_coasting_k, default_k):
    """(target, coasting target) in K, `default_k` and the target where they are missing.

    UserError naming --target or --target-coasting outside the range.
    """
    target_k = default_k if target_k is None else target_k
    target_k = check_temperature_k(target_k, '--target')
    coasting_k = target_k if target_coasting_k is None else target_coasting_k
    return target_k, check_temperature_k(coasting_k, '--target-coasting')


def validate_maps(maps, where):
    """Speeds strictly increasing, one value per speed in every map."""
    if any(b <= a for a, b in zip(maps.speed_rpm, maps.speed_rpm[1:])):
        raise ConfigError(f'{where}.speed_rpm: must be strictly increasing')
    for f in fields(maps):
        if len(getattr(maps, f.name)) != len(maps.speed_rpm):
            raise ConfigError(f'{where}.{f.name}: needs {len(maps.speed_rpm)} values, '
                              'one per speed_rpm')


def validate_pump(pump, where):
    """The flow limits in order."""
    if pump.min_flow_kg_s >= pump.max_flow_kg_s:
        raise ConfigError(f'{where}.pump: min_flow_kg_s ({pump.min_flow_kg_s}) must be below '
                          f'max_flow_kg_s ({pump.max_flow_kg_s})')


def validate_pid(pid, where):
    """A known anti-windup mode, finite gains <= 0, a filter >= 0 and a tracking time > 0."""
    if pid.anti_windup not in ANTI_WINDUP_MODES:
        raise ConfigError(f'{where}: control.pid.anti_windup "{pid.anti_windup}" '
                          f'(allowed: {", ".join(ANTI_WINDUP_MODES)})')
    for name in ('kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k'):
        value = getattr(pid, name)
        if not math.isfinite(value) or not _in_bounds(value, bounds(f'control.pid.{name}')):
            raise ConfigError(f'{where}: control.pid.{name} = {value!r} must be finite and <= 0 '
                              '(error = target - temperature; hotter must mean more flow)')
    for name in ('derivative_filter_s', 'tracking_time_s'):
        value, low_high = getattr(pid, name), bounds(f'control.pid.{name}')
        if not (math.isfinite(value) and _in_bounds(value, low_high)):
            raise ConfigError(f'{where}: control.pid.{name} must be {describe_bounds(low_high)}')


def validate_control(control, where):
    """Targets, the reference maximum and the period finite and > 0."""
    for name in ('target_k', 'target_coasting_k', 'reference_max_temperature_k', 'period_s'):
        value = getattr(control, name)
        if not (math.isfinite(value) and _in_bounds(value, bounds(f'control.{name}'))):
            raise ConfigError(f'{where}: control.{name} = {value!r} must be finite and '
                              f'{describe_bounds(bounds(f"control.{name}"))}')


def laps(value, where):
    """The number of laps: an integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, int) \
            or not _in_bounds(value, bounds('simulation.laps')):
        raise ConfigError(f'{where}.simulation.laps: {value!r} must be an integer >= 1')
    return value
