"""The ring's timing with a Foxglove client connected and without (same machine, same run).

    .venv/bin/python bench/bench_live.py [--duration 30] [--slow-client-ms 50] [--smoke]
        [--json] [--record AREA]

Runs `thermal-mgmt run` in real time (rate 1, pid) twice on a lap of `--duration` seconds:
without the live view, then with `--foxglove` and a WebSocket client that subscribes to every
channel and reads one frame every `--slow-client-ms` (a slow client: the server must drop for
it, not hold the graph). From each bag: the plant's step period from the head temperature's
header stamps (the plant's clock at each step): jitter |interval - dt| p50/p99/max and the
share of periods longer than 1.5 dt; and what the client received. Prints both side by side;
compare them as a ratio (the machine is shared).
"""
import argparse
import asyncio
import json
import socket
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import _common
import numpy as np

from thermal_mgmt import topics
from thermal_mgmt.bag import open_bag

REPO = _common.REPO


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


async def _slow_client(port, proc, delay_s):
    import websockets
    while True:
        try:
            ws = await websockets.connect(f'ws://127.0.0.1:{port}', max_size=None,
                                          subprotocols=['foxglove.sdk.v1'])
            break
        except OSError:
            if proc.poll() is not None:
                return 0
            await asyncio.sleep(0.2)
    frames = 0
    async with ws:
        while proc.poll() is None:
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.5)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                op = json.loads(frame)
                if op['op'] == 'advertise':
                    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': c['id'], 'channelId': c['id']} for c in op['channels']]}))
            elif frame[0] == 1:
                struct.unpack_from('<IQ', frame, 1)
                frames += 1
                await asyncio.sleep(delay_s)
    return frames


def _timing(bag_dir, dt_s):
    with open_bag(bag_dir) as bag:
        stamps = np.array([m.header.stamp.sec * 1e9 + m.header.stamp.nanosec
                           for _, m in bag.decoded([topics.HEAD_TEMPERATURE])])
    intervals = np.diff(stamps) / 1e9
    jitter_ms = np.abs(intervals - dt_s) * 1e3
    p50, p99, worst = np.percentile(jitter_ms, [50, 99, 100])
    return {'steps': int(stamps.size), 'jitter_p50_ms': p50, 'jitter_p99_ms': p99,
            'jitter_max_ms': worst, 'long_pct': 100.0 * float(np.mean(intervals > 1.5 * dt_s))}


def _run(workdir, lap, label, foxglove, delay_s):
    bag = workdir / label
    argv = [sys.executable, '-m', 'thermal_mgmt.cli', 'run', '--controller', 'pid', '--lap',
            str(lap), '--laps', '1', '--bag', str(bag), '--json', '--quiet']
    port = _free_port() if foxglove else None
    if port:
        argv += ['--foxglove', str(port)]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    frames = asyncio.run(_slow_client(port, proc, delay_s)) if port else None
    out, err = proc.communicate(timeout=600)
    result = json.loads(out)
    if not result['ok']:
        raise SystemExit(f'{label}: run failed: {err.decode()[-2000:]}')
    return dict(_timing(bag, result['run']['dt_s']), client_frames=frames)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=30.0, help='lap length, s')
    parser.add_argument('--slow-client-ms', type=float, default=50.0,
                        help='the client reads one frame per this many ms')
    _common.add_options(parser)
    args = parser.parse_args()
    if args.smoke:
        args.duration = 3.0
    with tempfile.TemporaryDirectory(prefix='bench_live_') as tmp:
        workdir = Path(tmp)
        lap = _common.write_lap(workdir / 'lap.csv', duration_s=args.duration)
        rows = {'without': _run(workdir, lap, 'without', False, 0.0),
                'with client': _run(workdir, lap, 'with', True, args.slow_client_ms / 1e3)}
    keys = ['steps', 'jitter_p50_ms', 'jitter_p99_ms', 'jitter_max_ms', 'long_pct',
            'client_frames']
    lines = [f'{"":16s}' + ''.join(f'{k:>15s}' for k in keys)]
    for name, row in rows.items():
        cells = ''.join(f'{row[k]:>15.3f}' if isinstance(row[k], float) else f'{row[k]!s:>15s}'
                        for k in keys)
        lines.append(f'{name:16s}{cells}')
    base, live = rows['without'], rows['with client']
    long_ratio = live['long_pct'] / base['long_pct'] if base['long_pct'] else float('nan')
    p99_ratio = live['jitter_p99_ms'] / base['jitter_p99_ms'] if base['jitter_p99_ms'] else \
        float('nan')
    lines.append(f'ratio with/without: p99 jitter {p99_ratio:.2f}, long periods {long_ratio:.2f}')
    figures = {f'{name} {k}': row[k] for name, row in rows.items() for k in keys}
    figures.update({'ratio p99 jitter with/without': p99_ratio,
                    'ratio long periods with/without': long_ratio})
    _common.report(args, 'bench_live', figures, text='\n'.join(lines))

if __name__ == '__main__':
    main()
