"""The detailed plant as a `model.plant.Plant`: boundary conditions per step, full model or ROM.

Per step (the pump's m_{k+1}, speed n_k, load state held): gas faces get h = factor_region
<alpha_c>(n, load) with T_mod (chamber) or the exhaust gas temperature (ports); water faces get
h = alpha_ref,jacket (m / m_ref)^m with their segment's water temperature, at the step's mean
flow m = (m_k + m_{k+1}) / 2 (the pump's flow moves from m_k to m_{k+1} during the step: holding
the end value would be a first-order lead; the trapezoidal mean keeps Crank-Nicolson second order
in the flow). The water warms along each jacket (head, block; the flow split by
`water.block_flow_fraction`) from the inlet temperature, cylinder after cylinder: segment c's
temperature is its inlet plus half its own rise, from the heat each segment took in the previous
step (lagged by one step: the water's own capacity is not modelled, so this is the only coupling,
and dt 10 -> 5 ms shows it is negligible).

The start of a run (`start`, the one rule for `simulate --plant detailed`, its studies and the
graph's engine_plant alike): the steady state of the lap-mean boundary at the pump's start flow
m_0 (`ModelConfig.initial_flow_kg_s`), with the water heating settled; the pump at m_0 and a PID
at its bias, as every run of every plant.

The reported water temperature is the mixed outlet, T_wi + Q / (m c_pw) at the step's mean flow;
the heat flows are the Crank-Nicolson fluxes of the step (at the mid-state (T_k + T_{k+1}) / 2),
so gas in = water out + stored exactly.
"""

import os

import numpy as np
from numba import njit

from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.detailed import geometry
from thermal_mgmt.model.detailed.assemble import EXHAUST_GAS, GAS, REGIONS, WATER, assemble
from thermal_mgmt.model.detailed.params import load_detailed
from thermal_mgmt.model.plant import Plant, StepResult
from thermal_mgmt.paths import config_dir


def default_detailed_path():
    """The shipped detailed-plant params-file."""
    return config_dir() / 'detailed.yaml'


@njit(cache=True)
def _water_temperatures(flow_kg_s, segment_heat_w, fraction, cp, order, first, direction, inlet_k):
    """Segment water temperatures (`Boundary.water_temperatures`)."""
    n = segment_heat_w.size
    rise = segment_heat_w / (fraction * flow_kg_s * cp)
    inlet = np.empty(n)
    for s in order:
        upstream = s - direction
        inlet[s] = inlet_k if first[s] else inlet[upstream] + rise[upstream]
    return inlet + 0.5 * rise


@njit(cache=True)
def _conditions(
    flow_kg_s, alpha_c, t_mod, t_exhaust, segment_heat_w, scale, resistance, source_id,
    water_scale, fraction, cp, order, first, direction, inlet_k,
):
    """(gamma, source temperature) per group (`Boundary.conditions`)."""
    t_water = _water_temperatures(
        flow_kg_s, segment_heat_w, fraction, cp, order, first, direction, inlet_k
    )
    gamma = np.empty(scale.size)
    source = np.empty(scale.size)
    for g in range(scale.size):
        s = source_id[g]
        h = scale[g] * (alpha_c if s < 2 else water_scale)
        gamma[g] = h / (1.0 + h * resistance[g])
        source[g] = t_mod if s == 0 else (t_exhaust if s == 1 else t_water[s - 2])
    return gamma, source


@njit(cache=True)
def _summary(group_heat_w, region, source_id, n_regions, n_segments):
    """(per-region gas heat W, per-segment heat to water W) (`Boundary.summary`)."""
    regions = np.zeros(n_regions)
    segments = np.zeros(n_segments)
    for g in range(group_heat_w.size):
        s = source_id[g]
        if s < 2:
            regions[region[g]] += group_heat_w[g]
        else:
            segments[s - 2] -= group_heat_w[g]
    return regions, segments


class Boundary:
    """Group conductances per area and source temperatures of one step."""

    def __init__(self, config, params, system):
        self.config, self.params, self.system = config, params, system
        self._combustion = CombustionModel(config.combustion)
        engine = config.engine
        water = system.group_kind == WATER
        exhaust = (system.group_kind == GAS) & (system.group_source == EXHAUST_GAS)
        # One id per source temperature: 0 chamber gas, 1 exhaust gas, 2 + water segment.
        self.source_ids = np.where(water, 2 + system.group_source, np.where(exhaust, 1, 0))
        self._scale = system.group_scale
        self._resistance = system.group_resistance
        self.total_area = np.asarray(system.group_area.sum(axis=1)).ravel()
        self._region = system.group_region
        self.n_segments = len(system.segment_names)
        fraction = params.water['block_flow_fraction']
        n_cyl = params.geometry['cylinders']
        self._jacket_fraction = np.repeat([1.0 - fraction, fraction], n_cyl)
        # Water runs along each jacket from the inlet end: cylinder 1 or cylinder N first.
        self._direction = 1 if params.water['inlet_end'] == 'first' else -1
        order = np.arange(self.n_segments).reshape(2, n_cyl)
        if self._direction < 0:
            order = order[:, ::-1]
        self._order = order.ravel()
        self._first_of_jacket = np.isin(np.arange(self.n_segments), order[:, 0])
        self._inlet = engine.inlet_water_temperature_k
        self._cp = engine.water_heat_capacity_j_kg_k
        self._m_ref, self._exp = engine.reference_flow_kg_s, engine.reynolds_exponent
        gas = params.gas
        self._t_exhaust = (
            gas['exhaust_coasting_temperature_k'],
            gas['exhaust_full_load_temperature_k'],
        )

    def water_temperatures(self, flow_kg_s, segment_heat_w):
        """Segment water temperatures from the segments' heat (W) and the flow."""
        return _water_temperatures(
            float(flow_kg_s), np.asarray(segment_heat_w, dtype=float), self._jacket_fraction,
            self._cp, self._order, self._first_of_jacket, self._direction, self._inlet,
        )

    def conditions(self, flow_kg_s, speed_rpm, full_load, segment_heat_w):
        """(gamma per group W/(m^2 K), source temperature per group K)."""
        alpha_c, t_mod = self._combustion.point(speed_rpm, full_load)
        flow = float(flow_kg_s)
        return _conditions(
            flow, alpha_c, t_mod, self._t_exhaust[bool(full_load)],
            np.asarray(segment_heat_w, dtype=float), self._scale, self._resistance,
            self.source_ids, (flow / self._m_ref) ** self._exp, self._jacket_fraction, self._cp,
            self._order, self._first_of_jacket, self._direction, self._inlet,
        )

    def heat(self, gamma, source, a_dot_t):
        """Heat into the solid per group (W): gamma (A_g T_g - a_g . T)."""
        return gamma * (self.total_area * source - a_dot_t)

    def summary(self, group_heat_w):
        """(per-region gas heat W, per-segment heat to water W)."""
        return _summary(
            np.asarray(group_heat_w, dtype=float), self._region, self.source_ids, len(REGIONS),
            self.n_segments,
        )


class DetailedPlant(Plant):
    """The 3D head; `engine` 'rom' (default from config) or 'full'.

    Options: `detailed` (a DetailedParams; default: config/detailed.yaml or the file named by
    `detailed_path`), `engine`, `mesh_refine`, `command_position`.
    """

    kind = 'detailed'
    region_names = REGIONS

    def __init__(
        self,
        config,
        detailed=None,
        detailed_path=None,
        engine=None,
        mesh_refine=None,
        command_position=None,
        rom_cache=True,
    ):
        from thermal_mgmt.errors import UserError

        params = detailed or load_detailed(detailed_path or default_detailed_path())
        if mesh_refine is not None:
            params = params.refined(mesh_refine)
        if engine is not None:
            params = params.with_engine(engine)
        self.config, self.params = config, params
        self.grid = geometry.build_grid(params)
        self.system = assemble(params, self.grid)
        self.position_names = self.system.position_names
        command = command_position or params.positions['command']
        if command not in self.position_names:
            raise UserError(
                f'{params.source}: detailed.positions.command = {command!r}: not a '
                f'position (allowed: {", ".join(self.position_names)})'
            )
        self.command_position = command
        self._command = self.position_names.index(command)
        self.boundary = Boundary(config, params, self.system)
        if params.solver['engine'] == 'full':
            from thermal_mgmt.model.detailed.solver import FullModel

            self.model = FullModel(self.system, params.solver['cg_tolerance_k'])
        else:
            from thermal_mgmt.model.detailed.rom import reduced_model

            self.model = reduced_model(
                self.system,
                self.boundary,
                params,
                config,
                cache=rom_cache and os.environ.get('THERMAL_MGMT_ROM_CACHE', '1') != '0',
            )
        self.reset()

    def reset(self, initial_temperature_k=None):
        """Uniform solid at `initial_temperature_k` (default config), water heat from zero."""
        t0 = (
            self.config.engine.initial_temperature_k
            if initial_temperature_k is None
            else initial_temperature_k
        )
        self._state = self.model.reset(t0)
        self._segment_heat = np.zeros(self.boundary.n_segments)
        self._flow = None  # m_k: unknown before the first step (which then holds m_1)
        self._positions = self.model.outputs(self._state)[0]

    @property
    def temperature_k(self):
        """T_k at the command position."""
        return float(self._positions[self._command])

    def position_temperatures_k(self):
        """T_k at every position."""
        return self._positions.copy()

    def get_state(self):
        """(model state, segment heats, last flow m_k or None): copies."""
        return self._state.copy(), self._segment_heat.copy(), self._flow

    def set_state(self, state):
        """Continue from `get_state`'s value."""
        self._state, self._segment_heat = state[0].copy(), state[1].copy()
        self._flow = state[2]
        self.model.reset(0.0)
        self._positions = self.model.outputs(self._state)[0]

    def steady_start(self, flow_kg_s, speed_rpm, full_load):
        """Start from the steady state of the lap-mean boundary at a flow (or one per step).

        The conductances and gamma x source temperatures are averaged over the given steps (a
        lap); the water heating is iterated to its steady value. `start` uses it at the flow m_0.
        """
        segment_heat = np.zeros(self.boundary.n_segments)
        flows = np.broadcast_to(np.asarray(flow_kg_s, dtype=float), np.shape(speed_rpm))
        for _ in range(4):
            gamma_sum = 0.0
            weighted_sum = 0.0
            for flow, speed, full in zip(flows, speed_rpm, full_load):
                gamma, source = self.boundary.conditions(flow, speed, bool(full), segment_heat)
                gamma_sum = gamma_sum + gamma
                weighted_sum = weighted_sum + gamma * source
            gamma, weighted = gamma_sum / len(speed_rpm), weighted_sum / len(speed_rpm)
            state = self.model.steady(gamma, weighted)
            a_dot_t = self.model.outputs(state)[1]
            segment_heat = self.boundary.summary(
                weighted * self.boundary.total_area - gamma * a_dot_t
            )[1]
        self._state, self._segment_heat, self._flow = state, segment_heat, float(flows[-1])
        self._positions = self.model.outputs(state)[0]

    def start(self, lap, dt_s=None, flow_kg_s=None):
        """The start of a run on `lap`: the steady state of its mean boundary at the pump's flow.

        The boundary is averaged over the lap's control steps (`dt_s`, default the config's
        control period: every lap a run accepts is a whole number of them). `flow_kg_s` is the
        pump's flow: m_0 (default; the closed-loop laws and the graph), or one value per step of
        the lap where the flow is known before the run (the mechanical pump's, `PlantLoop.
        mechanical_flows`), the step's mean flow as `step` takes it.
        """
        dt_s = self.config.control.period_s if dt_s is None else dt_s
        speed_rpm, full_load = lap.steps(dt_s)
        if flow_kg_s is None or np.ndim(flow_kg_s) == 0:
            flow = self.config.initial_flow_kg_s if flow_kg_s is None else float(flow_kg_s)
            self.steady_start(flow, speed_rpm, full_load)
            return
        flows = np.asarray(flow_kg_s, dtype=float)
        if flows.shape != speed_rpm.shape:
            raise ValueError(f'{flows.size} flows for a lap of {speed_rpm.size} steps')
        # the step's flow (m_k + m_{k+1}) / 2 on the periodic lap; the pump then at m_{n} = m_0
        self.steady_start(0.5 * (flows + np.roll(flows, 1)), speed_rpm, full_load)
        self._flow = float(flows[-1])

    def temperature_field(self, state=None):
        """(nx, ny, nz) cell temperatures K on `grid` (NaN outside the solid), now or of `state`.

        `state` is a value of `get_state`.
        """
        cells = self.model.field(self._state if state is None else state[0])
        field = np.full(self.grid.shape, np.nan)
        field[self.grid.labels >= geometry.FIRST_SOLID] = cells
        return field

    def section(self, cylinder=1, state=None):
        """The y-z section through cylinder `cylinder`'s axis (1-based), now or of `state`.

        A dict: `cylinder`, `x_m`, the cell edges `y_edges_m` and `z_edges_m`, `field_k`
        (len(z) - 1, len(y) - 1; NaN outside the solid) and `marks` [(y, z, name)]: the
        positions whose point lies in the section's cell layer. ValueError for a cylinder the
        head does not have.
        """
        grid = self.grid
        columns = np.flatnonzero(grid.cylinder[:, 0, 0] == cylinder - 1)
        if columns.size == 0:
            raise ValueError(f'the head has cylinders 1..{int(grid.cylinder.max()) + 1}')
        ix = int(columns[columns.size // 2])  # the axis is a cell centre (odd cells per pitch)
        x = grid.centres(0)[ix]
        half = grid.widths(0)[ix]
        marks = []
        for p in grid.positions:
            point = np.array(p.surface_point_m, dtype=float)
            point[p.normal_axis] += p.normal_sign * p.depth_m
            if abs(point[0] - x) <= half:
                marks.append((float(point[1]), float(point[2]), p.name))
        return {
            'cylinder': cylinder,
            'x_m': float(x),
            'y_edges_m': grid.edges[1],
            'z_edges_m': grid.edges[2],
            'field_k': self.temperature_field(state)[ix].T,
            'marks': marks,
        }

    def stored_j(self):
        """Heat stored in the solid, sum C_i T_i (J)."""
        return self.model.stored_j(self._state)

    def step(self, flow_kg_s, speed_rpm, full_load, dt_s):
        """One Crank-Nicolson step to the pump's m_{k+1}, op_k held (module docstring)."""
        flow = flow_kg_s if self._flow is None else 0.5 * (self._flow + flow_kg_s)
        self._flow = float(flow_kg_s)
        gamma, source = self.boundary.conditions(flow, speed_rpm, full_load, self._segment_heat)
        # a_dot_t at the mid-state (T_k + T_{k+1}) / 2: the trapezoidal rule's fluxes
        self._state, self._positions, a_dot_t = self.model.advance(
            self._state, gamma, source, dt_s
        )
        regions, segments = self.boundary.summary(self.boundary.heat(gamma, source, a_dot_t))
        self._segment_heat = segments
        heat_w = float(segments.sum())
        water_k = self.config.engine.inlet_water_temperature_k + heat_w / (
            flow * self.config.engine.water_heat_capacity_j_kg_k
        )
        return StepResult(
            float(self._positions[self._command]), water_k, heat_w, self._positions.copy(), regions
        )
