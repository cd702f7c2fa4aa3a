"""The plant interface: the lumped plant through the generic loop equals the compiled kernel."""
import numpy as np
import pytest

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.factory import make_plant
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.plant import LumpedPlant
from thermal_mgmt.model.plant_loop import PlantLoop
from thermal_mgmt.model.simulate import Simulator
from thermal_mgmt.paths import default_config_path, default_lap_path


@pytest.fixture(scope='module')
def setup():
    config = load_config(default_config_path())
    lap = load_lap(default_lap_path())
    return config, lap, Simulator(config, lap, laps=2)


@pytest.mark.slow
@pytest.mark.parametrize('strategy', ['mechanical', 'pid', 'ff_pid'])
def test_lumped_plant_loop_equals_kernel(setup, strategy):
    """Same ring order, same laws: the Python loop over LumpedPlant reproduces run_series."""
    config, lap, sim = setup
    ratio = sim.mechanical_ratio(407.0) if strategy == 'mechanical' else None
    expected = sim.run(strategy, target_k=430.0, ratio=ratio)
    loop = PlantLoop(config, lap, make_plant(config, 'lumped'))
    got = loop.run(strategy, target_k=430.0, ratio=ratio, laps=2)
    for key in ('temperature_k', 'water_temperature_k', 'heat_flow_w', 'flow_kg_s'):
        scale = np.abs(expected.series[key]).max()
        np.testing.assert_allclose(got.series[key], expected.series[key], rtol=0,
                                   atol=1e-9 * scale)
    head = got.positions["head"]["mean_temperature_k"]
    assert head == pytest.approx(expected.metrics["mean_temperature_k"], abs=1e-7)


def test_make_plant_names_the_allowed_kinds(setup):
    config = setup[0]
    with pytest.raises(UserError, match='allowed: lumped, detailed'):
        make_plant(config, 'fmu')
    plant = make_plant(config, 'thermal_mgmt.model.plant:LumpedPlant')
    assert isinstance(plant, LumpedPlant) and plant.command_position in plant.position_names
