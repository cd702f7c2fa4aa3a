"""`thermal-mgmt test` beyond lock-step on the lumped plant: an external controller under test
(real time), the detailed plant's positions and boiling margin, a real-time scenario on the wall
clock, and the combinations refused before anything runs."""
import json
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml

from conftest import REPO, cli_command, write_test_lap

# An external controller under test, not ours: a proportional law on the reading it sees,
# published as a candidate of the graph's discovery convention, silent after SILENT_AFTER
# answers (a controller that hangs). It prints what it sent.
SILENT_AFTER = 300
RIG_CONTROLLER = '''
import json, signal, rclpy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Temperature
from std_msgs.msg import Float64
from thermal_mgmt import topics
from thermal_mgmt.nodes.common import DATA_QOS
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node('rig_controller')
pub = node.create_publisher(Float64, topics.candidate_command_topic('rig'), DATA_QOS)
sent, stop = [], []
signal.signal(signal.SIGINT, lambda *_: stop.append(True))
def law(msg):
    if len(sent) >= %d:
        return
    sent.append(min(max(1.0 + 0.1 * (msg.temperature + 273.15 - 400.0), 0.3), 3.0))
    pub.publish(Float64(data=sent[-1]))
node.create_subscription(Temperature, topics.HEAD_TEMPERATURE, law, DATA_QOS)
while not stop:
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps({'sent': sent}))
''' % SILENT_AFTER


def _rig_law(temperature_k):
    return np.clip(1.0 + 0.1 * (temperature_k - 400.0), 0.3, 3.0)


def _messages(bag, topic):
    """A topic's (log time ns, message) by another tool's reader (rosbags)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [(t, store.deserialize_cdr(raw, c.msgtype))
                for c, t, raw in reader.messages(connections=conns)]


def _kelvin(bag, topic):
    return np.array([m.temperature + 273.15 for _, m in _messages(bag, topic)])


def _scenario(tmp_path, name, lap_s=5.0, **fields):
    lap = write_test_lap(tmp_path / f'{name}_lap.csv', duration_s=lap_s)
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(dict(name=name, lap=str(lap), **fields)))
    return path


def _test(spawned, *args, timeout=180):
    proc = spawned.start(cli_command('test', *map(str, args), '--json'))
    out, err = proc.communicate(timeout=timeout)
    return proc, out.decode(), err.decode()


@pytest.mark.slow
@pytest.mark.ros
def test_external_controller_under_test_in_real_time(spawned, tmp_path, ros_domain):
    """The run waits for the external node and forwards its commands from the first step (the
    bag's pump commands are its law of the recorded readings); when it goes silent the
    watchdog hands the pump to the fallback running beside it."""
    scenario = _scenario(tmp_path, 'external', controller={'external': 'rig'},
                         time_mode='realtime',
                         expectations=[{'kind': 'max_temperature', 'max_k': 420},
                                       {'kind': 'no_message_lost'}])
    rig = spawned.start([sys.executable, '-c', RIG_CONTROLLER])
    proc, out, err = _test(spawned, scenario, '--out', tmp_path / 'bags',
                           '--domain-id', ros_domain)
    rig.send_signal(signal.SIGINT)
    sent = json.loads(rig.communicate(timeout=30)[0])['sent']
    assert proc.returncode == 0, err
    assert 'waiting for the external controller rig on /controller/rig/flow_command' in err
    result = json.loads(out)['scenarios'][0]
    assert result['verdict'] == 'PASS' and not result['run_problem']
    bag = tmp_path / 'bags' / 'external'
    reading = _kelvin(bag, '/engine/cylinder_head_temperature')
    commands = np.array([m.data for _, m in _messages(bag, '/pump/flow_command')])
    n = SILENT_AFTER
    assert reading.size == 500 and len(sent) == n
    # the first n steps' commands are the rig's answers to those steps' readings, in order
    assert list(commands[:n]) == sent
    np.testing.assert_allclose(commands[:n], _rig_law(reading[:n]), rtol=0, atol=1e-12)
    # then a few periods of silence (the watchdog's 3) and the mechanical fallback to the end
    mechanical = {m.data for _, m in _messages(bag, '/controller/mechanical/flow_command')}
    assert 500 - 10 <= commands.size < 500 and set(commands[n:]) <= mechanical
    active = [m.data for _, m in _messages(bag, '/controller_manager/active_controller')]
    assert active == ['rig', 'mechanical']     # active from the start, until the watchdog
    switch = [json.loads(m.data) for _, m in _messages(bag, '/controller_manager/switch_events')]
    assert [(e['previous'], e['active']) for e in switch] == [('rig', 'mechanical')]
    assert switch[0]['reason'].startswith('watchdog')
    info = json.loads(_messages(bag, '/graph/start')[0][1].data)
    assert info['controller'] == 'rig' and info['external_controller'] == 'rig'
    measured = result['expectations'][0]['measured']
    assert measured == pytest.approx(reading.max(), abs=1e-9)   # ideal sensor: solid = reading


@pytest.mark.slow
@pytest.mark.ros
def test_detailed_plant_position_and_boiling_margin(spawned, tmp_path):
    """Lock-step on the detailed plant: a position's maximum and the boiling margin, against
    the bag read by rosbags and the saturation temperature by iapws (IAPWS-IF97)."""
    from iapws import IAPWS97

    from thermal_mgmt import paths
    from thermal_mgmt.model.params import load_config
    scenario = _scenario(tmp_path, 'detailed', controller='ff_pid', plant='detailed',
                         expectations=[{'kind': 'max_temperature', 'position': 'exhaust_roof_1',
                                        'max_k': 520},
                                       {'kind': 'boiling_margin', 'min_k': 5}])
    proc, out, err = _test(spawned, scenario, '--out', tmp_path / 'bags', timeout=300)
    assert proc.returncode == 0, err
    result = json.loads(out)['scenarios'][0]
    assert result['verdict'] == 'PASS'
    position, margin = (e['measured'] for e in result['expectations'])
    bag = tmp_path / 'bags' / 'detailed'
    roof = _kelvin(bag, '/engine/head/exhaust_roof_1')
    assert roof.size == 500 and position == pytest.approx(roof.max(), abs=1e-9)
    # the position is hotter than the command position: the expectation reads the position
    assert roof.max() > _kelvin(bag, '/engine/cylinder_head_temperature').max() + 1.0
    water = _kelvin(bag, '/engine/water_temperature')
    pressure_pa = load_config(paths.default_config_path()).engine.coolant_pressure_pa
    t_sat = IAPWS97(P=pressure_pa * 1e-6, x=0.0).T
    assert water.size == 500 and margin == pytest.approx(t_sat - water.max(), abs=0.01)


@pytest.mark.slow
@pytest.mark.ros
def test_realtime_scenario_runs_on_the_wall_clock(spawned, tmp_path):
    """Real time: verdicts come out, the plant steps every 10 ms of wall time, and a sensor
    fault acts in its window of the run (the reading beside the solid's temperature)."""
    scenario = _scenario(tmp_path, 'realtime', controller='pid', time_mode='realtime',
                         faults=[{'kind': 'sensor_offset', 'offset_k': 2.0, 'start_s': 2.0,
                                  'end_s': 3.0}],
                         expectations=[{'kind': 'max_temperature', 'max_k': 420},
                                       {'kind': 'no_message_lost'}])
    proc, out, err = _test(spawned, scenario, '--out', tmp_path / 'bags')
    assert proc.returncode == 0, err
    result = json.loads(out)['scenarios'][0]
    assert result['verdict'] == 'PASS'
    bag = tmp_path / 'bags' / 'realtime'
    temps = _messages(bag, '/engine/true/cylinder_head_temperature')
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in temps])
    log_s = np.array([t for t, _ in temps]) * 1e-9
    started = json.loads(_messages(bag, '/graph/start')[0][1].data)['started_wall_s']
    assert stamps.size == 500
    # the plant's stamps are the wall clock, one period apart, from the start of the run on
    assert 0.0 <= stamps[0] - started < 5.0
    assert np.median(np.diff(stamps)) == pytest.approx(0.01, rel=0.01)
    assert stamps[-1] - stamps[0] == pytest.approx(4.99, abs=0.05)
    assert log_s[-1] - log_s[0] == pytest.approx(4.99, abs=0.5)   # received on the wall clock
    reading = _kelvin(bag, '/engine/cylinder_head_temperature')
    true_k = np.array([m.temperature + 273.15 for _, m in temps])
    offset = reading - true_k
    np.testing.assert_allclose(offset[200:300], 2.0, atol=1e-9)
    np.testing.assert_allclose(np.delete(offset, np.s_[200:300]), 0.0, atol=1e-9)
    assert result['expectations'][0]['measured'] == pytest.approx(true_k.max(), abs=1e-9)


@pytest.mark.parametrize('fields, needle', [
    ({'controller': {'external': 'rig'}}, 'controller external rig: needs time_mode realtime'),
    ({'controller': {'external': 'pid'}, 'time_mode': 'realtime'}, 'not a built-in'),
    ({'controller': {'external': 'rig'}, 'time_mode': 'realtime',
      'faults': [{'kind': 'controller_nan'}]}, 'not in the external rig'),
    ({'controller': {'rig': 1}}, 'controller: unknown key "rig" (allowed: external)'),
    ({'time_mode': 'realtime', 'faults': [{'kind': 'sensor_dropout', 'start_s': 1.0}]},
     'faults[0] (sensor_dropout): lock-step only'),
    ({'time_mode': 'realtime',
      'faults': [{'kind': 'topic_lost', 'topic': '/engine/water_temperature'}]},
     'faults[0] (topic_lost): lock-step only'),
])
def test_combinations_that_cannot_work_are_one_line_exit_2(fields, needle, tmp_path):
    scenario = _scenario(tmp_path, 'bad', **dict({'controller': 'pid', 'expectations': [
        {'kind': 'no_message_lost'}]}, **fields))
    proc = subprocess.run(cli_command('test', scenario, '--out', tmp_path / 'bags'),
                          capture_output=True, text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 2 and needle in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / 'bags').exists()
