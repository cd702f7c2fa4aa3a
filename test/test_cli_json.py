"""With --json, stdout is exactly one JSON document: every command that takes it, cheap settings.

Each command runs in its own process (what a script reading stdout sees, native libraries'
output included) with the options that print something besides the result (--plot, --csv,
--out) and stdout is parsed with json.loads. The parser is walked for every command that has
--json, so a new one fails here until it has a case.
"""
import argparse
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import stand_in_plant

from conftest import cli_command, wait_for_line, write_test_lap
from thermal_mgmt import topics
from thermal_mgmt.cli import build_parser

SAMPLE = Path(__file__).resolve().parents[1] / 'bags' / 'sample_lap'
SCENARIOS = Path(__file__).resolve().parents[1] / 'config' / 'scenarios'
STAND_IN = 'stand_in_plant:make'
# these need a graph: test_graph_commands_print_one_json_document
GRAPH = {'run', 'status', 'switch', 'replay', 'topic list', 'topic hz', 'param list', 'param get'}


def json_commands(parser=None, prefix=()):
    """Every subcommand path (e.g. ('bag', 'info')) whose parser has --json."""
    parser = parser or build_parser()
    found = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found |= json_commands(sub, prefix + (name,))
    if any('--json' in a.option_strings for a in parser._actions):
        found.add(' '.join(prefix))
    return found


def _env():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [os.path.dirname(stand_in_plant.__file__)] + [p for p in [env.get('PYTHONPATH')] if p])
    return env


def json_stdout(*args, timeout=600, env=None):
    """Run `thermal-mgmt ARGS --json`; its stdout parsed as one JSON document."""
    proc = subprocess.run(cli_command(*args, '--json'), capture_output=True, text=True,
                          timeout=timeout, env=env or _env())
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


@pytest.fixture(scope='module')
def laps(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('laps')
    return {'short': write_test_lap(tmp / 'lap20.csv', duration_s=20.0),
            'tiny': write_test_lap(tmp / 'lap5.csv', duration_s=5.0)}


def _offline_cases(laps, tmp):
    short, tiny = laps['short'], laps['tiny']
    return {
        'simulate': ('simulate', '--strategy', 'pid', '--lap', short, '--laps', 1,
                     '--plot', tmp / 'sim.png', '--csv', tmp / 'sim.csv'),
        'tune': ('tune', '--flow', 1.2),
        'sweep': ('sweep', '--strategy', 'pid', '--targets', '400:402:1', '--lap', short,
                  '--laps', 1, '--plot', tmp / 'sweep.png', '--csv', tmp / 'sweep.csv'),
        'montecarlo': ('montecarlo', '--samples', 8, '--target', 407, '--laps', 1, '--lap',
                       tiny, '--out', tmp / 'mc'),
        'study anticyclical': ('study', 'anticyclical', '--strategy', 'pid', '--pair',
                               '395:415', '--lap', short, '--laps', 1, '--plot',
                               tmp / 'anti.png', '--csv', tmp / 'anti.csv'),
        'bag info': ('bag', 'info', SAMPLE),
        'bag export': ('bag', 'export', SAMPLE, '--format', 'csv', '-o', tmp / 'sample.csv'),
        'analyze': ('analyze', SAMPLE),
        # one parameter set (the budget): the fit's report, its file written
        'calibrate': ('calibrate', '--max-evaluations', 1, '--workers', 1, '--out',
                      tmp / 'detailed.yaml', '--report', tmp / 'calibration.json'),
        # a lock-step graph run of a shipped scenario with its JUnit and HTML report
        'test': ('test', SCENARIOS / 'sensor_stuck.yaml', '--out', tmp / 'hil', '--junit',
                 tmp / 'hil.xml', '--report', tmp / 'hil.html'),
    }


def test_every_json_command_has_a_case(laps, tmp_path):
    covered = set(_offline_cases(laps, tmp_path)) | GRAPH | {'twostage'}
    assert json_commands() == covered


@pytest.mark.slow
def test_offline_commands_print_one_json_document(laps, tmp_path, spawned):
    # every command at once, each in its own process (a graph run among them: the scenario)
    procs = {name: spawned.start(cli_command(*args, '--json'), env=_env(), text=True)
             for name, args in _offline_cases(laps, tmp_path).items()}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, (name, err[-2000:])
        document = json.loads(out)
        assert isinstance(document, dict) and document, name
    assert (tmp_path / 'sim.png').stat().st_size > 0 and (tmp_path / 'mc').is_dir()


@pytest.mark.slow
def test_detailed_plant_and_twostage_print_one_json_document(laps, tmp_path):
    tiny = laps['tiny']
    hot = ('--reference-max', 420)           # the detailed head is hotter than the lumped one
    sim = json_stdout('simulate', '--strategy', 'pid', '--target', 440, '--plant', 'detailed',
                      '--lap', tiny, '--laps', 1, *hot, '--plot', tmp_path / 'detailed.png',
                      '--csv', tmp_path / 'detailed.csv')
    assert sim['command_position'] in sim['positions']
    sweep = json_stdout('sweep', '--strategy', 'pid', '--plant', 'detailed', '--targets',
                        '440:440:10', '--lap', tiny, '--laps', 1, *hot, '--csv',
                        tmp_path / 'dsweep.csv', '--plot', tmp_path / 'dsweep.png')
    assert sweep['plant'] == 'detailed' and len(sweep['rows']) == 1
    row = sweep['rows'][0]
    assert sweep['command_position'] in row['positions'] and row['heat_saving_by_region_kw']
    # the sweep's CSV and figure on the detailed plant, as on the lumped one
    table = np.genfromtxt(tmp_path / 'dsweep.csv', delimiter=',', names=True)
    assert float(table['mean_temperature_k']) == pytest.approx(row['mean_temperature_k'],
                                                               abs=1e-9)
    assert (tmp_path / 'dsweep.png').stat().st_size > 0
    json_stdout('montecarlo', '--samples', 8, '--target', 407, '--laps', 1, '--lap', tiny,
                '--out', tmp_path / 'mc')
    two = json_stdout('twostage', '--from', tmp_path / 'mc', '--top', 1, '--targets',
                      '400:400:20', '--plant', STAND_IN, '--laps', 1, '--workers', 1, '--lap',
                      tiny, *hot, '--out', tmp_path / 'ts')
    assert two['plants'] == ['lumped', STAND_IN]


@pytest.mark.ros
@pytest.mark.slow
def test_graph_commands_print_one_json_document(realtime_alone, laps, tmp_path, spawned):
    """run (real time) with the clients of a running graph, then replay of its bag."""
    bag, png = tmp_path / 'run', tmp_path / 'run.png'
    # a lap long enough for every client below (each a new DDS participant; they run at once)
    lap = write_test_lap(tmp_path / 'lap30.csv', duration_s=30.0)
    proc = spawned.start(cli_command('run', '--json', '--controller', 'mechanical', '--laps', 1,
                                     '--lap', lap, '--bag', bag, '--plot', png,
                                     '--candidates', 'mechanical,pid'), text=True)
    wait_for_line(proc.stderr, 'graph up', 60)
    status = json_stdout('status', timeout=60)
    assert status['active'] == 'mechanical', status
    clients = {name: spawned.start(cli_command(*args, '--json'), env=_env(), text=True)
               for name, args in {
                   'switch': ('switch', 'pid', '--timeout', 5),
                   'topic list': ('topic', 'list', '-t'),
                   'topic hz': ('topic', 'hz', topics.HEAD_TEMPERATURE, '--duration', 2),
                   'param list': ('param', 'list', '/pid_controller'),
                   'param get': ('param', 'get', '/pid_controller', 'control.pid.kp_kg_k_s'),
               }.items()}
    documents = {}
    for name, client in clients.items():
        client_out, client_err = client.communicate(timeout=60)
        assert client.returncode == 0, (name, client_err[-2000:])
        documents[name] = json.loads(client_out)
    assert documents['switch']['effective']['to'] == 'pid', documents['switch']
    assert documents['topic list'] and documents['topic hz'] and documents['param list']
    assert documents['param get'] < 0
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    run = json.loads(out)
    assert run['plot'] == str(png) and png.stat().st_size > 0 and run['bag'] == str(bag)
    replayed = json_stdout('replay', bag, '--controller', 'pid', '--lockstep', '--bag',
                           tmp_path / 'replay', '--plot', tmp_path / 'replay.png', timeout=300)
    assert replayed['plot'] == str(tmp_path / 'replay.png') and replayed['metrics']
