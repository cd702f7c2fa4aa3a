"""The paper's detailed-model findings (issue 8, section 4), computed from the default config.

`findings.paper_figures` runs them once (ROM plant, periodic starts, one warm-up lap; the lumped
model on the same lap). The bounds are the issue's; where the model does not reach a finding the
test asserts what the model does give, and docs/detailed_model.md reports it beside the paper's
figure as not met. Nothing is tuned per test.
"""

import pytest

from thermal_mgmt.model.detailed import findings
from thermal_mgmt.model.detailed.plant import DetailedPlant
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path, default_lap_path


@pytest.fixture(scope='module')
def f():
    config = load_config(default_config_path())
    return findings.paper_figures(config, load_lap(default_lap_path()), DetailedPlant(config))


def test_mechanical_reference_is_calibrated(f):
    assert f['reference_max_k'] == pytest.approx(407.0, abs=0.05)


def test_feasible_range_is_wider_than_the_lumped_one(f):
    """Paper: 130 K, the lumped model 50 K less."""
    assert f['flow_at_low_kg_s'] > 4.4 and f['flow_at_high_kg_s'] < 0.3
    assert f['feasible_range_k'] > f['lumped_feasible_range_k'] + 10.0


def test_heat_saving_at_the_highest_target(f):
    """Paper: 8 kW, 15 % of the heat to the water; the lumped model less."""
    assert f['saving_kw'] > f['lumped_saving_kw']
    assert 0.10 <= f['saving_share'] <= 0.20


def test_where_the_heat_is_saved(f):
    """Paper: exhaust ports and liners 75 %, deck 12.5 %, valves and seats the rest."""
    assert 0.65 <= f['saving_share_ports_liners'] <= 0.85
    assert 0.065 <= f['saving_share_deck'] <= 0.185


def test_std_against_the_mechanical_pump(f):
    """Paper: best std 6 K below the mechanical pump's; at the highest target above it."""
    stds = f['std_by_target_k']
    assert min(stds.values()) <= f['reference_std_k'] - 3.0
    assert stds[findings.HIGH_TARGET_K] > f['reference_std_k']


def test_near_chamber_positions_follow_the_command_position(f):
    """Paper: the other points near the chamber behave like Indy 1."""
    for name in findings.NEAR_CHAMBER:
        assert f['correlation_with_command'][name] >= 0.9, name


def test_detailed_std_rises_less_steeply(f):
    assert f['std_slope'] < f['lumped_std_slope']


def test_feedforward_gap_is_larger_than_lumped(f):
    assert f['ff_gap_k'] > f['lumped_ff_gap_k']
