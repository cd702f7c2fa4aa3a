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
import os
import re
import subprocess

import numpy as np
import pytest

from conftest import cli_command, write_test_lap
from thermal_mgmt import paths
from thermal_mgmt.cli.detailed import csv_columns
from thermal_mgmt.cli.output import CSV_COLUMNS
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


def simulate_json(*args, timeout=600, env=None, stderr=False):
    proc = subprocess.run(cli_command('simulate', '--plant', 'detailed', '--json', *args),
                          capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return (json.loads(proc.stdout), proc.stderr) if stderr else json.loads(proc.stdout)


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
    """Two calibrations: one lap of a 10 s lap per run, a reference other than the default (it
    stays calibrated to --reference-max)."""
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


# ----------------------------------------------------------------------------- Monte Carlo rows
def _lumped_case(lap_file):
    from thermal_mgmt.model.simulate import Simulator
    config = load_config(paths.default_config_path())
    return config, Simulator(config, load_lap(lap_file), laps=3)


@pytest.mark.slow
def test_a_row_of_a_laps_metrics_is_the_metrics_lumped(lap_file):
    """`row_from_metrics` inverts `metrics_from_row`, and the row of `Simulator.run`'s lap is the
    compiled `run_sets` row of the same gains (an independent path: running sums in the loop)."""
    from thermal_mgmt.model.kernel import N_METRICS
    from thermal_mgmt.model.metric_rows import metrics_from_row, row_from_metrics
    from thermal_mgmt.model.metrics import METRIC_KEYS
    from thermal_mgmt.model.simulate import gains_vector
    config, sim = _lumped_case(lap_file)
    result = sim.run('ff_pid', target_k=430.0)
    row = row_from_metrics(result.metrics, result.lap_change_k)
    assert row.shape == (N_METRICS,) and np.isfinite(row).all()
    assert metrics_from_row(row, sim.lap.duration_s) == {k: result.metrics[k] for k in METRIC_KEYS}
    compiled = sim.run_sets('ff_pid', gains_vector(config.control.pid)[None], target_k=430.0)[0]
    np.testing.assert_allclose(row, compiled, rtol=1e-9, atol=1e-9)
    # one lap: no lap-to-lap change, NaN as in the compiled rows
    one = row_from_metrics(result.metrics)
    assert np.isnan(one).sum() == 1 and metrics_from_row(one, 1.0)['std_hydraulic_power_w'] \
        == result.metrics['std_hydraulic_power_w']


@pytest.fixture(scope='module')
def short_study(short_lap):
    from thermal_mgmt.model.detailed.study import DetailedStudy
    config = load_config(paths.default_config_path())
    plant = DetailedPlant(config)
    return DetailedStudy(config, load_lap(short_lap), plant, warmup_laps=1)


@pytest.mark.slow
def test_a_row_of_a_laps_metrics_is_the_metrics_detailed(short_study):
    """`montecarlo --plant detailed` rows: every column set (no uninitialised memory), the lap
    change that of the two laps, each run separately from the same start."""
    from thermal_mgmt.model.detailed.study import DetailedStudy
    from thermal_mgmt.model.metric_rows import metrics_from_row, row_from_metrics
    from thermal_mgmt.model.metrics import METRIC_KEYS, TEMPERATURE_METRICS
    from thermal_mgmt.model.simulate import gains_vector
    study = short_study
    pid = study.config.control.pid
    two = study.run('pid', target_k=440.0, pid_params=pid)
    one = DetailedStudy(study.config, study.lap, study.plant, warmup_laps=0).run(
        'pid', target_k=440.0, pid_params=pid)
    assert two.lap_change_k == pytest.approx(max(
        abs(two.metrics[k] - one.metrics[k]) for k in TEMPERATURE_METRICS), abs=1e-12)
    assert one.lap_change_k is None
    row = row_from_metrics(two.metrics, two.lap_change_k)
    assert metrics_from_row(row, study.lap.duration_s) == {k: two.metrics[k] for k in METRIC_KEYS}
    rows = study.run_sets('pid', np.array([gains_vector(pid)] * 2), target_k=440.0)
    assert rows.shape == (2, row.size) and np.isfinite(rows).all()
    np.testing.assert_array_equal(rows[0], row)
    np.testing.assert_array_equal(rows[1], row)


# ----------------------------------------------------------------------------- the start
@pytest.mark.slow
def test_a_lap_of_whole_steps_but_not_tenths_runs(tmp_path):
    """A 10.05 s lap (1005 steps of 10 ms): the start samples it on the control step, and its
    lap-mean boundary is the mean of the steps the run takes."""
    from thermal_mgmt.model.lap import Lap, write_lap
    t = np.r_[np.arange(0.0, 10.01, 0.5), 10.05]
    speed = 6000.0 + 2000.0 * np.sin(np.pi * t / 10.05) ** 2
    write_lap(tmp_path / 'odd.csv', Lap(t, speed, t < 7.0), comment='10.05 s')
    env = dict(os.environ, THERMAL_MGMT_REFERENCE_CACHE='0', THERMAL_MGMT_PROGRESS='1')
    payload, err = simulate_json('--strategy', 'pid', '--target', 440, '--laps', 1,
                                 '--lap', tmp_path / 'odd.csv', env=env, stderr=True)
    # progress on stderr (as on a terminal): the calibration's laps and the run's, in steps
    assert 'reference: ' in err and 'pid, 1 lap(s)' in err and '/1005' in err
    assert payload['reference']['calibration_laps'] >= 1
    assert payload['dt_s'] == 0.01 and payload['metrics']['duration_s'] == pytest.approx(10.05)
    from thermal_mgmt.model.detailed.study import REFERENCE_TOLERANCE_K
    assert abs(payload['reference']['metrics']['max_temperature_k'] - 407.0) \
        <= REFERENCE_TOLERANCE_K


# ----------------------------------------------------------------------------- the reference
@pytest.mark.slow
def test_the_reference_is_calibrated_once_and_kept_by_content(short_study, tmp_path,
                                                               monkeypatch):
    """From the plant's own start and one lap, the reference's maximum is the requested one;
    a second study of the same case reads it from the disk (no lap) and gets the same run; any
    other content is another entry; a damaged entry is calibrated again."""
    from thermal_mgmt.model import disk
    from thermal_mgmt.model.detailed import reference
    from thermal_mgmt.model.detailed.study import REFERENCE_TOLERANCE_K, DetailedStudy
    monkeypatch.setattr(reference, 'cache_dir', lambda: tmp_path)
    monkeypatch.delenv(disk.CACHE_ENV, raising=False)
    config, lap, plant = short_study.config, short_study.lap, short_study.plant

    def study(laps=1):
        return DetailedStudy(config, lap, plant, warmup_laps=laps - 1)

    first = study()
    ratio = first.mechanical_ratio(407.0)
    assert 1 <= first.calibration_laps <= 6
    run = first.run('mechanical', ratio=ratio)
    assert abs(run.metrics['max_temperature_k'] - 407.0) <= REFERENCE_TOLERANCE_K
    again = study()
    assert again.mechanical_ratio(407.0) == ratio and again.calibration_laps == 0
    cached = again.run('mechanical', ratio=ratio)
    rerun = again.run('mechanical', ratio=ratio)     # the cached run is used once, then run
    assert cached.metrics == run.metrics == rerun.metrics
    assert cached.positions == run.positions and cached.lap_change_k is None
    for name in run.series:
        np.testing.assert_array_equal(cached.series[name], rerun.series[name])
    np.testing.assert_array_equal(cached.position_series_k, rerun.position_series_k)
    np.testing.assert_array_equal(cached.region_heat_flow_w, rerun.region_heat_flow_w)
    keys = {reference.key(again, 407.0), reference.key(again, 408.0),
            reference.key(study(2), 407.0),
            reference.key(DetailedStudy(config.with_pid(kp_kg_k_s=-1.0), lap, plant), 407.0)}
    assert len(keys) == 4
    # the start at m_0 (every closed-loop run's) is kept too: the state `plant.start` gives
    first.run('pid', target_k=440.0)
    kept = reference.load_start(study())
    plant.start(lap, first.dt_s)
    for a, b in zip(kept, plant.get_state()):
        np.testing.assert_array_equal(a, b)
    for entry in tmp_path.glob('*.npz'):
        entry.write_bytes(b'damaged')
    assert reference.load_start(study()) is None
    third = study()   # calibrated again, from the root as its first guess: one run confirms it
    assert third.mechanical_ratio(407.0, guess=ratio) == ratio and third.calibration_laps == 1


@pytest.mark.slow
def test_a_calibration_asked_twice_at_once_runs_once(short_lap, tmp_path):
    """Two processes asking for the same calibration at the same time: one runs its laps, the
    other waits for its lock and reads the entry (the same ratio, no lap of its own)."""
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path))
    env.pop('THERMAL_MGMT_REFERENCE_CACHE', None)
    argv = cli_command('simulate', '--plant', 'detailed', '--strategy', 'mechanical', '--laps',
                       1, '--lap', short_lap, '--json', '--reference-max', 415)
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env) for _ in range(2)]
    try:
        outs = [p.communicate(timeout=600) for p in procs]
    finally:
        for p in procs:
            p.kill()
            p.wait()
    assert all(p.returncode == 0 for p in procs), [err[-2000:] for _, err in outs]
    references = [json.loads(out)['reference'] for out, _ in outs]
    assert sorted(r['calibration_laps'] > 0 for r in references) == [False, True], references
    assert references[0]['ratio_kg_s_rpm'] == references[1]['ratio_kg_s_rpm']


@pytest.mark.slow
def test_an_unreachable_reference_says_which_value_reaches(short_lap):
    """Exit 2 with one line naming the option and a value; that value is then reachable."""
    env = dict(os.environ, THERMAL_MGMT_REFERENCE_CACHE='0')
    argv = cli_command('simulate', '--plant', 'detailed', '--strategy', 'mechanical', '--laps',
                       1, '--lap', short_lap, '--json', '--reference-max', 330)
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 2 and proc.stdout == ''
    line = proc.stderr.strip()
    assert line.count('\n') == 0 and 'cannot keep' in line, line
    suggested = float(re.search(r'give --reference-max ([0-9.]+) or higher', line).group(1))
    assert 330.0 < suggested < 407.0
    payload = simulate_json('--strategy', 'mechanical', '--laps', 1, '--lap', short_lap,
                            '--reference-max', suggested, env=env)
    from thermal_mgmt.model.detailed.study import REFERENCE_TOLERANCE_K
    assert abs(payload['reference']['metrics']['max_temperature_k'] - suggested) \
        <= REFERENCE_TOLERANCE_K
