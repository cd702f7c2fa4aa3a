"""The graph in real time for an hour on a looping lap: memory growth, losses, misses, bag size.

    .venv/bin/python bench/bench_soak.py [--minutes 60] [--smoke] [--controller ff_pid]
                                         [--window-minutes 10] [--json]

Runs `run` in real time (one process per node, recorded) on the default lap, looped for
--minutes (`--smoke`: 20 s, windows of 5 s: the bench itself checked in seconds). Beside it, a
sampler reads every node process's resident memory (VmRSS) and the bag's size on disk every
SAMPLE_S seconds. Reports, as JSON with --json:
- per node: RSS at the start and the end, and its growth in MiB per hour (least-squares slope
  over the samples after the first WARMUP_SHARE of the run: start-up allocations are not growth);
- messages lost: the recorder's per-topic count (the rmw's message-lost events) and the steps the
  bag lacks (plant steps run minus head temperatures recorded);
- missed periods per window (`analysis.timing_metrics` on each window's steps, as `analyze`);
- the bag's size against its prediction: the bytes per second of the first PREDICT_SHARE of the
  run, extrapolated linearly to its end (a bag that grows faster than the run leaks per message).
A run shorter than an hour also gets each figure extrapolated to one hour with the measured
slope (`extrapolated_to_60_min`), marked as such.
"""
import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import time
import types
from pathlib import Path

import _common
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from thermal_mgmt import analysis, topics  # noqa: E402
from thermal_mgmt.bag import open_bag  # noqa: E402
from thermal_mgmt.graph.launcher import RunOptions, run_graph  # noqa: E402
from thermal_mgmt.model.lap import load_lap  # noqa: E402
from thermal_mgmt.paths import default_lap_path  # noqa: E402

SAMPLE_S = 5.0
SMOKE_S = 6.0
SMOKE_WINDOW_S = 2.0
SMOKE_SAMPLE_S = 0.5
WARMUP_SHARE = 0.1    # RSS slope over the samples after this share of the run
PREDICT_SHARE = 0.1   # the bag's bytes per second from this first share of the run
MIB = 1024 * 1024


def _rss_bytes(pid):
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _dir_bytes(path):
    try:
        return sum(f.stat().st_size for f in Path(path).glob('*.mcap'))
    except OSError:
        return 0


class Sampler(threading.Thread):
    """RSS of each node process and the bag's size, every `period_s`, until stopped."""

    def __init__(self, period_s, bag_dir):
        super().__init__(name='soak-sampler', daemon=True)
        self.period_s, self.bag_dir = period_s, bag_dir
        self.pids = {}
        self.rss = {}        # name -> [(t, bytes)]
        self.bag = []        # [(t, bytes)]
        self.t0 = None
        self._done = threading.Event()

    def begin(self, run):
        self.pids = dict(run.processes.pids())
        self.pids['launcher'] = os.getpid()
        self.t0 = time.monotonic()
        self.start()

    def run(self):
        while not self._done.is_set():
            t = time.monotonic() - self.t0
            for name, pid in self.pids.items():
                rss = _rss_bytes(pid)
                if rss is not None:
                    self.rss.setdefault(name, []).append((t, rss))
            self.bag.append((t, _dir_bytes(self.bag_dir)))
            self._done.wait(self.period_s)

    def finish(self):
        self._done.set()
        if self.is_alive():
            self.join(self.period_s + 1)


def _slope_per_hour(samples, since_s):
    """Least-squares slope of (t, value) after `since_s`, in value per hour (nan if < 3)."""
    pts = [(t, v) for t, v in samples if t >= since_s]
    if len(pts) < 3:
        return math.nan
    t, v = np.array(pts, dtype=float).T
    return float(np.polyfit(t, v, 1)[0] * 3600.0)


def _windows(series, window_s):
    """missed periods and periods of each window of `window_s` of the run's steps."""
    stamps, answers = series.stamps_ns, series.answer_stamps_ns
    start, out = stamps[0], []
    edges = np.arange(start, stamps[-1] + 1, int(window_s * 1e9))
    for lo in edges:
        hi = lo + int(window_s * 1e9)
        part = types.SimpleNamespace(
            info=series.info, stamps_ns=stamps[(stamps >= lo) & (stamps < hi)],
            answer_stamps_ns=answers[(answers >= lo) & (answers < hi + int(1e9))])
        timing = analysis.timing_metrics(part)
        if timing:
            out.append({'window_start_s': round((lo - start) / 1e9, 1),
                        'periods': timing['periods'], 'missed_periods': timing['missed_periods'],
                        'period_jitter_p99_ms': round(timing['period_jitter_p99_ms'], 3)})
    return out


def _bag_prediction(samples, duration_s):
    """The bag size the first PREDICT_SHARE of the run predicts for its end (bytes)."""
    early = [(t, b) for t, b in samples if 0 < t <= PREDICT_SHARE * duration_s and b > 0]
    if len(early) < 2:
        return None
    (t0, b0), (t1, b1) = early[0], early[-1]
    if t1 <= t0:
        return None
    return b0 + (b1 - b0) / (t1 - t0) * (duration_s - t0)


def soak(duration_s, window_s, sample_s, controller, progress):
    """Run and measure; the report dict."""
    work = Path(tempfile.mkdtemp(prefix='bench_soak_'))
    bag_dir = work / 'bag'
    lap = load_lap(default_lap_path())
    period_s = 0.01
    steps = int(round(duration_s / period_s))
    sampler = Sampler(sample_s, bag_dir)
    try:
        result = run_graph(RunOptions(
            controller=controller, rate=1.0, laps=int(duration_s // lap.duration_s) + 2,
            max_steps=steps, bag_dir=str(bag_dir), on_started=sampler.begin,
            progress=progress, quiet=True))
    finally:
        sampler.finish()
    if result.interrupted:
        raise SystemExit(130)
    series = analysis.read_run(bag_dir)
    with open_bag(bag_dir) as bag:
        # /graph/ready is the start handshake, overwritten on purpose (as the launcher counts)
        lost = {t: n for t, n in bag.messages_lost.items() if t != topics.GRAPH_READY}
        size = bag.size_bytes
    since = WARMUP_SHARE * duration_s
    nodes = {}
    for name, samples in sorted(sampler.rss.items()):
        nodes[name] = {'rss_start_mib': round(samples[0][1] / MIB, 1),
                       'rss_end_mib': round(samples[-1][1] / MIB, 1),
                       'rss_growth_mib_per_hour': round(_slope_per_hour(samples, since) / MIB, 2)}
    predicted = _bag_prediction(sampler.bag, duration_s)
    recorded_steps = int(series.stamps_ns.size)
    windows = _windows(series, window_s)
    bag_growth = _slope_per_hour(sampler.bag, since)
    report = {
        'duration_s': duration_s, 'controller': controller, 'ok': result.ok,
        'crashed': result.crashed, 'samples': len(sampler.bag),
        'nodes': nodes,
        'messages_lost': {'by_topic': lost, 'steps_run': steps,
                          'steps_recorded': recorded_steps,
                          'steps_missing': max(steps - recorded_steps, 0)},
        'window_s': window_s, 'missed_periods_by_window': windows,
        'missed_periods': sum(w['missed_periods'] for w in windows),
        'bag': {'bytes': size, 'predicted_bytes': int(predicted) if predicted else None,
                'ratio_to_prediction': round(size / predicted, 4) if predicted else None,
                'growth_mib_per_hour': round(bag_growth / MIB, 1)},
    }
    if duration_s < 3600:
        scale = 3600.0 / duration_s
        report['extrapolated_to_60_min'] = {
            'note': f'measured over {duration_s / 60:.1f} min; growth and counts scaled by the '
                    f'measured slope / rate to 60 min',
            'rss_end_mib': {n: round(v['rss_end_mib'] + v['rss_growth_mib_per_hour']
                                     * (3600.0 - duration_s) / 3600.0, 1)
                            for n, v in nodes.items()},
            'bag_mib': round((size + bag_growth * (3600.0 - duration_s) / 3600.0) / MIB, 1),
            'missed_periods': round(report['missed_periods'] * scale),
            'steps_missing': round(report['messages_lost']['steps_missing'] * scale),
        }
    shutil.rmtree(work, ignore_errors=True)
    return report


def main():
    """Parse, soak, print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--minutes', type=float, default=60.0, help='duration (default 60)')
    ap.add_argument('--window-minutes', type=float, default=10.0,
                    help='missed periods per window of this length (default 10)')
    ap.add_argument('--controller', default='ff_pid', help='active controller (default ff_pid)')
    ap.add_argument('--json', action='store_true', help='print JSON only')
    _common.add_options(ap)   # --smoke: SMOKE_S s, windows of SMOKE_WINDOW_S s; --record AREA
    args = ap.parse_args()
    if args.minutes <= 0 or args.window_minutes <= 0:
        ap.error('--minutes and --window-minutes must be > 0')
    duration = SMOKE_S if args.smoke else args.minutes * 60.0
    window = SMOKE_WINDOW_S if args.smoke else args.window_minutes * 60.0
    sample = SMOKE_SAMPLE_S if args.smoke else SAMPLE_S
    report = soak(duration, window, sample, args.controller,
                  progress=lambda text: print(f'  {text}', file=sys.stderr))
    _common.save(args, 'bench_soak', report)
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f'{duration / 60:.1f} min real time, {args.controller}, ok={report["ok"]}')
    for name, n in report['nodes'].items():
        print(f'  {name:40s} RSS {n["rss_start_mib"]:7.1f} -> {n["rss_end_mib"]:7.1f} MiB, '
              f'{n["rss_growth_mib_per_hour"]:+7.2f} MiB/h')
    lost = report['messages_lost']
    print(f'  messages lost: {lost["by_topic"] or 0}; steps missing {lost["steps_missing"]} of '
          f'{lost["steps_run"]}')
    for w in report['missed_periods_by_window']:
        print(f'  window at {w["window_start_s"]:7.1f} s: {w["missed_periods"]} missed of '
              f'{w["periods"]} periods (jitter p99 {w["period_jitter_p99_ms"]} ms)')
    b = report['bag']
    print(f'  bag {b["bytes"] / MIB:.1f} MiB, predicted {(b["predicted_bytes"] or 0) / MIB:.1f} '
          f'MiB (ratio {b["ratio_to_prediction"]}), {b["growth_mib_per_hour"]} MiB/h')
    if 'extrapolated_to_60_min' in report:
        print(f'  extrapolated to 60 min: {json.dumps(report["extrapolated_to_60_min"])}')


if __name__ == '__main__':
    main()
