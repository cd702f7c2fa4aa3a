"""`fmu export`: fmpy validates the FMU and runs it, in a fresh process, equal to `simulate`.

The fresh process has no thermal_mgmt to import (`python -S`, only site-packages on the path):
the FMU runs the model code it carries.
"""
import json
import subprocess
import sys
import sysconfig
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from conftest import cli_command
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.simulate import Simulator
from thermal_mgmt.paths import default_config_path, default_lap_path

TOLERANCE_K = 1e-9
# runs in a process that cannot import thermal_mgmt; prints where the FMU's model code came from
FRESH_RUN = """
import importlib.util, json, sys
import numpy as np
import fmpy
assert importlib.util.find_spec('thermal_mgmt') is None, 'thermal_mgmt importable'
fmu, signals, out, dt = sys.argv[1:5]
signals = np.load(signals)
n = signals.size
result = fmpy.simulate_fmu(fmu, input=signals, stop_time=n * float(dt), step_size=float(dt),
                           output_interval=float(dt))
np.save(out, result)
print(json.dumps({'physics': sys.modules['thermal_mgmt.model.physics'].__file__}))
"""


@pytest.fixture(scope='module')
def inputs():
    config = load_config(default_config_path())
    return config, load_lap(default_lap_path())


def _export(path, *extra):
    proc = subprocess.run([*cli_command('fmu', 'export', '-o', path), *extra],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc


def _fresh_run(fmu, signals, tmp_path, dt_s):
    np.save(tmp_path / 'signals.npy', signals)
    out = tmp_path / 'result.npy'
    env = {'PYTHONPATH': sysconfig.get_paths()['purelib'], 'PATH': '/usr/bin:/bin'}
    proc = subprocess.run([sys.executable, '-S', '-c', FRESH_RUN, str(fmu),
                           str(tmp_path / 'signals.npy'), str(out), repr(dt_s)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    origin = json.loads(proc.stdout.strip().splitlines()[-1])['physics']
    return np.load(out), origin


def _signals(series, dt_s, names):
    n = series['speed_rpm'].size
    dtype = [('time', float)] + [(name, np.bool_ if name == 'full_load' else float)
                                 for name in names]
    signals = np.zeros(n, dtype=dtype)
    signals['time'] = np.arange(n) * dt_s
    for name in names:
        signals[name] = series[name]
    return signals


def test_model_description_is_valid_with_units(tmp_path):
    fmu = tmp_path / 'plant.fmu'
    _export(fmu)
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    variables = {v.name: v for v in md.modelVariables}
    by_causality = {c: sorted(n for n, v in variables.items() if v.causality == c)
                    for c in ('input', 'output')}
    assert by_causality == {
        'input': ['flow_kg_s', 'full_load', 'speed_rpm'],
        'output': ['gas_heat_flow_w', 'head_temperature_k', 'heat_flow_w', 'water_temperature_k']}
    assert variables['head_temperature_k'].unit == 'K'
    assert variables['engine.reference_htc_w_m2_k'].unit == 'W/(m2.K)'
    assert variables['combustion.speed_rpm[1]'].unit == 'rpm'
    config = load_config(default_config_path())
    assert float(variables['engine.reference_htc_w_m2_k'].start) == \
        config.engine.reference_htc_w_m2_k
    assert float(variables['combustion.full_load_act_k[3]'].start) == \
        config.combustion.full_load_act_k[2]
    units = {u.name: u for u in md.unitDefinitions}
    assert units['rpm'].baseUnit.s == -1 and units['rpm'].baseUnit.factor == pytest.approx(1 / 60)
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
    assert {'resources/thermal_mgmt/model/physics.py', 'resources/lumped_slave.py',
            'binaries/linux64/ThermalMgmtLumpedPlant.so'} <= names


@pytest.mark.slow
def test_plant_fmu_in_fresh_fmpy_equals_simulate(inputs, tmp_path):
    config, lap = inputs
    fmu = tmp_path / 'plant.fmu'
    _export(fmu)
    dt = config.control.period_s
    run = Simulator(config, lap, laps=1).run('ff_pid')   # one lap from the start
    series = run.series
    result, origin = _fresh_run(fmu, _signals(series, dt, ('speed_rpm', 'full_load',
                                                           'flow_kg_s')), tmp_path, dt)
    assert '/resources/thermal_mgmt/model/physics.py' in origin
    n = series['temperature_k'].size
    # fmpy's row k is the communication point t_k: T_k, then the water and heat of step k-1
    np.testing.assert_allclose(result['head_temperature_k'][:n], series['temperature_k'],
                               rtol=0, atol=TOLERANCE_K)
    np.testing.assert_allclose(result['water_temperature_k'][1:n + 1],
                               series['water_temperature_k'], rtol=0, atol=TOLERANCE_K)
    np.testing.assert_allclose(result['heat_flow_w'][1:n + 1], series['heat_flow_w'], rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize('controller', ['ff_pid', 'mechanical'])
def test_controller_fmu_closes_the_loop_as_simulate(inputs, tmp_path, controller):
    """The FMU's default experiment (the config's laps of the default lap) is `simulate`'s run:
    its last lap, the one `simulate` scores, to 1e-9 K."""
    config, lap = inputs
    fmu = tmp_path / f'{controller}.fmu'
    _export(fmu, '--controller', controller)
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    variables = {v.name: v for v in md.modelVariables}
    assert 'flow_kg_s' not in {n for n, v in variables.items() if v.causality == 'input'}
    ratio = None
    if controller == 'mechanical':   # calibrated at export as `simulate` calibrates it
        ratio = float(variables['control.mechanical_ratio_kg_s_rpm'].start)
        assert ratio == Simulator(config, lap).mechanical_ratio(
            config.control.reference_max_temperature_k)
    dt = config.control.period_s
    run = Simulator(config, lap).run(controller, ratio=ratio)    # simulate's default run
    laps = run.laps
    assert float(md.defaultExperiment.stopTime) == laps * lap.duration_s
    speed, full_load = lap.steps(dt, laps)
    result, _ = _fresh_run(fmu, _signals({'speed_rpm': speed, 'full_load': full_load}, dt,
                                         ('speed_rpm', 'full_load')), tmp_path, dt)
    n = run.series['temperature_k'].size
    last = slice((laps - 1) * n, laps * n)
    np.testing.assert_allclose(result['head_temperature_k'][last], run.series['temperature_k'],
                               rtol=0, atol=TOLERANCE_K)
    after = slice((laps - 1) * n + 1, laps * n + 1)
    np.testing.assert_allclose(result['flow_kg_s'][after], run.series['flow_kg_s'], rtol=0,
                               atol=1e-9)


@pytest.mark.slow
def test_pump_command_fmu_equals_simulate(inputs, tmp_path):
    """`--input command`: the pump inside; driven with simulate's commands it gives simulate's
    flow and temperatures (in this process: the fresh-process run is the plant FMU's test)."""
    config, lap = inputs
    fmu = tmp_path / 'pump.fmu'
    _export(fmu, '--input', 'command')
    assert validate_fmu(str(fmu)) == []
    dt = config.control.period_s
    series = Simulator(config, lap, laps=1).run('ff_pid').series
    n = series['temperature_k'].size
    signals = _signals(dict(series, pump_command_kg_s=series['command_kg_s']), dt,
                       ('speed_rpm', 'full_load', 'pump_command_kg_s'))
    result = fmpy.simulate_fmu(str(fmu), input=signals, stop_time=n * dt, step_size=dt,
                               output_interval=dt)
    np.testing.assert_allclose(result['head_temperature_k'][:n], series['temperature_k'],
                               rtol=0, atol=TOLERANCE_K)
    np.testing.assert_allclose(result['flow_kg_s'][1:n + 1], series['flow_kg_s'], rtol=0,
                               atol=1e-9)


@pytest.mark.parametrize('args, needle', [
    (['--controller', 'pid', '--input', 'command'], '--input: not with --controller'),
    (['--laps', '0'], '--laps 0: must be >= 1'),
])
def test_bad_input_is_one_line(tmp_path, args, needle):
    out = tmp_path / 'x.fmu'
    proc = subprocess.run([*cli_command('fmu', 'export', '-o', out), *args],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()
