"""The FMU variable names and units: one home for the exported FMU and the FMU-backed plant.

Pure Python (no numpy, no ROS): the exported FMU carries this module and imports it.

The naming rule (docs/fmi.md): an FMU plant's variables are named as thermal_mgmt's SI names,
unit in the name, the same as the plant's step (`model/plant.py`):

| variable | causality | unit | meaning |
|---|---|---|---|
| `speed_rpm` | input | rpm | engine speed of the step |
| `full_load` | input (Boolean) | | true = full load, false = coasting |
| `flow_kg_s` | input | kg/s | water flow held over the step (output with a pump inside) |
| `pump_command_kg_s` | input | kg/s | pump command (an FMU with the pump inside) |
| `head_temperature_k` | output | K | head temperature at the end of the step, T_{k+1} |
| `water_temperature_k` | output | K | water temperature of the last step |
| `heat_flow_w` | output | W | heat flow solid -> water of the last step |
| `gas_heat_flow_w` | output | W | heat flow gas -> solid of the last step |

Parameters are the params-file's dotted names (`engine.reynolds_exponent`, `control.target_k`),
list entries 1-based (`combustion.speed_rpm[1]`), with the unit of their suffix.
"""
SPEED = 'speed_rpm'
FULL_LOAD = 'full_load'
FLOW = 'flow_kg_s'
PUMP_COMMAND = 'pump_command_kg_s'
HEAD_TEMPERATURE = 'head_temperature_k'
WATER_TEMPERATURE = 'water_temperature_k'
HEAT_FLOW = 'heat_flow_w'
GAS_HEAT_FLOW = 'gas_heat_flow_w'
# what a plant FMU must have (import), and what it may have (missing ones report NaN)
REQUIRED = (SPEED, FULL_LOAD, FLOW, HEAD_TEMPERATURE)
OPTIONAL = (WATER_TEMPERATURE, HEAT_FLOW, GAS_HEAT_FLOW)
INPUTS = (SPEED, FULL_LOAD, FLOW)
# what the exported FMU's third input is without a controller inside: the flow or the command
INPUT_MODES = ('flow', 'command')

# FMI 2.0 unit definitions of the SI name suffixes, longest first: (suffix, unit name, SI base
# unit exponents, factor to SI); no suffix is dimensionless (no unit attribute)
UNITS = (
    ('_j_kg_k', 'J/(kg.K)', {'m': 2, 's': -2, 'K': -1}, 1.0),
    ('_w_m2_k', 'W/(m2.K)', {'kg': 1, 's': -3, 'K': -1}, 1.0),
    ('_kg_k_s2', 'kg/(K.s2)', {'kg': 1, 'K': -1, 's': -2}, 1.0),
    ('_kg_k_s', 'kg/(K.s)', {'kg': 1, 'K': -1, 's': -1}, 1.0),
    ('_kg_s_rpm', 'kg/s/rpm', {'kg': 1}, 60.0),
    ('_kg_m3', 'kg/m3', {'kg': 1, 'm': -3}, 1.0),
    ('_kg_k', 'kg/K', {'kg': 1, 'K': -1}, 1.0),
    ('_kg_s', 'kg/s', {'kg': 1, 's': -1}, 1.0),
    ('_m2', 'm2', {'m': 2}, 1.0),
    ('_pa', 'Pa', {'kg': 1, 'm': -1, 's': -2}, 1.0),
    ('_rpm', 'rpm', {'s': -1}, 1.0 / 60.0),
    ('_w', 'W', {'kg': 1, 'm': 2, 's': -3}, 1.0),
    ('_k', 'K', {'K': 1}, 1.0),
    ('_s', 's', {'s': 1}, 1.0),
    ('_m', 'm', {'m': 1}, 1.0),
)


def unit_of(name):
    """(unit name, base exponents, factor) of a variable name's suffix, or None."""
    base = name.split('[')[0]
    for suffix, unit, exponents, factor in UNITS:
        if base.endswith(suffix):
            return unit, exponents, factor
    return None
