"""Bad input: one clear line, exit 2, no traceback, nothing written half."""
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from thermal_mgmt.errors import ConfigError
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path, default_lap_path


def cli(*args):
    return subprocess.run([sys.executable, '-m', 'thermal_mgmt.cli', *args], capture_output=True,
                          text=True, timeout=120)


def _config_with(tmp_path, edit):
    params = yaml.safe_load(default_config_path().read_text())
    edit(params['/**']['ros__parameters'])
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(params))
    return path


@pytest.mark.parametrize('edit, message', [
    (lambda p: p['engine'].pop('water_wetted_area_m2'), 'missing key "water_wetted_area_m2"'),
    (lambda p: p['engine'].update(water_wetted_area_m2=-0.1),
     'water_wetted_area_m2: -0.1 must be > 0'),
    (lambda p: p['engine'].update(reynolds_exponent=0.0), 'reynolds_exponent: 0.0 must be > 0'),
    (lambda p: p['pump'].update(min_flow_kg_s=5.0),
     'min_flow_kg_s (5.0) must be below max_flow_kg_s'),
    (lambda p: p['control']['pid'].update(anti_windup='sometimes'), 'anti_windup "sometimes"'),
    (lambda p: p['control']['pid'].update(kp_kg_k_s=1.4),
     'kp_kg_k_s = 1.4 must be finite and <= 0'),
    (lambda p: p['engine'].update(typo_k=1.0), 'unknown key "typo_k"'),
    (lambda p: p['combustion'].update(coasting_act_k=[400.0]), 'coasting_act_k: must be a list'),
    (lambda p: p['combustion'].update(speed_rpm=[9000.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
     'strictly increasing'),
    (lambda p: p['engine'].update(inlet_water_temperature_k='hot'),
     "'hot' is not a finite number"),
    (lambda p: p.pop('pump'), 'missing section "pump"'),
])
def test_config_errors_name_file_and_key(tmp_path, edit, message):
    path = _config_with(tmp_path, edit)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_config_not_a_params_file(tmp_path):
    path = tmp_path / 'plain.yaml'
    path.write_text('engine: {}\n')
    with pytest.raises(ConfigError, match='expected a ROS params-file'):
        load_config(path)
    path.write_text('/**:\n  ros__parameters: [1\n')
    with pytest.raises(ConfigError, match='not valid YAML at line'):
        load_config(path)


@pytest.mark.parametrize('body, message', [
    # Line numbers are of the file: line 1 is a comment, line 2 the header.
    ('0,5000,full_load\n1,5000,full_load\n1,5100,coasting\n',
     ':5: column 1 (time_s): 1.0 does not increase'),
    ('0,5000,full_load\n1,nan,coasting\n',
     ':4: column 2 (speed_rpm): "nan" is not a finite number'),
    ('0,5000,full_load\n1,5000,braking\n', ':4: column 3 (load): "braking" is not a load state'),
    ('0,5000,full_load\n1,-3,coasting\n', ':4: column 2 (speed_rpm): "-3" must be > 0'),
    ('0,5000\n', ':3: expected 3 columns'),
    ('0.5,5000,full_load\n1,5000,coasting\n', ':3: column 1 (time_s): the lap must start at 0'),
])
def test_lap_errors_name_line_and_column(tmp_path, body, message):
    path = tmp_path / 'lap.csv'
    path.write_text('# a comment\ntime_s,speed_rpm,load\n' + body)
    with pytest.raises(ConfigError) as err:
        load_lap(path)
    assert str(err.value).startswith(f'{path}{message}')


def test_lap_header_checked(tmp_path):
    path = tmp_path / 'lap.csv'
    path.write_text('time_s,speed_rpm\n0,5000\n')
    with pytest.raises(ConfigError, match=':1: header must be "time_s,speed_rpm,load"'):
        load_lap(path)


def test_default_lap_is_valid_race_lap():
    lap = load_lap(default_lap_path())
    assert 90 <= lap.duration_s <= 120
    assert lap.full_load.any() and (~lap.full_load).any()
    assert 4000 <= lap.speed_rpm.min() and lap.speed_rpm.max() <= 10000
    assert lap.speed_rpm[0] == lap.speed_rpm[-1] and lap.full_load[0] == lap.full_load[-1]


def test_every_lap_is_the_first_bit_for_bit():
    """Step k of a later lap is step k mod n of the first (the lap player's and the offline
    loops' rule): `k * dt` wrapped by the duration rounds a few ulp off on later laps."""
    lap, dt = load_lap(default_lap_path()), 0.01
    speed, full = lap.steps(dt, laps=3)
    n = speed.size // 3
    first_speed, first_full = lap.sample(np.arange(n) * dt)
    for k in range(3):
        assert np.array_equal(speed[k * n:(k + 1) * n], first_speed)
        assert np.array_equal(full[k * n:(k + 1) * n], first_full)
    assert lap.step_samples(7 * n + 3, dt)[0] == first_speed[3]
    later = np.arange(n, 3 * n) * dt
    assert not np.array_equal(lap.sample(later)[0], np.tile(first_speed, 2))  # why the rule


@pytest.mark.parametrize('args, message', [
    (['simulate', '--strategy', 'bang_bang'], "invalid choice: 'bang_bang'"),
    (['simulate', '--strategy', 'pid', '--target', 'warm'], '"warm" is not a temperature in K'),
    (['simulate', '--strategy', 'pid', '--dt', '-0.01'],
     '--dt -0.01: the step must be in (0, 1] s'),
    (['simulate', '--strategy', 'pid', '--dt', '0.007'], 'is not a whole number of 0.007 s steps'),
    (['simulate', '--strategy', 'pid', '--kp', '2'], 'kp_kg_k_s = 2.0 must be finite and <= 0'),
    (['simulate', '--strategy', 'pid', '--lap', '/no/such/lap.csv'],
     '/no/such/lap.csv: cannot read lap file'),
    (['simulate', '--strategy', 'mechanical', '--reference-max', '300'],
     'cannot reach it within the flow limits'),
    (['tune', '--flow', '9'], '--flow 9.0: must be within the pump limits'),
])
@pytest.mark.slow
def test_cli_bad_input_is_one_line_exit_2(args, message):
    result = cli(*args)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert 'Traceback' not in result.stderr and len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_cli_bad_config_leaves_no_output(tmp_path):
    path = _config_with(tmp_path, lambda p: p['pump'].update(max_flow_kg_s=0.1))
    csv = tmp_path / 'out.csv'
    result = cli('simulate', '--strategy', 'pid', '--config', str(path), '--csv', str(csv))
    assert result.returncode == 2 and 'max_flow_kg_s' in result.stderr
    assert not csv.exists() and sorted(p.name for p in tmp_path.iterdir()) == ['bad.yaml']


@pytest.mark.slow
def test_simulate_outputs(tmp_path):
    csv, png = tmp_path / 'lap.csv', tmp_path / 'lap.png'
    result = cli('simulate', '--strategy', 'ff_pid', '--target', '407', '--csv', str(csv),
                 '--plot', str(png), '--json')
    assert result.returncode == 0, result.stderr
    payload = yaml.safe_load(result.stdout)
    header = csv.read_text().splitlines()[0].split(',')
    assert header[:5] == ['time_s', 'speed_rpm', 'full_load', 'target_k', 'temperature_k']
    # one row per control step of the lap: its duration over the config's period
    config = load_config(default_config_path())
    steps = round(load_lap(default_lap_path()).duration_s / config.control.period_s)
    series = np.genfromtxt(csv, delimiter=',', names=True)
    assert series.size == steps
    # the metrics are those of the written series (the CSV rounds to 6 digits)
    metrics = payload['metrics']
    assert metrics['mean_temperature_k'] == pytest.approx(series['temperature_k'].mean(), abs=1e-3)
    assert metrics['mean_heat_flow_kw'] == pytest.approx(series['heat_flow_w'].mean() / 1e3,
                                                         rel=1e-5)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['lap.csv', 'lap.png']
    umask = os.umask(0)
    os.umask(umask)
    assert csv.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_tune_reports_paper_and_exact():
    result = cli('tune', '--flow', '1.2', '--tau-c', '5', '--json')
    assert result.returncode == 0, result.stderr
    out = yaml.safe_load(result.stdout)
    for side in ('paper', 'exact'):
        gains = out[side]
        assert gains['ki_kg_k_s2'] < 0 and gains['kp_kg_k_s'] < 0 and gains['kd_kg_k'] < 0
        assert gains['kp_kg_k_s'] == pytest.approx(gains['ki_kg_k_s2'] * (gains['tau_e_s'] + 0.2))
        assert 1.0 / (gains['ki_kg_k_s2'] * gains['k_se_k_s_kg']) == pytest.approx(5.0)
    # tau_e at 1.2 kg/s and the lap's mean full-load speed, from the paper's equations here:
    # paper C/alpha_w0, exact C/(chi alpha_c + alpha_eff); the docs quote 1.58x and 1.85x
    config = load_config(default_config_path())
    e, c = config.engine, config.combustion
    speed = out['operating_point']['speed_rpm']
    alpha_c = np.interp(speed, c.speed_rpm, c.full_load_htc_w_m2_k)
    alpha_w0 = e.reference_htc_w_m2_k * (1.2 / e.reference_flow_kg_s) ** e.reynolds_exponent
    alpha_eff = alpha_w0 / (1 + e.water_wetted_area_m2 * alpha_w0
                            / (1.2 * e.water_heat_capacity_j_kg_k))
    capacity = e.solid_heat_capacity_j_kg_k * e.solid_density_kg_m3 * e.wall_thickness_m
    assert out['paper']['tau_e_s'] == pytest.approx(capacity / alpha_w0, rel=1e-12)
    assert out['exact']['tau_e_s'] == pytest.approx(
        capacity / (e.area_ratio_chi * alpha_c + alpha_eff), rel=1e-12)
    # the exact gain is the slope of the steady state over the flow (central difference)
    act = np.interp(speed, c.speed_rpm, c.full_load_act_k)

    def steady_k(flow):
        a_w = e.reference_htc_w_m2_k * (flow / e.reference_flow_kg_s) ** e.reynolds_exponent
        a_eff = a_w / (1 + e.water_wetted_area_m2 * a_w / (flow * e.water_heat_capacity_j_kg_k))
        gas = e.area_ratio_chi * alpha_c
        return (gas * act + a_eff * e.inlet_water_temperature_k) / (gas + a_eff)
    slope = (steady_k(1.2 + 1e-6) - steady_k(1.2 - 1e-6)) / 2e-6
    assert out['exact']['k_se_k_s_kg'] == pytest.approx(slope, rel=1e-6)
    assert out['ratio_exact_to_paper']['tau_e'] == pytest.approx(1.58, abs=0.005)
    assert out['ratio_exact_to_paper']['k_se'] == pytest.approx(1.85, abs=0.005)
