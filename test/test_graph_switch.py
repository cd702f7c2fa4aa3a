"""Live switch under load: bumpless (<= 0.05 kg/s), no gap (median <= 1.5 periods); services.

The run uses the default `--realtime auto` (SCHED_FIFO where permitted). The gap is judged on
five switches of one run by the pump's own answer stamps: their median gap <= 1.5 periods (the
documented bound; a lone stall of this shared machine during one switch moves a maximum, not
the median).
"""
import json
import pathlib
import subprocess
import time

import numpy as np
import pytest
import yaml

from conftest import cli_command, wait_for_line, write_test_lap
from thermal_mgmt import analysis, paths

PERIOD_S = 0.01


@pytest.fixture(scope='module')
def switched_run(tmp_path_factory):
    from conftest import Spawned
    tmp = tmp_path_factory.mktemp('switch')
    lap = write_test_lap(tmp / 'steady.csv', duration_s=36.0, constant=True)
    bag = tmp / 'bag'
    # These tests are about switching: a longer watchdog than the default 3 periods keeps this
    # shared machine's stalls of one process (30-350 ms seen) from tripping it
    # (test_graph_faults tests the default).
    graph = yaml.safe_load((pathlib.Path(paths.config_dir()) / 'graph.yaml').read_text())
    graph['controller_manager']['ros__parameters']['watchdog_periods'] = 100.0
    graph['pump_actuator']['ros__parameters']['command_timeout_periods'] = 150.0
    graph_file = tmp / 'graph.yaml'
    graph_file.write_text(yaml.safe_dump(graph))
    spawned = Spawned()
    try:
        proc = spawned.start(cli_command('run', '--json', '--controller', 'mechanical',
                                         '--laps', 1, '--lap', lap, '--bag', bag,
                                         '--graph-config', graph_file,
                                         '--candidates', 'mechanical,ff_pid,pid'))
        wait_for_line(proc.stderr, 'graph up', 60)
        time.sleep(6.0)   # steady state under the mechanical law
        replies = {}
        for name in ('ff_pid', 'nonsense'):
            r = subprocess.run(cli_command('switch', name, '--json', '--timeout', '2'),
                               capture_output=True, text=True, timeout=30)
            replies[name] = r
        params = _set_params(switches=('pid', 'mechanical', 'pid', 'ff_pid'))  # 5 in all
        status = subprocess.run(cli_command('status', '--json'), capture_output=True, text=True,
                                timeout=30)
        out, err = proc.communicate(timeout=60)
        yield {'proc': proc, 'out': out, 'err': err, 'bag': bag, 'replies': replies,
               'status': status, 'params': params}
    finally:
        spawned.cleanup()


def _set_params(switches=()):
    """Run-time gains: a positive kp is rejected with a reason, a valid one accepted.

    Then `switches` through the manager's service, 0.5 s apart (one client: no discovery each).
    """
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.signals import SignalHandlerOptions
    owned = not rclpy.ok()  # other modules' fixtures may keep the default context up
    if owned:
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('test_switch_params')
    try:
        client = node.create_client(SetParameters, '/pid_controller/set_parameters')
        assert client.wait_for_service(timeout_sec=10)
        results = []
        for kp in (0.5, -1.2):
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=kp)
            future = client.call_async(SetParameters.Request(
                parameters=[Parameter(name='control.pid.kp_kg_k_s', value=value)]))
            rclpy.spin_until_future_complete(node, future, timeout_sec=10)
            results.append(future.result().results[0])
        switch = node.create_client(SetParameters, '/controller_manager/switch_controller')
        assert switch.wait_for_service(timeout_sec=10)
        for name in switches:
            value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=name)
            future = switch.call_async(SetParameters.Request(
                parameters=[Parameter(name='activate', value=value)]))
            rclpy.spin_until_future_complete(node, future, timeout_sec=10)
            assert json.loads(future.result().results[0].reason)['result'] == 'switched'
            time.sleep(0.5)
        return results
    finally:
        node.destroy_node()
        if owned:
            rclpy.shutdown()


def test_switch_cli_reports_effect(switched_run):
    r = switched_run['replies']['ff_pid']
    assert r.returncode == 0, r.stderr
    reply = json.loads(r.stdout)
    assert reply['reply']['result'] == 'switched'
    eff = reply['effective']
    assert eff['from'] == 'mechanical' and eff['to'] == 'ff_pid'
    assert eff['effective_at_s'] >= eff['requested_at_s']
    # What it reports is what the pump got: the forwarded commands, as recorded, change source
    # at the reported step. (How soon a switch takes effect is judged on the median of five
    # switches in test_switch_is_bumpless_and_gapless: one sample is one stall of this machine.)
    commands = [value for _, value in analysis.read_run(switched_run['bag']).command]
    step = eff['effective_step']
    assert commands[step - 1] == eff['last_command'] and commands[step] == eff['first_command']


def test_unknown_switch_is_rejected(switched_run):
    r = switched_run['replies']['nonsense']
    assert r.returncode == 2 and 'unknown controller' in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_status_lists_candidates(switched_run):
    s = switched_run['status']
    assert s.returncode == 0, s.stderr
    listing = json.loads(s.stdout)
    assert listing['active'] == 'ff_pid', listing
    names = {c['name']: c for c in listing['candidates']}
    assert {'mechanical', 'ff_pid', 'pid'} <= set(names), listing
    assert {'mechanical', 'ff_pid', 'pid'} <= set(names)
    assert names['ff_pid']['state'] == 'active' and names['pid']['state'] == 'inactive'
    assert names['pid']['messages'] > 0 and names['mechanical']['messages'] > 0
    assert any(n.endswith('/engine_plant') for n in listing['nodes']), listing['nodes']
    # one name per node: the recorder's helper node is not renamed to /recorder too
    assert len(set(listing['nodes'])) == len(listing['nodes']), listing['nodes']
    assert '/recorder' in listing['nodes']


def test_runtime_gain_validation(switched_run):
    rejected, accepted = switched_run['params']
    # the gain's range (validation.BOUNDS, declared by the node) refuses it in rclpy
    assert not rejected.successful and 'out of range' in rejected.reason
    assert 'Max: 0.0' in rejected.reason, rejected.reason
    assert accepted.successful


def test_bag_records_switch_events_and_parameters(switched_run):
    from thermal_mgmt.bag import open_bag
    with open_bag(switched_run['bag']) as bag:
        events = [json.loads(msg.data)
                  for _, msg in bag.decoded(['/controller_manager/switch_events'])]
        start = [json.loads(msg.data) for _, msg in bag.decoded(['/graph/start'])]
    requests = [e for e in events if e['event'] == 'request']
    assert {(e['request'].get('activate'), e['result']) for e in requests} >= {
        ('ff_pid', 'switched'), ('nonsense', 'rejected')}
    switch = [e for e in events if e['event'] == 'switch']
    assert switch and switch[0]['previous'] == 'mechanical' and switch[0]['active'] == 'ff_pid'
    assert switch[0]['time_s'] >= requests[0]['requested_at_s']
    params = start[-1]['parameters']
    pid = params['pid_controller']['ros__parameters']['control']['pid']
    # the model config's anti-windup, as `simulate` resolves it
    assert pid['anti_windup'] == params['/**']['ros__parameters']['control']['pid']['anti_windup']
    assert params['/**']['ros__parameters']['engine']['wall_thickness_m'] == 0.015


def test_switch_is_bumpless_and_gapless(switched_run):
    assert switched_run['proc'].returncode == 0, switched_run['err'][-2000:]
    series = analysis.read_run(switched_run['bag'])
    t_switch = [t for t, name in series.active if name == 'ff_pid']
    assert t_switch, 'no switch recorded'
    times = np.array([t for t, _ in series.command])
    values = np.array([v for _, v in series.command])
    i = int(np.searchsorted(times, t_switch[0]))      # first command after the switch
    bump = abs(values[i] - values[i - 1])
    assert bump <= 0.05, (values[i - 3:i + 3], bump)
    # gaps: the pump's answer stamps (node clock) around each switch's time (manager's clock)
    from thermal_mgmt.bag import open_bag
    with open_bag(switched_run['bag']) as b:
        answers = np.array(sorted(m.stamp.sec + m.stamp.nanosec * 1e-9 for _, m in b.decoded(
            ['/pump/flow_stamp'])))
        events = [json.loads(m.data) for _, m in b.decoded(['/controller_manager/switch_events'])]
    switches = [e['time_s'] for e in events if e['event'] == 'switch']
    assert len(switches) == 5, events
    gaps = []
    for t in switches:
        j = int(np.searchsorted(answers, t))
        gaps.append(np.diff(answers[max(j - 2, 0):j + 3]).max())
    assert np.median(gaps) <= 1.5 * PERIOD_S, gaps
