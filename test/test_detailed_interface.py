"""`simulate --plant detailed` files and the detailed plant's public field, on a 20 s test lap.

- `--csv`: the lumped columns plus every position; its means, stds and maxima are the JSON's
  metrics and positions (computed separately from the same run), the command position's column
  is `temperature_k`; `--plot` writes a PNG.
- `--match-max`: the lap maximum at the command position is the requested one.
- `temperature_field` / `section`: the field maps the model's cells onto the grid (the position
  weights applied to it give the positions), a uniform start is uniform, a `get_state` value
  gives the field of then; `plot_section` draws it.
"""
import csv
import json
import subprocess

import numpy as np
import pytest

from conftest import cli_command, write_test_lap
from thermal_mgmt import paths
from thermal_mgmt.cli.detailed import csv_columns
from thermal_mgmt.cli.offline import CSV_COLUMNS
from thermal_mgmt.model.detailed import geometry
from thermal_mgmt.model.detailed.plant import DetailedPlant
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config

pytestmark = pytest.mark.slow

POSITION_NAMES = tuple(f'{kind}_{c}' for c in range(1, 5)
                       for kind in ('indy', 'intake_deck', 'exhaust_roof', 'liner_top'))


@pytest.fixture(scope='module')
def lap_file(tmp_path_factory):
    return write_test_lap(tmp_path_factory.mktemp('lap') / 'lap.csv', duration_s=20.0)


def simulate_json(*args, timeout=600):
    proc = subprocess.run(cli_command('simulate', '--plant', 'detailed', '--json', *args),
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


@pytest.fixture(scope='module')
def simulated(lap_file, tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    payload = simulate_json('--strategy', 'pid', '--target', 440, '--laps', 2, '--lap', lap_file,
                            '--csv', out / 'lap.csv', '--plot', out / 'lap.png')
    with open(out / 'lap.csv', encoding='utf-8', newline='') as stream:
        reader = csv.reader(stream)
        header = next(reader)
        data = np.array([[float(v) for v in row] for row in reader])
    return payload, dict(zip(header, data.T)), header, out


def test_csv_has_the_lumped_columns_and_every_position(simulated):
    payload, _, header, _ = simulated
    positions = payload['positions']        # JSON keys sorted; the CSV keeps the plant's order
    assert len(positions) == 16
    assert tuple(header[:len(CSV_COLUMNS)]) == CSV_COLUMNS
    assert header[len(CSV_COLUMNS):] == [f'{name}_temperature_k' for name in POSITION_NAMES]
    assert set(POSITION_NAMES) == set(positions)
    assert tuple(header) == csv_columns(POSITION_NAMES)


def test_csv_figures_are_the_json_metrics(simulated):
    payload, columns, _, out = simulated
    metrics = payload['metrics']
    assert columns['time_s'].size == 2000 and columns['time_s'][1] == pytest.approx(0.01)
    np.testing.assert_array_equal(columns['temperature_k'],
                                  columns[f'{payload["command_position"]}_temperature_k'])
    t = columns['temperature_k']
    assert t.mean() == pytest.approx(metrics['mean_temperature_k'], abs=1e-6)
    assert t.std() == pytest.approx(metrics['std_temperature_k'], abs=1e-6)
    assert t.max() == pytest.approx(metrics['max_temperature_k'], abs=1e-6)
    assert columns['heat_flow_w'].mean() / 1e3 == pytest.approx(metrics['mean_heat_flow_kw'],
                                                                abs=1e-6)
    assert columns['flow_kg_s'].mean() == pytest.approx(metrics['mean_flow_kg_s'], abs=1e-9)
    for name, m in payload['positions'].items():
        row = columns[f'{name}_temperature_k']
        assert row.mean() == pytest.approx(m['mean_temperature_k'], abs=1e-6), name
        assert row.std() == pytest.approx(m['std_temperature_k'], abs=1e-6), name
        assert row.max() == pytest.approx(m['max_temperature_k'], abs=1e-6), name
    assert (out / 'lap.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def short_lap(tmp_path_factory):
    return write_test_lap(tmp_path_factory.mktemp('lap') / 'lap10.csv', duration_s=10.0)


@pytest.mark.parametrize('strategy, maximum', [('mechanical', 425.0), ('pid', 435.0)])
def test_match_max_reaches_the_requested_maximum(short_lap, strategy, maximum):
    """Two calibrations of about ten runs each: one lap of a 10 s lap per run (from the start
    and without a warm-up lap the mechanical pump cannot hold 407 K there: reference 420 K)."""
    payload = simulate_json('--strategy', strategy, '--match-max', maximum, '--laps', 1,
                            '--reference-max', 420, '--lap', short_lap)
    assert payload['metrics']['max_temperature_k'] == pytest.approx(maximum, abs=0.01)
    command = payload['positions'][payload['command_position']]
    assert command['max_temperature_k'] == payload['metrics']['max_temperature_k']
    # the reference stays calibrated to --reference-max
    assert payload['reference']['metrics']['max_temperature_k'] == pytest.approx(420.0, abs=0.01)


@pytest.fixture(scope='module')
def plant():
    return DetailedPlant(load_config(paths.default_config_path()))


def test_temperature_field_maps_the_cells_onto_the_grid(plant, lap_file):
    plant.reset(431.0)
    field = plant.temperature_field()
    solid = plant.grid.labels >= geometry.FIRST_SOLID
    assert field.shape == plant.grid.shape
    assert np.isnan(field[~solid]).all()
    # the uniform field is in the ROM basis: exact up to the basis' orthonormality round-off
    np.testing.assert_allclose(field[solid], 431.0, rtol=1e-11, atol=0)
    plant.start(load_lap(lap_file))
    field = plant.temperature_field()
    # the position weights (assembled separately from the grid) applied to the field
    np.testing.assert_allclose(plant.system.positions @ field[solid],
                               plant.position_temperatures_k(), rtol=0, atol=1e-9)
    assert np.nanmax(field) - np.nanmin(field) > 20.0      # a real gradient, not uniform


def test_section_of_a_state_is_the_field_of_then(plant, lap_file, tmp_path):
    from thermal_mgmt.plots.twostage import plot_section
    plant.start(load_lap(lap_file))
    then = plant.get_state()
    cut_then = plant.section(2)
    plant.reset()
    cut = plant.section(2, then)
    np.testing.assert_array_equal(cut['field_k'], cut_then['field_k'])
    assert cut['field_k'].shape == (cut['z_edges_m'].size - 1, cut['y_edges_m'].size - 1)
    assert cut['x_m'] == pytest.approx(1.5 * 0.100, abs=1e-12)    # cylinder 2's axis
    assert {'indy_2', 'intake_deck_2', 'exhaust_roof_2'} <= {m[2] for m in cut['marks']}
    with pytest.raises(ValueError, match='cylinders 1..4'):
        plant.section(5)
    plot_section(tmp_path / 'field.png', cut['y_edges_m'], cut['z_edges_m'], cut['field_k'],
                 ('y', 'z'), marks=cut['marks'])
    assert (tmp_path / 'field.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
