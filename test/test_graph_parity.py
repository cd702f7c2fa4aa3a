"""The graph gives the offline model's numbers: lock-step, --rate 10, single process, replay.

The tolerances are the ones docs/graph.md states ("Parity"): lock-step, in one process or many,
is the kernel's step order exactly (1e-6 K); `--rate 10` is a timed mode: a controller uses the
latest value of each input and the plant closes a step without the pump's answer after 0.1 s of
wall time, so a busy machine shifts the lap a little (0.1 K, 1 % of the heat flow).
"""
import json
import subprocess

import numpy as np
import pytest

from conftest import cli_command, write_test_lap
from thermal_mgmt import paths
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.simulate import Simulator

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TEMPERATURES = ('mean_temperature_k', 'std_temperature_k', 'min_temperature_k',
                'max_temperature_k')
FLOWS = ('mean_flow_kg_s', 'mean_heat_flow_kw', 'mean_hydraulic_power_w')
EXACT_K, EXACT_REL = 1e-6, 1e-6        # lock-step: the same arithmetic in the same order
RATE_K, RATE_HEAT = 0.1, 0.01          # --rate 10: K on mean and std, relative on the heat flow


@pytest.fixture(scope='module')
def lap_file(tmp_path_factory):
    return write_test_lap(tmp_path_factory.mktemp('lap') / 'lap.csv', duration_s=20.0)


def offline(lap_file, strategy, run_info):
    """`simulate` of the case a graph run recorded (its laps and the nodes' anti-windup)."""
    cfg = load_config(paths.default_config_path()).with_pid(anti_windup=run_info['anti_windup'])
    sim = Simulator(cfg, load_lap(lap_file), cfg.control.period_s, run_info['laps'])
    return sim.run(strategy).metrics


def run_json(*args, timeout=150):
    proc = subprocess.run(cli_command('run', '--json', *args), capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def assert_exact(graph, reference, abs_k=EXACT_K, rel=EXACT_REL):
    """Every metric equal: temperatures to `abs_k`, flows and powers to `rel`."""
    for key in TEMPERATURES:
        assert graph[key] == pytest.approx(reference[key], rel=0, abs=abs_k), key
    for key in FLOWS:
        assert graph[key] == pytest.approx(reference[key], rel=rel), key
    assert graph['duration_s'] == reference['duration_s']


@pytest.fixture(scope='module')
def lockstep_run(lap_file, tmp_path_factory):
    bag = tmp_path_factory.mktemp('bags') / 'pid_lockstep'
    return run_json('--controller', 'pid', '--lockstep', '--laps', 2, '--lap', lap_file,
                    '--processes', 'per-node', '--bag', bag), bag


def test_lockstep_multiprocess_parity(lockstep_run, lap_file):
    result, bag = lockstep_run
    assert result['ok'] and result['crashed'] == []
    assert result['run']['steps'] == 4000 and result['run']['processes'] == 'per-node'
    default = load_config(paths.default_config_path()).control.pid.anti_windup
    assert result['run']['anti_windup'] == default  # the model config's, as for `simulate`
    assert_exact(result['metrics'], offline(lap_file, 'pid', result['run']))
    assert (bag / f'{bag.name}_0.mcap').exists() and (bag / 'metadata.yaml').exists()
    # step for step, every head temperature (the other layouts: test_graph_lockstep.py)
    from thermal_mgmt import topics
    from thermal_mgmt.bag import open_bag
    from thermal_mgmt.control.schedule import SwitchSchedule
    with open_bag(bag) as b:
        temps = np.array([topics.celsius_to_kelvin(m.temperature) for _, m in b.decoded(
            [topics.HEAD_TEMPERATURE], log_time_order=False)])
    cfg = load_config(paths.default_config_path())
    sim = Simulator(cfg, load_lap(lap_file), cfg.control.period_s, 2)
    ref = sim.run_switched(SwitchSchedule('pid', [], sim.dt_s)).run_series['temperature_k']
    np.testing.assert_allclose(temps, ref, rtol=0, atol=1e-6)


def test_rate10_parity(lap_file, tmp_path):
    result = run_json('--controller', 'ff_pid', '--rate', 10, '--laps', 1, '--lap', lap_file,
                      '--candidates', 'ff_pid', '--anti-windup', 'none',
                      '--bag', tmp_path / 'ff_pid_rate10')
    assert result['ok']
    assert result['run']['rate'] == 10.0 and result['run']['anti_windup'] == 'none'
    graph, reference = result['metrics'], offline(lap_file, 'ff_pid', result['run'])
    for key in ('mean_temperature_k', 'std_temperature_k'):
        assert graph[key] == pytest.approx(reference[key], abs=RATE_K), key
    heat = graph['mean_heat_flow_kw']
    assert heat == pytest.approx(reference['mean_heat_flow_kw'], rel=RATE_HEAT)
    assert graph['duration_s'] == reference['duration_s']


def test_single_process_lockstep_parity(lap_file, tmp_path):
    result = run_json('--controller', 'mechanical', '--lockstep', '--single-process', '--laps', 1,
                      '--lap', lap_file, '--bag', tmp_path / 'mech')
    assert result['ok'] and result['run']['single_process']
    assert_exact(result['metrics'], offline(lap_file, 'mechanical', result['run']))


def test_replay_reproduces_metrics(lockstep_run, tmp_path):
    result, bag = lockstep_run
    out = tmp_path / 'replayed'
    proc = subprocess.run(cli_command('replay', bag, '--controller', 'pid', '--lockstep',
                                      '--bag', out, '--json'),
                          capture_output=True, text=True, timeout=150)
    assert proc.returncode == 0, proc.stderr[-2000:]
    replay = json.loads(proc.stdout)
    assert replay['run']['laps'] == 2 and 'replayed lap' in replay['run']['lap']
    assert_exact(replay['metrics'], result['metrics'], abs_k=1e-9, rel=1e-12)
