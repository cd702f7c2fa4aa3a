"""The live view both ways: Foxglove's services, parameters and playback control, as the
Foxglove app uses them (test/foxglove_client.py speaks the protocol), checked in the bag the run
recorded (what the graph really did) and in the player's own replies.
"""
import asyncio
import json
import signal

import pytest
from foxglove_client import FoxgloveClient
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String
from test_live_foxglove import free_port

from conftest import REPO, cli_command, write_test_lap
from thermal_mgmt import topics
from thermal_mgmt.bag import open_bag

SWITCH = f'/controller_manager/{topics.SWITCH_SERVICE}'
GAIN = '/pid_controller.control.pid.kp_kg_k_s'
SAMPLE = REPO / 'bags' / 'sample_lap'
LAYOUT = REPO / 'config' / 'foxglove_layout.json'
pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _run(argv, port, spawned, session, interrupt=False):
    """Start `argv`, run `session(client)` against its server, wait for the exit.

    `interrupt`: end the command with SIGINT (Ctrl-C) after the session: `run` stops the graph
    and closes its bag (exit 130; 0 if its lap ended first); the lap need not be waited for.
    """
    proc = spawned.start(argv)

    async def main():
        client = await FoxgloveClient.connect(port, proc)
        try:
            await client.until(lambda: client.server_info is not None, 15, 'serverInfo')
            return await session(client)
        finally:
            await client.close()
    result = asyncio.run(main())
    if interrupt:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode in ((0, 130) if interrupt else (0,)), err.decode()[-3000:]
    return result, out.decode()


async def _parameter(client, name, timeout_s=60):
    """The value of `name` once its node answers (a node's services appear after it starts)."""
    for k in range(int(timeout_s / 0.5)):
        values = await client.get_parameters([name], f'wait-{name}-{k}')
        if name in values:
            return values[name]['value']
        await client.pump(0.5)
    raise AssertionError(f'{name}: no value within {timeout_s} s')


def _layout_switch_panel():
    """(service, CDR request, candidate) of the shipped layout's switch panel.

    The panel holds the request as the app's Service Call panel does, JSON of the request
    type; the app sends it as CDR of that type, as rclpy serialises it here.
    """
    panel = json.loads(LAYOUT.read_text())['configById']['CallService!switch']
    request = json.loads(panel['requestPayload'])
    msg = SetParameters.Request(parameters=[
        ParameterMsg(name=p['name'], value=ParameterValue(**p['value']))
        for p in request['parameters']])
    activate = {p.name: p.value.string_value for p in msg.parameters}['activate']
    return panel['serviceName'], serialize_message(msg), activate


def test_switch_and_gains_from_foxglove_reach_the_graph(tmp_path, spawned):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=120.0)   # longer than the session
    bag_dir, port = tmp_path / 'run', free_port()

    async def session(client):
        assert {'services', 'parameters', 'time'} <= set(client.server_info['capabilities'])
        assert 'playbackControl' not in client.server_info['capabilities']
        await client.subscribe(topics.ACTIVE_CONTROLLER, 60)
        await client.until(lambda: SWITCH in client.services, 60, 'the switch service')
        advertised = client.services[SWITCH]
        assert advertised['type'] == 'rcl_interfaces/srv/SetParameters'
        assert advertised['request']['schemaName'] == 'rcl_interfaces/srv/SetParameters_Request'
        before = await _parameter(client, GAIN)
        await client.ws.send(json.dumps({'op': 'subscribeParameterUpdates',
                                         'parameterNames': [GAIN]}))
        # outside the model's bound kP <= 0: the node's own range check refuses it
        refused = await client.set_parameters(
            [{'name': GAIN, 'value': 5.0, 'type': 'float64'}], 's1')
        assert refused[GAIN]['value'] == before
        assert any('out of range' in s['message'] and GAIN in s['message']
                   for s in client.statuses)
        # an integer for the double gain, as a JSON client sends 2.0
        accepted = await client.set_parameters([{'name': GAIN, 'value': -2}], 's2')
        assert accepted[GAIN]['value'] == -2.0
        # the node's parameter event reaches the subscribed client as an update (no id)
        await client.until(lambda: (client.parameter_values.get(None) or {}).get(
            GAIN, {}).get('value') == -2.0, 15, 'parameter update')
        period = '/pid_controller.control.period_s'      # read-only at run time
        dt = (await client.get_parameters([period], 'g2'))[period]['value']
        fixed = await client.set_parameters([{'name': period, 'value': 2 * dt}], 's3')
        assert fixed[period]['value'] == dt
        service, request, activate = _layout_switch_panel()
        assert service == SWITCH
        encoding, payload = await client.call_service(SWITCH, request, 7)
        assert encoding == 'cdr'
        reply = deserialize_message(payload, SetParameters.Response).results[0]
        assert reply.successful, reply.reason
        # live: the manager's latched active controller turns to the panel's candidate
        await client.until(lambda: any(
            deserialize_message(data, String).data == activate
            for _, data in client.messages.get(topics.ACTIVE_CONTROLLER, [])), 60, activate)
        return before, json.loads(reply.reason), activate

    (before, reply, activate), _ = _run(cli_command(
        'run', '--controller', 'mechanical', '--lap', lap, '--laps', '1', '--rate', '3',
        '--single-process', '--quiet', '--bag', bag_dir, '--foxglove', port), port, spawned,
        session, interrupt=True)
    assert reply['result'] in ('switched', 'pending') and reply['previous'] == 'mechanical'
    with open_bag(bag_dir) as bag:
        active = [m.data for _, m in bag.decoded([topics.ACTIVE_CONTROLLER])]
        events = [m for _, m in bag.decoded(['/parameter_events'])]
    assert active[0] == 'mechanical' and active[-1] == activate == 'ff_pid'   # it switched
    changes = [(e.node, p.name, p.value.double_value) for e in events
               for p in e.changed_parameters]
    # exactly the one accepted change of the gain, from its old value to -2.0
    assert [c for c in changes if c[1] == 'control.pid.kp_kg_k_s'] == [
        ('/pid_controller', 'control.pid.kp_kg_k_s', -2.0)]
    assert before != -2.0


def test_read_only_live_view_looks_and_does_not_act(tmp_path, spawned):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=120.0)   # longer than the session
    bag_dir, port = tmp_path / 'run', free_port()

    async def session(client):
        assert 'services' not in client.server_info['capabilities']
        assert 'playbackControl' not in client.server_info['capabilities']
        before = await _parameter(client, GAIN)      # reading stays allowed
        after = await client.set_parameters([{'name': GAIN, 'value': -3.0}], 's')
        assert after[GAIN]['value'] == before
        assert any('read-only' in s['message'] for s in client.statuses)
        await client.pump(2.0)
        assert client.services == {}
        return before

    _run(cli_command('run', '--controller', 'pid', '--lap', lap, '--laps', '1', '--rate', '4',
                     '--single-process', '--quiet', '--bag', bag_dir, '--foxglove', port,
                     '--foxglove-read-only'), port, spawned, session, interrupt=True)
    with open_bag(bag_dir) as bag:
        events = [m for _, m in bag.decoded(['/parameter_events'])]
    assert not [p for e in events for p in e.changed_parameters
                if p.name == 'control.pid.kp_kg_k_s']


def test_playback_controls_drive_the_player(spawned):
    port = free_port()
    with open_bag(SAMPLE) as bag:
        start_ns = bag.start_ns
    seek_ns = start_ns + 60 * 10**9

    async def session(client):
        info = client.server_info
        assert 'playbackControl' in info['capabilities']
        assert info['dataStartTime'] == {'sec': start_ns // 10**9, 'nsec': start_ns % 10**9}
        assert info['dataEndTime']['sec'] == (start_ns + 80 * 10**9) // 10**9
        await client.until(lambda: client.times, 30, 'server time')
        paused = await client.playback_control(False, 2.0, seek_ns, 'p1')
        assert paused == {'status': 'paused', 'time_ns': seek_ns, 'speed': 2.0,
                          'did_seek': True, 'request_id': 'p1'}
        await client.pump(1.0)
        client.times.clear()
        await client.pump(0.5)
        # paused at the seek: the server's time (the player's /clock) stands at the seek time
        assert client.times and set(client.times) == {seek_ns}
        playing = await client.playback_control(True, 2.0, None, 'p2')
        assert playing['status'] == 'playing' and playing['speed'] == 2.0
        assert seek_ns <= playing['time_ns'] < seek_ns + 10**9
        await client.pump(2.0)
        # two wall seconds later at speed 2: about four bag seconds on
        ran = (max(client.times) - seek_ns) / 1e9
        assert 2.5 < ran < 5.5, ran
        return True

    _, out = _run(cli_command('play', SAMPLE, '--foxglove', port, '--playback-duration', '80',
                              '--quiet'), port, spawned, session)
    assert 'played' in out
