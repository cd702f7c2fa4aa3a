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

import functools
import math
import os

import numpy as np
from numba import njit

from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.detailed import geometry, water
from thermal_mgmt.model.detailed.assemble import EXHAUST_GAS, GAS, REGIONS, WATER, assemble
from thermal_mgmt.model.detailed.boiling import BoilingMonitor
from thermal_mgmt.model.detailed.params import load_detailed
from thermal_mgmt.model.detailed.passages import branch_hydraulics
from thermal_mgmt.model.plant import Plant, StepResult
from thermal_mgmt.model.plant_kinds import DETAILED
from thermal_mgmt.paths import config_dir

OUTLET, SEGMENTS, VOLUMES = range(3)  # water.temperature_model, WATER_MODES order
WATER_MODES = ('outlet', 'segments', 'volumes')
STEADY_ITERATIONS = 200  # at most, for the water heating of a steady state (`steady_start`)


def default_detailed_path():
    """The shipped detailed-plant params-file."""
    return config_dir() / 'detailed.yaml'


@njit(cache=True)
def _water_temperatures(jacket_flow_kg_s, segment_heat_w, cp, order, first, direction, inlet_k,
                        mode, water_k):
    """Water temperature per segment.

    outlet: every segment at T_wi + Q / (m c_p) (the paper's eq. 4); segments: along each
    jacket from the inlet, segment s at its inlet plus half its own rise; volumes: the segments'
    own (well-mixed) water temperatures `water_k`, the plant's state.
    """
    n = segment_heat_w.size
    if mode == VOLUMES:
        return water_k.copy()
    if mode == OUTLET:
        total_flow = jacket_flow_kg_s[0] + jacket_flow_kg_s[n - 1]
        return np.full(n, inlet_k + segment_heat_w.sum() / (total_flow * cp))
    rise = segment_heat_w / (jacket_flow_kg_s * cp)
    inlet = np.empty(n)
    for s in order:
        upstream = s - direction
        inlet[s] = inlet_k if first[s] else inlet[upstream] + rise[upstream]
    return inlet + 0.5 * rise


@njit(cache=True)
def _conditions(
    flow_kg_s, alpha_c, t_mod, t_exhaust, segment_heat_w, wall_k, scale, resistance, source_id,
    group_passage, correction, passage_branch, passage_parallel, p_area,
    p_diameter, p_length, b_area, b_diameter, b_length, b_loss, b_parallel, n_cyl, cp, order,
    first, direction, inlet_k, mode, water_k, t0, step, rho_t, mu_t, k_t, cp_t,
):
    """(gamma, source temperature) per group, h and Re per passage (`Boundary.conditions`)."""
    # the split at the bulk water's properties (inlet water: the rise moves them little)
    rho = water.lookup(t0, step, rho_t, inlet_k)
    mu = water.lookup(t0, step, mu_t, inlet_k)
    branch_flow = water.split(flow_kg_s, b_area, b_diameter, b_length, b_loss, b_parallel, rho,
                              mu)
    n_seg = segment_heat_w.size
    jacket_flow = np.empty(n_seg)
    jacket_flow[:n_cyl] = branch_flow[water.HEAD] + branch_flow[water.BRIDGE]
    jacket_flow[n_cyl:] = branch_flow[water.BLOCK]
    t_water = _water_temperatures(jacket_flow, segment_heat_w, cp, order, first, direction,
                                  inlet_k, mode, water_k)
    n_p = passage_branch.size
    h = np.empty(n_p)
    re = np.empty(n_p)
    for p in range(n_p):
        # the bulk: the branch's jacket segments (head and bridge: the head's; block: the block's)
        head = passage_branch[p] != water.BLOCK
        bulk = t_water[:n_cyl].mean() if head else t_water[n_cyl:].mean()
        film = 0.5 * (bulk + (bulk if math.isnan(wall_k[p]) else wall_k[p]))
        h[p], re[p] = water.passage_htc(
            branch_flow[passage_branch[p]] / passage_parallel[p], p_area[p], p_diameter[p],
            p_length[p], film, t0, step, mu_t, k_t, cp_t)
    gamma = np.empty(scale.size)
    source = np.empty(scale.size)
    for g in range(scale.size):
        s = source_id[g]
        hg = scale[g] * (alpha_c if s < 2 else correction * h[group_passage[g]])
        gamma[g] = hg / (1.0 + hg * resistance[g])
        source[g] = t_mod if s == 0 else (t_exhaust if s == 1 else t_water[s - 2])
    return gamma, source, h, re, branch_flow


@njit(cache=True)
def _lap_mean(n_groups, flows, alpha_c, t_mod, t_exhaust, *state):
    """Sums of `_conditions`' gamma and gamma x source over the steps, divided by their number."""
    gamma_sum = np.zeros(n_groups)
    weighted_sum = np.zeros(n_groups)
    for k in range(flows.size):
        gamma, source, _, _, _ = _conditions(flows[k], alpha_c[k], t_mod[k], t_exhaust[k],
                                             *state)
        gamma_sum += gamma
        weighted_sum += gamma * source
    return gamma_sum / flows.size, weighted_sum / flows.size


@njit(cache=True)
def _advance_water(water_k, jacket_flow_kg_s, segment_heat_w, capacity_j_k, cp, order, first,
                   direction, inlet_k, dt_s):
    """The segments' water one step on (implicit Euler, upstream first): the `volumes` model.

    C_s (T_s' - T_s) / dt = m_j c_p (T_in' - T_s') + Q_s, T_in' the upstream segment's T'.
    dt = inf gives the steady state T_s = T_in + Q_s / (m_j c_p).
    """
    out = np.empty(water_k.size)
    for s in order:
        upstream = inlet_k if first[s] else out[s - direction]
        flow_cp = jacket_flow_kg_s[s] * cp
        stored = capacity_j_k[s] / dt_s
        out[s] = (stored * water_k[s] + flow_cp * upstream + segment_heat_w[s]) / (
            stored + flow_cp)
    return out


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


@njit(cache=True)
def _passage_walls(a_dot_t, group_passage, passage_area, n_passages):
    """Area-weighted mean temperature (K) of the cells under each passage's faces."""
    walls = np.zeros(n_passages)
    for g in range(a_dot_t.size):
        p = group_passage[g]
        if p >= 0:
            walls[p] += a_dot_t[g]
    return walls / passage_area


def _aitken(x0, x1, x2):
    """Vector Aitken extrapolation of three fixed-point iterates (x2 when it cannot)."""
    d1, d2 = x2 - x1, x2 - 2.0 * x1 + x0
    norm = float(d2 @ d2)
    return x2 if norm == 0.0 else x2 - d1 * (float(d1 @ d2) / norm)


@functools.lru_cache(maxsize=4)
def _properties(pressure_pa):
    return water.property_table(pressure_pa)


class Boundary:
    """Group conductances per area and source temperatures of one step."""

    def __init__(self, config, params, system):
        self.config, self.params, self.system = config, params, system
        self._combustion = CombustionModel(config.combustion)
        engine = config.engine
        water_groups = system.group_kind == WATER
        exhaust = (system.group_kind == GAS) & (system.group_source == EXHAUST_GAS)
        # One id per source temperature: 0 chamber gas, 1 exhaust gas, 2 + water segment.
        self.source_ids = np.where(water_groups, 2 + system.group_source,
                                   np.where(exhaust, 1, 0))
        self._scale = system.group_scale
        self._resistance = system.group_resistance
        self.total_area = np.asarray(system.group_area.sum(axis=1)).ravel()
        self._region = system.group_region
        self.n_segments = len(system.segment_names)
        n_cyl = params.geometry['cylinders']
        self._n_cyl = n_cyl
        # Water runs along each jacket from the inlet end: cylinder 1 or cylinder N first.
        self._direction = 1 if params.water['inlet_end'] == 'first' else -1
        order = np.arange(self.n_segments).reshape(2, n_cyl)
        if self._direction < 0:
            order = order[:, ::-1]
        self._order = order.ravel()
        self._first_of_jacket = np.isin(np.arange(self.n_segments), order[:, 0])
        self._inlet = engine.inlet_water_temperature_k
        self._cp = engine.water_heat_capacity_j_kg_k
        self.mode = WATER_MODES.index(params.water['temperature_model'])
        self._correction = params.water['htc_correction']
        passages = system.passages
        self.passages = passages
        self._group_passage = system.group_passage.astype(np.int64)
        self._p_branch = passages.branch.astype(np.int64)
        self._p_parallel = np.where(passages.branch == water.BRIDGE, n_cyl, 1).astype(float)
        self._branches = branch_hydraulics(passages, params)
        self.passage_area = np.bincount(
            self._group_passage[water_groups], weights=self.total_area[water_groups],
            minlength=passages.count)
        dry = (self.passage_area > 0) & ~(passages.area_m2 * passages.diameter_m > 0)
        if dry.any():
            raise ValueError(f'passage {int(np.flatnonzero(dry)[0])} has wetted faces but no '
                             'water section along x')
        self._passage_area_safe = np.where(self.passage_area > 0, self.passage_area, 1.0)
        self.saturation_k = water.saturation_temperature_k(engine.coolant_pressure_pa)
        temps, rho, mu, k, cp = _properties(engine.coolant_pressure_pa)
        self._table = (float(temps[0]), water.PROPERTY_STEP_K, rho, mu, k, cp)
        # the segments' water (`volumes`): its volume x rho at the inlet x the heat balance's c_p
        self._water_capacity = passages.segment_volume_m3 * self._cp * water.lookup(
            *self._table[:3], self._inlet)
        gas = params.gas
        self._t_exhaust = (
            gas['exhaust_coasting_temperature_k'],
            gas['exhaust_full_load_temperature_k'],
        )
        self.last_htc_w_m2_k = None  # per passage, of the last `conditions`
        self.last_reynolds = None
        self.last_branch_flow_kg_s = None

    @property
    def coolant_mass_kg(self):
        """Water in the jackets' segments (kg): the grid's volume x rho at the inlet."""
        return float(self._water_capacity.sum() / self._cp)

    def no_walls(self):
        """Wall temperatures of no information (film at the bulk temperature)."""
        return np.full(self.passages.count, np.nan)

    def passage_walls(self, a_dot_t):
        """Mean cell temperature under each passage's faces (K) from a_g . T per group."""
        walls = _passage_walls(np.asarray(a_dot_t, dtype=float), self._group_passage,
                               self._passage_area_safe, self.passages.count)
        return np.where(self.passage_area > 0, walls, np.nan)

    def jacket_flows(self):
        """Flow (kg/s) through each segment's jacket at the last `conditions`."""
        b = self.last_branch_flow_kg_s
        return np.repeat([b[water.HEAD] + b[water.BRIDGE], b[water.BLOCK]], self._n_cyl)

    def advance_water(self, water_k, segment_heat_w, dt_s):
        """The `volumes` model's segment water after a step (dt_s = inf: its steady state)."""
        return _advance_water(np.asarray(water_k, dtype=float), self.jacket_flows(),
                              np.asarray(segment_heat_w, dtype=float), self._water_capacity,
                              self._cp, self._order, self._first_of_jacket, self._direction,
                              self._inlet, float(dt_s))

    def outlet_k(self, water_k, flow_kg_s, heat_w):
        """The mixed outlet temperature (K): the jackets' last segments (`volumes`), else eq. 4."""
        if self.mode != VOLUMES:
            return self._inlet + heat_w / (flow_kg_s * self._cp)
        last = self._order.reshape(2, self._n_cyl)[:, -1]
        flows = self.jacket_flows()[last]
        return float((flows * np.asarray(water_k)[last]).sum() / flows.sum())

    def conditions(self, flow_kg_s, speed_rpm, full_load, segment_heat_w, wall_k=None,
                   water_k=None):
        """(gamma per group W/(m^2 K), source temperature per group K).

        `wall_k`: per passage, the wall temperature its film properties are taken at (the
        previous step's, `passage_walls`); None: the bulk water's. `water_k`: the segments'
        water (`volumes` model; None: the inlet temperature).
        """
        alpha_c, t_mod = self._combustion.point(speed_rpm, full_load)
        gamma, source, h, re, branch = _conditions(
            float(flow_kg_s), alpha_c, t_mod, self._t_exhaust[bool(full_load)],
            *self._state_args(segment_heat_w, wall_k, water_k))
        self.last_htc_w_m2_k, self.last_reynolds, self.last_branch_flow_kg_s = h, re, branch
        return gamma, source

    def lap_mean(self, flow_kg_s, speed_rpm, full_load, segment_heat_w, wall_k=None,
                 water_k=None):
        """(mean gamma, mean gamma x source) per group over steps, one flow per step.

        `conditions` at every step (the same compiled function, summed in step order), in one
        compiled loop: the steady start's lap mean under a flow per step. The `last_*` facts
        are the last step's, as after `conditions` at each step in turn.
        """
        alpha_c, t_mod = self._combustion.at(speed_rpm, full_load)
        t_exhaust = np.where(np.asarray(full_load, dtype=bool), self._t_exhaust[1],
                             self._t_exhaust[0])
        means = _lap_mean(self._scale.size, np.asarray(flow_kg_s, dtype=float), alpha_c, t_mod,
                          t_exhaust, *self._state_args(segment_heat_w, wall_k, water_k))
        self.conditions(flow_kg_s[-1], speed_rpm[-1], bool(full_load[-1]), segment_heat_w,
                        wall_k, water_k)
        return means

    def _state_args(self, segment_heat_w, wall_k, water_k):
        """The arguments of `_conditions` after the operating point's."""
        return (
            np.asarray(segment_heat_w, dtype=float),
            self.no_walls() if wall_k is None else np.asarray(wall_k, dtype=float),
            self._scale, self._resistance, self.source_ids, self._group_passage,
            self._correction, self._p_branch, self._p_parallel,
            self.passages.area_m2, self.passages.diameter_m, self.passages.length_m,
            *self._branches, self._n_cyl, self._cp, self._order, self._first_of_jacket,
            self._direction, self._inlet, self.mode,
            np.full(self.n_segments, self._inlet) if water_k is None else np.asarray(
                water_k, dtype=float), *self._table,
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

    kind = DETAILED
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
            from thermal_mgmt.model.detailed.rom_cache import reduced_model

            self.model = reduced_model(
                self.system,
                self.boundary,
                params,
                config,
                cache=rom_cache and os.environ.get('THERMAL_MGMT_ROM_CACHE', '1') != '0',
            )
        self.boiling = BoilingMonitor(self.system, self.boundary, self.model)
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
        self._walls = self.boundary.no_walls()
        self._water = np.full(self.boundary.n_segments,
                              self.config.engine.inlet_water_temperature_k)
        self._flow = None  # m_k: unknown before the first step (which then holds m_1)
        self._positions = self.model.outputs(self._state)[0]
        self.boiling.reset()

    @property
    def temperature_k(self):
        """T_k at the command position."""
        return float(self._positions[self._command])

    def position_temperatures_k(self):
        """T_k at every position."""
        return self._positions.copy()

    def get_state(self):
        """(model state, segment heats, last flow m_k or None, passage walls, water): copies."""
        return (self._state.copy(), self._segment_heat.copy(), self._flow, self._walls.copy(),
                self._water.copy())

    def set_state(self, state):
        """Continue from `get_state`'s value."""
        self._state, self._segment_heat = state[0].copy(), state[1].copy()
        self._flow, self._walls, self._water = state[2], state[3].copy(), state[4].copy()
        self.model.reset(0.0)
        self._positions = self.model.outputs(self._state)[0]

    def steady_start(self, flow_kg_s, speed_rpm, full_load):
        """Start from the steady state of the lap-mean boundary at a flow (or one per step).

        The gas side's conductances and gamma x source temperatures are averaged over the given
        steps (a lap); the water side (the flow split, film properties, water heating) is
        iterated with the steady field until the heat to the water settles to 1e-10 of itself,
        at the one flow, or averaged over the steps at a flow per step. `start` uses it.
        """
        b = self.boundary
        zero = np.zeros(b.n_segments)
        gas = b.source_ids < 2
        constant = np.ndim(flow_kg_s) == 0
        flows = np.broadcast_to(np.asarray(flow_kg_s, dtype=float), np.shape(speed_rpm))

        def lap_mean(segment_heat, walls, water_k):
            return b.lap_mean(flows, speed_rpm, full_load, segment_heat, walls, water_k)

        segment_heat, walls = zero, b.no_walls()
        water_k = np.full(b.n_segments, self.config.engine.inlet_water_temperature_k)
        gamma_gas, weighted_gas = lap_mean(zero, walls, water_k)  # the gas side's, once
        history = []
        for _ in range(STEADY_ITERATIONS):
            if constant:   # the water side does not depend on the operating point
                gamma, source = b.conditions(flows[0], speed_rpm[0], bool(full_load[0]),
                                             segment_heat, walls, water_k)
                weighted = gamma * source
            else:          # a flow per step: the water side's lap mean too
                gamma, weighted = lap_mean(segment_heat, walls, water_k)
            gamma = np.where(gas, gamma_gas, gamma)
            weighted = np.where(gas, weighted_gas, weighted)
            state = self.model.steady(gamma, weighted)
            a_dot_t = self.model.outputs(state)[1]
            previous = segment_heat
            segment_heat = b.summary(weighted * b.total_area - gamma * a_dot_t)[1]
            walls = b.passage_walls(a_dot_t)
            if np.abs(segment_heat - previous).max() <= 1e-10 * np.abs(segment_heat).sum():
                break
            # The water heating's fixed point contracts slowly at low flow (more heat, warmer
            # water, less heat): Aitken's extrapolation of every third iterate.
            history.append(segment_heat)
            if len(history) == 3:
                segment_heat = _aitken(*history)
                history = []
            water_k = b.advance_water(water_k, segment_heat, np.inf)
        self._state, self._segment_heat, self._flow = state, segment_heat, float(flows[-1])
        self._walls, self._water = walls, water_k
        self.steady_boundary = (gamma, weighted)  # for variants of the same steady state
        self._positions = self.model.outputs(state)[0]
        self.boiling.reset()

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
        gamma, source = self.boundary.conditions(flow, speed_rpm, full_load, self._segment_heat,
                                                 self._walls, self._water)
        # a_dot_t at the mid-state (T_k + T_{k+1}) / 2: the trapezoidal rule's fluxes
        self._state, self._positions, a_dot_t = self.model.advance(
            self._state, gamma, source, dt_s
        )
        self._walls = self.boundary.passage_walls(a_dot_t)
        self.boiling.sample(self._state, gamma, source)
        regions, segments = self.boundary.summary(self.boundary.heat(gamma, source, a_dot_t))
        self._segment_heat = segments
        heat_w = float(segments.sum())
        if self.boundary.mode == VOLUMES:
            self._water = self.boundary.advance_water(self._water, segments, dt_s)
        water_k = self.boundary.outlet_k(self._water, flow, heat_w)
        return StepResult(
            float(self._positions[self._command]), water_k, heat_w, self._positions.copy(), regions
        )
