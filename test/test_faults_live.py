"""The live view abused: 20 clients connecting and leaving in a loop, sending malformed frames.

Two real-time runs of the same lap with `--foxglove`: one without clients (the noise of this
machine), one with 20 clients that connect, send malformed frames (random bytes, broken JSON,
unknown ops, subscriptions to channels that do not exist, client-publish frames without a
channel), and leave, cleanly or by dropping the TCP connection, again and again. The server
stays up (a well-behaved client still gets the graph's channels at the end, no node exited) and
the control ring's missed periods stay within the noise of the run without clients.
"""
import asyncio
import json
import random
import threading

import pytest
import websockets
from test_live_foxglove import SUBPROTOCOLS, free_port

from conftest import cli_command, wait_for_line, write_test_lap
from thermal_mgmt import topics

CLIENTS = 20
RUN_S = 20.0
# within the noise: the abused run misses at most this many more periods than the quiet one
# (per cent of the run's periods; the quiet run's own spread on this machine is of that order)
NOISE_PCT = 0.5


def _malformed(rng):
    """A few frames no Foxglove server should accept."""
    return rng.sample([
        bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 64))),
        b'\x01' + bytes(12),                                     # publish, unknown channel
        '{"op": ',                                               # broken JSON
        json.dumps({'op': 'nonsense', 'x': [1, 2]}),
        json.dumps({'op': 'subscribe', 'subscriptions': [{'id': -1, 'channelId': 99999}]}),
        json.dumps({'op': 'unsubscribe', 'subscriptionIds': ['a']}),
        json.dumps({'op': 'advertise', 'channels': [{'id': 'x'}]}),
        'x' * rng.randrange(1, 2000),                            # text, not JSON
    ], 4)


async def _abuser(url, stop, counts, seed):
    rng = random.Random(seed)
    while not stop.is_set():
        try:
            ws = await websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None,
                                          open_timeout=5)
        except (OSError, websockets.InvalidHandshake, asyncio.TimeoutError):
            counts['refused'] += 1
            await asyncio.sleep(0.2)
            continue
        counts['connected'] += 1
        try:
            for frame in _malformed(rng):
                await ws.send(frame)
            await asyncio.sleep(rng.uniform(0.05, 0.4))
        except websockets.ConnectionClosed:
            counts['closed_by_server'] += 1
        finally:
            if rng.random() < 0.5:
                await ws.close()
            else:
                ws.transport.abort()   # gone without a close frame
        await asyncio.sleep(rng.uniform(0.05, 0.3))


def _abuse(port, stop, counts):
    async def main():
        url = f'ws://127.0.0.1:{port}'
        await asyncio.gather(*(_abuser(url, stop, counts, seed) for seed in range(CLIENTS)))
    asyncio.run(main())


async def _channels(port):
    """The topics a well-behaved client is advertised."""
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS,
                                  max_size=None, open_timeout=10) as ws:
        seen = set()
        while topics.HEAD_TEMPERATURE not in seen:
            op = json.loads(await asyncio.wait_for(_text(ws), 10))
            if op.get('op') == 'advertise':
                seen.update(c['topic'] for c in op['channels'])
        return seen


async def _text(ws):
    while True:
        frame = await ws.recv()
        if isinstance(frame, str):
            return frame


def _run(spawned, tmp_path, name, abuse):
    lap = write_test_lap(tmp_path / f'{name}.csv', duration_s=RUN_S)
    port = free_port()
    proc = spawned.start(cli_command('run', '--controller', 'pid', '--lap', lap, '--laps', 1,
                                     '--bag', tmp_path / name, '--foxglove', port,
                                     '--candidates', 'pid', '--json'))
    wait_for_line(proc.stderr, 'graph up', 120)
    counts = {'connected': 0, 'refused': 0, 'closed_by_server': 0}
    stop = threading.Event()
    thread = threading.Thread(target=_abuse, args=(port, stop, counts), daemon=True)
    if abuse:
        thread.start()
        stop.wait(RUN_S - 6.0)   # the abuse lasts most of the run
        stop.set()
        thread.join(30)
    advertised = asyncio.run(_channels(port))   # the server is up and serves the graph
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err.decode()[-2000:]
    result = json.loads(out)
    assert result['crashed'] == []   # the server process did not exit
    return result, advertised, counts, tmp_path / name


def _timing(bag):
    from thermal_mgmt.analysis import read_run, timing_metrics
    return timing_metrics(read_run(bag))


@pytest.mark.slow
@pytest.mark.ros
def test_live_view_abused(realtime_alone, spawned, tmp_path):
    _, quiet_topics, _, quiet_bag = _run(spawned, tmp_path, 'quiet', abuse=False)
    _, abused_topics, counts, abused_bag = _run(spawned, tmp_path, 'abused', abuse=True)
    assert counts['connected'] >= 2 * CLIENTS, counts   # every client came and went, again
    assert topics.HEAD_TEMPERATURE in abused_topics and abused_topics >= quiet_topics - {'/rosout'}
    quiet, abused = _timing(quiet_bag), _timing(abused_bag)
    print(f'missed periods: quiet {quiet["missed_periods"]} of {quiet["periods"]}, abused '
          f'{abused["missed_periods"]} of {abused["periods"]}; clients {counts}')
    assert abused['missed_pct'] <= quiet['missed_pct'] + NOISE_PCT, (quiet, abused, counts)
