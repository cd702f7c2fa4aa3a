"""Woschni single-zone cycle: correlation, cycle physics, CCV, derived maps against the config."""
import importlib.util
import pathlib

import numpy as np
import pytest

from thermal_mgmt.model import woschni
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path

pytestmark = pytest.mark.slow

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def config_maps():
    return load_config(default_config_path()).combustion


@pytest.fixture(scope='module')
def maps(config_maps):
    return woschni.derive_maps(np.asarray(config_maps.speed_rpm), n_cycles=60, seed=7,
                               step_deg=1.0)


def test_woschni_correlation_at_a_textbook_point():
    """B = 0.1 m, p = 50 bar, T = 1500 K, w = 20 m/s.

    3.26 * 1.585 * 910.9 * 0.017905 * 10.99 = 925.5 W/(m^2 K).
    """
    assert woschni.woschni_htc_w_m2_k(0.1, 50e5, 1500.0, 20.0) == pytest.approx(925.5, rel=1e-3)
    # w = C1 c_m when motored (p = p_mot); the combustion term adds
    # C2 V_d T_r/(p_r V_r) (p - p_mot)
    assert woschni.woschni_velocity_m_s(2.28, 10.0, 30e5, 30e5, 5e-4, 350.0, 2e5, 5.5e-4,
                                        3.24e-3) == pytest.approx(22.8)
    added = 3.24e-3 * 5e-4 * 350.0 / (2e5 * 5.5e-4) * 20e5
    assert woschni.woschni_velocity_m_s(2.28, 10.0, 50e5, 30e5, 5e-4, 350.0, 2e5, 5.5e-4,
                                        3.24e-3) == \
        pytest.approx(22.8 + added)


def test_geometry_and_wiebe():
    geo = woschni.EngineGeometry()
    assert geo.volume_m3(0.0) == pytest.approx(geo.clearance_m3)
    assert geo.volume_m3(180.0) / geo.volume_m3(0.0) == pytest.approx(geo.compression_ratio)
    theta = np.linspace(-180.0, 180.0, 20001)
    assert np.trapezoid(geo.dvolume_m3_deg(theta[theta <= 0]),
                        theta[theta <= 0]) == pytest.approx(-geo.displacement_m3, rel=1e-6)
    assert woschni.wiebe_fraction(-12.0 + 200.0, -12.0, 55.0) == pytest.approx(1.0, abs=1e-9)
    assert np.trapezoid(woschni.wiebe_rate_per_deg(theta, -12.0, 55.0),
                        theta) == pytest.approx(1.0, rel=1e-4)


def test_motored_cycle_is_polytropic():
    """Coasting (motored, throttled): peak p = p_ivc (V_ivc/V_c)^n, n ~1.3, just before TDC."""
    geo = woschni.EngineGeometry()
    state = woschni.coasting_state()
    cyc = woschni.simulate_cycles([6000.0], state, geo, n_cycles=1, cyclic_variation=False)
    p = cyc.pressure_pa[0, 0]
    p_ivc = p[np.argmin(np.abs(cyc.theta_deg - state.ivc_deg))]
    exponent = np.log(p.max() / p_ivc) / np.log(geo.volume_m3(state.ivc_deg) / geo.clearance_m3)
    assert 1.30 < exponent < 1.37
    # heat loss moves the motored peak before TDC
    assert -3.0 <= cyc.theta_deg[np.argmax(p)] <= 0.0
    assert p_ivc == pytest.approx(state.intake_pressure_pa)
    assert cyc.heat_release_j.max() == 0.0


def test_first_law_closes_over_the_closed_cycle():
    """Q_release - Q_wall - W = m (u(T_evo) - u(T_ivc)), u = int R/(gamma(T)-1) dT, to 0.01 % Q."""
    geo, state, speed = woschni.EngineGeometry(), woschni.full_load_state(), 7000.0
    cyc = woschni.simulate_cycles([speed], state, geo, n_cycles=1, cyclic_variation=False,
                                  step_deg=0.25)
    theta = cyc.theta_deg
    closed = (theta >= state.ivc_deg) & (theta <= state.evo_deg)
    th, p = theta[closed], cyc.pressure_pa[0, 0, closed]
    t, h = cyc.temperature_k[0, 0, closed], cyc.htc_w_m2_k[0, 0, closed]
    mass = p[0] * geo.volume_m3(th[0]) / (woschni.GAS_CONSTANT_J_KG_K * t[0])
    work = np.trapezoid(p * geo.dvolume_m3_deg(th), th)
    wall = np.trapezoid(h * geo.wall_area_m2(th) * (t - state.wall_temperature_k), th)
    wall /= 6.0 * speed
    b = 8.13e-5
    u = lambda temp: -woschni.GAS_CONSTANT_J_KG_K / b * np.log(0.392 - b * temp)  # noqa: E731
    heat = cyc.heat_release_j[0, 0]
    assert heat - wall - work == pytest.approx(mass * (u(t[-1]) - u(t[0])), abs=1e-4 * heat)
    otto = 1.0 - geo.compression_ratio ** (1.0 - 1.3)
    assert 0.30 < work / heat < otto       # indicated efficiency of the closed part
    assert 0.04 < wall / heat < 0.20       # wall heat share of a race SI engine
    assert 80e5 < p.max() < 150e5 and 2300.0 < t.max() < 2800.0


def test_full_load_scales_close_to_n08(maps, config_maps):
    """Firing n^0.70, not 0.8 (Woschni's combustion term does not scale with c_m); coasting 0.8."""
    speeds = np.asarray(config_maps.speed_rpm)
    assert 0.65 < woschni.speed_exponent(speeds, maps.full_load_htc_w_m2_k) < 0.75
    assert woschni.speed_exponent(speeds, maps.coasting_htc_w_m2_k) == pytest.approx(0.80,
                                                                                     abs=0.01)
    assert np.all(np.diff(maps.full_load_htc_w_m2_k) > 0)


def test_cycle_to_cycle_variation_is_real_and_seeded(config_maps):
    speeds = [5000.0, 9000.0]
    a = woschni.derive_maps(speeds, n_cycles=30, seed=11, step_deg=1.0)
    b = woschni.derive_maps(speeds, n_cycles=30, seed=11, step_deg=1.0)
    c = woschni.derive_maps(speeds, n_cycles=30, seed=12, step_deg=1.0)
    assert np.all(a.full_load_spread_w_m2_k > 0.005 * a.full_load_htc_w_m2_k)
    assert np.all(a.coasting_spread_w_m2_k > 0)
    np.testing.assert_array_equal(a.full_load.cycle_mean_htc_w_m2_k,
                                  b.full_load.cycle_mean_htc_w_m2_k)
    assert not np.array_equal(a.full_load.cycle_mean_htc_w_m2_k, c.full_load.cycle_mean_htc_w_m2_k)
    peak = a.full_load.peak_pressure_pa
    cov = peak.std(axis=-1) / peak.mean(axis=-1)
    assert np.all((0.03 < cov) & (cov < 0.15))


def test_derived_maps_land_on_config(maps, config_maps):
    """The config maps are the derived ones (200 cycles, 0.5 deg) x one HTC scale for both states.

    Re-derived here with fewer cycles and a coarser step, they land within 2 % (HTC, after the
    one scale) and 1.5 % (ACT) of the config.
    """
    full_scale = woschni.scale_factor(maps.full_load_htc_w_m2_k, config_maps.full_load_htc_w_m2_k)
    coast_scale = woschni.scale_factor(maps.coasting_htc_w_m2_k, config_maps.coasting_htc_w_m2_k)
    # one factor for both load states (the calibration fitted one HTC scale, not two)
    assert full_scale == pytest.approx(coast_scale, rel=0.02)
    assert np.max(np.abs(woschni.shape_deviation(maps.full_load_htc_w_m2_k,
                                                 config_maps.full_load_htc_w_m2_k))) < 0.02
    assert np.max(np.abs(woschni.shape_deviation(maps.coasting_htc_w_m2_k,
                                                 config_maps.coasting_htc_w_m2_k))) < 0.02
    np.testing.assert_allclose(maps.full_load_act_k, config_maps.full_load_act_k, rtol=0.015)
    np.testing.assert_allclose(maps.coasting_act_k, config_maps.coasting_act_k, rtol=0.015)
    ratio = maps.coasting_htc_w_m2_k / maps.full_load_htc_w_m2_k
    cfg_ratio = (np.asarray(config_maps.coasting_htc_w_m2_k)
                 / np.asarray(config_maps.full_load_htc_w_m2_k))
    np.testing.assert_allclose(ratio, cfg_ratio, rtol=0.03)


def test_tool_prints_and_plots(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location('woschni_maps',
                                                  ROOT / 'tools' / 'woschni_maps.py')
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    png = tmp_path / 'maps.png'
    assert tool.main(['--cycles', '10', '--step', '1.0', '--plot', str(png)]) == 0
    out = capsys.readouterr().out
    assert 'scale factor' in out and 'coasting/firing' in out and '10000' in out
    assert png.stat().st_size > 10_000
