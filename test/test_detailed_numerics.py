"""Detailed plant numerics (issue 8, section 2): analytic slab, symmetry, energy, dt, the ROM.

Figures these tests check are in docs/detailed_model.md; the mesh-refinement study runs in
bench/bench_detailed.py (a refined mesh has 8x the cells and its ROM build takes minutes: not a
unit test).
"""

import numpy as np
import pytest
from scipy.optimize import brentq

from thermal_mgmt.errors import ConfigError
from thermal_mgmt.model import physics
from thermal_mgmt.model.detailed import geometry as geo
from thermal_mgmt.model.detailed.assemble import GAS, WATER, assemble
from thermal_mgmt.model.detailed.params import load_detailed, parse_detailed
from thermal_mgmt.model.detailed.plant import DetailedPlant, default_detailed_path
from thermal_mgmt.model.detailed.solver import FullModel
from thermal_mgmt.model.detailed.study import DetailedStudy
from thermal_mgmt.model.lap import Lap, load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.plant_loop import PlantLoop
from thermal_mgmt.paths import default_config_path, default_lap_path

K, RHO, CP = 150.0, 2700.0, 900.0
H_GAS, H_WATER, T_GAS, T_WATER, T0 = 1200.0, 9000.0, 1100.0, 375.0, 400.0
THICKNESS = 0.010


@pytest.fixture(scope='module')
def params():
    return load_detailed(default_detailed_path())


@pytest.fixture(scope='module')
def config():
    return load_config(default_config_path())


@pytest.fixture(scope='module')
def lap():
    return load_lap(default_lap_path())


def _slab(params, cells):
    """A column of head cells between the chamber (z = 0) and the head jacket (z = L)."""
    inner = np.linspace(0.0, THICKNESS, cells + 1)
    edges = (
        np.array([0.0, 0.01]),
        np.array([0.0, 0.01]),
        np.concatenate([[-0.001], inner, [THICKNESS + 0.001]]),
    )
    labels = np.full((1, 1, cells + 2), geo.HEAD, dtype=np.int8)
    labels[0, 0, 0], labels[0, 0, -1] = geo.CHAMBER, geo.HEAD_JACKET
    grid = geo.Grid(edges, labels, np.zeros(labels.shape, dtype=int), (), liner_area_m2=1.0)
    system = assemble(params, grid)
    gas = system.group_kind == GAS
    h = np.where(gas, H_GAS, H_WATER)
    gamma = h / (1.0 + h * system.group_resistance)
    source = np.where(gas, T_GAS, T_WATER)
    z = 0.5 * (grid.edges[2][1:-2] + grid.edges[2][2:-1])
    return system, gamma, source, z


def _steady(z):
    resistance = 1 / H_GAS + THICKNESS / K + 1 / H_WATER
    q = (T_GAS - T_WATER) / resistance
    return T_GAS - q * (1 / H_GAS + z / K)


def _transient(z, t):
    """Eigen-series of the slab with convection on both faces, from a uniform T0."""
    a = K / (RHO * CP)

    def mode(lam, x):
        return np.cos(lam * x) + H_GAS / (K * lam) * np.sin(lam * x)

    def condition(lam):
        x = THICKNESS
        derivative = -lam * np.sin(lam * x) + H_GAS / K * np.cos(lam * x)
        return K * derivative + H_WATER * mode(lam, x)

    grid = np.linspace(1e-3, 40 * np.pi / THICKNESS, 200000)
    values = condition(grid)
    changes = np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
    roots = [brentq(condition, grid[i], grid[i + 1]) for i in changes][:40]
    x = np.linspace(0.0, THICKNESS, 20001)
    initial = T0 - _steady(x)
    out = _steady(z)
    for lam in roots:
        shape = mode(lam, x)
        coefficient = np.trapezoid(initial * shape, x) / np.trapezoid(shape * shape, x)
        out = out + coefficient * mode(lam, z) * np.exp(-a * lam * lam * t)
    return out


@pytest.mark.slow
def test_slab_matches_the_analytic_steady_and_transient_solution(params):
    """1D slab, convective both sides: steady and transient (1, 5, 20 s) within 0.1 K."""
    head = params.materials['head']
    assert (head.conductivity_w_m_k, head.density_kg_m3, head.heat_capacity_j_kg_k) == (K, RHO, CP)
    system, gamma, source, z = _slab(params, 50)
    model = FullModel(system, tolerance_k=1e-10, max_iterations=5000)
    steady = model.steady(gamma, gamma * source)
    assert np.abs(steady - _steady(z)).max() < 0.1
    state, dt, t = model.reset(T0), 0.002, 0.0
    for check in (1.0, 5.0, 20.0):
        while t < check - 1e-9:
            state = model.solve(state, gamma, source, dt)
            t += dt
        assert np.abs(state - _transient(z, check)).max() < 0.1, check


def test_material_edge_inside_a_cell_gives_the_series_solution(params):
    """Steady conduction through head aluminium and seat steel whose edge lies inside a cell of
    the valve-disc layer, convective both sides: the cut-cell conductances give the analytic
    piecewise-linear profile at every cell centre (to 1e-6 K: the face groups key d/k to 1e-12;
    a label per cell is 3.7 K off)."""
    cells, width, s = 6, 0.001, geo.DISC_SAMPLES
    edges = (np.arange(cells + 3) * width, np.array([0.0, 0.01]), np.array([0.0, 0.01]))
    labels = np.full((cells + 2, 1, 1), geo.HEAD, dtype=np.int8)
    samples = np.full((cells + 2, 1, s, s), geo.HEAD, dtype=np.int8)
    edge_cell = 3  # steel from a quarter into this cell on
    samples[edge_cell, :, s // 4:] = geo.SEAT
    samples[edge_cell + 1:] = geo.SEAT
    labels[edge_cell + 1:] = geo.SEAT
    labels[0], labels[-1] = geo.CHAMBER, geo.HEAD_JACKET
    grid = geo.Grid(edges, labels, np.zeros(labels.shape, dtype=int), (), liner_area_m2=1.0,
                    disc_layers=np.array([0]), disc_samples=samples)
    system = assemble(params, grid)
    gas = system.group_kind == GAS
    h = np.where(gas, H_GAS, H_WATER)
    gamma = h / (1.0 + h * system.group_resistance)
    steady = FullModel(system, tolerance_k=1e-10).steady(
        gamma, gamma * np.where(gas, T_GAS, T_WATER)
    )
    k_head = params.materials['head'].conductivity_w_m_k
    k_seat = params.materials['seat'].conductivity_w_m_k
    x_edge = (edge_cell + 0.25) * width

    def resistance(x):  # from the gas face at x = width to x, per area
        return (np.minimum(x, x_edge) - width) / k_head + np.maximum(x - x_edge, 0.0) / k_seat

    end = (cells + 1) * width
    q = (T_GAS - T_WATER) / (1 / H_GAS + resistance(end) + 1 / H_WATER)
    centres = width * (np.arange(1, cells + 1) + 0.5)
    assert np.abs(steady - (T_GAS - q * (1 / H_GAS + resistance(centres)))).max() < 1e-6


def test_symmetric_head_gives_a_mirrored_field(params, config):
    """One cylinder is symmetric about its axis in x: the steady field is too (to 1e-9 K)."""
    one = params.with_values({('geometry', 'cylinders'): 1, ('solver', 'engine'): 'full',
                              ('positions', 'command'): 'indy_1'})
    plant = DetailedPlant(config, detailed=one)
    speed, full = np.array([7000.0, 5000.0]), np.array([True, False])
    plant.steady_start(1.5, speed, full)
    grid = geo.build_grid(one)
    solid = grid.labels >= geo.FIRST_SOLID
    cube = np.full(grid.shape, np.nan)
    cube[solid] = plant.get_state()[0]
    assert np.array_equal(solid, solid[::-1]), 'the geometry itself is mirrored'
    assert np.nanmax(np.abs(cube - cube[::-1])) < 1e-9
    assert np.nanmax(cube) - np.nanmin(cube) > 50.0, 'a real gradient, not a trivial field'


def test_bad_geometry_names_the_key(params):
    tree = {
        '/**': {
            'ros__parameters': {
                'detailed': {
                    'geometry': dict(params.geometry, bore_m=-0.08),
                    'mesh': params.mesh,
                    'materials': {n: vars(m) for n, m in params.materials.items()},
                    'gas': params.gas,
                    'water': params.water,
                    'mass': params.mass,
                    'solver': params.solver,
                    'positions': params.positions,
                }
            }
        }
    }
    with pytest.raises(
        ConfigError, match=r'detailed\.geometry\.bore_m = -0\.08: must be a number'
    ):
        parse_detailed(tree, 'x.yaml')
    tree['/**']['ros__parameters']['detailed']['geometry']['bore_m'] = 0.086
    tree['/**']['ros__parameters']['detailed']['geometry']['intake_valve_diameter_m'] = 0.05
    with pytest.raises(ConfigError, match=r'intake_valve_diameter_m = 0\.05: the valve'):
        parse_detailed(tree, 'x.yaml')


def test_default_mesh_has_at_least_10000_cells(params, config):
    assert assemble(params).cells >= 10000


def _depth_point(position):
    point = np.array(position.surface_point_m)
    point[position.normal_axis] += position.normal_sign * position.depth_m
    return point


def test_positions_interpolate_at_their_physical_point(params):
    """A field linear in x, y, z is read exactly at every position's point (1 mm deep)."""
    grid = geo.build_grid(params)
    system = assemble(params, grid)
    solid = grid.labels >= geo.FIRST_SOLID
    slope, offset = np.array([300.0, -700.0, 1100.0]), 400.0
    centres = np.meshgrid(*[grid.centres(a) for a in range(3)], indexing='ij')
    field = offset + sum(s * c for s, c in zip(slope, centres))
    read = system.positions @ field[solid]
    for position, value in zip(grid.positions, read):
        assert value == pytest.approx(offset + slope @ _depth_point(position), abs=1e-9)


@pytest.mark.slow
def test_first_cell_under_every_position_is_surface_cell_m(params):
    """The 1 mm positions lie at a cell centre (default) or a cell face (2x refined)."""
    for factor in (1, 2):
        grid = geo.build_grid(params.refined(factor))
        for position in grid.positions:
            edges = grid.edges[position.normal_axis]
            i = int(np.argmin(np.abs(edges - position.surface_point_m[position.normal_axis])))
            step = abs(edges[i + position.normal_sign] - edges[i])
            assert step * factor == pytest.approx(params.mesh['surface_cell_m']), position.name



def _bridge_floor_water_m2(g, half_x_m, y_lo_m, y_hi_m):
    """Analytic water area of the jacket floor over cylinder 1's exhaust bridge: the rectangle
    |x - x_c| < half_x_m, y_lo_m < y < y_hi_m outside the two exhaust shafts' walls (discs of
    the shaft radius + wall thickness at x_c +/- valve_offset_x_m, y = valve_offset_y_m)."""
    radius = g['port_throat_ratio'] * g['exhaust_valve_diameter_m'] / 2 + g['wall_thickness_m']
    y = np.linspace(y_lo_m, y_hi_m, 200001)
    d = np.abs(y - g['valve_offset_y_m'])
    wall_x = g['valve_offset_x_m'] - np.sqrt(np.maximum(radius**2 - d**2, 0.0))
    width = 2 * np.where(d < radius, np.clip(wall_x, 0.0, half_x_m), half_x_m)
    return float(np.sum(0.5 * (width[1:] + width[:-1]) * np.diff(y)))


@pytest.mark.slow
def test_jacket_floor_is_wet_where_the_walls_are(params):
    """The jacket floor's water area over Indy 1's bridge is the analytic one (to 1 %) on the
    default and the 2x refined mesh; by the cells' centres it was 13 % and 6.5 % short."""
    g = params.geometry
    x_c, oy = 0.5 * g['cylinder_pitch_m'], g['valve_offset_y_m']
    for factor in (1, 2):
        grid = geo.build_grid(params.refined(factor))
        system = assemble(params.refined(factor), grid)
        x, y = grid.edges[0], grid.edges[1]
        # whole cells around the bridge: three default-mesh cells in x, +/- 8 mm in y
        half_x = np.min(np.abs(x - x_c)[np.abs(x - x_c) > 8e-3])
        y_lo, y_hi = y[np.searchsorted(y, oy - 8e-3)], y[np.searchsorted(y, oy + 8e-3)]
        floor = grid.wet_layers[0] - 1
        columns = np.zeros(grid.shape, dtype=bool)
        columns[np.abs(grid.centres(0) - x_c) < half_x, :, floor] = True
        columns[:, (grid.centres(1) < y_lo) | (grid.centres(1) > y_hi), :] = False
        solid = grid.labels >= geo.FIRST_SOLID
        water = system.group_area[system.group_kind == WATER].sum(axis=0).A1
        analytic = _bridge_floor_water_m2(g, half_x, y_lo, y_hi)
        assert water[columns[solid]].sum() == pytest.approx(analytic, rel=0.01), factor
        by_centre = np.outer(grid.widths(0), grid.widths(1))[
            columns[:, :, floor] & (grid.labels[:, :, floor + 1] == geo.HEAD_JACKET)
        ].sum()
        assert abs(by_centre / analytic - 1.0) > 0.05, factor

@pytest.fixture(scope='module')
def rom_plant(config):
    return DetailedPlant(config, engine='rom')


@pytest.fixture(scope='module')
def full_plant(config):
    """The shipped engine (config/detailed.yaml: solver.engine)."""
    return DetailedPlant(config, engine='full')


@pytest.mark.slow
@pytest.mark.parametrize('engine', ['full', 'rom'])
def test_lap_energy_closes(engine, config, lap, request):
    """Over the lap's first 40 s: gas in = water out + stored, to 0.1 % (Crank-Nicolson
    mid-state fluxes), on both engines."""
    plant = request.getfixturevalue(f'{engine}_plant')
    loop = PlantLoop(config, _first_seconds(lap, DT_CHECK_S), plant)
    plant.reset(400.0)
    before = plant.stored_j()
    run = loop.run('mechanical', ratio=2.0 / 8000.0, laps=1)
    stored = plant.stored_j() - before
    gas_in = run.region_heat_flow_w.sum() * loop.dt_s
    water_out = run.series['heat_flow_w'].sum() * loop.dt_s
    assert abs(gas_in - water_out - stored) < 1e-3 * gas_in
    assert abs(stored) > 0.01 * gas_in, 'the balance has a stored share to close'


def _first_seconds(lap, duration_s):
    """The first `duration_s` of `lap` as a lap of its own (its samples up to then)."""
    keep = lap.time_s <= duration_s + 1e-9
    return Lap(lap.time_s[keep], lap.speed_rpm[keep], lap.full_load[keep],
               f'{lap.source} (first {duration_s:g} s)')


# The time-step checks run over the default lap's first 40 s: two straights, their braking
# zones and corners (five full-load/coasting changes, 5200-9000 rpm), a third of the lap's steps.
DT_CHECK_S = 40.0


@pytest.mark.slow
def test_dt_halving_changes_lap_statistics_little(full_plant, config, lap):
    """dt 10 -> 5 ms: every position's mean within 0.05 K, std within 0.02 K (same start).

    The open-loop mechanical pump; the PID's flows: the next test.
    """
    runs, lap = {}, _first_seconds(lap, DT_CHECK_S)
    for dt in (0.01, 0.005):
        study = DetailedStudy(config, lap, full_plant, dt_s=dt, warmup_laps=0)
        runs[dt] = study.run('mechanical', ratio=2.0 / 8000.0)
    for name in full_plant.position_names:
        a, b = runs[0.01].positions[name], runs[0.005].positions[name]
        assert abs(a['mean_temperature_k'] - b['mean_temperature_k']) < 0.05, name
        assert abs(a['std_temperature_k'] - b['std_temperature_k']) < 0.02, name


def _replay(plant, config, lap, start, flow_kg_s, commands, substeps):
    """Positions (x control steps) of the plant driven by a command series through the pump.

    The command of control step k is held over it; the pump (exact PT1) and the plant advance in
    `substeps` steps of the control period, the lap's operating point sampled at each.
    """
    pump = config.pump
    dt_s = config.control.period_s / substeps
    speed, full = lap.steps(dt_s)
    decay = physics.pump_decay(dt_s, pump.time_constant_s)
    plant.set_state(start)
    flow = flow_kg_s
    out = np.empty((len(plant.position_names), commands.size))
    for k, command in enumerate(commands):
        out[:, k] = plant.position_temperatures_k()
        for j in range(k * substeps, (k + 1) * substeps):
            flow = physics.pump_advance(
                flow, command, decay, pump.min_flow_kg_s, pump.max_flow_kg_s
            )
            plant.step(flow, speed[j], bool(full[j]), dt_s)
    return out


@pytest.mark.slow
def test_dt_halving_on_the_pid_flows_changes_lap_statistics_little(full_plant, config, lap):
    """PID at the paper's gains (430 K) in the loop: plant dt 10 -> 5 ms moves every position's
    lap mean < 0.05 K and std < 0.02 K.

    The loop's own lap std is ill-conditioned (no anti-windup, the pump at a limit most of the lap:
    a 1 mK offset of the start moves Indy 1's std by 0.06 K, docs/detailed_model.md), so it cannot
    measure a time step: the PID's commands of a lap are recorded at the controller's 10 ms period
    and replayed with the plant at 10 and 5 ms, from the same start (`Plant.start`).
    """
    lap = _first_seconds(lap, DT_CHECK_S)
    study = DetailedStudy(config, lap, full_plant, warmup_laps=0)
    full_plant.start(lap)   # the start of every run; the replays start there too
    flow, start = config.initial_flow_kg_s, full_plant.get_state()
    run = study.loop.run('pid', target_k=430.0, flow_kg_s=flow, state=start)
    commands = run.series['command_kg_s']
    assert 0.05 < np.mean(commands > config.pump.min_flow_kg_s) < 0.95, 'the PID acts'
    coarse = _replay(full_plant, config, lap, start, flow, commands, 1)
    assert np.abs(coarse - run.position_series_k).max() < 1e-9, 'the replay is the loop'
    fine = _replay(full_plant, config, lap, start, flow, commands, 2)
    d_mean = np.abs(fine.mean(axis=1) - coarse.mean(axis=1))
    d_std = np.abs(fine.std(axis=1) - coarse.std(axis=1))
    assert d_mean.max() < 0.05, full_plant.position_names[int(d_mean.argmax())]
    assert d_std.max() < 0.02, full_plant.position_names[int(d_std.argmax())]


@pytest.mark.slow
def test_reduced_model_follows_the_full_model_over_a_lap(rom_plant, full_plant, config, lap):
    """The same flows on both, every position within 0.5 K all lap: a fixed mechanical ratio
    (from a uniform 420 K), and the full model's PID commands of a lap at 420 K (paper's gains:
    the pump jumps between its limits; it reaches its maximum 4 % of the lap, at 430 K 0.6 %)
    replayed on the ROM from its own `Plant.start` (the replay is the loop: the PID dt test).
    """
    mechanical = []
    for plant in (rom_plant, full_plant):
        plant.reset(420.0)
        mechanical.append(PlantLoop(config, lap, plant).run('mechanical', ratio=2.0 / 8000.0,
                                                            laps=1).position_series_k)
    error = np.abs(mechanical[0] - mechanical[1]).max(axis=1)
    assert error.max() <= 0.5, rom_plant.position_names[int(error.argmax())]
    full_plant.start(lap)
    flow = config.initial_flow_kg_s
    run = PlantLoop(config, lap, full_plant).run('pid', target_k=420.0, laps=1)
    commands = run.series['command_kg_s']
    assert np.mean(commands >= config.pump.max_flow_kg_s) > 0.02, 'the pump reaches its maximum'
    rom_plant.start(lap)
    rom = _replay(rom_plant, config, lap, rom_plant.get_state(), flow, commands, 1)
    error = np.abs(rom - run.position_series_k).max(axis=1)
    assert error.max() <= 0.5, rom_plant.position_names[int(error.argmax())]


def test_reduced_step_is_the_dense_crank_nicolson_solve(rom_plant):
    """The compiled step (packed triangles, blocked Cholesky) against numpy's dense solve of
    (I/dt + A/2) x_new = (I/dt - A/2) x + b with A from the full projected matrices."""
    model, boundary = rom_plant.model, rom_plant.boundary
    rng = np.random.default_rng(8)
    state = model.reset(420.0) + model.basis.T @ (rng.standard_normal(model.basis.shape[0])
                                                  * rom_plant.system.capacity_j_k)
    gamma, source = boundary.conditions(1.3, 6500.0, True, np.full(boundary.n_segments, 2e3))
    dt = 0.01
    new, positions, a_dot_mid = model.advance(state, gamma, source, dt)
    gm = np.empty(model._mats.shape[0])
    gm[model._matrix_group] = gamma
    a = np.tril(model._base + np.tensordot(gm, model._mats, axes=1))
    a = a + np.tril(a, -1).T
    eye = np.eye(model.rank) / dt
    expected = np.linalg.solve(eye + 0.5 * a, (eye - 0.5 * a) @ state
                               + model._vecs.T @ (gamma * source))
    assert np.abs(model.basis @ (new - expected)).max() < 1e-9   # K, every cell
    assert np.abs(positions - model._positions @ expected).max() < 1e-9
    np.testing.assert_allclose(a_dot_mid, model._vecs @ (0.5 * (state + expected)),
                               rtol=1e-12, atol=0)


def test_reduced_step_does_not_depend_on_where_its_arrays_lie(rom_plant):
    """Bit for bit the same step when A/2 T_k's work array lies just past the packed A/2: that
    is where a vectorised loop's run-time overlap check (its range widened by the negative-index
    wrap) fails and its scalar fallback runs, so a sum there would be added in another order."""
    model, boundary = rom_plant.model, rom_plant.boundary
    state = model.reset(420.0) + model.basis.T @ (np.linspace(-1.0, 1.0, model.basis.shape[0])
                                                  * rom_plant.system.capacity_j_k)
    gamma, source = boundary.conditions(0.8, 8450.0, True, np.full(boundary.n_segments, 2e3))
    apart = model.advance(state, gamma, source, 0.01)
    work = model._work
    try:
        size, r = model._base_packed.size, model.rank
        row = r // 2                      # its wrapped read of A/2 starts size + row's offset
        start = size + row * (row + 1) // 2
        block = np.empty(2 * size + r)
        model._work = (block[:size], work[1], block[start:start + r])
        adjacent = model.advance(state, gamma, source, 0.01)
    finally:
        model._work = work
    for x, y in zip(apart, adjacent):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize('size', [1, 2, 5, 9, 146, 147])
def test_compiled_cholesky_solves_spd_systems(size):
    """Every row blocking path (odd sizes, fewer than four columns left) against numpy."""
    from thermal_mgmt.model.detailed.rom_kernels import _spd_solve
    rng = np.random.default_rng(size)
    m = rng.standard_normal((size, size))
    a = m @ m.T + size * np.eye(size)
    b = rng.standard_normal(size)
    np.testing.assert_allclose(_spd_solve(np.tril(a), b), np.linalg.solve(a, b), rtol=1e-10,
                               atol=1e-12)
