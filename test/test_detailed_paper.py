"""The paper's detailed-model findings (section 4 and conclusions), from the shipped config.

`studies.paper_figures.paper_figures` runs them once (default engine, `DetailedPlant.start`,
one warm-up lap; the lumped model on the same lap). Every test asserts the issue's bound.
Findings the model does not reproduce are strict xfails naming the measured value
(docs/detailed_model.md reports them beside the paper's figure): if a recalibration makes one
come out, its xfail fails and must go.
"""
import pytest

from thermal_mgmt.model.detailed.plant import DetailedPlant
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path, default_lap_path
from thermal_mgmt.studies.paper_figures import HIGH_TARGET_K, NEAR_CHAMBER, paper_figures

pytestmark = pytest.mark.slow

NOT_MET = 'not reproduced by the default calibration (docs/detailed_model.md): '


@pytest.fixture(scope='module')
def f():
    config = load_config(default_config_path())
    return paper_figures(config, load_lap(default_lap_path()), DetailedPlant(config))


def test_mechanical_reference_is_calibrated(f):
    assert f['reference_max_k'] == pytest.approx(407.0, abs=0.05)


def test_the_shipped_ratio_is_the_root(f):
    """The shipped first guess (config/detailed_reference_ratios.json) lands within the
    tolerance: one run, or none when the cache has it."""
    assert f['reference_calibration_laps'] in (0, f['laps']), (
        f"{f['reference_calibration_laps']} calibration laps: the shipped ratio is no longer the "
        'root: python tools/reference_ratios.py')


def test_range_ends_are_the_flow_limits(f):
    assert f['flow_at_low_kg_s'] > 4.49 and f['flow_at_high_kg_s'] < 0.26


@pytest.mark.xfail(strict=True, reason=NOT_MET + 'range 112.7 K inside 130 +/- 20 K, but the '
                   'lumped 80.8 K + 35 K is 115.8 K')
def test_feasible_range(f):
    """Paper: 130 K, the lumped model 50 K less."""
    assert 110.0 <= f['feasible_range_k'] <= 150.0
    assert f['feasible_range_k'] >= f['lumped_feasible_range_k'] + 35.0


def test_heat_saving_at_the_highest_target(f):
    """Paper: 8 kW, 15 % of the heat to the water; the lumped model less."""
    assert 5.5 <= f['saving_kw'] <= 10.5
    assert 0.10 <= f['saving_share'] <= 0.20
    assert f['saving_kw'] > f['lumped_saving_kw']


@pytest.mark.xfail(strict=True, reason=NOT_MET + 'ports + liners 91.1 %, deck 3.5 %')
def test_where_the_heat_is_saved(f):
    """Paper: exhaust ports and liners 75 %, deck 12.5 %, valves and seats the rest."""
    assert 0.65 <= f['saving_share_ports_liners'] <= 0.85
    assert 0.065 <= f['saving_share_deck'] <= 0.185


def test_best_std_below_the_mechanical_pump(f):
    """Paper: the std can be reduced up to 6 K against the mechanical pump (>= 3 K here)."""
    assert min(f['std_by_target_k'].values()) <= f['reference_std_k'] - 3.0


@pytest.mark.xfail(strict=True, reason=NOT_MET + 'top std 16.4 K above the reference')
def test_top_std_above_the_mechanical_pump(f):
    """Paper: at the highest mean temperature the std was 6 K higher (6 +/- 3 K)."""
    above = f['std_by_target_k'][HIGH_TARGET_K] - f['reference_std_k']
    assert 3.0 <= above <= 9.0


def test_near_chamber_positions_follow_the_command_position(f):
    """Paper: the other points near the chamber behave like Indy 1."""
    for name in NEAR_CHAMBER:
        assert f['correlation_with_command'][name] >= 0.9, name


def test_detailed_std_rises_less_steeply(f):
    assert f['std_slope'] < f['lumped_std_slope']


def test_feedforward_gap_is_larger_than_lumped(f):
    """Paper: the FF vs FF+PID difference is larger on the detailed model."""
    assert f['ff_gap_k'] > f['lumped_ff_gap_k']


def test_saving_under_coasting_below_4_kw(f):
    """Paper: the saving at the highest target drops below 4 kW under coasting."""
    assert f['coasting_saving_kw'] < 4.0


def test_saturation_is_reported(f):
    """Every detailed run reports the wetted share above saturation and the largest superheat."""
    for report in (f['boiling_at_high'], f['boiling_reference']):
        assert 0.0 <= report['wetted_share_above_saturation_mean'] <= (
            report['wetted_share_above_saturation_max']) <= 1.0
        assert report['saturation_temperature_k'] == pytest.approx(412.0, abs=0.1)
    # the hottest run boils more than the reference (at 3.5 bar, 412 K)
    assert (f['boiling_at_high']['max_wall_superheat_k']
            > f['boiling_reference']['max_wall_superheat_k'])
