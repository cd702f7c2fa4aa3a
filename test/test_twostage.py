"""The two-stage workflow and a resolved plant in the graph, on the stand-in plant of
`stand_in_plant.py` (several positions and regions, figures computable independently).

- `twostage` runs a Monte Carlo's best set and the paper's strategies on both plants through a
  LocalCluster of two worker processes; its lumped rows equal the compiled kernel's `simulate`,
  its savings are reference minus run, region savings add up to the plant's gas-side saving.
- `run --lockstep --plant KIND` equals the offline loop on the same plant at every position and
  every step to 1e-6 K; `analyze` and `plot` of its bag show the positions and regions.
"""
import csv
import json
import os
import subprocess

import numpy as np
import pytest
import stand_in_plant

from conftest import cli_command, write_test_lap
from thermal_mgmt import analysis, paths, topics
from thermal_mgmt.cli import main
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.plant_loop import PlantLoop
from thermal_mgmt.model.simulate import Simulator

pytestmark = pytest.mark.slow

STAND_IN = 'stand_in_plant:make'


@pytest.fixture(scope='module')
def lap_file(tmp_path_factory):
    return write_test_lap(tmp_path_factory.mktemp('lap') / 'lap.csv', duration_s=20.0)


def _env():
    """The environment of a user's shell that can import the stand-in plant's module."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [os.path.dirname(stand_in_plant.__file__)] + [p for p in [env.get('PYTHONPATH')] if p])
    return env


def _cli(*args, timeout=300):
    """`thermal-mgmt ARGS` in its own process, as a user runs it (a Dask cluster of its own)."""
    proc = subprocess.run(cli_command(*args), capture_output=True, text=True, timeout=timeout,
                          env=_env())
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


@pytest.fixture(scope='module')
def mc_dir(lap_file, tmp_path_factory):
    out = tmp_path_factory.mktemp('mc') / 'mc'
    _cli('montecarlo', '--samples', 32, '--laps', 1, '--target', 407, '--lap', lap_file,
         '--out', out, '--json')
    return out


@pytest.fixture(scope='module')
def study(mc_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp('twostage') / 'out'
    _cli('twostage', '--from', mc_dir, '--top', 1, '--targets', '400:420:20', '--plant',
         STAND_IN, '--laps', 2, '--workers', 2, '--out', out, '--json')
    with open(out / 'twostage.json', encoding='utf-8') as stream:
        return out, json.load(stream)


def test_twostage_writes_tables_and_figures(study):
    out, doc = study
    expected = {'twostage.json', 'runs.csv', 'positions.csv', 'regions.csv', 'feasible_range.png',
                'std_vs_target.png', 'heat_saving.png', 'saving_by_region.png', 'positions.png'}
    assert set(os.listdir(out)) == expected
    cases = ['mc1', 'feedforward', 'pid', 'ff_pid', 'anticyclical']
    assert doc['plants'] == ['lumped', STAND_IN]
    assert sorted((r['plant'], r['case'], r['target_k']) for r in doc['rows']) == sorted(
        (p, c, t) for p in doc['plants'] for c in cases for t in (400.0, 420.0))
    with open(out / 'runs.csv', encoding='utf-8') as stream:
        assert len(list(csv.DictReader(stream))) == len(doc['rows'])
    with open(out / 'positions.csv', encoding='utf-8') as stream:
        rows = list(csv.DictReader(stream))
    assert {r['position'] for r in rows if r['plant'] == STAND_IN} == set(stand_in_plant.POSITIONS)
    for name in expected - {'twostage.json', 'runs.csv', 'positions.csv', 'regions.csv'}:
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_twostage_lumped_rows_are_the_compiled_simulate(study, lap_file):
    _, doc = study
    config = load_config(paths.default_config_path())
    sim = Simulator(config, load_lap(lap_file), laps=2)
    ref = sim.run('mechanical', ratio=sim.mechanical_ratio(407.0)).metrics
    assert doc['references']['lumped']['mean_heat_flow_kw'] == pytest.approx(
        ref['mean_heat_flow_kw'], abs=1e-6)
    mc1 = next(c for c in doc['cases'] if c['label'] == 'mc1')
    for row in (r for r in doc['rows'] if r['plant'] == 'lumped'):
        case = next(c for c in doc['cases'] if c['label'] == row['case'])
        pid = None
        if case['gains']:
            kp, ki, kd = case['gains']
            pid = config.with_pid(kp_kg_k_s=kp, ki_kg_k_s2=ki, kd_kg_k=kd).control.pid
        expect = sim.run(case['strategy'], target_k=row['target_k'],
                         target_coasting_k=row['target_coasting_k'], pid_params=pid).metrics
        for key in ('mean_temperature_k', 'std_temperature_k', 'max_temperature_k'):
            assert row[key] == pytest.approx(expect[key], abs=1e-6), (row['case'], key)
        assert row['heat_saving_kw'] == pytest.approx(
            ref['mean_heat_flow_kw'] - expect['mean_heat_flow_kw'], abs=1e-6)
    assert mc1['strategy'] == 'pid' and len(mc1['gains']) == 3
    anticyclical = next(c for c in doc['cases'] if c['label'] == 'anticyclical')
    assert anticyclical['coasting_offset_k'] == 20.0


def test_twostage_region_savings_add_up_on_the_resolved_plant(study):
    _, doc = study
    ref = doc['references'][STAND_IN]
    assert ref['max_temperature_k'] == pytest.approx(407.0, abs=1e-3)  # calibrated
    for row in (r for r in doc['rows'] if r['plant'] == STAND_IN):
        by_region = row['heat_saving_by_region_kw']
        assert list(by_region) == list(stand_in_plant.REGIONS)
        gas_saving = sum(ref['heat_flow_by_region_kw'].values()) - sum(
            row['heat_flow_by_region_kw'].values())
        assert sum(by_region.values()) == pytest.approx(gas_saving, abs=1e-9)
        for region, share in zip(stand_in_plant.REGIONS, stand_in_plant.REGION_SHARES):
            assert by_region[region] == pytest.approx(share * gas_saving, abs=1e-9)
        # the positions follow the command position with the stand-in's offsets
        positions = row['positions']
        assert positions[stand_in_plant.POSITIONS[0]]['mean_temperature_k'] == pytest.approx(
            row['mean_temperature_k'], abs=1e-9)
    for plant in doc['plants']:
        for label, summary in doc['summary'][plant].items():
            mine = [r for r in doc['rows'] if r['plant'] == plant and r['case'] == label]
            means = [r['mean_temperature_k'] for r in mine]
            assert summary['feasible_range_k'] == pytest.approx(max(means) - min(means))
            feasible = [r['target_k'] for r in mine if r['feasible']]
            assert summary['highest_feasible_target_k'] == (max(feasible) if feasible else None)


@pytest.mark.parametrize('argv, message', [
    (['--from', '/nonexistent/mc'], '--from /nonexistent/mc: no such directory'),
    (['--targets', '400:380:5'], '--targets "400:380:5": STOP must be >= START'),
    (['--plant', 'lumped'], '--plant lumped: stage two needs another plant'),
    (['--plant', 'no_such_module:make'], 'plant "no_such_module:make": cannot import it'),
    (['--top', '-1'], '--top -1: must be >= 0'),
])
def test_twostage_bad_input_is_one_line(mc_dir, tmp_path, capsys, argv, message):
    args = ['twostage', '--from', str(mc_dir), '--out', str(tmp_path / 'out'), *argv]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / 'out').exists()


@pytest.fixture(scope='module')
def graph_bag(lap_file, tmp_path_factory):
    bag = tmp_path_factory.mktemp('bags') / 'stand_in'
    proc = _cli('run', '--json', '--lockstep', '--controller', 'pid', '--laps', 2, '--lap',
                lap_file, '--plant', STAND_IN, '--bag', bag, timeout=150)
    return bag, json.loads(proc.stdout)


@pytest.mark.ros
def test_lockstep_graph_equals_the_offline_loop_at_every_position(graph_bag, lap_file):
    bag, result = graph_bag
    info = result['run']
    assert info['plant']['positions'] == list(stand_in_plant.POSITIONS)
    config = load_config(paths.default_config_path()).with_pid(anti_windup=info['anti_windup'])
    loop = PlantLoop(config, load_lap(lap_file), stand_in_plant.make(config))
    # Both laps offline: a 1-lap and a 2-lap run share their first lap (same start).
    laps = []
    for count in (1, 2):
        loop.plant.reset()
        laps.append(loop.run('pid', target_k=info['target_k'], laps=count))
    head = np.concatenate([run.series['temperature_k'] for run in laps])
    positions = np.concatenate([run.position_series_k for run in laps], axis=1)
    regions = np.concatenate([run.region_heat_flow_w for run in laps], axis=1)
    series = analysis.read_run(bag)
    # Every recorded step, found by its stamp k * dt (the stamps are exact multiples).
    steps = np.rint(series.stamps_s / info['dt_s']).astype(int)
    assert steps.size >= loop.steps_per_lap and (np.diff(steps) == 1).all()
    np.testing.assert_allclose(series.temperature_k, head[steps], rtol=0, atol=1e-6)
    for i, name in enumerate(stand_in_plant.POSITIONS):
        np.testing.assert_allclose(series.positions_k[name], positions[i, steps], rtol=0,
                                   atol=1e-6)
    for i, name in enumerate(stand_in_plant.REGIONS):
        np.testing.assert_allclose(series.region_heat_flow_w[name], regions[i, steps],
                                   rtol=1e-9, atol=1e-6)


@pytest.mark.ros
def test_analyze_and_plot_of_a_resolved_run(graph_bag, tmp_path, capsys):
    bag, result = graph_bag
    assert main(['analyze', str(bag), '--json']) == 0
    payload = json.loads(capsys.readouterr().out)
    assert set(payload['positions']) == set(stand_in_plant.POSITIONS)  # JSON keys sorted
    command = payload['positions'][stand_in_plant.POSITIONS[0]]
    assert command['mean_temperature_k'] == pytest.approx(
        payload['metrics']['mean_temperature_k'], abs=1e-9)
    regions = payload['heat_flow_by_region_kw']
    total = sum(regions.values())
    for region, share in zip(stand_in_plant.REGIONS, stand_in_plant.REGION_SHARES):
        assert regions[region] == pytest.approx(share * total, rel=1e-9)
    assert main(['analyze', str(bag), '--reference', str(bag), '--json']) == 0
    payload = json.loads(capsys.readouterr().out)
    assert all(abs(v) < 1e-12 for v in payload['heat_saving_by_region_kw'].values())
    png = tmp_path / 'run.png'
    assert main(['plot', str(bag), '-o', str(png)]) == 0
    assert png.read_bytes()[:4] == b'\x89PNG'
    assert topics.head_position_topic('bridge_1') == '/engine/head/bridge_1'
    with pytest.raises(ValueError):
        topics.head_position_topic('1 bad')
