"""A graph across launchers with hardware in the loop: `run --without` / `run --only`.

Three processes in one ROS domain, as two hosts and a rig would be: launcher A runs the graph
without the pump actuator (a stand-in "hardware pump" obeys /pump/flow_command and reports
/pump/flow) and without the mechanical candidate, which launcher B runs (`--only`). One start
gate (A runs the plant), readiness across both, every step recorded.
"""
import json
import signal
import sys

import pytest

from conftest import cli_command, write_test_lap
from thermal_mgmt import topics
from thermal_mgmt.bag import open_bag
from thermal_mgmt.errors import UserError
from thermal_mgmt.graph.split import GraphSplit

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.usefixtures('realtime_alone')]

# The rig: an ideal pump (the flow follows the command at once, within the pump's limits).
HARDWARE_PUMP = '''
import json, os, signal
from thermal_mgmt import topics
from thermal_mgmt.graph.ladder import ladder_priority
# hardware does not share our cores: the rig runs at the pump's rung (its DDS threads, created
# by rclpy.init below, inherit it), so the other tests' load cannot hold its answers back
try:
    os.sched_setscheduler(0, os.SCHED_FIFO,
                          os.sched_param(ladder_priority(topics.PUMP_NODE, 50)))
except OSError:
    pass
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64
from thermal_mgmt.nodes.common import DATA_QOS
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(1))
node = rclpy.create_node('rig_pump')
pub = node.create_publisher(Float64, topics.PUMP_FLOW, DATA_QOS)
answered, readers = [], []
def obey(msg):
    flow = min(max(msg.data, 0.1), 6.0)
    answered.append(flow)
    readers.append(pub.get_subscription_count())   # the readers this writer has matched
    pub.publish(Float64(data=flow))
node.create_subscription(Float64, topics.PUMP_COMMAND, obey, DATA_QOS)
executor = EventsExecutor()
executor.add_node(node)
while not stop:
    executor.spin_once(timeout_sec=0.1)
print(json.dumps({'answered': answered, 'readers': readers}))
'''

PLANNED = ['lap_player', 'engine_plant', 'pump_actuator', 'controller_manager',
           'mechanical_pump', 'pid_controller', 'recorder']


def test_split_rules():
    split = GraphSplit(PLANNED, without=['pump_actuator'])
    assert 'pump_actuator' not in split.local + split.expected and split.gives_start
    other = GraphSplit(PLANNED, only=['mechanical_pump'], without=['pump_actuator'])
    assert other.local == ['mechanical_pump'] and not other.gives_start
    assert 'engine_plant' in other.expected and 'pump_actuator' not in other.expected
    assert GraphSplit(PLANNED).complete
    for kwargs, message in (
            ({'without': ['pump']}, '--without pump: not a node of this graph'),
            ({'only': ['pid_controller'], 'lockstep': True}, 'lock-step needs every node'),
            ({'without': ['pump_actuator'], 'rate': 10.0}, 'runs in real time'),
            ({'only': ['recorder'], 'without': ['recorder']}, 'in --without and --only')):
        with pytest.raises(UserError, match=message):
            GraphSplit(PLANNED, **kwargs)


def test_two_launchers_and_a_hardware_pump(tmp_path, spawned):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=5.0)
    bag_dir = tmp_path / 'hil'
    common = ['run', '--controller', 'pid', '--lap', lap, '--laps', '1', '--bag', bag_dir,
              '--json', '--quiet']
    rig = spawned.start([sys.executable, '-c', HARDWARE_PUMP])
    other = spawned.start(cli_command(*common, '--only', 'mechanical_pump',
                                      '--without', 'pump_actuator'))
    main = spawned.start(cli_command(*common, '--without', 'pump_actuator,mechanical_pump',
                                     '--single-process'))
    out, err = main.communicate(timeout=240)
    assert main.returncode == 0, err.decode()[-3000:]
    other_out, other_err = other.communicate(timeout=60)
    assert other.returncode == 0, other_err.decode()[-3000:]
    assert b'waiting for the launcher of the engine plant' in other_err
    rig.send_signal(signal.SIGINT)
    rig_out, _ = rig.communicate(timeout=30)
    rig_log = json.loads(rig_out)
    answered = rig_log['answered']
    # A writer sends only to the readers it has matched itself; the start gate sees the
    # recorder's side of that match, not the rig's (hardware reports nothing): answers the rig
    # sent before it had matched every reader cannot be in the bag.
    matched_all = rig_log['readers'].index(max(rig_log['readers']))
    result = json.loads(out)
    steps = result['run']['steps']
    assert result['ok'] and result['metrics']
    assert json.loads(other_out)['ok']
    with open_bag(bag_dir) as bag:
        counts = {t.name: t.message_count for t in bag.topics()}
        flows = [msg.data for _, msg in bag.decoded([topics.PUMP_FLOW])]
    assert counts[topics.GRAPH_START] == 1                      # one start gate
    assert counts[topics.HEAD_TEMPERATURE] == steps
    # the mechanical candidate of launcher B ran through the whole run
    assert counts[topics.candidate_command_topic('mechanical')] >= 0.9 * steps
    # the recorded pump flows are the rig's answers, in order and without a gap, from the
    # latest when the rig had matched every reader on (a rig that lags on a loaded machine may
    # still answer queued commands after the recorder closed)
    start = _offset(flows, answered)
    assert start is not None and start <= matched_all and len(flows) >= 0.95 * steps, (
        f'{len(flows)} flows recorded, {len(answered)} answered by the rig, {steps} steps, '
        f'{counts[topics.PUMP_COMMAND]} commands recorded; the flows are the rig\'s answers '
        f'from {start} on (None: not a run of them); it had matched every reader at {matched_all}')


def _offset(recorded, answered):
    """The index of `answered` from which `recorded` is its slice, or None."""
    for k in range(len(answered) - len(recorded) + 1):
        if answered[k:k + len(recorded)] == recorded:
            return k
    return None
