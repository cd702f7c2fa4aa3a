"""Lock-step in every process layout and with a switch schedule: the offline model exactly.

Lock-step reproduces the kernel's step order, so the graph's commands and temperatures equal
`simulate`'s (1e-6) whatever the nodes' grouping into processes; a `--switch` schedule hands
over as `simulate --switch` does (model.switching), command for command. The detailed plant
starts alike in both (`Plant.start`), so its lock-step run is `simulate --plant detailed`'s too.
"""
import json
import subprocess

import numpy as np
import pytest

from conftest import cli_command, write_test_lap
from thermal_mgmt import analysis, paths, topics
from thermal_mgmt.bag import open_bag
from thermal_mgmt.control.schedule import SwitchSchedule, parse_switch
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.simulate import Simulator

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SWITCHES = ('3.0:pid', '7.455:ff_pid', '13.2:mechanical')


@pytest.fixture(scope='module')
def lap_file(tmp_path_factory):
    return write_test_lap(tmp_path_factory.mktemp('lap') / 'lap.csv', duration_s=20.0)


def run_json(*args, timeout=150):
    proc = subprocess.run(cli_command('run', '--json', '--lockstep', *args), capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def recorded(bag, topic):
    """Every message of a topic in publish order (the recorder writes each topic in order)."""
    with open_bag(bag) as b:
        return [msg for _, msg in b.decoded([topic], log_time_order=False)]


def offline_series(lap_file, run, strategy=None, switches=()):
    cfg = load_config(paths.default_config_path()).with_pid(anti_windup=run['anti_windup'])
    sim = Simulator(cfg, load_lap(lap_file), cfg.control.period_s, run['laps'])
    schedule = SwitchSchedule(strategy or run['controller'],
                              [parse_switch(s, ('mechanical', 'feedforward', 'pid', 'ff_pid'))
                               for s in switches], sim.dt_s, steps=sim.speed_rpm.size)
    return sim.run_switched(schedule, ratio=run['ratio_kg_s_rpm']).run_series


@pytest.mark.parametrize('layout', ['single', 'plant_pump'])
def test_lockstep_layouts_match_simulate(lap_file, tmp_path, layout):
    """`single` and a shipped grouped layout (per-node: test_graph_parity)."""
    bag = tmp_path / layout
    result = run_json('--controller', 'ff_pid', '--laps', 1, '--lap', lap_file,
                      '--processes', layout, '--bag', bag)
    assert result['ok'] and result['run']['processes'] == layout
    ref = offline_series(lap_file, result['run'])
    temps = np.array([topics.celsius_to_kelvin(m.temperature)
                      for m in recorded(bag, topics.HEAD_TEMPERATURE)])
    commands = np.array([m.data for m in recorded(bag, topics.PUMP_COMMAND)])
    assert temps.size == commands.size == result['run']['steps'] == 2000
    np.testing.assert_allclose(temps, ref['temperature_k'], rtol=0, atol=1e-6)
    np.testing.assert_allclose(commands, ref['command_kg_s'], rtol=0, atol=1e-6)


@pytest.fixture(scope='module')
def switched(lap_file, tmp_path_factory):
    bag = tmp_path_factory.mktemp('switched') / 'bag'
    args = ['--controller', 'feedforward', '--laps', 1, '--lap', lap_file, '--bag', bag]
    for s in SWITCHES:
        args += ['--switch', s]
    return run_json(*args), bag


def test_switch_schedule_matches_simulate_switch(switched, lap_file):
    """Three switches: every command within 1e-6 kg/s of the offline handover."""
    result, bag = switched
    assert result['ok'], result['crashed']
    steps = [s['step'] for s in result['run']['switch_schedule']]
    assert steps == [300, 746, 1320]
    ref = offline_series(lap_file, result['run'], switches=SWITCHES)
    commands = np.array([m.data for m in recorded(bag, topics.PUMP_COMMAND)])
    assert commands.size == 2000
    np.testing.assert_allclose(commands, ref['command_kg_s'], rtol=0, atol=1e-6)
    temps = np.array([topics.celsius_to_kelvin(m.temperature)
                      for m in recorded(bag, topics.HEAD_TEMPERATURE)])
    np.testing.assert_allclose(temps, ref['temperature_k'], rtol=0, atol=1e-6)


def test_switch_schedule_hands_over_at_its_step(switched):
    """The applied command is the scheduled candidate's answer for each step; an inactive PID
    answers the previous applied command (it tracks it); each switch is recorded at its step."""
    result, bag = switched
    applied = np.array([m.data for m in recorded(bag, topics.PUMP_COMMAND)])
    answers = {name: np.array([m.data for m in recorded(
                                   bag, topics.candidate_command_topic(name))])
               for name in ('feedforward', 'pid', 'ff_pid', 'mechanical')}
    assert all(a.size == 2000 for a in answers.values())
    bounds = [0, 300, 746, 1320, 2000]
    for name, k0, k1 in zip(('feedforward', 'pid', 'ff_pid', 'mechanical'), bounds, bounds[1:]):
        np.testing.assert_array_equal(applied[k0:k1], answers[name][k0:k1])
    m0 = load_config(paths.default_config_path()).initial_flow_kg_s
    previous = np.concatenate([[m0], applied[:-1]])
    for name, inactive in (('pid', np.r_[0:300, 746:2000]), ('ff_pid', np.r_[0:746, 1320:2000])):
        np.testing.assert_allclose(answers[name][inactive], previous[inactive], rtol=0,
                                   atol=1e-12)
    events = [json.loads(m.data) for m in recorded(bag, '/controller_manager/switch_events')]
    switches = [(e['step'], e['active']) for e in events if e['event'] == 'switch']
    assert switches == [(300, 'pid'), (746, 'ff_pid'), (1320, 'mechanical')]


def test_lockstep_detailed_plant_matches_simulate(lap_file, tmp_path):
    """`run --plant detailed` and `simulate --plant detailed` start alike (`Plant.start`): the
    scored lap's command position and every position within 1e-6 K, step for step."""
    bag = tmp_path / 'detailed'
    common = ('--target', 440, '--anti-windup', 'none', '--laps', 2, '--lap', lap_file)
    result = run_json('--controller', 'pid', '--plant', 'detailed', '--bag', bag, *common,
                      timeout=300)
    assert result['ok'] and result['run']['steps'] == 4000
    proc = subprocess.run(cli_command('simulate', '--plant', 'detailed', '--strategy', 'pid',
                                      '--csv', tmp_path / 'lap.csv', '--json', *common),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    offline = np.genfromtxt(tmp_path / 'lap.csv', delimiter=',', names=True)
    series = analysis.read_run(bag)
    steps = np.rint(series.stamps_s / result['run']['dt_s']).astype(int)
    scored = steps >= offline.size         # the second lap, the one simulate scores
    assert scored.sum() == offline.size == 2000
    k = steps[scored] - offline.size
    np.testing.assert_allclose(series.temperature_k[scored], offline['temperature_k'][k],
                               rtol=0, atol=1e-6)
    names = result['run']['plant']['positions']
    assert len(names) == 16
    for name in names:
        np.testing.assert_allclose(series.positions_k[name][scored],
                                   offline[f'{name}_temperature_k'][k], rtol=0, atol=1e-6)
