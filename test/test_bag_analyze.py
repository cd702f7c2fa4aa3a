"""analyze / plot / replay on the shipped sample bag: the same numbers as `simulate`."""
import json
import pathlib
import shutil
import subprocess
import sys

import pytest
from rosbags.rosbag2 import Reader

from thermal_mgmt import paths
from thermal_mgmt.analysis import run_metrics
from thermal_mgmt.bag import open_bag
from thermal_mgmt.bag.writer import BagWriter
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.metrics import METRIC_KEYS
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.simulate import Simulator

SAMPLE = pathlib.Path(__file__).resolve().parents[1] / 'bags' / 'sample_lap'


def cli(*args, timeout=120):
    return subprocess.run([sys.executable, '-m', 'thermal_mgmt.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def sample_info():
    _, series = run_metrics(SAMPLE)
    return series.info


def test_sample_bag_is_small_and_standard():
    assert sum(p.stat().st_size for p in SAMPLE.iterdir()) < 5 * 2**20
    with Reader(SAMPLE) as reader:  # rosbags opens the directory
        topics = {c.topic for c in reader.connections}
    assert {'/engine/cylinder_head_temperature', '/pump/flow', '/engine/speed'} <= topics


@pytest.mark.slow
def test_analyze_equals_simulate(sample_info):
    """The sample was recorded in lock-step: its metrics are the offline kernel's."""
    result = cli('analyze', SAMPLE, '--json')
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    cfg = load_config(paths.default_config_path()).with_pid(anti_windup=sample_info['anti_windup'])
    sim = Simulator(cfg, load_lap(paths.default_lap_path()), laps=sample_info['laps'])
    offline = sim.run(sample_info['controller'], target_k=sample_info['target_k']).metrics
    for key in METRIC_KEYS:
        assert out['metrics'][key] == pytest.approx(offline[key], rel=1e-6, abs=1e-6), key
    assert out['lap'] == 1 and out['run']['controller'] == 'ff_pid'


@pytest.mark.ros
@pytest.mark.slow
def test_replay_against_mechanical_and_compare(tmp_path):
    mech = tmp_path / 'mech'
    result = cli('replay', SAMPLE, '--controller', 'mechanical', '--lockstep', '--bag', mech,
                 '--json', timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    assert 'replayed lap' in json.loads(result.stdout)['run']['lap']
    # the fastest graph there is (the mechanical law runs ahead of the plant): nothing lost
    steps = json.loads(result.stdout)['run']['steps']
    with open_bag(mech) as bag:
        counts = {t.name: t.message_count for t in bag.topics()}
    for topic in ('/engine/speed', '/engine/full_load', '/engine/cylinder_head_temperature',
                  '/engine/water_temperature', '/engine/heat_flow', '/pump/flow',
                  '/pump/flow_command', '/controller/mechanical/flow_command'):
        assert counts[topic] == steps, (topic, counts[topic], steps)
    compared = cli('analyze', SAMPLE, '--reference', mech, '--json')
    assert compared.returncode == 0, compared.stderr
    out = json.loads(compared.stdout)
    ref = out['reference']['metrics']
    assert ref['max_temperature_k'] == pytest.approx(407.0, abs=0.05)  # calibrated on this lap
    assert out['metrics']['heat_saving_kw'] == pytest.approx(
        ref['mean_heat_flow_kw'] - out['metrics']['mean_heat_flow_kw'])
    assert out['differences']['std_temperature_k'] < 0  # FF + PID is steadier than the pump
    png = tmp_path / 'cmp.png'
    plotted = cli('plot', SAMPLE, '--reference', mech, '-o', png)
    assert plotted.returncode == 0, plotted.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 50_000


@pytest.mark.parametrize('args, message', [
    (['--lap', '2'], '--lap 2: the bag holds 1 complete lap(s) (allowed: 1..1)'),
])
@pytest.mark.slow
def test_analyze_bad_lap(args, message):
    result = cli('analyze', SAMPLE, *args)
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_analyze_bag_without_run_topics(tmp_path):
    from std_msgs.msg import Float64
    bag = tmp_path / 'other'
    with BagWriter(bag) as writer:
        writer.add_topic('/x', 'std_msgs/msg/Float64')
        writer.write_message('/x', Float64(data=1.0), 1)
    before = (bag / 'other_0.mcap').read_bytes()
    result = cli('analyze', bag)
    assert result.returncode == 2
    assert 'missing topic(s) /engine/cylinder_head_temperature' in result.stderr
    assert 'Traceback' not in result.stderr and (bag / 'other_0.mcap').read_bytes() == before


@pytest.mark.slow
def test_truncated_bag_says_recover(tmp_path):
    cut = tmp_path / 'cut'
    shutil.copytree(SAMPLE, cut)
    mcap = cut / 'sample_lap_0.mcap'
    mcap.write_bytes(mcap.read_bytes()[:len(mcap.read_bytes()) // 2])
    result = cli('analyze', cut)
    assert result.returncode == 2 and 'recover' in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_replay_unknown_controller_is_one_line(tmp_path):
    result = cli('replay', SAMPLE, '--controller', 'bang_bang', '--lockstep',
                 '--bag', tmp_path / 'x')
    assert result.returncode == 2 and 'unknown controller "bang_bang"' in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / 'x').exists()
