"""`run --foxglove` / `play --foxglove`: a real WebSocket client against the live server.

The client speaks the Foxglove WebSocket protocol with the `websockets` package: JSON
serverInfo/advertise/subscribe, binary message data (opcode 1: subscription id u32, log time
u64, CDR payload) and time (opcode 2: u64). The SDK's server names the protocol
`foxglove.sdk.v1`; the client offers that and the older `foxglove.websocket.v1`.
"""
import asyncio
import json
import socket
import struct
import subprocess
import time

import pytest
import websockets
from rclpy.serialization import deserialize_message

from conftest import REPO, cli_command, write_test_lap
from thermal_mgmt import topics
from thermal_mgmt.bag import msgdefs, open_bag

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
# A subscription sent in the same instant as the advertisement was seen refused by the SDK's
# server ("unknown channel") now and then; a client subscribes a moment after it.
SUBSCRIBE_DELAY_S = 0.3
SAMPLE = REPO / 'bags' / 'sample_lap'
STAMPED = (topics.HEAD_TEMPERATURE, topics.WATER_TEMPERATURE)
# Sim-time stamps here are below this (an hour); wall time is ~1.8e18 ns. Only bounds that
# another sim-time graph in the same domain cannot break are checked (a shared machine).
SIM_TIME_LIMIT_NS = 3600 * 10**9


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


async def _watch(port, proc, connect_timeout_s=90.0):
    """Subscribe to every advertised channel until `proc` exits; (channels, messages, times)."""
    deadline = time.monotonic() + connect_timeout_s
    while True:
        try:
            ws = await websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS,
                                          max_size=None)
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError('no Foxglove server to connect to') from None
            await asyncio.sleep(0.2)
    channels, subscribed, messages, times = {}, {}, {}, []
    pending, due = [], None     # advertised, subscribed a moment later (as a user would)
    async with ws:
        assert ws.subprotocol in SUBPROTOCOLS
        end = None
        while end is None or time.monotonic() < end:
            if end is None and proc.poll() is not None:
                end = time.monotonic() + 0.5
            if pending and time.monotonic() >= due:
                await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': pending}))
                pending = []
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.1)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                op = json.loads(frame)
                if op['op'] == 'advertise':
                    for channel in op['channels']:
                        channels[channel['id']] = channel
                        sub_id = len(subscribed) + 1
                        subscribed[sub_id] = channel['topic']
                        pending.append({'id': sub_id, 'channelId': channel['id']})
                    due = time.monotonic() + SUBSCRIBE_DELAY_S
            elif frame[0] == 1:
                sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
                messages.setdefault(subscribed[sub_id], []).append((log_time, frame[13:]))
            elif frame[0] == 2:
                times.append(struct.unpack_from('<Q', frame, 1)[0])
    return {c['topic']: c for c in channels.values()}, messages, times


def _watch_command(argv, port, spawned):
    proc = spawned.start(argv)
    try:
        channels, messages, times = asyncio.run(_watch(port, proc))
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, out.decode(), err.decode(), channels, messages, times


def _by_stamp(pairs):
    """{header stamp ns: temperature} of decoded sensor_msgs/Temperature messages."""
    return {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m.temperature for m in pairs}


def _decode(type_name, payloads):
    cls = msgdefs.message_class(type_name)
    return [deserialize_message(data, cls) for _, data in payloads]


def test_run_serves_every_topic_with_the_bag_values(tmp_path, spawned):
    lap = write_test_lap(tmp_path / 'lap.csv', duration_s=20.0)
    bag_dir, port = tmp_path / 'live', free_port()
    code, out, err, channels, messages, times = _watch_command(cli_command(
        'run', '--controller', 'pid', '--lap', lap, '--laps', '1', '--rate', '10', '--json',
        '--quiet', '--bag', bag_dir, '--foxglove', port, '--max-bag-duration', '2',
        '--single-process'),
        port, spawned)
    assert code == 0, err[-3000:]
    result = json.loads(out)
    assert result['ok'] and result['metrics']
    with open_bag(bag_dir) as bag:
        assert len(bag.files) >= 10            # the run's bag split every 2 s of sim time
        recorded = {t.name: t.type for t in bag.topics()}
        values = {t: _by_stamp(msg for _, msg in bag.decoded([t])) for t in STAMPED}
        start_ns, end_ns = bag.start_ns, bag.end_ns
    missing = set(recorded) - set(channels)
    assert not missing, f'not advertised: {missing}'
    for name, type_name in recorded.items():
        channel = channels[name]
        assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
        assert channel['schemaName'] == type_name
        assert channel['schema'] == msgdefs.message_definition(type_name)
    for name in STAMPED:
        live = _by_stamp(_decode(recorded[name], messages.get(name, [])))
        common = set(live) & set(values[name])
        # 100 Hz topics at 10x real time: the viewer keeps up with most of them
        assert len(common) > 0.5 * len(values[name]), (name, len(common), len(values[name]))
        assert all(live[s] == values[name][s] for s in common)
    # the server's time is the graph's sim clock (not wall time) and reached the run's end
    assert times and all(t < SIM_TIME_LIMIT_NS for t in times)
    assert max(times) >= end_ns - 10**9 and start_ns < end_ns


def test_play_serves_the_bag(spawned):
    port = free_port()
    code, out, err, channels, messages, times = _watch_command(cli_command(
        'play', SAMPLE, '--rate', '5', '--clock', '100', '--playback-duration', '10',
        '--foxglove', port, '--quiet'), port, spawned)
    assert code == 0, err[-3000:]
    assert f'Foxglove server on ws://127.0.0.1:{port}' in err
    with open_bag(SAMPLE) as bag:
        values = _by_stamp(msg for m, msg in bag.decoded([topics.HEAD_TEMPERATURE])
                           if m.log_time_ns <= bag.start_ns + 10 * 10**9)
    live = _by_stamp(_decode('sensor_msgs/msg/Temperature',
                             messages.get(topics.HEAD_TEMPERATURE, [])))
    assert live and set(live) <= set(values)
    assert all(live[s] == values[s] for s in live)
    # the bag's clock (its run started at 0 s), not wall time, up to the playback's end
    assert times and all(t < SIM_TIME_LIMIT_NS for t in times)
    assert max(times) >= 9 * 10**9


def test_non_local_bind_warns_once_and_busy_port_is_one_line(tmp_path):
    result = subprocess.run(cli_command('run', '--laps', '0', '--foxglove', free_port(),
                                        '--foxglove-host', '0.0.0.0', '--no-bag'),
                            capture_output=True, text=True, timeout=60)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 2, result.stderr
    assert 'warning' in lines[0] and 'network' in lines[0] and '--laps 0' in lines[1]
    with socket.create_server(('127.0.0.1', 0)) as busy:
        port = busy.getsockname()[1]
        result = subprocess.run(cli_command('play', SAMPLE, '--foxglove', port),
                                capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert f'--foxglove {port}: cannot listen' in result.stderr
