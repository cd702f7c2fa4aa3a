"""`--plant fmu:FILE.fmu`: the exported FMU as the plant equals the native one, offline and in
lock-step; an FMU of another tool (the Reference FMUs' Feedthrough, compiled here from its C
source) through a mapping file; one error line naming a missing variable."""
import json
import math
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import cli_command, write_test_lap
from thermal_mgmt import analysis
from thermal_mgmt.control.schedule import SwitchSchedule
from thermal_mgmt.errors import UserError
from thermal_mgmt.fmi.export import build_fmu
from thermal_mgmt.model.factory import make_plant
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.plant_loop import PlantLoop
from thermal_mgmt.model.simulate import Simulator
from thermal_mgmt.paths import default_config_path, default_lap_path

TOLERANCE_K = 1e-9
REFERENCE_FMUS = Path(__file__).parent / 'data' / 'third_party' / 'reference_fmus'
TEMPERATURE_METRICS = ('mean_temperature_k', 'std_temperature_k', 'min_temperature_k',
                       'max_temperature_k', 'mean_flow_kg_s', 'mean_heat_flow_kw')


@pytest.fixture(scope='module')
def config():
    return load_config(default_config_path())


@pytest.fixture(scope='module')
def fmus(tmp_path_factory, config):
    """The exported plant FMU, a controller FMU (no flow input) and a short lap."""
    root = tmp_path_factory.mktemp('fmi')
    lap = load_lap(default_lap_path())
    build_fmu(config, lap, root / 'plant.fmu')
    build_fmu(config, lap, root / 'ff_pid.fmu', controller='ff_pid')
    return {'plant': root / 'plant.fmu', 'controller': root / 'ff_pid.fmu',
            'lap': write_test_lap(root / 'lap.csv', duration_s=20.0)}


@pytest.mark.slow
def test_offline_round_trip_equals_native(config, fmus):
    """One default lap of FF + PID from the start: every series of the FMU plant, the native."""
    lap = load_lap(default_lap_path())
    runs = []
    for kind in ('lumped', f'fmu:{fmus["plant"]}'):
        plant = make_plant(config, kind)
        plant.start(lap)
        runs.append(PlantLoop(config, lap, plant).run('ff_pid', laps=1))
    native, fmu = runs
    assert native.series['temperature_k'].size == 11400
    for key in ('temperature_k', 'water_temperature_k', 'flow_kg_s', 'command_kg_s'):
        np.testing.assert_allclose(fmu.series[key], native.series[key], rtol=0, atol=TOLERANCE_K)
    np.testing.assert_allclose(fmu.series['heat_flow_w'], native.series['heat_flow_w'],
                               rtol=1e-12)
    np.testing.assert_allclose(fmu.region_heat_flow_w, native.region_heat_flow_w, rtol=1e-12)


def _cli_json(*args, timeout=600):
    proc = subprocess.run(cli_command(*args, '--json'), capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


@pytest.mark.slow
def test_simulate_on_the_fmu_plant_equals_the_kernel(fmus):
    common = ('--strategy', 'ff_pid', '--lap', fmus['lap'], '--laps', 1)
    kernel = _cli_json('simulate', *common)
    fmu = _cli_json('simulate', *common, '--plant', f'fmu:{fmus["plant"]}')
    assert fmu['plant'] == f'fmu:{fmus["plant"]}' and fmu['fmu'] == str(fmus['plant'])
    for key in TEMPERATURE_METRICS:
        assert fmu['metrics'][key] == pytest.approx(kernel['metrics'][key], abs=TOLERANCE_K)


@pytest.mark.slow
def test_sweep_on_the_fmu_plant_equals_the_kernel(fmus):
    common = ('--strategy', 'pid', '--targets', '400:410:10', '--lap', fmus['lap'], '--laps', 1)
    kernel = _cli_json('sweep', *common)
    fmu = _cli_json('sweep', *common, '--plant', f'fmu:{fmus["plant"]}')
    assert [r['target_k'] for r in fmu['rows']] == [r['target_k'] for r in kernel['rows']]
    for ours, theirs in zip(fmu['rows'], kernel['rows']):
        for key in TEMPERATURE_METRICS:
            assert ours[key] == pytest.approx(theirs[key], abs=TOLERANCE_K)


@pytest.mark.slow
@pytest.mark.ros
def test_lockstep_round_trip_equals_native(config, fmus, tmp_path):
    """`run --lockstep` with the FMU plant: the native plant's run, step for step.

    The native reference is the offline ring of the graph's step order (`run_switched`, which
    test_graph_lockstep holds the native lock-step graph to).
    """
    bag = tmp_path / 'fmu'
    result = _cli_json('run', '--lockstep', '--controller', 'ff_pid', '--laps', 1,
                       '--lap', fmus['lap'], '--plant', f'fmu:{fmus["plant"]}', '--bag', bag)
    assert result['ok'] and result['run']['steps'] == 2000
    assert result['run']['plant']['kind'] == f'fmu:{fmus["plant"]}'
    cfg = config.with_pid(anti_windup=result['run']['anti_windup'])
    sim = Simulator(cfg, load_lap(fmus['lap']), cfg.control.period_s, 1)
    native = sim.run_switched(SwitchSchedule('ff_pid', [], sim.dt_s, steps=sim.speed_rpm.size))
    recorded = analysis.read_run(bag)
    assert recorded.temperature_k.size == 2000
    np.testing.assert_allclose(recorded.temperature_k, native.run_series['temperature_k'],
                               rtol=0, atol=TOLERANCE_K)
    np.testing.assert_allclose(recorded.water_temperature_k,
                               native.run_series['water_temperature_k'], rtol=0,
                               atol=TOLERANCE_K)


def test_missing_variable_is_one_line(fmus):
    proc = subprocess.run(cli_command('simulate', '--strategy', 'pid', '--lap', fmus['lap'],
                                      '--laps', 1, '--plant', f'fmu:{fmus["controller"]}'),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'no input variable "flow_kg_s"' in lines[0], proc.stderr


def test_not_an_fmu_is_one_line(tmp_path, config):
    bad = tmp_path / 'bad.fmu'
    bad.write_text('not a zip')
    with pytest.raises(UserError, match='not a readable FMU'):
        make_plant(config, f'fmu:{bad}')
    with pytest.raises(UserError, match='no such file'):
        make_plant(config, f'fmu:{tmp_path / "none.fmu"}')


# ------------------------------------------------------------------ an FMU of another tool
@pytest.fixture(scope='module')
def feedthrough(tmp_path_factory):
    """The Reference FMUs' Feedthrough (outputs = inputs), built from its C source with gcc."""
    root = tmp_path_factory.mktemp('feedthrough')
    library = root / 'Feedthrough.so'
    src = REFERENCE_FMUS
    subprocess.run(['gcc', '-shared', '-fPIC', '-O1', '-DFMI_VERSION=2', '-DDISABLE_PREFIX',
                    f'-I{src / "include"}', f'-I{src / "Feedthrough"}',
                    str(src / 'src' / 'fmi2Functions.c'), str(src / 'src' / 'cosimulation.c'),
                    str(src / 'Feedthrough' / 'model.c'), '-o', str(library), '-lm'],
                   check=True, capture_output=True, timeout=120)
    fmu = root / 'Feedthrough.fmu'
    with zipfile.ZipFile(fmu, 'w') as archive:
        archive.write(src / 'Feedthrough' / 'FMI2.xml', 'modelDescription.xml')
        archive.write(library, 'binaries/linux64/Feedthrough.so')
    mapping = root / 'feedthrough.yaml'
    mapping.write_text('speed_rpm: Float64_discrete_input\n'
                       'full_load: Boolean_input\n'
                       'flow_kg_s: Float64_continuous_input\n'
                       'head_temperature_k: Float64_continuous_output\n'
                       'water_temperature_k: Float64_discrete_output\n')
    return fmu, mapping


def test_foreign_fmu_through_a_mapping_file(config, feedthrough):
    from fmpy.validation import validate_fmu
    fmu, mapping = feedthrough
    assert validate_fmu(str(fmu)) == []
    plant = make_plant(config, f'fmu:{fmu}:{mapping}')
    assert plant.temperature_k == 0.0          # Feedthrough's start values
    # the FMU's own definition: each output is its input
    result = plant.step(1.5, 6000.0, True, 0.01)
    assert result.temperature_k == 1.5 and result.water_temperature_k == 6000.0
    assert math.isnan(result.heat_flow_w)      # an output the FMU does not have
    # Feedthrough can save its state (canGetAndSetFMUstate): a snapshot restores it
    state = plant.get_state()
    assert plant.step(2.5, 7000.0, False, 0.01).temperature_k == 2.5
    plant.set_state(state)
    assert plant.temperature_k == 1.5
    assert plant.step(3.0, 7000.0, False, 0.01).temperature_k == 3.0
    plant.close()


def test_foreign_fmu_without_mapping_names_the_variable(config, feedthrough, tmp_path):
    fmu, _ = feedthrough
    with pytest.raises(UserError, match=r'no input variable "speed_rpm"'):
        make_plant(config, f'fmu:{fmu}')
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text('speed_rpm: Float64_discrete_input\nfull_load: Boolean_input\n'
                     'flow_kg_s: Float64_continuous_input\nhead_temperature_k: T_head\n')
    with pytest.raises(UserError, match=r'no output variable "T_head" \(mapped from '
                                        r'head_temperature_k\)'):
        make_plant(config, f'fmu:{fmu}:{wrong}')
