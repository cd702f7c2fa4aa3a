"""The lumped mechanical ratio the graph runs with (model.mechanical_ratio): kept by content.

Checked against the lap maximum it is defined by (a run at the ratio, `Simulator`), the search
itself, and a fresh process that reads the entry without loading the compiled kernel.
"""
import dataclasses
import json
import subprocess
import sys

import pytest

from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.mechanical_ratio import calibrated_ratio
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.simulate import Simulator
from thermal_mgmt.paths import default_config_path, default_lap_path

# a fresh process: the ratio, and whether the compiled kernel was loaded for it
_READ_BACK = """
import json, sys
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.mechanical_ratio import calibrated_ratio
from thermal_mgmt.model.params import load_config
from thermal_mgmt.paths import default_config_path, default_lap_path
ratio = calibrated_ratio(load_config(default_config_path()), load_lap(default_lap_path()), 1)
print(json.dumps([ratio, 'thermal_mgmt.model.kernel' in sys.modules]))
"""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path))
    monkeypatch.delenv('THERMAL_MGMT_REFERENCE_CACHE', raising=False)
    return tmp_path / 'thermal_mgmt'


def _entries(cache):
    return sorted(cache.glob('ratio-*.npz')) if cache.exists() else []


def test_the_ratio_is_the_root_and_is_read_back_without_the_kernel(cache):
    config, lap = load_config(default_config_path()), load_lap(default_lap_path())
    ratio = calibrated_ratio(config, lap, 1)
    sim = Simulator(config, lap, config.control.period_s, 1)
    assert ratio == sim.reference_ratio()
    peak = sim.run('mechanical', ratio=ratio).metrics['max_temperature_k']
    assert peak == pytest.approx(config.control.reference_max_temperature_k, abs=1e-6)
    assert len(_entries(cache)) == 1
    out = subprocess.run([sys.executable, '-c', _READ_BACK], capture_output=True, text=True,
                         check=True)
    read, kernel_loaded = json.loads(out.stdout)
    assert read == ratio and not kernel_loaded


def test_other_content_is_another_entry_and_a_damaged_one_is_computed_again(cache,
                                                                            monkeypatch):
    config, lap = load_config(default_config_path()), load_lap(default_lap_path())
    ratio = calibrated_ratio(config, lap, 1)
    hotter = dataclasses.replace(config, control=dataclasses.replace(
        config.control,
        reference_max_temperature_k=config.control.reference_max_temperature_k + 5.0))
    assert calibrated_ratio(hotter, lap, 1) < ratio      # a hotter maximum: less flow
    assert len(_entries(cache)) == 2
    for entry in _entries(cache):
        entry.write_bytes(b'not an npz')
    assert calibrated_ratio(config, lap, 1) == ratio
    monkeypatch.setenv('THERMAL_MGMT_REFERENCE_CACHE', '0')
    for entry in _entries(cache):
        entry.unlink()
    assert calibrated_ratio(config, lap, 1) == ratio and _entries(cache) == []
