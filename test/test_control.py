"""The control laws as a controls engineer checks them (docs/control.md): the start is forgotten,
anti-windup keeps integral action inside the limits, a switch hands over every term continuously,
the water side reports its margin to boiling.
"""
import dataclasses
import itertools

import numpy as np
import pytest

from thermal_mgmt import paths
from thermal_mgmt.control.schedule import Switch, SwitchSchedule, parse_switch, switch_step
from thermal_mgmt.errors import UserError
from thermal_mgmt.model import physics
from thermal_mgmt.model.lap import Lap, load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.pid import start_bias
from thermal_mgmt.model.simulate import PERIODIC_TOLERANCE_K, Simulator
from thermal_mgmt.studies import anticyclical, montecarlo

LAP_CHANGE = montecarlo.MC_KEYS.index('lap_change_k')


def generated_lap(segments, sample_s=0.1):
    """A lap of (full-load s, coasting s, corner rpm, straight-end rpm) segments, linear ramps."""
    speeds, loads = [], []
    for full_s, coast_s, low, high in segments:
        n_full, n_coast = round(full_s / sample_s), round(coast_s / sample_s)
        speeds += list(np.linspace(low, high, n_full, endpoint=False)) + list(
            np.linspace(high, low, n_coast, endpoint=False))
        loads += [True] * n_full + [False] * n_coast
    speeds.append(speeds[0])
    loads.append(loads[0])
    return Lap(np.arange(len(speeds)) * sample_s, np.array(speeds), np.array(loads, dtype=bool),
               source='<generated>')


LAPS = {
    'shipped': load_lap(paths.default_lap_path()),
    'long straights': generated_lap([(28.0, 5.0, 5000, 9000), (22.0, 4.5, 5500, 9000),
                                     (30.0, 5.5, 4800, 9000)]),
    'twisty': generated_lap([(3.5, 3.4, 4500, 7500), (4.2, 3.6, 5000, 7800)] * 7),
}


@pytest.fixture(scope='module')
def config():
    return load_config(paths.default_config_path())


# ----------------------------------------------------------------------------- the start
GRID = np.array([(-1.4, -0.05, -1.0)] + list(itertools.product(
    (montecarlo.DEFAULT_RANGES['kp'][0], -0.6, montecarlo.DEFAULT_RANGES['kp'][1]),
    (0.0, -0.01, montecarlo.DEFAULT_RANGES['ki'][0]),
    (montecarlo.DEFAULT_RANGES['kd'][0], montecarlo.DEFAULT_RANGES['kd'][1]))))


@pytest.mark.parametrize('mode', ['none', 'conditional', 'back_calculation'])
def test_metrics_do_not_depend_on_the_initial_temperature(config, mode):
    """Every periodic run gives the same metrics within 0.1 K from a head at 390 K or 420 K;
    the runs that do not are flagged non-periodic; kI = 0 runs are always periodic."""
    tables = []
    for initial in (390.0, 420.0):
        cfg = dataclasses.replace(config.with_pid(anti_windup=mode), engine=dataclasses.replace(
            config.engine, initial_temperature_k=initial))
        sim = Simulator(cfg, LAPS['shipped'])
        tables.append({strategy: montecarlo.run_gain_sets(sim, strategy, GRID, 407.0)
                       for strategy in ('pid', 'ff_pid')})
    for strategy in ('pid', 'ff_pid'):
        a, b = tables[0][strategy], tables[1][strategy]
        periodic = ((a[:, LAP_CHANGE] <= PERIODIC_TOLERANCE_K)
                    & (b[:, LAP_CHANGE] <= PERIODIC_TOLERANCE_K))
        difference = np.abs(a - b)[:, :4].max(axis=1)   # mean, std, min, max temperature
        worst = GRID[periodic][difference[periodic] > 0.1]
        assert np.all(difference[periodic] <= 0.1), (strategy, worst)
        p_only = GRID[:, 1] == 0.0
        assert np.all(periodic[p_only]), (strategy, GRID[p_only & ~periodic])
        assert np.all(difference[p_only] <= 0.1)


def test_p_only_controller_has_its_documented_bias(config):
    """kI = 0: u = m_0 + kP e + kD d (pid) and u = FF + kP e + kD d (ff_pid), from the start."""
    pid = config.with_pid(ki_kg_k_s2=0.0).control.pid
    m0 = config.initial_flow_kg_s
    for strategy, bias in (('pid', m0), ('ff_pid', 0.0)):
        assert start_bias(strategy == 'ff_pid', m0) == bias
        sim = Simulator(config, LAPS['twisty'], laps=1)
        result = sim.run_switched(SwitchSchedule(strategy, [], sim.dt_s), pid_params=pid)
        s = result.run_series
        assert np.all(s[f'{strategy}_i_kg_s'] == bias)
        expected = np.clip(bias + s[f'{strategy}_ff_kg_s'] + s[f'{strategy}_p_kg_s']
                           + s[f'{strategy}_d_kg_s'], 0.25, 4.5)
        np.testing.assert_allclose(s['command_kg_s'], expected, atol=1e-12)
        assert s[f'{strategy}_d_kg_s'][0] == 0.0   # no derivative history at the start


def test_a_run_that_is_not_periodic_says_so(config):
    """No anti-windup and an infeasible coasting target: the integral winds, 3 laps != 6 laps."""
    cfg = config.with_pid(anti_windup='none')
    three = Simulator(cfg, LAPS['shipped'], laps=3).run('pid', 380.0, 400.0)
    six = Simulator(cfg, LAPS['shipped'], laps=6).run('pid', 380.0, 400.0)
    assert not three.periodic and three.lap_change_k > PERIODIC_TOLERANCE_K
    assert abs(three.metrics['std_temperature_k'] - six.metrics['std_temperature_k']) > 0.5
    one = Simulator(cfg, LAPS['shipped'], laps=1).run('pid', 407.0)
    assert one.lap_change_k is None and not one.periodic


# ----------------------------------------------------------------------------- anti-windup
@pytest.mark.parametrize('lap_name', list(LAPS))
def test_anti_windup_keeps_integral_action_inside_the_limits(config, lap_name):
    """Inside the flow limits the mean error is within 0.5 K (conditional, back-calculation);
    without anti-windup the lap mean equals the time-weighted target within 0.05 K."""
    for mode, strategy, (target, coasting) in itertools.product(
            ('none', 'conditional', 'back_calculation'), ('pid', 'ff_pid'),
            ((410.0, 410.0), (410.0, 420.0))):
        sim = Simulator(config.with_pid(anti_windup=mode), LAPS[lap_name])
        result = sim.run(strategy, target, coasting)
        s = result.series
        error = s['target_k'] - s['temperature_k']
        if mode == 'none':
            assert abs(error.mean()) <= 0.05, (mode, strategy, coasting, error.mean())
        else:
            inside = (s['command_kg_s'] > 0.25) & (s['command_kg_s'] < 4.5)
            assert inside.mean() > 0.3
            assert abs(error[inside].mean()) <= 0.5, (mode, strategy, coasting,
                                                      error[inside].mean())


# ----------------------------------------------------------------------------- switching
def test_parse_switch_and_schedule():
    assert parse_switch('20.4:pid', ('pid',)) == Switch(20.4, 'pid')
    for bad in ('20.4', 'x:pid', '-1:pid', 'nan:pid', '3:nope'):
        with pytest.raises(UserError):
            parse_switch(bad, ('pid',))
    assert switch_step(20.4, 0.01) == 2040 and switch_step(20.401, 0.01) == 2041
    schedule = SwitchSchedule('mechanical', [Switch(1.0, 'pid'), Switch(0.5, 'ff_pid')], 0.01)
    assert schedule.changes == ((50, 'ff_pid'), (100, 'pid'))
    assert [schedule.active(k) for k in (0, 49, 50, 99, 100)] == [
        'mechanical', 'mechanical', 'ff_pid', 'ff_pid', 'pid']
    with pytest.raises(UserError):
        SwitchSchedule('pid', [Switch(1.0, 'ff_pid'), Switch(0.995, 'pid')], 0.01)
    with pytest.raises(UserError):
        SwitchSchedule('pid', [Switch(5.0, 'ff_pid')], 0.01, steps=100)


def _instants(sim):
    """Switch steps at full load, coasting and two steps before a load change (lap 2)."""
    full, n = sim.full_load, sim.steps_per_lap
    changes = np.flatnonzero(full[1:] != full[:-1]) + 1
    changes = changes[(changes > n) & (changes < 2 * n)]
    middle_full = [k for k in range(n + 200, 2 * n) if full[k - 200:k + 200].all()][0]
    middle_coast = [k for k in range(n + 50, 2 * n) if not full[k - 50:k + 50].any()][0]
    return {'full load': middle_full, 'coasting': middle_coast,
            'before a load change': int(changes[0]) - 2}


@pytest.mark.slow
@pytest.mark.parametrize('incoming', ['pid', 'ff_pid'])
def test_each_term_is_continuous_at_a_switch(config, incoming):
    """Each term's change over the first step after the switch is no larger than its largest
    change over the 50 steps before it, while it tracked; the first command continues the last."""
    sim = Simulator(config.with_pid(anti_windup='conditional'), LAPS['shipped'], laps=2)
    for where, step in _instants(sim).items():
        schedule = SwitchSchedule('mechanical', [Switch(step * sim.dt_s, incoming)], sim.dt_s)
        assert schedule.changes[0][0] == step
        s = sim.run_switched(schedule).run_series
        assert s['active'][step - 1] != s['active'][step]
        for term in ('p', 'i', 'd', 'ff'):
            values = s[f'{incoming}_{term}_kg_s']
            before = np.abs(np.diff(values[step - 51:step])).max()
            after = abs(values[step] - values[step - 1])
            assert after <= before + 1e-12, (where, term, after, before)
        # first command = last applied + the change of the incoming terms + kI e dt
        terms = sum(s[f'{incoming}_{t}_kg_s'] for t in ('p', 'd', 'ff'))
        error = s['target_k'][step] - s['temperature_k'][step]
        expected = (s['command_kg_s'][step - 1] + terms[step] - terms[step - 1]
                    + config.control.pid.ki_kg_k_s2 * error * sim.dt_s)
        assert s['command_kg_s'][step] == pytest.approx(np.clip(expected, 0.25, 4.5), abs=1e-12)


@pytest.mark.slow
def test_switched_run_without_switches_is_the_compiled_run(config):
    """The Python handover loop and the numba kernel step the same laws in the same order."""
    sim = Simulator(config, LAPS['twisty'], laps=2)
    for strategy in ('mechanical', 'feedforward', 'pid', 'ff_pid'):
        compiled = sim.run(strategy, 410.0, 420.0)
        switched = sim.run_switched(SwitchSchedule(strategy, [], sim.dt_s), 410.0, 420.0,
                                    ratio=compiled.ratio_kg_s_rpm or None)
        for key in ('temperature_k', 'command_kg_s', 'flow_kg_s', 'heat_flow_w'):
            np.testing.assert_allclose(switched.series[key], compiled.series[key],
                                       rtol=1e-12, atol=1e-9)


# ----------------------------------------------------------------------------- water side
def test_saturation_temperature_against_steam_tables():
    """IAPWS-IF97: 1 atm -> 373.124 K; 1 MPa -> 453.03 K; 3.5 bar -> 412.0 K (steam tables)."""
    assert physics.saturation_temperature_k(101325.0) == pytest.approx(373.124, abs=2e-3)
    assert physics.saturation_temperature_k(1e6) == pytest.approx(453.03, abs=0.01)
    assert physics.saturation_temperature_k(3.5e5) == pytest.approx(412.01, abs=0.02)


def test_boiling_margin_and_warning(config, capsys):
    from thermal_mgmt.cli import main
    sim = Simulator(config, LAPS['shipped'])
    hot = sim.run('pid', 470.0).metrics       # 0.25 kg/s all lap: the water runs hottest
    water = sim.run('pid', 470.0).series['water_temperature_k']
    t_sat = physics.saturation_temperature_k(config.engine.coolant_pressure_pa)
    assert hot['min_boiling_margin_k'] == pytest.approx(t_sat - water.max())
    assert hot['min_boiling_margin_k'] < 0 < sim.run('pid', 407.0).metrics['min_boiling_margin_k']
    assert main(['simulate', '--strategy', 'pid', '--target', '470', '--laps', '1']) == 0
    err = capsys.readouterr().err
    assert 'saturation' in err and err.count('\n') == 1


# ----------------------------------------------------------------------------- CLI
@pytest.mark.slow
def test_simulate_switch_cli(tmp_path, capsys):
    import json

    from thermal_mgmt.cli import main
    csv_path, png = tmp_path / 'run.csv', tmp_path / 'switch.png'
    assert main(['simulate', '--strategy', 'mechanical', '--switch', '20.4:pid',
                 '--switch', '43.9:ff_pid', '--laps', '1', '--csv', str(csv_path),
                 '--switch-plot', str(png), '--json']) == 0
    payload = json.loads(capsys.readouterr().out)
    assert [s['step'] for s in payload['switches']] == [2040, 4390]
    assert payload['periodic'] is False and payload['lap_change_k'] is None
    header = csv_path.read_text().splitlines()[0].split(',')
    expected = {'active', 'pid_p_kg_s', 'ff_pid_i_kg_s', 'ff_pid_d_kg_s', 'ff_pid_ff_kg_s'}
    assert expected <= set(header)
    assert png.read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize('argv', [
    ['simulate', '--strategy', 'pid', '--switch', '20'],
    ['simulate', '--strategy', 'pid', '--switch', '20:nope'],
    ['simulate', '--strategy', 'pid', '--switch', '9999:ff_pid', '--laps', '1'],
    ['simulate', '--strategy', 'pid', '--switch-plot', 'x.png'],
    ['study', 'anticyclical', '--strategy', 'pid', '--pair', '400'],
])
def test_switch_and_study_bad_input_exit_2(argv, capsys):
    from thermal_mgmt.cli import main
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert 'error' in err and '\n' not in err, err


def test_anticyclical_study_compares_at_equal_lap_mean(config):
    sim = Simulator(config, LAPS['twisty'])
    result = anticyclical.anticyclical_study(sim, 'ff_pid', [(395.0, 415.0)])
    row = result['rows'][0]
    assert row['constant']['mean_temperature_k'] == pytest.approx(
        row['anticyclical']['mean_temperature_k'], abs=1e-3)
    assert row['std_difference_k'] == pytest.approx(
        row['anticyclical']['std_temperature_k'] - row['constant']['std_temperature_k'])


def test_paper_gains_are_not_kessler_gains(config, capsys):
    """G_c = kI (1 + T1 s)(1 + T2 s)/s rebuilt from T1, T2 gives the configured kP and kD."""
    import json

    from thermal_mgmt.cli import main
    from thermal_mgmt.model.linear import controller_time_constants, paper_point
    t1, t2 = controller_time_constants(-1.4, -0.05, -1.0)
    assert (t1, t2) == pytest.approx((27.3, 0.73), abs=0.05)   # the figures
    assert -0.05 * (t1 + t2) == pytest.approx(-1.4) and -0.05 * t1 * t2 == pytest.approx(-1.0)
    tau_e, k_se = paper_point(config, 1.2)
    e = config.engine
    alpha_w0 = e.reference_htc_w_m2_k * (1.2 / e.reference_flow_kg_s) ** 0.7
    assert tau_e == pytest.approx(e.capacity_j_m2_k / alpha_w0)
    assert k_se == pytest.approx((373.0 - 419.0) / alpha_w0 * 0.7 * 1.2 ** -0.3
                                 * e.reference_htc_w_m2_k / e.reference_flow_kg_s ** 0.7)
    assert main(['tune', '--flow', '1.2', '--paper-point', '--json']) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload['point'] == 'paper' and payload['paper']['tau_e_s'] == pytest.approx(tau_e)
    assert payload['configured_gains']['t_r2_s'] == pytest.approx(t2)
