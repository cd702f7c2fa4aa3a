"""The calibration command and its link to the shipped config/detailed.yaml."""
import json
import subprocess

import numpy as np
import pytest

from conftest import cli_command
from thermal_mgmt.cli.calibrate import fitted_yaml
from thermal_mgmt.model.detailed import boiling, calibration
from thermal_mgmt.model.detailed.params import load_detailed
from thermal_mgmt.model.detailed.plant import default_detailed_path
from thermal_mgmt.paths import config_dir

REPORT = config_dir() / 'detailed_calibration.json'


def test_shipped_config_is_the_calibration_output():
    """config/detailed.yaml holds the fitted values of the shipped report, inside their bounds."""
    params = load_detailed(default_detailed_path())
    report = json.loads(REPORT.read_text())
    for p in calibration.PARAMETERS:
        value = getattr(params, p.section)[p.key]
        assert p.low <= value <= p.high, p.key
        assert value == pytest.approx(report['fitted'][f'{p.section}.{p.key}'], rel=1e-3), p.key
    assert set(report['bounds']) == {f'{p.section}.{p.key}' for p in calibration.PARAMETERS}


def test_shipped_reference_ratios_are_for_the_shipped_cases():
    """config/detailed_reference_ratios.json has a first guess for every shipped case (its key
    follows the configs and the lap: an edit of either needs the tool run again)."""
    import sys

    from conftest import REPO
    proc = subprocess.run([sys.executable, 'tools/reference_ratios.py', '--check'], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_fitted_yaml_changes_only_the_calibrated_values(tmp_path):
    path = default_detailed_path()
    params = load_detailed(path)
    changed = params.with_values({('water', 'htc_correction'): 1.111,
                                  ('gas', 'deck_htc_factor'): 0.4321})
    out = tmp_path / 'detailed.yaml'
    out.write_text(fitted_yaml(path.read_text(), changed))
    again = load_detailed(out)
    assert again.water['htc_correction'] == pytest.approx(1.111)
    assert again.gas['deck_htc_factor'] == pytest.approx(0.4321)
    assert again.geometry == params.geometry and again.mass == params.mass
    # the comments (value sources) are kept
    assert out.read_text().count('#') == path.read_text().count('#')


def test_at_bounds_names_the_parameter():
    values = [p.low for p in calibration.PARAMETERS]
    names = calibration.at_bounds(values)
    assert len(names) == len(calibration.PARAMETERS)
    assert 'lower bound' in names[0]
    assert calibration.at_bounds([0.5 * (p.low + p.high) for p in calibration.PARAMETERS]) == []


def test_residuals_are_zero_on_target_and_constraints_met():
    figures = {t.name: t.value for t in calibration.TARGETS}
    figures.update(reachable_margin_k=1.0, jet_htc_at_max_flow_w_m2_k=1.0)
    assert np.allclose(calibration.residuals(figures), 0.0)
    figures.update(reachable_margin_k=-1.0)
    assert calibration.residuals(figures)[-2] > 0


def test_bergles_rohsenow_onset():
    """A hand-computed point: 1 MW/m2 at 3.5 bar."""
    p = 3.5
    expected = 0.556 * (1e6 / (1082.0 * p ** 1.156)) ** (0.463 * p ** 0.0234)
    assert boiling.onset_superheat_k(1e6, 3.5e5) == pytest.approx(expected, rel=1e-12)
    assert 6.0 < expected < 8.0
    assert boiling.onset_superheat_k(0.0, 3.5e5) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize('args, text', [
    (['--max-evaluations', '0'], '--max-evaluations 0'),
    (['--detailed-config', 'no/such.yaml'], 'no/such.yaml'),
    (['--out', 'no/such/dir/detailed.yaml'], '--out no/such/dir/detailed.yaml'),
])
def test_bad_input_is_one_line(args, text):
    done = subprocess.run(cli_command('calibrate', *args), capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], done.stderr
