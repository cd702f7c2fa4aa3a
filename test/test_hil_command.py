"""`thermal-mgmt test` end to end: shipped scenarios, JUnit (junitparser), the HTML report in a
real browser, reproducibility, parallel jobs, killed and hung runs, full disk, bad input."""
import json
import math
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO, alive, cli_command, descendants, wait_for_line

SCENARIOS = REPO / 'config' / 'scenarios'


def _run(spawned, tmp_path, *args, timeout=600):
    proc = spawned.start(cli_command('test', *map(str, args)))
    out, err = proc.communicate(timeout=timeout)
    return proc, out.decode(), err.decode()


def _rosbags_series(bag, topic):
    """A topic's values by another tool's reader (rosbags): Temperature in K, else .data."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        out = []
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            out.append(msg.temperature + 273.15 if hasattr(msg, 'temperature') else msg.data)
    return np.array(out)


def _copy(tmp_path, name, new_name, **changes):
    data = yaml.safe_load((SCENARIOS / name).read_text())
    data.update(name=new_name, lap=str(SCENARIOS / data['lap']), **changes)
    path = tmp_path / f'{new_name}.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
@pytest.mark.ros
def test_shipped_scenarios_verdicts_junit_and_report(spawned, tmp_path):
    names = ['controller_killed', 'pump_failure_expected_fail', 'sensor_model_noise']
    junit, report = tmp_path / 'out.xml', tmp_path / 'out.html'
    proc, out, err = _run(spawned, tmp_path, *[SCENARIOS / f'{n}.yaml' for n in names],
                          '--junit', junit, '--report', report, '--jobs', 2, '--out',
                          tmp_path / 'bags', '--json')
    assert proc.returncode == 1, err          # the expected failure fails the command
    result = json.loads(out)
    by_name = {s['name']: s for s in result['scenarios']}
    assert {n: by_name[n]['verdict'] for n in names} == {
        'controller_killed': 'PASS', 'pump_failure_expected_fail': 'FAIL',
        'sensor_model_noise': 'PASS'}
    assert by_name['pump_failure_expected_fail']['expected_verdict'] == 'FAIL'
    assert 'failure(s) expected by the scenario file' in result['summary']

    # the killed controller: its commands stop at the fault's step (10 s = step 1000), the
    # manager falls back to the mechanical pump, and every step was still answered
    bag = tmp_path / 'bags' / 'controller_killed'
    assert _rosbags_series(bag, '/controller/ff_pid/flow_command').size == 1000
    assert _rosbags_series(bag, '/pump/flow').size == 3000
    killed = by_name['controller_killed']['expectations']
    assert killed[0]['measured'] == 0.0    # lock-step: the ring waits, the fallback answers

    # measured maxima against another reader of the bag
    failed = by_name['pump_failure_expected_fail']['expectations']
    head = _rosbags_series(tmp_path / 'bags' / 'pump_failure_expected_fail',
                           '/engine/cylinder_head_temperature')
    assert failed[0]['measured'] == pytest.approx(head.max(), abs=1e-9) and head.max() > 415

    # the sensor model: the reading is the first-order lag of the solid's temperature, plus the
    # seed's noise, quantised to 0.1 K (computed here from the recorded solid temperature)
    bag = tmp_path / 'bags' / 'sensor_model_noise'
    true_k = _rosbags_series(bag, '/engine/true/cylinder_head_temperature')
    reading = _rosbags_series(bag, '/engine/cylinder_head_temperature')
    assert true_k.size == reading.size == 3000
    decay, lagged, y = math.exp(-0.01 / 0.1), np.empty(true_k.size), true_k[0]
    for k, t in enumerate(true_k):
        y = t + (y - t) * decay if k else t
        lagged[k] = y
    expect = np.round((lagged + 0.2 * np.random.default_rng(7).standard_normal(true_k.size))
                      / 0.1) * 0.1
    outside_drift = np.r_[0:2000, 2500:3000]
    assert np.abs(reading[outside_drift] - expect[outside_drift]).max() < 1e-6
    assert np.abs(reading - true_k).max() > 0.3     # the controller did not see the solid

    # JUnit: read by junitparser, one case per expectation plus the run, measured in messages
    from junitparser import Failure, JUnitXml
    xml = JUnitXml.fromfile(str(junit))
    suites = {s.name: s for s in xml}
    assert set(suites) == set(names)
    for name in names:
        cases = list(suites[name])
        assert len(cases) == 1 + len(by_name[name]['expectations'])
        failures = [c for c in cases if any(isinstance(r, Failure) for r in c.result)]
        assert suites[name].failures == len(failures)
        assert len(failures) == sum(e['verdict'] == 'FAIL' for e in by_name[name]['expectations'])
    failure = next(r for c in suites['pump_failure_expected_fail'] for r in c.result)
    assert f'measured {failed[0]["measured"]:.6g} K' in failure.message
    assert xml.tests == sum(1 + len(s['expectations']) for s in result['scenarios'])

    # the report: self-contained, one section per scenario with its plot and its bag
    text = report.read_text()
    assert 'src="http' not in text and text.count('data:image/png;base64,') == 3
    for name in names:
        assert f'<section id="{name}">' in text and str(tmp_path / 'bags' / name) in text
    _browser_check(report, tmp_path)


def _browser_check(report, tmp_path):
    """Render the report in headless Chromium: the verdict colours must be on the page."""
    browser = shutil.which('chromium') or shutil.which('chromium-browser')
    if browser is None:
        pytest.skip('no chromium on PATH: the report was not checked in a browser')
    shot = tmp_path / 'report.png'
    subprocess.run([browser, '--headless', '--no-sandbox', '--disable-gpu',
                    f'--screenshot={shot}', '--window-size=1200,1600', report.as_uri()],
                   check=True, capture_output=True, timeout=120)
    import matplotlib.image as mpimg
    pixels = (mpimg.imread(shot)[..., :3] * 255).round().astype(int)
    green = np.all(pixels == (0x1a, 0x7f, 0x37), axis=-1).sum()
    red = np.all(pixels == (0xcf, 0x22, 0x2e), axis=-1).sum()
    assert green > 200 and red > 200, (green, red)   # PASS and FAIL cells were drawn


@pytest.mark.slow
@pytest.mark.ros
def test_reproducible_in_parallel_jobs_and_full_disk_keeps_the_bags(spawned, tmp_path):
    """Two copies of a kill scenario (two processes each, localhost discovery) and two of a
    seeded noise scenario, two at a time: the same values to 1e-9, no cross-talk. The report
    goes to a full file system: one line, exit 2, the bags complete."""
    files = [_copy(tmp_path, 'controller_killed.yaml', f'kill_{i}') for i in 'ab'] + \
        [_copy(tmp_path, 'sensor_model_noise.yaml', f'noise_{i}') for i in 'ab']
    full = tmp_path / 'full'
    full.mkdir()
    mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=32k', 'tmpfs', str(full)],
                             capture_output=True).returncode == 0
    try:
        proc, out, err = _run(spawned, tmp_path, *files, '--jobs', 2, '--json', '--out',
                              tmp_path / 'bags', '--report', full / 'report.html')
        if mounted:
            assert proc.returncode == 2, err
            last = err.strip().splitlines()[-1]
            assert last.startswith('thermal-mgmt test: error: --report') and \
                'No space left on device' in last and 'Traceback' not in err
        else:
            assert proc.returncode == 0, err
    finally:
        if mounted:
            subprocess.run(['umount', str(full)], check=True)
    by_name = {s['name']: s for s in json.loads(out)['scenarios']}
    for kind in ('kill', 'noise'):
        a, b = by_name[f'{kind}_a'], by_name[f'{kind}_b']
        assert a['verdict'] == b['verdict'] == 'PASS'
        for ea, eb in zip(a['expectations'], b['expectations']):
            assert abs(ea['measured'] - eb['measured']) <= 1e-9, (ea, eb)
        series = [_rosbags_series(tmp_path / 'bags' / f'{kind}_{i}',
                                  '/engine/cylinder_head_temperature') for i in 'ab']
        assert series[0].size == 3000 and np.abs(series[0] - series[1]).max() <= 1e-9
    if not mounted:
        pytest.skip('mount not permitted: the full-disk case was not run')


def _scenario_processes():
    return [pid for pid in map(int, filter(str.isdigit, os.listdir('/proc')))
            if b'thermal_mgmt.graph.scenario' in _cmdline(pid) and alive(pid)]


def _cmdline(pid):
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes()
    except OSError:
        return b''


@pytest.mark.slow
@pytest.mark.ros
def test_hung_and_killed_runs_fail_and_leave_no_process(spawned, tmp_path):
    hung = _copy(tmp_path, 'controller_killed.yaml', 'hung', timeout_s=4.0)
    killed = _copy(tmp_path, 'controller_nan.yaml', 'killed')
    proc = spawned.start(cli_command('test', hung, killed, '--jobs', 2, '--json', '--out',
                                     tmp_path / 'bags', '--junit', tmp_path / 'out.xml'))
    wait_for_line(proc.stderr, 'killed: running', 60)
    worker = next(pid for pid in descendants(proc.pid)
                  if b'thermal_mgmt.graph.scenario' in _cmdline(pid)
                  and b'killed' in Path(json.loads(_spec(pid))['scenario']).name.encode())
    spawned.remember_tree(proc)
    os.kill(worker, signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    by_name = {s['name']: s for s in json.loads(out)['scenarios']}
    assert by_name['hung']['verdict'] == 'FAIL' and 'timeout of 4 s' in \
        by_name['hung']['run_problem']
    assert by_name['killed']['verdict'] == 'FAIL' and 'without a result' in \
        by_name['killed']['run_problem']
    assert all(e['verdict'] == 'FAIL' for s in by_name.values() for e in s['expectations'])
    from junitparser import JUnitXml
    run_cases = [c for s in JUnitXml.fromfile(str(tmp_path / 'out.xml')) for c in s
                 if c.name == 'graph run']
    assert len(run_cases) == 2 and all(not c.is_passed for c in run_cases)
    left = [pid for pid in spawned.known if alive(pid)]
    assert not left and not _scenario_processes(), left


def _spec(pid):
    spec = next(a for a in _cmdline(pid).split(b'\0') if a.endswith(b'spec.json'))
    return Path(spec.decode()).read_text()


@pytest.mark.parametrize('content, needle', [
    ('controller: ff_pid\n', 'missing key "expectations"'),
    ('controller: warp\nexpectations: [{kind: no_message_lost}]\n', 'controller "warp"'),
    ('controller: pid\nfaults: [{kind: sensor_stuck, start_s: 500}]\n'
     'expectations: [{kind: no_message_lost}]\n', 'not before the end of the run'),
    ('controller: pid\nfaults: [{kind: sensor_delay, delay_s: 0.015}]\n'
     'expectations: [{kind: no_message_lost}]\n', 'not a whole number'),
    ('controller: [1\n', 'not valid YAML'),
    ('controller: pid\nfaults: [{kind: topic_lost, topic: /nope}]\n'
     'expectations: [{kind: no_message_lost}]\n', 'topic /nope is not a topic of the graph'),
])
def test_bad_scenarios_are_one_line_exit_2_before_anything_runs(content, needle, tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(content)
    proc = subprocess.run(cli_command('test', path, '--out', tmp_path / 'bags'),
                          capture_output=True, text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 2 and needle in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / 'bags').exists()


def test_unwritable_report_path_is_one_line_exit_2(tmp_path):
    scenario = SCENARIOS / 'controller_nan.yaml'
    for report, needle in ((tmp_path / 'no' / 'r.html', 'does not exist'),
                           ('/proc/r.html', 'not writable')):
        proc = subprocess.run(cli_command('test', scenario, '--report', report, '--out',
                                          tmp_path / 'bags'),
                              capture_output=True, text=True, cwd=REPO, timeout=60)
        assert proc.returncode == 2 and needle in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1


def test_every_shipped_scenario_is_valid_and_says_what_it_expects():
    from thermal_mgmt.hil.schema import load_scenario
    files = sorted(SCENARIOS.glob('*.yaml'))
    scenarios = [load_scenario(p) for p in files]
    assert len({s.name for s in scenarios}) == len(files) >= 6
    failing = [s for s in scenarios if s.expected_verdict == 'FAIL']
    assert failing and all('expected_fail' in s.name and s.reason for s in failing)
    assert {f.host for s in scenarios for f in s.faults} >= {'sensor', 'pump', 'controller'}
    from thermal_mgmt.model.lap import load_lap
    assert all(load_lap(s.lap).duration_s <= 40 for s in scenarios)


@pytest.mark.slow
@pytest.mark.ros
def test_sensor_dropout_and_topic_delay_in_the_graph(spawned, tmp_path):
    """A sensor dropout stalls the PID: the fallback answers the dropout's first step; a
    delayed topic carries the messages of d steps earlier; the bag records both windows."""
    scenario = tmp_path / 'dropout.yaml'
    scenario.write_text(yaml.safe_dump({
        'name': 'dropout', 'lap': str(SCENARIOS / 'sprint_lap.csv'), 'controller': 'pid',
        'faults': [{'kind': 'sensor_dropout', 'start_s': 10.0, 'end_s': 12.0},
                   {'kind': 'topic_delay', 'topic': '/engine/water_temperature',
                    'delay_s': 0.05, 'start_s': 5.0, 'end_s': 6.0}],
        'expectations': [{'kind': 'fallback_within', 'fault': 0, 'max_periods': 0},
                         {'kind': 'no_message_lost'}]}))
    proc, out, err = _run(spawned, tmp_path, scenario, '--json', '--out', tmp_path / 'bags')
    assert proc.returncode == 0, err
    assert json.loads(out)['scenarios'][0]['verdict'] == 'PASS'
    bag = tmp_path / 'bags' / 'dropout'
    reading = _rosbags_series(bag, '/engine/cylinder_head_temperature')
    true_k = _rosbags_series(bag, '/engine/true/cylinder_head_temperature')
    assert true_k.size == 3000 and reading.size == 3000 - 200     # 2 s of no message
    water = _rosbags_series(bag, '/engine/water_temperature')
    assert water.size == 3000
    # in the delay window's first 5 steps the messages of 5 steps before come again
    assert np.array_equal(water[500:505], water[495:500])
    assert not np.array_equal(water[600:605], water[595:600])
    events = [json.loads(m) for m in _rosbags_series_raw(bag, '/hil/fault_events')]
    assert sorted((e['name'], e['event'], e['step']) for e in events) == [
        ('sensor_dropout@10s', 'end', 1200), ('sensor_dropout@10s', 'start', 1000),
        ('topic_delay@5s', 'end', 600), ('topic_delay@5s', 'start', 500)]


def _rosbags_series_raw(bag, topic):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [store.deserialize_cdr(raw, c.msgtype).data
                for c, _, raw in reader.messages(connections=conns)]
