"""Typed, validated parameters of the detailed plant (config/detailed.yaml, `/**.detailed`).

Every key is required and checked once here: a bad value raises ConfigError naming the key and
what is allowed (the CLI turns it into one line and exit 2).
"""

import math
from dataclasses import dataclass, replace

from thermal_mgmt.errors import ConfigError
from thermal_mgmt.model.params import WILDCARD, read_params_file

ENGINES = ('rom', 'full')
# outlet: every water face at T_wi + Q / (m c_p) (the paper's eq. 4, the setting comparable with
# the paper); segments: each cylinder's segment at its own water temperature along the jacket;
# volumes: each segment's water a well-mixed volume with its heat capacity (transit time)
WATER_TEMPERATURE_MODELS = ('outlet', 'segments', 'volumes')
MATERIALS = ('head', 'valve', 'seat', 'liner')

# section -> key -> (kind, lower bound (exclusive unless kind ends with '0'), upper bound incl.)
_SPEC = {
    'geometry': {
        'cylinders': ('int', 0, 12),
        'bore_m': ('m', 0.02, 0.3),
        'cylinder_pitch_m': ('m', 0.02, 0.4),
        'head_width_m': ('m', 0.02, 0.5),
        'deck_thickness_m': ('m', 0.002, 0.05),
        'jacket_height_m': ('m', 0.004, 0.1),
        'roof_thickness_m': ('m', 0.002, 0.05),
        'wall_thickness_m': ('m', 0.001, 0.03),
        'intake_valve_diameter_m': ('m', 0.005, 0.15),
        'exhaust_valve_diameter_m': ('m', 0.005, 0.15),
        'valve_offset_x_m': ('m', 0.0, 0.1),
        'valve_offset_y_m': ('m', 0.0, 0.1),
        'valve_thickness_m': ('m', 0.001, 0.02),
        'seat_width_m': ('m', 0.0005, 0.02),
        'port_floor_m': ('m', 0.0, 0.15),
        'port_roof_m': ('m', 0.0, 0.15),
        'port_throat_ratio': ('x', 0.0, 1.0),
        'liner_length_m': ('m', 0.005, 0.3),
        'liner_thickness_m': ('m', 0.001, 0.03),
        'liner_jacket_width_m': ('m', 0.001, 0.05),
    },
    'mesh': {
        'max_cell_m': ('m', 0.0005, 0.05),
        'surface_cell_m': ('m', 0.0002, 0.05),
        'refine': ('int', 0, 8),
    },
    'gas': {
        'deck_htc_factor': ('x0', 0.0, 100.0),
        'valve_htc_factor': ('x0', 0.0, 100.0),
        'liner_htc_factor': ('x0', 0.0, 100.0),
        'liner_exposure_fraction': ('x0', 0.0, 1.0),
        'exhaust_htc_factor': ('x0', 0.0, 100.0),
        'exhaust_full_load_temperature_k': ('K', 250.0, 3000.0),
        'exhaust_coasting_temperature_k': ('K', 250.0, 3000.0),
    },
    'water': {
        'temperature_model': ('choice', WATER_TEMPERATURE_MODELS, None),
        'htc_correction': ('x', 0.0, 10.0),
        'deck_jet_htc_factor': ('x', 0.0, 100.0),
        'bridge_diameter_m': ('m', 0.0005, 0.05),
        'bridge_length_m': ('m', 0.005, 0.5),
        'bridge_loss_coefficient': ('x0', 0.0, 1000.0),
        'head_loss_coefficient': ('x0', 0.0, 1000.0),
        'block_loss_coefficient': ('x0', 0.0, 1000.0),
        'inlet_end': ('choice', ('first', 'last'), None),
    },
    'mass': {
        'head_attached_kg_per_cylinder': ('kg0', 0.0, 100.0),
        'block_attached_kg_per_cylinder': ('kg0', 0.0, 100.0),
    },
    'solver': {
        'engine': ('choice', ENGINES, None),
        'cg_tolerance_k': ('K', 0.0, 1.0),
        'rom_tolerance': ('x', 0.0, 0.1),
    },
    'positions': {'command': ('str', None, None), 'depth_m': ('m', 0.0, 0.01)},
}
_MATERIAL_SPEC = {
    'conductivity_w_m_k': ('W/(m K)', 0.0, 1e4),
    'density_kg_m3': ('kg/m^3', 0.0, 1e5),
    'heat_capacity_j_kg_k': ('J/(kg K)', 0.0, 1e5),
}


@dataclass(frozen=True)
class Material:
    """Solid properties: conductivity W/(m K), density kg/m^3, heat capacity J/(kg K)."""

    conductivity_w_m_k: float
    density_kg_m3: float
    heat_capacity_j_kg_k: float


@dataclass(frozen=True)
class DetailedParams:
    """The validated `detailed` section: a mapping per section (key -> value), materials."""

    geometry: dict
    mesh: dict
    materials: dict
    gas: dict
    water: dict
    mass: dict
    solver: dict
    positions: dict
    source: str = '<dict>'

    def refined(self, factor):
        """A copy with mesh.refine = factor (validated)."""
        return self.with_values({('mesh', 'refine'): factor})

    def with_engine(self, engine):
        """A copy with solver.engine = engine (rom or full)."""
        return self.with_values({('solver', 'engine'): engine})

    def with_values(self, changes):
        """A copy with {(section, key): value} changed, each value validated as when read."""
        sections = {}
        for (section, key), value in changes.items():
            if section not in _SPEC or key not in _SPEC[section]:
                raise ConfigError(f'{self.source}: detailed.{section}.{key}: not a parameter')
            sections.setdefault(section, dict(getattr(self, section)))[key] = (
                _check_value(section, key, value, self.source))
        out = replace(self, **sections)
        _check_geometry(out.geometry, self.source)
        return out


def _allowed(kind, low, high):
    if kind == 'int':
        return f'an integer in {low + 1}..{high}'
    if kind == 'choice':
        return 'one of ' + ', '.join(low)
    if kind == 'str':
        return 'a position name'
    unit = '' if kind in ('x', 'x0') else f' {kind.rstrip("0")}'
    if kind.endswith('0'):
        return f'a number in [{low}, {high}]{unit}'
    return f'a number in ({low}, {high}]{unit}'


def _check_value(section, key, value, source, spec=None):
    kind, low, high = (spec or _SPEC[section])[key]
    where = f'{source}: detailed.{section}.{key} = {value!r}'
    if kind == 'choice':
        ok = value in low
    elif kind == 'str':
        ok = isinstance(value, str) and value != ''
    elif kind == 'int':
        ok = isinstance(value, int) and not isinstance(value, bool) and low < value <= high
    else:
        ok = (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and math.isfinite(value)
            and ((low <= value) if kind.endswith('0') else (low < value))
            and value <= high
        )
    if not ok:
        raise ConfigError(f'{where}: must be {_allowed(kind, low, high)}')
    return value if kind in ('choice', 'str', 'int') else float(value)


def _mapping(tree, key, where, allowed):
    value = tree.get(key)
    if not isinstance(value, dict):
        raise ConfigError(f'{where}: missing section "{key}" (a mapping)')
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ConfigError(
            f'{where}.{key}: unknown key "{unknown[0]}" (allowed: {", ".join(sorted(allowed))})'
        )
    missing = [k for k in allowed if k not in value]
    if missing:
        raise ConfigError(f'{where}.{key}: missing key "{missing[0]}"')
    return value


def _check_geometry(g, source):
    def fail(key, text):
        raise ConfigError(f'{source}: detailed.geometry.{key} = {g[key]!r}: {text}')

    radius = g['bore_m'] / 2
    for side in ('intake', 'exhaust'):
        key = f'{side}_valve_diameter_m'
        reach = (
            math.hypot(g['valve_offset_x_m'], g['valve_offset_y_m'])
            + g[key] / 2
            + g['seat_width_m']
        )
        if reach > radius:
            fail(
                key,
                f'the valve and its seat must fit in the bore (centre distance + radius + '
                f'seat {reach * 1e3:.1f} mm > bore radius {radius * 1e3:.1f} mm)',
            )
        if g[key] / 2 + g['seat_width_m'] >= g['valve_offset_x_m']:
            fail(
                key,
                'the two valves of a side (at x_c +/- valve_offset_x_m) and their seats '
                'must not touch: need diameter/2 + seat_width_m < valve_offset_x_m',
            )
    if g['cylinder_pitch_m'] < g['bore_m'] + 2 * g['liner_thickness_m']:
        fail(
            'cylinder_pitch_m',
            'must be at least bore_m + 2 liner_thickness_m (liners may not overlap)',
        )
    if g['head_width_m'] < g['bore_m'] + 2 * g['wall_thickness_m']:
        fail('head_width_m', 'must be at least bore_m + 2 wall_thickness_m')
    if not g['valve_thickness_m'] < g['deck_thickness_m']:
        fail('valve_thickness_m', 'must be below deck_thickness_m')
    top = g['deck_thickness_m'] + g['jacket_height_m']
    if (
        not g['valve_thickness_m']
        < g['port_floor_m']
        < g['port_roof_m']
        < top - g['wall_thickness_m']
    ):
        fail(
            'port_roof_m',
            'need valve_thickness_m < port_floor_m < port_roof_m < deck_thickness_m '
            '+ jacket_height_m - wall_thickness_m',
        )


def parse_detailed(params, source='<dict>'):
    """Validate the `/**: ros__parameters: detailed:` mapping of a params-file."""
    try:
        tree = params[WILDCARD]['ros__parameters']['detailed']
    except (KeyError, TypeError):
        raise ConfigError(
            f'{source}: expected "{WILDCARD}: ros__parameters: detailed:" (a mapping)'
        ) from None
    where = f'{source}: detailed'
    sections = set(_SPEC) | {'materials'}
    if not isinstance(tree, dict):
        raise ConfigError(f'{where}: must be a mapping')
    unknown = sorted(set(tree) - sections)
    if unknown:
        raise ConfigError(
            f'{where}: unknown section "{unknown[0]}" (allowed: {", ".join(sorted(sections))})'
        )
    values = {}
    for section, spec in _SPEC.items():
        raw = _mapping(tree, section, where, spec)
        values[section] = {key: _check_value(section, key, raw[key], source) for key in spec}
    raw = _mapping(tree, 'materials', where, MATERIALS)
    materials = {}
    for name in MATERIALS:
        entry = _mapping(raw, name, f'{where}.materials', _MATERIAL_SPEC)
        materials[name] = Material(
            **{
                k: _check_value(f'materials.{name}', k, entry[k], source, _MATERIAL_SPEC)
                for k in _MATERIAL_SPEC
            }
        )
    _check_geometry(values['geometry'], source)
    if values['mesh']['surface_cell_m'] > values['mesh']['max_cell_m']:
        raise ConfigError(
            f'{source}: detailed.mesh.surface_cell_m = {values["mesh"]["surface_cell_m"]}: '
            'must not exceed max_cell_m'
        )
    return DetailedParams(materials=materials, source=source, **values)


def load_detailed(path):
    """Read and validate a detailed params-file."""
    return parse_detailed(read_params_file(path), source=str(path))
