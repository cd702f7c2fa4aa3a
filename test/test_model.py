"""The pure model: physics, pump, laws, PID, and the paper's lumped-model headlines.

Each check is against a quantity computed here, independently of the code under test: an RK4
integration of the ODE, the lap's energy balance, the steady state of a constant lap, a PID step
by hand, the paper's figures.
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from thermal_mgmt.model import physics
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.metrics import heat_saving
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.pid import Pid
from thermal_mgmt.model.simulate import Simulator
from thermal_mgmt.paths import default_config_path, default_lap_path


@pytest.fixture(scope='module')
def config():
    return load_config(default_config_path())


@pytest.fixture(scope='module')
def sim(config):
    return Simulator(config, load_lap(default_lap_path()))


@pytest.fixture(scope='module')
def reference(sim):
    return sim.run('mechanical', ratio=sim.mechanical_ratio(407.0))


def test_water_heating_is_solved_exactly(config):
    """T_w = T_wi + Q/(m c_pw) and Q = A alpha_w (T - T_w) hold together, no iteration."""
    e = config.engine
    temperature, flow = 420.0, 0.6
    _, water, heat = physics.plant_step(temperature, flow, 1500.0, 1100.0, 0.01, *e.plant_args())
    assert water == pytest.approx(
        e.inlet_water_temperature_k + heat / (flow * e.water_heat_capacity_j_kg_k), rel=1e-12)
    alpha_w = physics.water_htc(flow, e.reference_htc_w_m2_k, e.reference_flow_kg_s,
                                e.reynolds_exponent)
    assert heat == pytest.approx(e.water_wetted_area_m2 * alpha_w * (temperature - water),
                                 rel=1e-12)


def test_plant_step_matches_ode_solution(config):
    """The exponential step equals a fine RK4 integration of the paper's ODE with held inputs."""
    eng = config.engine.plant_args()
    e = config.engine
    t, flow, alpha_c, act, dt = 400.0, 1.0, 1500.0, 1100.0, 0.5
    exact, _, _ = physics.plant_step(t, flow, alpha_c, act, dt, *eng)

    def rhs(temp):
        alpha_eff, _ = physics.effective_water_htc(flow, e.reference_htc_w_m2_k,
                                                   e.reference_flow_kg_s,
                                                   e.reynolds_exponent, e.water_wetted_area_m2,
                                                   e.water_heat_capacity_j_kg_k)
        return (e.area_ratio_chi * alpha_c * (act - temp)
                + alpha_eff * (e.inlet_water_temperature_k - temp)) / e.capacity_j_m2_k
    h, y = dt / 1000, t
    for _ in range(1000):
        k1 = rhs(y)
        k2 = rhs(y + h / 2 * k1)
        k3 = rhs(y + h / 2 * k2)
        k4 = rhs(y + h * k3)
        y += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert exact == pytest.approx(y, abs=1e-9)


def test_step_size_convergence(config):
    """Halving dt from 10 ms to 5 ms changes the lap std by less than 0.01 K."""
    lap = load_lap(default_lap_path())
    for strategy in ('mechanical', 'pid', 'ff_pid'):
        a = Simulator(config, lap, dt_s=0.01)
        b = Simulator(config, lap, dt_s=0.005)
        ratio = a.mechanical_ratio(407.0) if strategy == 'mechanical' else None
        std_a = a.run(strategy, ratio=ratio).metrics['std_temperature_k']
        std_b = b.run(strategy, ratio=ratio).metrics['std_temperature_k']
        assert abs(std_a - std_b) < 0.01, strategy


def test_pump_lag_and_limits(config):
    p = config.pump
    flow = physics.pump_step(1.0, 3.0, p.time_constant_s, p.time_constant_s, p.min_flow_kg_s,
                             p.max_flow_kg_s)
    assert flow == pytest.approx(3.0 - 2.0 * math.exp(-1.0))
    assert physics.pump_step(4.4, 99.0, 10.0, p.time_constant_s, p.min_flow_kg_s,
                             p.max_flow_kg_s) == pytest.approx(4.5)
    assert physics.pump_step(0.3, -5.0, 10.0, p.time_constant_s, p.min_flow_kg_s,
                             p.max_flow_kg_s) == pytest.approx(0.25)


def test_feedforward_law(config):
    e, p = config.engine, config.pump
    args = (e.area_ratio_chi, e.reference_htc_w_m2_k, e.reference_flow_kg_s, e.reynolds_exponent,
            e.inlet_water_temperature_k, p.min_flow_kg_s, p.max_flow_kg_s)
    target = 410.0
    flow = physics.feedforward_flow(1500.0, 1100.0, target, *args)
    # Steady state of the paper's ODE with T_w = T_wi at that flow holds the target.
    alpha_w = physics.water_htc(flow, e.reference_htc_w_m2_k, e.reference_flow_kg_s,
                                e.reynolds_exponent)
    balance = (e.area_ratio_chi * 1500.0 * (1100.0 - target)
               + alpha_w * (e.inlet_water_temperature_k - target))
    assert p.min_flow_kg_s < flow < p.max_flow_kg_s
    assert balance == pytest.approx(0.0, abs=1e-6 * alpha_w * target)
    # Coasting below the target, or a target under the inlet water: minimum flow.
    assert physics.feedforward_flow(400.0, 400.0, target, *args) == p.min_flow_kg_s
    assert physics.feedforward_flow(1500.0, 1100.0, e.inlet_water_temperature_k - 1,
                                    *args) == p.min_flow_kg_s
    assert physics.feedforward_flow(5e5, 1100.0, target, *args) == p.max_flow_kg_s


def _pid(config, **changes):
    params = config.with_pid(**changes).control.pid if changes else config.control.pid
    return Pid(params, config.pump.min_flow_kg_s, config.pump.max_flow_kg_s)


def test_pid_sign_and_terms(config):
    pid = _pid(config)
    pid.start(1.0)
    assert pid.update(407.0, 407.0, 0.01) == pytest.approx(1.0)  # the bias at zero error
    hot = pid.update(407.0, 410.0, 0.01)
    assert hot > 1.0  # hotter than the target: more flow
    p, i, d = pid.components
    assert p == pytest.approx(-1.4 * (407.0 - 410.0))
    assert d > 0  # rising temperature: derivative on the measurement adds flow


def test_pid_two_steps_by_hand(config):
    """kP -1.4, kI -0.05, kD -1.0, filter 0.05 s, dt 0.01 s, started with a bias of 1 kg/s.

    Step 0, T 407 K at the target, no history: P = 0, D = 0, I = 1.
    Step 1, T 407 -> 407.01 K: error -0.01 K, P = 0.014; raw derivative of -T: -1 K/s, filtered
    -1 * 0.01/0.06 = -1/6, D = 1/6; I = 1 + (-0.05)(-0.01)(0.01) = 1.000005.
    Step 2, T held: raw 0, filtered -1/6 * (1 - 1/6) = -5/36, D = 5/36; I = 1.00001.
    """
    pid = _pid(config)
    pid.start(1.0)
    assert pid.update(407.0, 407.0, 0.01) == pytest.approx(1.0, abs=1e-12)
    assert pid.update(407.0, 407.01, 0.01) == pytest.approx(0.014 + 1.000005 + 1 / 6, abs=1e-12)
    assert pid.update(407.0, 407.01, 0.01) == pytest.approx(0.014 + 1.00001 + 5 / 36, abs=1e-12)


@pytest.mark.parametrize('mode', ['none', 'conditional', 'back_calculation'])
def test_anti_windup_modes(config, mode):
    """Held hot for 60 s then at target: without anti-windup the integral runs away."""
    pid = _pid(config, anti_windup=mode)
    pid.start(2.0)
    for _ in range(6000):
        out = pid.update(407.0, 420.0, 0.01)
        assert out == 4.5
    recovery = [pid.update(407.0, 400.0, 0.01) for _ in range(200)]
    if mode == 'none':
        assert pid.integral_kg_s > 40 and recovery[-1] == 4.5
    else:
        assert pid.integral_kg_s < 10 and recovery[-1] < 4.5


def test_pid_rejects_bad_input_and_keeps_state(config):
    pid = _pid(config)
    pid.start(1.5)
    state = pid.integral_kg_s
    for bad in ((407.0, math.nan, 0.01), (407.0, 405.0, 0.0), (407.0, 405.0, -0.01),
                (math.inf, 405.0, 0.01), (407.0, 405.0, math.nan)):
        with pytest.raises(ValueError):
            pid.update(*bad)
    with pytest.raises(ValueError):
        pid.update(407.0, 405.0, 0.01, feedforward_kg_s=math.nan)
    assert pid.integral_kg_s == state
    assert math.isfinite(pid.update(407.0, 405.0, 0.01))


def test_track_and_take_over_by_hand(config):
    """Take-over = the last applied command + the change of P and D over one step + kI e dt."""
    pid = _pid(config)
    kp, ki, kd = -1.4, -0.05, -1.0

    def temperature(k):
        return 407.0 + 2.0 * math.sin(k * 0.01)
    for k in range(500):
        assert pid.track(1.3, 407.0, temperature(k), 0.01, feedforward_kg_s=0.4) == 1.3
    p_before, _, d_before = pid.components
    first = pid.take_over(1.3, 407.0, temperature(500), 0.01, feedforward_kg_s=0.4)
    p_after, _, d_after = pid.components
    error = 407.0 - temperature(500)
    assert p_after == pytest.approx(kp * error)
    assert p_before == pytest.approx(kp * (407.0 - temperature(499)))
    expected = 1.3 + (p_after - p_before) + (d_after - d_before) + ki * error * 0.01
    assert first == pytest.approx(expected, abs=1e-12)
    assert d_after == pytest.approx(kd * pid._filtered)
    assert abs(first - 1.3) < 0.05


def test_headline_flow_saturation(sim):
    """Without anti-windup, 380 K holds 4.5 kg/s all lap and 470 K holds 0.25 kg/s."""
    low = sim.run('pid', target_k=380.0)
    high = sim.run('pid', target_k=470.0)
    assert np.all(low.series['flow_kg_s'] == pytest.approx(4.5, abs=1e-9))
    assert np.all(high.series['flow_kg_s'] == pytest.approx(0.25, abs=1e-9))


def test_headline_mechanical_and_feedforward(sim, reference):
    """Mechanical pump at 407 K max: std 6 +/- 1 K; feed-forward at the same max below 0.6x."""
    assert reference.metrics['max_temperature_k'] == pytest.approx(407.0, abs=1e-3)
    assert reference.metrics['std_temperature_k'] == pytest.approx(6.0, abs=1.0)
    target = sim.target_for_max('feedforward', 407.0)
    ff = sim.run('feedforward', target_k=target)
    assert ff.metrics['max_temperature_k'] == pytest.approx(407.0, abs=1e-3)
    assert ff.metrics['std_temperature_k'] < 0.6 * reference.metrics['std_temperature_k']


def _gas_side_heat_kw(config, result):
    """Lap mean of the heat the combustion side puts into the head, A chi <alpha_c> (T_mod - T).

    In a periodic lap the head stores nothing net, so this equals the heat to the water. The
    maps are interpolated here from the config arrays, T by the trapezoid over each step.
    """
    e, c, s = config.engine, config.combustion, result.series
    full, speed = s['full_load'], s['speed_rpm']
    htc = np.where(full, np.interp(speed, c.speed_rpm, c.full_load_htc_w_m2_k),
                   np.interp(speed, c.speed_rpm, c.coasting_htc_w_m2_k))
    act = np.where(full, np.interp(speed, c.speed_rpm, c.full_load_act_k),
                   np.interp(speed, c.speed_rpm, c.coasting_act_k))
    temperature = s['temperature_k']
    step_mean = (temperature + np.r_[temperature[1:], temperature[0]]) / 2
    gas_side_w = e.water_wetted_area_m2 * e.area_ratio_chi * htc * (act - step_mean)
    return float(np.mean(gas_side_w)) / 1e3


@pytest.mark.parametrize('strategy, target', [('mechanical', None), ('pid', 407.0),
                                              ('pid', 470.0), ('ff_pid', 407.0)])
def test_heat_to_the_water_is_the_lap_energy_balance(config, sim, reference, strategy, target):
    """The heat the plant reports leaving to the water equals the heat the gas puts in (1e-4)."""
    result = reference if strategy == 'mechanical' else sim.run(strategy, target_k=target)
    assert result.metrics['mean_heat_flow_kw'] == pytest.approx(
        _gas_side_heat_kw(config, result), rel=1e-4)


def test_headline_heat_saving(config, sim, reference):
    """Shifting the target to 470 K saves 5 +/- 1.5 kW, 10 +/- 3 % of the heat to the water.

    The saving is checked on the energy balance (heat the gas puts in, mechanical minus 470 K),
    not on the code's own difference of means.
    """
    hot = sim.run('pid', target_k=470.0)
    kw, share = heat_saving(hot.metrics, reference.metrics)
    balance_ref = _gas_side_heat_kw(config, reference)
    balance_kw = balance_ref - _gas_side_heat_kw(config, hot)
    assert kw == pytest.approx(balance_kw, abs=0.01)
    assert share == pytest.approx(balance_kw / balance_ref, abs=0.001)
    assert balance_kw == pytest.approx(5.0, abs=1.5)
    assert balance_kw / balance_ref == pytest.approx(0.10, abs=0.03)


# --------------------------------------------------------------- the root finders, analytically
SPEED_RPM, MAX_K = 7000.0, 410.0    # a map node of the config: no interpolation


@pytest.fixture(scope='module')
def constant_lap(tmp_path_factory):
    """A lap at constant speed and full load: the last lap sits at the steady state."""
    path = tmp_path_factory.mktemp('lap') / 'constant.csv'
    path.write_text(f'time_s,speed_rpm,load\n0,{SPEED_RPM},full_load\n100,{SPEED_RPM},full_load\n')
    return load_lap(path)


def _steady_state_inputs(config):
    """(chi <alpha_c>, T_mod, alpha_w(m), alpha_eff(m)) of the constant lap (paper's eqs.)."""
    e, c = config.engine, config.combustion
    i = list(c.speed_rpm).index(SPEED_RPM)
    gas = e.area_ratio_chi * c.full_load_htc_w_m2_k[i]

    def alpha_w(flow):
        return e.reference_htc_w_m2_k * (flow / e.reference_flow_kg_s) ** e.reynolds_exponent

    def alpha_eff(flow):   # T_w = T_wi + Q/(m c_pw), Q = A alpha_w (T - T_w), solved for T_w
        return alpha_w(flow) / (1 + e.water_wetted_area_m2 * alpha_w(flow)
                                / (flow * e.water_heat_capacity_j_kg_k))
    return gas, c.full_load_act_k[i], alpha_w, alpha_eff


def _flow_for_steady_state(config, temperature_k):
    """The flow of steady state `temperature_k`: chi a_c (T_mod - T) = alpha_eff (T - T_wi)."""
    gas, act, _, alpha_eff = _steady_state_inputs(config)
    t_wi = config.engine.inlet_water_temperature_k
    needed = gas * (act - temperature_k) / (temperature_k - t_wi)
    return brentq(lambda m: alpha_eff(m) - needed, 0.01, 100.0, xtol=1e-15, rtol=1e-15)


def test_mechanical_ratio_on_a_constant_lap(config, constant_lap):
    """The ratio whose lap maximum is 410 K: the steady-state flow over the speed."""
    flow = _flow_for_steady_state(config, MAX_K)
    assert config.pump.min_flow_kg_s < flow < config.pump.max_flow_kg_s
    ratio = Simulator(config, constant_lap).mechanical_ratio(MAX_K)
    assert ratio == pytest.approx(flow / SPEED_RPM, rel=1e-7)


def test_feedforward_target_for_max_on_a_constant_lap(config, constant_lap):
    """The feed-forward target whose maximum is 410 K: the target at which the law, neglecting
    the water heating (T_w = T_wi), asks for the flow whose true steady state is 410 K."""
    flow = _flow_for_steady_state(config, MAX_K)
    gas, act, alpha_w, _ = _steady_state_inputs(config)
    t_wi = config.engine.inlet_water_temperature_k
    target = (gas * act + alpha_w(flow) * t_wi) / (gas + alpha_w(flow))
    assert target < MAX_K       # the law's bias: the head runs hotter than its target
    found = Simulator(config, constant_lap).target_for_max('feedforward', MAX_K)
    assert found == pytest.approx(target, abs=1e-5)


def test_anticyclical_target_raises_coasting_temperature(sim):
    flat = sim.run('pid', target_k=407.0)
    anti = sim.run('pid', target_k=407.0, target_coasting_k=420.0)
    coasting = ~flat.series['full_load']
    hot, cool = anti.series['temperature_k'][coasting], flat.series['temperature_k'][coasting]
    assert hot.mean() > cool.mean()
    assert np.all(anti.series['target_k'][coasting] == 420.0)


def test_mechanical_flow_is_proportional_to_speed(sim, reference):
    ratio = reference.ratio_kg_s_rpm
    command = reference.series['command_kg_s']
    assert np.allclose(command, ratio * reference.series['speed_rpm'])



def test_periodic_steady_state(config):
    """Two warm-up laps: a fourth lap changes the metrics by less than 0.01 K."""
    lap = load_lap(default_lap_path())
    three = Simulator(config, lap, laps=3).run('ff_pid').metrics
    four = Simulator(config, lap, laps=4).run('ff_pid').metrics
    assert abs(three['mean_temperature_k'] - four['mean_temperature_k']) < 0.01
    assert abs(three['std_temperature_k'] - four['std_temperature_k']) < 0.01


# ----------------------------------------------------------------------------- vector_math
def _ulps(got, expected):
    return np.max(np.abs(got - expected) / (np.abs(expected) * np.finfo(float).eps))


@pytest.fixture(scope='module')
def vector_loops():
    """The Monte Carlo's exp, log, power and water HTC in numba loops over arrays."""
    from numba import njit

    from thermal_mgmt.model import kernel, vector_math

    def loop(function):
        @njit(error_model='numpy')
        def run(x, y):
            out = np.empty_like(x)
            for i in range(x.size):
                out[i] = function(x[i], y)
            return out
        return run
    return {
        'exp': loop(njit(lambda x, _: vector_math.exp(x))),
        'log': loop(njit(lambda x, _: vector_math.log(x))),
        'power': loop(vector_math.power),
        'water_htc': loop(njit(lambda m, n: kernel._water_htc_vector(m, 16120.0, 1.2, n))),
    }


@pytest.mark.slow
def test_vector_exp_and_log_equal_libm_to_2_ulp(vector_loops):
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-700, 700, 100_000), rng.uniform(-1, 1, 50_000),
                        rng.uniform(-1e-3, 1e-3, 10_000), [0.0, -1e-300, 1e-300]])
    assert _ulps(vector_loops['exp'](x, 0.0), np.array([math.exp(v) for v in x])) <= 2.0
    x = np.concatenate([np.exp(rng.uniform(-700, 700, 100_000)), rng.uniform(0.5, 2.0, 50_000),
                        1.0 + rng.uniform(-1e-6, 1e-6, 10_000)])
    expected = np.array([math.log(v) for v in x])
    scale = np.maximum(np.abs(expected), 1.0)     # absolute near x = 1, where ln x -> 0
    assert np.max(np.abs(vector_loops['log'](x, 0.0) - expected) / scale) <= 2.0 * 2.0 ** -52
    assert vector_loops['log'](np.array([1.0]), 0.0)[0] == 0.0


@pytest.mark.parametrize('exponent', [0.5, 0.7, 0.8, 1.0])   # Reynolds exponents
def test_vector_power_and_water_htc_equal_libm_to_4_ulp(vector_loops, exponent):
    """The Monte Carlo's water HTC is physics.water_htc to rounding, over every flow."""
    flow = np.random.default_rng(2).uniform(0.01, 20.0, 100_000)
    assert _ulps(vector_loops['power'](flow, exponent), flow ** exponent) <= 4.0
    expected = np.array([physics.water_htc(m, 16120.0, 1.2, exponent) for m in flow])
    assert _ulps(vector_loops['water_htc'](flow, exponent), expected) <= 4.0
