"""Offline studies: the paper's Monte Carlo trends and feasible ranges, computed from the default
config; the compiled Monte Carlo path against an independent step-by-step loop of the model's
functions (the nodes' way); the CLI writes what it promises; bad input exits 2.

Everything here is computed from the shipped config and lap (nothing hard-coded but the paper's
statements and their tolerances).
"""
import csv
import os
import subprocess
import sys

import numpy as np
import pytest

from thermal_mgmt import paths
from thermal_mgmt.cli import main
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import physics
from thermal_mgmt.model.combustion import CombustionModel
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.metrics import METRIC_KEYS
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.pid import Pid, start_bias
from thermal_mgmt.model.simulate import Simulator
from thermal_mgmt.studies import montecarlo, sweep

TARGET_K = 407.0  # the paper's Monte Carlo target


@pytest.fixture(scope='module')
def config():
    return load_config(paths.default_config_path())


@pytest.fixture(scope='module')
def simulator(config):
    return Simulator(config, load_lap(paths.default_lap_path()))


@pytest.fixture(scope='module')
def paper_gains(config):
    pid = config.control.pid
    return np.array([pid.kp_kg_k_s, pid.ki_kg_k_s2, pid.kd_kg_k])


def scan(simulator, paper_gains, index, values):
    """One-dimensional scan of one gain at the paper's other gains: (std, mean) per value."""
    gains = np.tile(paper_gains, (len(values), 1))
    gains[:, index] = values
    table = montecarlo.run_gain_sets(simulator, 'pid', gains, TARGET_K)
    return (montecarlo.column(table, 'std_temperature_k'),
            montecarlo.column(table, 'mean_temperature_k'))


# ----------------------------------------------------------------------------- paper trends
def test_paper_gains_are_the_defaults(paper_gains):
    np.testing.assert_allclose(paper_gains, [-1.4, -0.05, -1.0])


def test_spread_falls_with_kp_and_flattens_beyond_about_one(simulator, paper_gains):
    kp = np.array([-0.1, -0.2, -0.4, -0.6, -0.8, -1.0, -1.2, -1.4, -2.0, -3.0])
    std, _ = scan(simulator, paper_gains, 0, kp)
    assert np.all(np.diff(std) < 1e-6), f'std not falling with |kP|: {std.round(4)}'
    at_1 = std[kp == -1.0][0]
    gain_up_to_1 = std[0] - at_1
    gain_beyond_1 = at_1 - std[-1]
    assert gain_up_to_1 > 0.1, f'|kP| 0.1 -> 1 lowers std by only {gain_up_to_1:.4f} K'
    # flattens: beyond |kP| = 1 (three times the range) less than a fifth of the gain up to 1
    assert gain_beyond_1 < 0.2 * gain_up_to_1, (gain_up_to_1, gain_beyond_1)
    assert gain_beyond_1 < 0.05 * at_1, f'|kP| 1 -> 3 still lowers std by {gain_beyond_1:.4f} K'


def test_spread_rises_with_ki(simulator, paper_gains):
    ki = np.array([0.0, -0.01, -0.02, -0.05, -0.1, -0.15, -0.2, -0.3])
    std, _ = scan(simulator, paper_gains, 1, ki)
    assert np.all(np.diff(std) > 0), f'std not rising with |kI|: {std.round(4)}'
    assert std[-1] - std[1] > 0.2, f'|kI| 0.01 -> 0.3 raises std by only {std[-1] - std[1]:.4f} K'


def test_ki_zero_leaves_a_lap_mean_offset(simulator, paper_gains):
    std, mean = scan(simulator, paper_gains, 1, np.array([0.0, -0.05]))
    offset_without, offset_paper = abs(mean[0] - TARGET_K), abs(mean[1] - TARGET_K)
    assert offset_without > 1.0, f'kI = 0: lap mean only {offset_without:.3f} K off the target'
    assert offset_paper < 0.1, f'paper kI: lap mean {offset_paper:.3f} K off the target'


def test_little_change_beyond_kd_0_3(simulator, paper_gains):
    kd = np.array([0.0, -0.1, -0.2, -0.3, -0.5, -1.0, -1.5, -2.0])
    std, _ = scan(simulator, paper_gains, 2, kd)
    at_03 = std[3]
    slope_below = (std[0] - at_03) / 0.3  # K per kg/K
    slope_beyond = abs(at_03 - std[-1]) / 1.7
    assert slope_below > 0, f'kD 0 -> 0.3 does not lower the spread: {std.round(4)}'
    assert slope_beyond < 0.3 * slope_below, (slope_below, slope_beyond)
    assert np.ptp(std[3:]) < 0.05 * at_03, f'std beyond |kD| 0.3 varies by {np.ptp(std[3:]):.4f} K'


# ----------------------------------------------------------------------------- feasible range
@pytest.fixture(scope='module')
def pid_sweep(simulator, config):
    targets = sweep.parse_targets('360:500:1')
    return sweep.sweep(simulator, 'pid', targets, std_limit_k=6.0, pid_params=config.control.pid,
                         reference_max_k=407.0)


@pytest.mark.slow
def test_sweep_saturates_at_both_ends(pid_sweep, config):
    rows = pid_sweep['rows']
    assert rows[0]['mean_flow_kg_s'] == pytest.approx(config.pump.max_flow_kg_s, rel=1e-6)
    assert rows[-1]['mean_flow_kg_s'] == pytest.approx(config.pump.min_flow_kg_s, rel=1e-6)


def test_feasible_mean_temperature_range_is_80_k(pid_sweep):
    span = pid_sweep['feasible_range']['span_k']
    assert 70.0 <= span <= 90.0, f'feasible range {span:.2f} K (paper: about 80 K)'


def test_range_with_std_within_6_k_is_60_k(pid_sweep):
    limited = pid_sweep['std_limited_range']
    assert limited is not None, 'no target keeps the std within 6 K'
    span = limited['span_k']
    assert 50.0 <= span <= 70.0, f'std <= 6 K range {span:.2f} K (paper: 60 K)'


def test_sweep_rows_and_reference(pid_sweep, simulator):
    rows = pid_sweep['rows']
    assert [r['target_k'] for r in rows] == pytest.approx(np.arange(360.0, 501.0))
    for row in rows:
        assert set(METRIC_KEYS) <= set(row)
    # the saving at a target is the mechanical pump's heat minus that target's, each run alone
    mechanical = simulator.run('mechanical', ratio=simulator.mechanical_ratio(407.0)).metrics
    for row in rows[::35]:
        alone = simulator.run('pid', target_k=row['target_k']).metrics
        assert row['heat_saving_kw'] == pytest.approx(
            mechanical['mean_heat_flow_kw'] - alone['mean_heat_flow_kw'], rel=1e-9, abs=1e-9)
    assert pid_sweep['reference']['max_temperature_k'] == pytest.approx(407.0, abs=1e-6)
    means = [r['mean_temperature_k'] for r in rows]
    assert pid_sweep['feasible_range']['span_k'] == pytest.approx(max(means) - min(means))


# ----------------------------------------------------------------------------- two code paths
def stepwise_lap(config, lap, strategy, kp, ki, kd, target_k):
    """One lap the way the nodes run it: Pid object, pump and plant steps, one step at a time.

    The step order of docs/graph.md: T_k -> command u_k -> pump m_{k+1} -> plant T_{k+1} with
    m_{k+1} held; samples T_k, m_{k+1}, the heat of step k. Metrics computed here with numpy.
    """
    e, p, h = config.engine, config.pump, config.hydraulics
    dt = config.control.period_s
    pid = Pid(config.with_pid(kp_kg_k_s=kp, ki_kg_k_s2=ki, kd_kg_k=kd).control.pid,
              p.min_flow_kg_s, p.max_flow_kg_s)
    combustion = CombustionModel(config.combustion)
    ff_args = (e.area_ratio_chi, e.reference_htc_w_m2_k, e.reference_flow_kg_s,
               e.reynolds_exponent, e.inlet_water_temperature_k, p.min_flow_kg_s, p.max_flow_kg_s)

    def feedforward(speed, full):
        if strategy != 'ff_pid':
            return 0.0
        return physics.feedforward_flow(*combustion.point(speed, full), target_k, *ff_args)
    speeds, loads = lap.steps(dt)
    temperature, flow = e.initial_temperature_k, config.initial_flow_kg_s
    pid.start(start_bias(strategy == 'ff_pid', flow))   # the documented start of a run
    samples = []
    for speed, full in zip(speeds, loads):
        command = pid.update(target_k, temperature, dt, feedforward_kg_s=feedforward(speed, full))
        flow = physics.pump_step(flow, command, dt, p.time_constant_s, p.min_flow_kg_s,
                                 p.max_flow_kg_s)
        following, _, heat = physics.plant_step(temperature, flow, *combustion.point(speed, full),
                                                dt, *e.plant_args())
        samples.append((temperature, flow, heat))
        temperature = following
    t, m, q = np.array(samples).T
    power = (h.reference_pressure_drop_pa * (m / h.reference_flow_kg_s) ** 2 * m
             / h.water_density_kg_m3)
    return {'mean_temperature_k': t.mean(), 'std_temperature_k': t.std(),
            'min_temperature_k': t.min(), 'max_temperature_k': t.max(), 'mean_flow_kg_s': m.mean(),
            'mean_heat_flow_kw': q.mean() / 1e3, 'mean_hydraulic_power_w': power.mean(),
            'max_hydraulic_power_w': power.max(), 'std_hydraulic_power_w': power.std(),
            'duration_s': lap.duration_s}


@pytest.mark.slow
@pytest.mark.parametrize('strategy', ['pid', 'ff_pid'])
def test_monte_carlo_path_equals_a_stepwise_loop(config, strategy):
    """The compiled, blocked, parallel Monte Carlo gives each set the metrics of a plain loop."""
    lap = load_lap(paths.default_lap_path())
    sets = [(-1.4, -0.05, -1.0), (-0.3, -0.2, -0.1), (-2.5, 0.0, -1.8)]
    table = montecarlo.run_gain_sets(Simulator(config, lap, laps=1), strategy, np.array(sets),
                                  TARGET_K)
    for row, gains in zip(table, sets):
        expected = stepwise_lap(config, lap, strategy, *gains, TARGET_K)
        for j, key in enumerate(METRIC_KEYS):
            assert row[j] == pytest.approx(expected[key], rel=1e-9, abs=1e-9), (gains, key)


# ----------------------------------------------------------------------------- pieces
def test_parse_targets():
    np.testing.assert_allclose(sweep.parse_targets('380:470:5'), np.arange(380, 471, 5))
    np.testing.assert_allclose(sweep.parse_targets('400:402:0.5'), [400, 400.5, 401, 401.5, 402])
    np.testing.assert_allclose(sweep.parse_targets('400:400:1'), [400])
    np.testing.assert_allclose(sweep.parse_targets('400:403:2'), [400, 402])


@pytest.mark.parametrize('text', ['380:470', '380:470:0', '380:470:-5', '470:380:5', 'a:470:5',
                                  '380:470:5:1', '380:nan:5', '1:100000:0.01', ''])
def test_parse_targets_rejects(text):
    with pytest.raises(UserError):
        sweep.parse_targets(text)


@pytest.mark.parametrize('text', ['0:1', '-1:1', '-1:-2', '-1:-1', '-1', 'x:0', '-1:0:1'])
def test_parse_gain_range_rejects(text):
    with pytest.raises(UserError):
        montecarlo.parse_gain_range(text, 'kp')


def test_samplers_fill_the_box_and_are_seeded():
    ranges = dict(montecarlo.DEFAULT_RANGES)
    for sampler in montecarlo.SAMPLERS:
        a = montecarlo.sample_gains(200, 7, ranges, sampler)
        assert a.shape == (200, 3)
        np.testing.assert_array_equal(a, montecarlo.sample_gains(200, 7, ranges, sampler))
        assert not np.array_equal(a, montecarlo.sample_gains(200, 8, ranges, sampler))
        for j, gain in enumerate(montecarlo.GAINS):
            low, high = ranges[gain]
            assert low <= a[:, j].min() and a[:, j].max() <= high
            # space-filling: every quarter of each axis is populated
            counts = np.histogram(a[:, j], bins=4, range=(low, high))[0]
            assert counts.min() >= 35, (sampler, gain, counts)


def test_pareto_front():
    spread = np.array([1.0, 2.0, 3.0, 1.5, 2.5, 1.0])
    cost = np.array([5.0, 3.0, 1.0, 4.0, 3.5, 6.0])
    front = montecarlo.pareto_front(spread, cost)
    assert list(front) == [0, 3, 1, 2]


# ----------------------------------------------------------------------------- CLI end to end
def read_csv(path):
    with open(path, newline='') as stream:
        return list(csv.DictReader(stream))


@pytest.mark.slow
def test_montecarlo_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / 'mc'
    code = main(['montecarlo', '--samples', '48', '--seed', '3', '--target', '407',
                 '--out', str(out), '--kp', '-2:-0.2', '--ki=-0.2:-0.01', '--laps', '1',
                 '--best', '5', '--chunk', '20'])
    assert code == 0
    assert 'Pareto' in capsys.readouterr().out
    expected = ['samples.csv', 'best.csv', 'pareto.csv', 'map_kp_ki_std.png', 'map_kp_kd_std.png',
                'map_kp_ki_hydraulic.png', 'map_kp_kd_hydraulic.png',
                'map_kp_ki_hydraulic_std.png', 'pareto.png', 'montecarlo.json']
    assert sorted(os.listdir(out)) == sorted(expected)  # no temp files left
    assert not [p for p in os.listdir(tmp_path) if p.startswith('.')]
    for name in expected[3:-1]:
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    columns = ['index', 'kp_kg_k_s', 'ki_kg_k_s2', 'kd_kg_k', *METRIC_KEYS, 'lap_change_k',
               'periodic', 'score']
    samples = read_csv(out / 'samples.csv')
    assert len(samples) == 48 and list(samples[0]) == columns
    kp = np.array([float(r['kp_kg_k_s']) for r in samples])
    ki = np.array([float(r['ki_kg_k_s2']) for r in samples])
    kd = np.array([float(r['kd_kg_k']) for r in samples])
    assert kp.min() >= -2 and kp.max() <= -0.2 and ki.min() >= -0.2 and ki.max() <= -0.01
    assert kd.min() >= -2 and kd.max() <= 0  # default range
    std = np.array([float(r['std_temperature_k']) for r in samples])
    power = np.array([float(r['mean_hydraulic_power_w']) for r in samples])
    best = read_csv(out / 'best.csv')
    assert list(best[0]) == ['ranking', 'rank', *columns]
    by_std = [r for r in best if r['ranking'] == 'std']
    by_score = [r for r in best if r['ranking'] == 'score']
    assert len(by_std) == len(by_score) == 5
    assert float(by_std[0]['std_temperature_k']) == pytest.approx(std.min())
    assert float(by_score[0]['score']) == pytest.approx(min(float(r['score']) for r in samples))
    pareto = read_csv(out / 'pareto.csv')
    front = montecarlo.pareto_front(std, power)
    assert [int(r['index']) for r in pareto] == list(front)
    # the set of the lowest std is on the front; no sample dominates a front point
    assert int(pareto[0]['index']) == int(np.argmin(std))
    for r in pareto:
        s, p = float(r['std_temperature_k']), float(r['mean_hydraulic_power_w'])
        assert not np.any((std < s) & (power <= p) | (std <= s) & (power < p))
    # rerun into the existing directory replaces the files, same seed -> same samples
    assert main(['montecarlo', '--samples', '48', '--seed', '3', '--target', '407', '--out',
                 str(out),
                 '--kp', '-2:-0.2', '--ki=-0.2:-0.01', '--laps', '1', '--json']) == 0
    assert read_csv(out / 'samples.csv') == samples


def test_sweep_cli_csv_and_plot(tmp_path, capsys):
    csv_path, png = tmp_path / 'sweep.csv', tmp_path / 'sweep.png'
    code = main(['sweep', '--strategy', 'ff_pid', '--targets', '390:420:10', '--laps', '1',
                 '--csv', str(csv_path), '--plot', str(png), '--target-coasting-offset', '5'])
    assert code == 0
    text = capsys.readouterr().out
    assert 'feasible mean-temperature range' in text and 'std <= 6 K' in text
    rows = read_csv(csv_path)
    assert [float(r['target_k']) for r in rows] == [390, 400, 410, 420]
    assert [float(r['target_coasting_k']) for r in rows] == [395, 405, 415, 425]
    assert {'heat_saving_kw', *METRIC_KEYS} <= set(rows[0])
    assert png.read_bytes()[:4] == b'\x89PNG'
    assert sorted(os.listdir(tmp_path)) == ['sweep.csv', 'sweep.png']


@pytest.mark.parametrize('argv', [
    ['sweep', '--strategy', 'pid', '--targets', '400:390:5'],
    ['sweep', '--strategy', 'pid', '--targets', '380:470'],
    ['sweep', '--strategy', 'pid', '--targets', '380:470:0'],
    ['sweep', '--strategy', 'pid', '--targets', '100:120:5'],
    ['sweep', '--strategy', 'pid', '--targets', '400:410:5', '--std-limit', '0'],
    ['sweep', '--strategy', 'pid', '--targets', '400:410:5', '--laps', '0'],
    ['sweep', '--strategy', 'pid', '--targets', '400:410:5', '--config', '/nonexistent.yaml'],
    ['montecarlo', '--samples', '8', '--target', '407', '--out', 'OUT', '--kp', '0:1'],
    ['montecarlo', '--samples', '8', '--target', '407', '--out', 'OUT', '--kp', '-1:-2'],
    ['montecarlo', '--samples', '8', '--target', '407', '--out', 'OUT', '--ki', '-0.1'],
    ['montecarlo', '--samples', '0', '--target', '407', '--out', 'OUT'],
    ['montecarlo', '--samples', '8', '--seed', '-1', '--target', '407', '--out', 'OUT'],
    ['montecarlo', '--samples', '8', '--target', '1500', '--out', 'OUT'],
    ['montecarlo', '--samples', '8', '--target', '407', '--out', 'OUT', '--dt', '0'],
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv):
    argv = [str(tmp_path / 'mc') if a == 'OUT' else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('thermal-mgmt ') and 'error' in err and '\n' not in err, err
    assert os.listdir(tmp_path) == []  # nothing written, not even half


@pytest.mark.slow
@pytest.mark.parametrize('sampler', montecarlo.SAMPLERS)
def test_samplers_equal_scipy_qmc_bit_for_bit(sampler):
    """samples.csv of a seed is what scipy.stats.qmc gave before `sampling` replaced it."""
    import warnings

    from scipy.stats import qmc
    ranges = {'kp': (-3.0, -0.5), 'ki': (-0.3, -0.01), 'kd': (-2.0, 0.0)}
    for seed in (0, 3, 7, 2 ** 31 + 5):
        for samples in (1, 2, 3, 48, 1000, 10_000):
            if sampler == 'sobol':
                with warnings.catch_warnings():   # scipy: n not a power of 2
                    warnings.simplefilter('ignore', UserWarning)
                    unit = qmc.Sobol(d=3, scramble=True, rng=seed).random(samples)
            else:
                unit = qmc.LatinHypercube(d=3, rng=seed).random(samples)
            expected = qmc.scale(unit, *zip(*(ranges[g] for g in montecarlo.GAINS)))
            np.testing.assert_array_equal(montecarlo.sample_gains(samples, seed, ranges, sampler),
                                          expected)


@pytest.mark.slow
def test_monte_carlo_process_loads_no_scipy_linalg():
    """numba's BLAS probe would import scipy.linalg at the first call (0.2-0.3 s of start-up).

    (`import numba` itself imports the top of scipy, to check its version.)
    """
    code = ('import sys\n'
            'from thermal_mgmt import paths\n'
            'from thermal_mgmt.studies import montecarlo\n'
            'from thermal_mgmt.model.lap import load_lap\n'
            'from thermal_mgmt.model.params import load_config\n'
            'from thermal_mgmt.model.simulate import Simulator\n'
            'sim = Simulator(load_config(paths.default_config_path()),\n'
            '                load_lap(paths.default_lap_path()), laps=1)\n'
            'gains = montecarlo.sample_gains(8, 0, montecarlo.DEFAULT_RANGES)\n'
            'assert montecarlo.run_gain_sets(sim, "pid", gains, 407.0).shape[0] == 8\n'
            'print(sorted(m for m in sys.modules if m.startswith("scipy.linalg")))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == '[]', out.stdout


@pytest.mark.slow
@pytest.mark.parametrize('failing_first', [False, True])   # in a forked drawer, or not
def test_figure_workers_report_a_failed_figure_and_end(tmp_path, failing_first):
    from thermal_mgmt.plots.workers import FigureWorkers
    calls = [('plot_pareto', (np.ones((3, len(montecarlo.MC_KEYS))), montecarlo.MC_KEYS, [0],
                              TARGET_K, str(tmp_path / 'pareto.png'))),
             ('no_such_figure', ())]
    with FigureWorkers() as workers:
        child = workers._child
        workers.send(calls[::-1] if failing_first else calls)
        with pytest.raises(RuntimeError, match='no_such_figure'):
            workers.results()
    assert child.poll() is not None
    with pytest.raises(ProcessLookupError):   # its drawers ended with it
        os.killpg(child.pid, 0)
    assert (tmp_path / 'pareto.png').read_bytes()[:4] == b'\x89PNG'
