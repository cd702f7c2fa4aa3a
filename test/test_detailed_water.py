"""The water side's correlations against the field's libraries (ht, fluids, iapws)."""
import numpy as np
import pytest
from fluids.friction import Prandtl_von_Karman_Nikuradse, friction_laminar
from ht.conv_internal import laminar_entry_thermal_Hausen, turbulent_Gnielinski
from iapws import IAPWS97
from scipy.optimize import brentq

from thermal_mgmt.model.detailed import water

RE = np.geomspace(100.0, 5e6, 400)
PR = (0.8, 1.6, 3.0, 7.0)


@pytest.mark.parametrize('pr', PR)
def test_nusselt_is_the_libraries_correlation(pr):
    """Laminar: Hausen (ht); turbulent: Gnielinski with the same fd (ht); to 1e-9."""
    for re in RE:
        nu = water.nusselt(re, pr, 0.2)
        if re <= water.LAMINAR_RE:
            expected = laminar_entry_thermal_Hausen(re, pr, 1.0, 0.2)
        elif re >= water.TURBULENT_RE:
            expected = turbulent_Gnielinski(re, pr, water.friction_filonenko(re))
        else:
            continue
        assert nu == pytest.approx(expected, rel=1e-9), re


def test_blend_is_continuous_and_between_its_ends():
    lam = laminar_entry_thermal_Hausen(water.LAMINAR_RE, 1.6, 1.0, 0.2)
    turb = turbulent_Gnielinski(water.TURBULENT_RE, 1.6,
                                water.friction_filonenko(water.TURBULENT_RE))
    for re in np.linspace(water.LAMINAR_RE, water.TURBULENT_RE, 50):
        assert min(lam, turb) - 1e-9 <= water.nusselt(re, 1.6, 0.2) <= max(lam, turb) + 1e-9
    assert water.nusselt(water.LAMINAR_RE, 1.6, 0.2) == pytest.approx(lam, rel=1e-12)
    assert water.nusselt(water.TURBULENT_RE, 1.6, 0.2) == pytest.approx(turb, rel=1e-12)


def test_friction_against_fluids():
    """Laminar 64/Re exactly (fluids); Filonenko within 4 % of the smooth-pipe law from 4000."""
    for re in RE:
        if re <= water.LAMINAR_RE:
            assert water.friction(re) == pytest.approx(friction_laminar(re), rel=1e-12)
        elif re >= water.TURBULENT_RE:
            assert water.friction(re) == pytest.approx(Prandtl_von_Karman_Nikuradse(re),
                                                       rel=0.04 if re < 1e4 else 0.02)


def test_properties_against_iapws():
    temps, rho, mu, k, cp = water.property_table(350000.0)
    rng = np.random.default_rng(1)
    for t in rng.uniform(290.0, 410.0, 40):
        state = IAPWS97(T=t, P=0.35)
        for table, value in ((rho, state.rho), (mu, state.mu), (k, state.k),
                             (cp, state.cp * 1e3)):
            got = water.lookup(temps[0], water.PROPERTY_STEP_K, table, t)
            assert got == pytest.approx(value, rel=5e-5)
    assert water.saturation_temperature_k(350000.0) == pytest.approx(
        IAPWS97(P=0.35, x=0.0).T, abs=1e-9)


BRANCHES = (np.array([1.9e-3, np.pi * 0.004 ** 2 / 4, 6.6e-4]), np.array([0.0228, 0.004, 0.0147]),
            np.array([0.4, 0.06, 0.4]), np.array([2.0, 1.5, 4.0]), np.array([1.0, 4.0, 1.0]))


@pytest.mark.parametrize('total', (0.25, 0.5, 1.2, 3.0, 4.5))
def test_split_has_equal_pressure_drops(total):
    """The branch flows sum to the total at one pressure drop (checked with brentq)."""
    area, diameter, length, loss, parallel = BRANCHES
    rho, mu = 953.0, 2.6e-4
    flows = water.split(total, area, diameter, length, loss, parallel, rho, mu)
    assert flows.sum() == pytest.approx(total, rel=1e-12)
    drops = [water.branch_pressure_drop(flows[b], area[b], diameter[b], length[b], loss[b],
                                        parallel[b], rho, mu) for b in range(3)]
    assert max(drops) - min(drops) <= 1e-9 * max(drops)

    def excess(dp):
        return sum(brentq(lambda m: water.branch_pressure_drop(
            m, area[b], diameter[b], length[b], loss[b], parallel[b], rho, mu) - dp,
            0.0, 1e3, xtol=1e-15) for b in range(3)) - total

    dp = brentq(excess, 1e-6, 1e7, xtol=1e-12, rtol=1e-14)
    assert drops[0] == pytest.approx(dp, rel=1e-9)


def test_small_passage_loses_its_share_at_low_flow():
    """A small passage turns laminar first: its share falls with the flow."""
    area, diameter, length, loss, parallel = BRANCHES
    low = water.split(0.05, area, diameter, length, loss, parallel, 953.0, 2.6e-4)
    high = water.split(4.5, area, diameter, length, loss, parallel, 953.0, 2.6e-4)
    assert low[1] / 0.05 < high[1] / 4.5
